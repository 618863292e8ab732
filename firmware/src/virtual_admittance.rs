//! The virtual-admittance (VA) controller `G_va`: from the EMF error
//! `x = v_r - v` to the current reference `i_r = G_va x` (Fig. 1(b)).
//!
//! Two designs (both Tustin-discretised, both isotropic, written in
//! complex-vector form on `x = x_d + j x_q`):
//!
//! * **Conventional** (eq. Gvreg_conv): `G_va = Y_v`, the target admittance
//!   (eq. yv)
//!   ```text
//!   Y_v(s) = 1 / (s L_v + R_v + j omega_g L_v) = (1/L_v) / (s - p_c),
//!   p_c = -R_v/L_v - j omega_g
//!   ```
//!   i.e. `G^dd = G^qq = (s L_v + R_v)/((s L_v + R_v)^2 + (omega_g L_v)^2)` and
//!   `G^dq = -G^qd = omega_g L_v / (...)` (eqs. Gva_conv_dd_qq, Gva_conv_dq_qd).
//!
//! * **IMC** (eq. Gvreg_prop): `G_va = G_ireg^-1 (G_ff - I + (G_Lf + G_ireg + G_dec) Y_v)`,
//!   which in complex-vector form, with `a = k_i/k_p` and
//!   `N_L(s) = L_f s^2 + (R_f + k_p) s + k_i`, is
//!   ```text
//!   G_va(s) = (G_ff(s) - 1) s / (k_p (s + a))  +  N_L(s) / (k_p L_v (s + a)(s - p_c))
//!           = d + g_e(s)/k_p + (r_a - (a/k_p) g_e(s)) / (s + a) + r_c / (s - p_c)
//!   g_e = G_ff - 1,  d = L_f/(k_p L_v),
//!   r_a = N_L(-a) / (k_p L_v (-a - p_c)),  r_c = N_L(p_c) / (k_p L_v (p_c + a)).
//!   ```
//!   Its dq matrix is the paper's closed form (eqs. Gva_prop_dd_qq,
//!   Gva_prop_dq_qd, [`ImcClosedForm`]); the tests check the two agree.
//!   With the paper's tuning (`k_i/k_p = R_f/L_f`) `N_L(-a) = 0`, so `r_a = 0`.
//!
//! The realisation follows that sum: the feedforward filter of `g_e` (its
//! state is the filtered EMF error), one real-pole section `1/(s + a)` and
//! one complex-pole section `r_c/(s - p_c)`. Only `g_e` depends on `f_ff`,
//! and its state is a physical signal, so retuning `f_ff` online keeps the
//! state and is bumpless. No pole cancellation is realised (the closed form's
//! cancelled pole `-sigma + j omega_g` of the dq pair never appears) and
//! coincident poles (`f_ff = R_f/(2 pi L_f)`) need no special case.
//!
//! Anti-windup: the caller limits `|i_r|` with [`VirtualAdmittance::limit`],
//! which scales the whole VA state with the output (see there), so the VA
//! states do not wind up during limiting.

use crate::discretise::{polyval, FirstOrder, RealSection, Section, SectionState, Tustin};
use crate::feedforward::{Feedforward, FeedforwardFilter};
use crate::params::Design;
use crate::real::Real;
use num_complex::Complex;

/// Which virtual-admittance design.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VaDesign {
    /// `G_va = Y_v` (eq. Gvreg_conv).
    Conventional,
    /// Internal-model-control design (eq. Gvreg_prop).
    Imc,
}

/// The target admittance `Y_v(s)` (eq. yv) in complex-vector form.
pub fn y_v<T: Real>(d: &Design<T>, s: Complex<T>) -> Complex<T> {
    (s * d.l_v_h + Complex::new(d.r_v_ohm, d.omega_g_rad_s * d.l_v_h)).inv()
}

/// The continuous `G_va(s)` of either design, as the sum realised in the
/// firmware (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VaContinuous<T> {
    /// The design.
    pub design: VaDesign,
    /// Direct term `d` \[S\].
    pub d: T,
    /// `1/k_p` for the feedforward compensation (`0` for the conventional design) \[S\].
    pub inv_k_p: T,
    /// Real pole magnitude `a = k_i/k_p` [rad/s].
    pub a: T,
    /// Residue `r_a` at `-a` [S/s].
    pub r_a: Complex<T>,
    /// The complex-pole section `r_c/(s - p_c)`.
    pub c: FirstOrder<T>,
    /// The feedforward it compensates.
    pub feedforward: Feedforward<T>,
}

impl<T: Real> VaContinuous<T> {
    /// `G_va` of `design.va` for `design` (any feedforward mode).
    pub fn new(design: &Design<T>) -> Self {
        Self::with_feedforward(design, design.feedforward)
    }

    /// `G_va` with another feedforward (an online retune).
    ///
    /// Inlined, so that `design` need not be in memory and the
    /// controller's constructor writes every coefficient in place (no
    /// `memcpy` of the design into the controller).
    #[inline(always)]
    pub fn with_feedforward(design: &Design<T>, feedforward: Feedforward<T>) -> Self {
        let zero = Complex::new(T::zero(), T::zero());
        let l_v = design.l_v_h;
        let p_c = Complex::new(-design.r_v_ohm / l_v, -design.omega_g_rad_s);
        match design.va {
            VaDesign::Conventional => Self {
                design: VaDesign::Conventional,
                d: T::zero(),
                inv_k_p: T::zero(),
                a: design.k_i / design.k_p,
                r_a: zero,
                c: FirstOrder {
                    p: p_c,
                    r: Complex::new(T::one() / l_v, T::zero()),
                },
                feedforward,
            },
            VaDesign::Imc => {
                let (k_p, l_f) = (design.k_p, design.l_f_h);
                let a = design.k_i / k_p;
                let n_l = [l_f, design.r_f_ohm + k_p, design.k_i];
                let scale = k_p * l_v;
                let minus_a = Complex::new(-a, T::zero());
                Self {
                    design: VaDesign::Imc,
                    d: l_f / scale,
                    inv_k_p: T::one() / k_p,
                    a,
                    r_a: polyval(&n_l, minus_a) / ((minus_a - p_c) * scale),
                    c: FirstOrder {
                        p: p_c,
                        r: polyval(&n_l, p_c) / ((p_c - minus_a) * scale),
                    },
                    feedforward,
                }
            }
        }
    }

    /// `G_va(s)` in complex-vector form.
    pub fn eval(&self, s: Complex<T>) -> Complex<T> {
        let g_e = self.feedforward.eval(s) - T::one();
        let inner = Complex::new(self.d, T::zero()) + g_e * self.inv_k_p;
        let real_pole = (self.r_a - g_e * (self.a * self.inv_k_p)) / (s + self.a);
        inner + real_pole + self.c.eval(s)
    }

    /// Tustin-discretised coefficients.
    pub fn discretise(&self, tustin: &Tustin<T>) -> VirtualAdmittance<T> {
        // `g_e = F x - x` with the filtered `F x`, `-x` without feedforward,
        // 0 unfiltered (`VirtualAdmittance::tick`).
        let a_over_k_p = self.a * self.inv_k_p;
        let (d_x, r_x, f_d, f_a) = match self.feedforward {
            Feedforward::LowPass { .. } => (
                self.d - self.inv_k_p,
                self.r_a + a_over_k_p,
                self.inv_k_p,
                a_over_k_p,
            ),
            Feedforward::Off => (
                self.d - self.inv_k_p,
                self.r_a + a_over_k_p,
                T::zero(),
                T::zero(),
            ),
            Feedforward::Unfiltered => (self.d, self.r_a, T::zero(), T::zero()),
        };
        VirtualAdmittance {
            design: self.design,
            d: self.d,
            inv_k_p: self.inv_k_p,
            a_over_k_p: self.a * self.inv_k_p,
            r_a: self.r_a,
            d_x,
            r_x,
            f_d,
            f_a,
            ff: FeedforwardFilter::new(self.feedforward, tustin),
            s_a: tustin.real_section(-self.a, T::one()),
            s_c: tustin.section(self.c),
        }
    }
}

/// The paper's closed form of the IMC `G_va` (eqs. Gva_prop_dd_qq,
/// Gva_prop_dq_qd): polynomial coefficients, lowest power first
/// (`a[k]` is `A_k`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImcClosedForm<T> {
    /// `A_0 .. A_3`.
    pub a: [T; 4],
    /// `B_0 .. B_4`.
    pub b: [T; 5],
    /// `C_0 .. C_2`.
    pub c: [T; 3],
    /// `omega_ff` [rad/s] (`0` for no feedforward).
    pub omega_ff: T,
}

impl<T: Real> ImcClosedForm<T> {
    /// The coefficients for `design`; `None` for unfiltered feedforward,
    /// which the closed form does not cover (`omega_ff -> inf`).
    pub fn new(design: &Design<T>) -> Option<Self> {
        let w_ff = match design.feedforward {
            Feedforward::Off => T::zero(),
            Feedforward::LowPass { f_ff_hz } => T::lit(2.0) * T::PI() * f_ff_hz,
            Feedforward::Unfiltered => return None,
        };
        let (k_p, k_i) = (design.k_p, design.k_i);
        let (l_f, r_f) = (design.l_f_h, design.r_f_ohm);
        let (l_v, r_v) = (design.l_v_h, design.r_v_ohm);
        let w_g = design.omega_g_rad_s;
        let two = T::lit(2.0);
        Some(Self {
            a: [
                k_i * r_v * r_v + k_i * l_v * l_v * w_g * w_g,
                k_p * r_v * r_v + k_p * l_v * l_v * w_g * w_g + two * k_i * l_v * r_v,
                k_i * l_v * l_v + two * k_p * r_v * l_v,
                k_p * l_v * l_v,
            ],
            b: [
                k_i * r_v * w_ff,
                (r_f + k_p) * r_v * w_ff + k_i * (l_v * w_ff + r_v),
                l_f * r_v * w_ff + (r_f + k_p) * (l_v * w_ff + r_v) + k_i * l_v
                    - r_v * r_v
                    - l_v * l_v * w_g * w_g,
                l_f * (l_v * w_ff + r_v) + (r_f + k_p) * l_v - two * l_v * r_v,
                l_f * l_v - l_v * l_v,
            ],
            c: [
                k_i * l_v * w_g,
                k_p * l_v * w_g + l_v * r_f * w_g,
                l_f * l_v * w_g,
            ],
            omega_ff: w_ff,
        })
    }

    fn poly(coeffs_low_first: &[T], s: Complex<T>) -> Complex<T> {
        let mut acc = Complex::new(T::zero(), T::zero());
        for &c in coeffs_low_first.iter().rev() {
            acc = acc * s + c;
        }
        acc
    }

    /// `G^dd(s) = G^qq(s)` (eq. Gva_prop_dd_qq).
    pub fn dd(&self, s: Complex<T>) -> Complex<T> {
        Self::poly(&self.b, s) / ((s + self.omega_ff) * Self::poly(&self.a, s))
    }

    /// `G^dq(s) = -G^qd(s)` (eq. Gva_prop_dq_qd).
    pub fn dq(&self, s: Complex<T>) -> Complex<T> {
        Self::poly(&self.c, s) / Self::poly(&self.a, s)
    }
}

/// Discrete VA coefficients (`Copy`): what the VA *is*.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VirtualAdmittance<T> {
    design: VaDesign,
    d: T,
    inv_k_p: T,
    a_over_k_p: T,
    r_a: Complex<T>,
    /// The tick's coefficients ([`Self::tick`]): of `x` directly and into
    /// the real-pole section, and of the feedforward filter's output `F x`
    /// directly and into that section, for the feedforward mode in use.
    d_x: T,
    r_x: Complex<T>,
    f_d: T,
    f_a: T,
    ff: FeedforwardFilter<T>,
    s_a: RealSection<T>,
    s_c: Section<T>,
}

/// What the VA *remembers* (`Clone`, not `Copy`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VaState<T> {
    /// Feedforward filter of the EMF error (IMC only).
    pub ff: SectionState<T>,
    /// Real-pole section (IMC only).
    pub s_a: SectionState<T>,
    /// Complex-pole section.
    pub s_c: SectionState<T>,
}

impl<T: Real> VirtualAdmittance<T> {
    /// Builds the discrete VA of `design` (plain Tustin at `T_s`).
    pub fn new(design: &Design<T>) -> Self {
        VaContinuous::new(design).discretise(&Tustin::new(design.ts_s))
    }

    /// The design.
    pub fn design(&self) -> VaDesign {
        self.design
    }

    /// The feedforward the IMC design compensates.
    pub fn feedforward(&self) -> Feedforward<T> {
        self.ff.mode()
    }

    /// One step: `i_r = G_va x` for the EMF error `x = v_r - v` (not limited).
    ///
    /// The IMC form is `d x + g_e / k_p + S_a(r_a x - (a/k_p) g_e) + S_c x`
    /// with `g_e = G_e x` the feedforward's error: `F x - x` with the
    /// low-pass `F`, `-x` without feedforward, 0 unfiltered. Its terms are
    /// gathered at design time into
    /// `d_x x + f_d (F x) + S_a(r_x x - f_a (F x)) + S_c x`: low-pass
    /// `d_x = d - 1/k_p`, `r_x = r_a + a/k_p`, `f_d = 1/k_p`, `f_a = a/k_p`;
    /// off the same with `f_d = f_a = 0`; unfiltered `d_x = d`, `r_x = r_a`,
    /// `f_d = f_a = 0`. So a tick forms no `g_e` and does not branch on the
    /// mode; the filter runs in every mode (a switch to the low-pass is
    /// bumpless), and a non-finite filter state reaches the output in
    /// every mode (`0 * NaN` is NaN), so the output guard sees it.
    #[inline(always)]
    pub fn tick(&self, state: &mut VaState<T>, x: Complex<T>) -> Complex<T> {
        let y_c = self.s_c.tick(&mut state.s_c, x);
        match self.design {
            VaDesign::Conventional => y_c,
            VaDesign::Imc => {
                let f_x = self.ff.section.tick(&mut state.ff, x);
                let y_a = self.s_a.tick(&mut state.s_a, self.r_x * x - f_x * self.f_a);
                x * self.d_x + f_x * self.f_d + y_a + y_c
            }
        }
    }

    /// Limits `|i_r|` to `max` (anti-windup by state scaling).
    ///
    /// `G_va` is linear, and after a tick its output is a linear function of
    /// its state (the sections' last inputs and outputs). When `|i_r| > max`
    /// every state variable is scaled by `k = max/|i_r|`: the state then is
    /// the one an input history scaled by `k` would have left, and its output
    /// is exactly the clamped `k i_r`. So the VA's memory never holds more
    /// than the limit accounts for, whichever design and whatever mix of
    /// direct and dynamic terms made the excess. Returns the limited
    /// reference and whether it was limited.
    #[inline(always)]
    pub fn limit(&self, state: &mut VaState<T>, i_r: Complex<T>, max: T) -> (Complex<T>, bool) {
        let mag2 = i_r.norm_sqr();
        if mag2 > max * max {
            // mag2 > max^2 >= 0, so the root is positive and k is in [0, 1).
            let k = max * mag2.recip_sqrt();
            for s in [&mut state.ff, &mut state.s_a, &mut state.s_c] {
                s.u = s.u * k;
                s.y = s.y * k;
            }
            (i_r * k, true)
        } else {
            (i_r, false)
        }
    }

    /// Frequency response at `z` (complex-vector form).
    pub fn eval_z(&self, z: Complex<T>) -> Complex<T> {
        let y_c = self.s_c.eval_z(z);
        match self.design {
            VaDesign::Conventional => y_c,
            VaDesign::Imc => {
                let g_e = self.ff.eval_z(z) - T::one();
                let y_a = self.s_a.eval_z(z) * (self.r_a - g_e * self.a_over_k_p);
                g_e * self.inv_k_p + y_a + y_c + self.d
            }
        }
    }

    /// The state at steady state for a constant EMF error `x`.
    pub fn steady_state(&self, x: Complex<T>) -> VaState<T> {
        let ff = self.ff.steady_state(x);
        let g_e = match self.ff.mode() {
            Feedforward::LowPass { .. } | Feedforward::Unfiltered => {
                Complex::new(T::zero(), T::zero())
            }
            Feedforward::Off => -x,
        };
        VaState {
            ff,
            s_a: self.s_a.steady_state(self.r_a * x - g_e * self.a_over_k_p),
            s_c: self.s_c.steady_state(x),
        }
    }
}

#[cfg(feature = "state-vector")]
impl<T> crate::state_vector::StateVector<T> for VaState<T> {
    const LEN: usize = 3 * SectionState::<T>::LEN;

    fn visit<V: crate::state_vector::Visitor<T>>(&mut self, v: &mut V) {
        use crate::state_vector::Quantity;
        let Self { ff, s_a, s_c } = self;
        // ff filters the EMF error (V); s_a takes `r_a x - a/k_p g_e` (A/s)
        // to a current; s_c takes a voltage to a current.
        ff.visit_as(v, "ff", Quantity::Voltage, Quantity::Voltage);
        s_a.visit_as(v, "s_a", Quantity::CurrentRate, Quantity::Current);
        s_c.visit_as(v, "s_c", Quantity::Voltage, Quantity::Current);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{Params, TABLE_I, TABLE_II_5KW};

    type C = Complex<f64>;
    /// A dq transfer matrix at one frequency, `[[dd, dq], [qd, qq]]`.
    type Mat2<T> = [[Complex<T>; 2]; 2];

    fn design(base: &Params<f64>, va: VaDesign, ff: Feedforward<f64>) -> Design<f64> {
        let mut p = *base;
        p.va = va;
        p.feedforward = ff;
        p.design().unwrap()
    }

    fn jw(f_hz: f64) -> C {
        C::new(0.0, 2.0 * core::f64::consts::PI * f_hz)
    }

    fn log_freqs(f_min: f64, f_max: f64, n: usize) -> impl Iterator<Item = f64> {
        (0..n).map(move |k| f_min * (f_max / f_min).powf(k as f64 / (n - 1) as f64))
    }

    // --- 2x2 complex matrix helpers, test-only ---
    fn diag(x: C) -> Mat2<f64> {
        [[x, C::default()], [C::default(), x]]
    }
    fn add(a: Mat2<f64>, b: Mat2<f64>) -> Mat2<f64> {
        [
            [a[0][0] + b[0][0], a[0][1] + b[0][1]],
            [a[1][0] + b[1][0], a[1][1] + b[1][1]],
        ]
    }
    fn sub(a: Mat2<f64>, b: Mat2<f64>) -> Mat2<f64> {
        [
            [a[0][0] - b[0][0], a[0][1] - b[0][1]],
            [a[1][0] - b[1][0], a[1][1] - b[1][1]],
        ]
    }
    fn mul(a: Mat2<f64>, b: Mat2<f64>) -> Mat2<f64> {
        let mut m = [[C::default(); 2]; 2];
        for (r, row) in m.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = a[r][0] * b[0][c] + a[r][1] * b[1][c];
            }
        }
        m
    }
    fn inv(a: Mat2<f64>) -> Mat2<f64> {
        let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        [
            [a[1][1] / det, -a[0][1] / det],
            [-a[1][0] / det, a[0][0] / det],
        ]
    }
    fn max_rel_diff(a: Mat2<f64>, b: Mat2<f64>) -> f64 {
        let scale = b.iter().flatten().map(|x| x.norm()).fold(0.0, f64::max);
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .map(|(x, y)| (x - y).norm() / scale)
            .fold(0.0, f64::max)
    }

    /// The paper's blocks as real 2x2 matrices, written out independently.
    struct Blocks {
        d: Design<f64>,
    }
    impl Blocks {
        fn g_lf(&self, s: C) -> Mat2<f64> {
            let (l, r, w) = (self.d.l_f_h, self.d.r_f_ohm, self.d.omega_g_rad_s);
            [[s * l + r, C::from(-w * l)], [C::from(w * l), s * l + r]]
        }
        fn g_dec(&self) -> Mat2<f64> {
            let wl = self.d.omega_g_rad_s * self.d.l_f_h;
            [[C::default(), C::from(wl)], [C::from(-wl), C::default()]]
        }
        fn g_ireg(&self, s: C) -> Mat2<f64> {
            diag(C::from(self.d.k_p) + self.d.k_i / s)
        }
        fn g_ff(&self, s: C) -> Mat2<f64> {
            diag(self.d.feedforward.eval(s))
        }
        fn y_v(&self, s: C) -> Mat2<f64> {
            let (l, r, w) = (self.d.l_v_h, self.d.r_v_ohm, self.d.omega_g_rad_s);
            inv([[s * l + r, C::from(-w * l)], [C::from(w * l), s * l + r]])
        }
        /// eq. Gvreg_prop, as matrices.
        fn g_va_imc(&self, s: C) -> Mat2<f64> {
            let sum = add(add(self.g_lf(s), self.g_ireg(s)), self.g_dec());
            let inner = add(sub(self.g_ff(s), diag(C::from(1.0))), mul(sum, self.y_v(s)));
            mul(inv(self.g_ireg(s)), inner)
        }
        /// eq. y with G_del = I.
        fn y_inner(&self, s: C, g_va: Mat2<f64>) -> Mat2<f64> {
            let g = add(self.g_lf(s), add(self.g_dec(), self.g_ireg(s)));
            let rhs = sub(
                add(diag(C::from(1.0)), mul(self.g_ireg(s), g_va)),
                self.g_ff(s),
            );
            mul(inv(g), rhs)
        }
    }

    /// The dq matrix `[[G_R, -G_I], [G_I, G_R]]` of the complex-vector VA,
    /// `G_R(s) = (G(s) + conj G(conj s))/2`, `G_I(s) = (G(s) - conj G(conj s))/(2j)`.
    fn va_matrix(va: &VaContinuous<f64>, s: C) -> Mat2<f64> {
        let (g, g_bar) = (va.eval(s), va.eval(s.conj()).conj());
        let g_r = (g + g_bar) * 0.5;
        let g_i = (g - g_bar) * C::new(0.0, -0.5);
        [[g_r, -g_i], [g_i, g_r]]
    }

    const FEEDFORWARDS: [Feedforward<f64>; 5] = [
        Feedforward::Off,
        Feedforward::LowPass { f_ff_hz: 5.0 },
        Feedforward::LowPass { f_ff_hz: 50.0 },
        Feedforward::LowPass { f_ff_hz: 1500.0 },
        Feedforward::Unfiltered,
    ];

    #[test]
    fn realised_imc_equals_the_matrix_formula_of_eq_gvreg_prop() {
        for base in [TABLE_I, TABLE_II_5KW] {
            for ff in FEEDFORWARDS {
                let d = design(&base, VaDesign::Imc, ff);
                let va = VaContinuous::new(&d);
                let blocks = Blocks { d };
                for f in log_freqs(0.5, 5000.0, 200) {
                    let err = max_rel_diff(va_matrix(&va, jw(f)), blocks.g_va_imc(jw(f)));
                    assert!(err < 1e-12, "{ff:?} f = {f}: {err}");
                }
            }
        }
    }

    #[test]
    fn closed_form_coefficients_match_eq_gvreg_prop() {
        for base in [TABLE_I, TABLE_II_5KW] {
            for ff in [
                Feedforward::Off,
                Feedforward::LowPass { f_ff_hz: 5.0 },
                Feedforward::LowPass { f_ff_hz: 1500.0 },
            ] {
                let d = design(&base, VaDesign::Imc, ff);
                let cf = ImcClosedForm::new(&d).unwrap();
                let blocks = Blocks { d };
                for f in log_freqs(0.5, 5000.0, 200) {
                    let m = blocks.g_va_imc(jw(f));
                    let closed = [[cf.dd(jw(f)), cf.dq(jw(f))], [-cf.dq(jw(f)), cf.dd(jw(f))]];
                    let err = max_rel_diff(closed, m);
                    assert!(err < 1e-10, "{ff:?} f = {f}: {err}");
                }
            }
        }
    }

    #[test]
    fn closed_form_denominator_factors_as_the_pi_zero_times_the_virtual_impedance() {
        // A(s) = (k_p s + k_i) ((s L_v + R_v)^2 + (omega_g L_v)^2): the realised
        // poles -k_i/k_p and -R_v/L_v -+ j omega_g are the closed form's.
        let d = design(
            &TABLE_I,
            VaDesign::Imc,
            Feedforward::LowPass { f_ff_hz: 50.0 },
        );
        let cf = ImcClosedForm::new(&d).unwrap();
        for f in [1.0, 37.0, 500.0] {
            let s = jw(f);
            let z_v = s * d.l_v_h + d.r_v_ohm;
            let a_factored =
                (s * d.k_p + d.k_i) * (z_v * z_v + (d.omega_g_rad_s * d.l_v_h).powi(2));
            let a = ImcClosedForm::poly(&cf.a, s);
            assert!((a - a_factored).norm() < 1e-12 * a.norm());
        }
    }

    #[test]
    fn conventional_is_the_target_admittance() {
        let d = design(
            &TABLE_I,
            VaDesign::Conventional,
            Feedforward::LowPass { f_ff_hz: 50.0 },
        );
        let va = VaContinuous::new(&d);
        let blocks = Blocks { d };
        for f in log_freqs(1.0, 2000.0, 50) {
            assert!(max_rel_diff(va_matrix(&va, jw(f)), blocks.y_v(jw(f))) < 1e-14);
        }
    }

    #[test]
    fn imc_inner_admittance_equals_target_without_delay_and_conventional_does_not() {
        for base in [TABLE_I, TABLE_II_5KW] {
            for ff in FEEDFORWARDS {
                let d_imc = design(&base, VaDesign::Imc, ff);
                let d_conv = design(&base, VaDesign::Conventional, ff);
                let (imc, conv) = (VaContinuous::new(&d_imc), VaContinuous::new(&d_conv));
                let blocks = Blocks { d: d_imc };
                let mut worst_conv: f64 = 0.0;
                for f in log_freqs(1.0, 2000.0, 300) {
                    let s = jw(f);
                    let target = blocks.y_v(s);
                    let err = max_rel_diff(blocks.y_inner(s, va_matrix(&imc, s)), target);
                    assert!(err < 1e-9, "IMC {ff:?} at {f} Hz: {err}");
                    worst_conv = worst_conv
                        .max(max_rel_diff(blocks.y_inner(s, va_matrix(&conv, s)), target));
                }
                assert!(worst_conv > 0.1, "conventional {ff:?}: {worst_conv}");
            }
        }
    }

    #[test]
    fn paper_tuning_puts_a_zero_on_the_current_loop_pole() {
        let d = design(
            &TABLE_I,
            VaDesign::Imc,
            Feedforward::LowPass { f_ff_hz: 50.0 },
        );
        let va = VaContinuous::new(&d);
        assert!(va.r_a.norm() < 1e-12 * va.c.r.norm());
    }

    #[test]
    fn discrete_is_the_tustin_image_of_the_continuous() {
        for va_design in [VaDesign::Conventional, VaDesign::Imc] {
            for ff in FEEDFORWARDS {
                let d = design(&TABLE_I, va_design, ff);
                let t = Tustin::new(d.ts_s);
                let cont = VaContinuous::new(&d);
                let disc = cont.discretise(&t);
                for f in log_freqs(1.0, 1900.0, 60) {
                    for sign in [1.0, -1.0] {
                        let z = (jw(sign * f) * d.ts_s).exp();
                        let expected = cont.eval(t.s_of_z(z));
                        assert!((disc.eval_z(z) - expected).norm() < 1e-9 * expected.norm());
                    }
                }
            }
        }
    }

    #[test]
    fn f32_imc_response_stays_within_half_a_percent_and_degree_of_f64_at_50_khz() {
        for ff in [
            Feedforward::LowPass { f_ff_hz: 150.0 },
            Feedforward::LowPass { f_ff_hz: 1500.0 },
            Feedforward::Off,
            Feedforward::Unfiltered,
        ] {
            let mut p64 = TABLE_II_5KW;
            p64.feedforward = ff;
            let va64 = VirtualAdmittance::new(&p64.design().unwrap());
            let va32 = VirtualAdmittance::new(&Params::<f32>::from_f64(&p64).design().unwrap());
            let ts = 1.0 / p64.f_s_hz;
            // Coefficient quantisation: the f32 coefficients' exact response.
            let cast = |c: Complex<f32>| C::new(f64::from(c.re), f64::from(c.im));
            let va32_in_64 = VirtualAdmittance {
                design: va32.design,
                d: f64::from(va32.d),
                inv_k_p: f64::from(va32.inv_k_p),
                a_over_k_p: f64::from(va32.a_over_k_p),
                r_a: cast(va32.r_a),
                d_x: f64::from(va32.d_x),
                r_x: cast(va32.r_x),
                f_d: f64::from(va32.f_d),
                f_a: f64::from(va32.f_a),
                ff: FeedforwardFilter {
                    mode: ff,
                    section: RealSection {
                        a: f64::from(va32.ff.section.a),
                        g: f64::from(va32.ff.section.g),
                    },
                },
                s_a: RealSection {
                    a: f64::from(va32.s_a.a),
                    g: f64::from(va32.s_a.g),
                },
                s_c: Section {
                    a: cast(va32.s_c.a),
                    g: cast(va32.s_c.g),
                },
            };
            for f in log_freqs(1.0, 0.4 * p64.f_s_hz, 400) {
                for sign in [1.0, -1.0] {
                    let z = (jw(sign * f) * ts).exp();
                    let (h64, h32) = (va64.eval_z(z), va32_in_64.eval_z(z));
                    let mag = (h32.norm() / h64.norm() - 1.0).abs();
                    let deg = (h32 / h64).arg().abs().to_degrees();
                    assert!(
                        mag < 0.005 && deg < 0.5,
                        "{ff:?} {} Hz: {mag} {deg} deg",
                        sign * f
                    );
                }
            }
            // Arithmetic: run the f32 filter on a rotating input and compare
            // its steady-state output with the f64 response.
            for f in [-50.0, 1.0, 50.0, 160.0, 1000.0, 20_000.0] {
                let n_settle = 40_000;
                let n_window = 10_000;
                let mut st = VaState::<f32>::default();
                let mut acc = C::default();
                for n in 0..n_settle + n_window {
                    let phase = 2.0 * core::f64::consts::PI * f * ts * f64::from(n);
                    let x = C::new(phase.cos(), phase.sin());
                    let y = va32.tick(&mut st, Complex::new(x.re as f32, x.im as f32));
                    if n >= n_settle {
                        acc += cast(y) / x;
                    }
                }
                let h32 = acc / f64::from(n_window);
                let h64 = va64.eval_z((jw(f) * ts).exp());
                let mag = (h32.norm() / h64.norm() - 1.0).abs();
                let deg = (h32 / h64).arg().abs().to_degrees();
                assert!(
                    mag < 0.005 && deg < 0.5,
                    "{ff:?} run at {f} Hz: {mag} {deg} deg"
                );
            }
        }
    }

    #[test]
    fn retuning_the_imc_feedforward_at_steady_state_is_bumpless() {
        let d = design(
            &TABLE_I,
            VaDesign::Imc,
            Feedforward::LowPass { f_ff_hz: 50.0 },
        );
        let slow = VirtualAdmittance::new(&d);
        let fast = VaContinuous::with_feedforward(&d, Feedforward::LowPass { f_ff_hz: 1500.0 })
            .discretise(&Tustin::new(d.ts_s));
        let x = C::new(1.5e3, -4e3);
        let mut st = slow.steady_state(x);
        let before = slow.tick(&mut st, x);
        let after = fast.tick(&mut st, x);
        assert!(
            (after - before).norm() < 1e-9 * before.norm(),
            "{before} -> {after}"
        );
        // And the steady state is the DC admittance of the target.
        let y_dc = y_v(&d, C::default()) * x;
        assert!((before - y_dc).norm() < 1e-9 * y_dc.norm());
    }

    #[test]
    fn limiting_writes_back_so_the_reference_recovers_at_the_admittance_pace() {
        for va_design in [VaDesign::Conventional, VaDesign::Imc] {
            let d = design(&TABLE_I, va_design, Feedforward::LowPass { f_ff_hz: 50.0 });
            let va = VirtualAdmittance::new(&d);
            let mut st = VaState::default();
            let max = 100.0;
            // A huge EMF error for 1 s: limited (after the first ticks).
            let mut n_limited = 0;
            for _ in 0..4000 {
                let raw = va.tick(&mut st, C::new(1e6, 0.0));
                let (i_r, limited) = va.limit(&mut st, raw, max);
                assert!(i_r.norm() <= max * (1.0 + 1e-12));
                n_limited += usize::from(limited);
            }
            assert!(n_limited > 3990, "{va_design:?}: {n_limited}");
            // Then one that asks for about half the limit: within five of
            // the slowest time constants the reference is back to
            // G_va(0) x = Y_v(0) x, with no wound-up state (an unprotected VA
            // would still be off by e^-5 of 1e6 Y_v(0), a quarter of it).
            let x = C::new(2.5e4, 0.0);
            let target = y_v(&d, C::default()) * x;
            let tau = (d.l_v_h / d.r_v_ohm)
                .max(d.k_p / d.k_i)
                .max(1.0 / (2.0 * core::f64::consts::PI * 50.0));
            let n = (5.0 * tau / d.ts_s) as usize;
            let mut i_r = C::default();
            for _ in 0..n {
                let raw = va.tick(&mut st, x);
                i_r = va.limit(&mut st, raw, max).0;
            }
            assert!(
                (i_r - target).norm() < 0.05 * target.norm(),
                "{va_design:?}: {i_r} vs {target}"
            );
        }
    }
}
