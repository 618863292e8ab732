//! Analytic (continuous, s-domain) dq admittance of the converter: `Y_inner`
//! of eq. (y), and `Y_outer`, the same with the power loops the firmware
//! implements (`gfm_firmware::power_loops`), linearised at an
//! [`OperatingPoint`]. The derivation, with every sign, is in
//! `docs/admittance-model.md`; the summary:
//!
//! ```text
//! plant (grid frame):   G_Lf i = e - v                                   eq. (GLf)
//! delay:                e = G_del (e_r + j e_r0 (1 + s tau_c) theta)     eq. (Gdel)
//! Park at theta:        v_c = v - j v0 theta,   i_c = i - j i0 theta
//! VA:                   i_r = G_va (v_r - v_c),  v_r = V_base (E + j0)
//! PI + dec + ff:        e_r = G_ireg (i_r - i_c) - G_dec i_c + G_ff v_c
//! powers [pu]:          P = G_vp v + G_ip i,     Q = G_vq v + G_iq i
//! angle:                theta = -H_pq (k_pp + R_a^p + k_ip/s)/s P
//! back-EMF [pu]:        E = -H_pq k_iq/s Q
//! ```
//!
//! Eliminating `theta` and `E` (scalars) leaves a 2x2 problem:
//!
//! ```text
//! Y_outer = A^-1 B
//! A = G + G_del (G_p m_th G_ip + G_q m_E G_iq),   G = G_Lf + G_del (G_ireg + G_dec)
//! B = N + G_del (G_p m_th G_vp + G_q m_E G_vq),   N = I + G_del G_ireg G_va - G_del G_ff
//! m_th = j e_r0 (1 + s tau_c) - G_ff j v0 + (G_ireg + G_dec) j i0 + G_ireg G_va j v0
//! m_E  = G_ireg G_va [V_base, 0]^T
//! ```
//!
//! With the outer-loop gains zero, `A = G`, `B = N` and `Y_outer = G^-1 N =
//! Y_inner` exactly (the paper's remark below eq. y_outer).
//!
//! Approximations: every block is its continuous design (the firmware's
//! Tustin sections are the bilinear images of these, exact at DC and close
//! well below `f_s/2`: at `f` the discrete response equals the continuous one
//! at `(f_s/pi) tan(pi f/f_s)`, e.g. 1273 Hz for 1 kHz at 4 kHz); the
//! forward-Euler integrators of the power loops are `1/s`; the 1.5-sample
//! computation-plus-PWM delay is the pure delay `tau_d`; no limiter or clamp
//! is active at the operating point (checked by [`OperatingPoint`]).

use super::{sweep_at, Admittance, SweepRow};
use crate::analysis::mat2;
use crate::plant::network::y_grid_dq;
use crate::plant::{GridParams, Topology};
use gfm_firmware::{Design, FirstOrder, Section, VaContinuous};
use nalgebra::{Matrix2, Vector2};
use num_complex::Complex64;
use std::fmt;

const J: Complex64 = Complex64 { re: 0.0, im: 1.0 };
const ONE: Complex64 = Complex64 { re: 1.0, im: 0.0 };
use gfm_firmware::PEAK_PER_LL_RMS;

/// Why an analytic model or operating point could not be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AnalyticError {
    /// The delay `tau_d` is negative or not finite.
    InvalidDelay {
        /// The refused value \[s\].
        tau_d_s: f64,
    },
    /// A grid or operating-point input is unusable (`name` as the field).
    InvalidInput {
        /// Field name.
        name: &'static str,
        /// The refused value.
        value: f64,
    },
    /// No steady state was found: the requested power exceeds what the
    /// converter and grid can transfer, or Newton did not converge.
    NoSteadyState {
        /// Remaining `|S - (P_r + j Q_r)|` \[pu\].
        residual_pu: f64,
    },
    /// The steady state needs a clamped or limited signal, so the linear
    /// model does not describe the firmware there.
    Saturated {
        /// Which signal (`"E"`, `"omega - omega_0"`, `"|i_r|"`).
        signal: &'static str,
        /// Its steady value \[pu, rad/s or A\].
        value: f64,
        /// The limit it reaches \[same unit\].
        limit: f64,
    },
}

impl fmt::Display for AnalyticError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            AnalyticError::InvalidDelay { tau_d_s } => {
                write!(f, "delay tau_d = {tau_d_s} s: must be finite and >= 0")
            }
            AnalyticError::InvalidInput { name, value } => write!(f, "`{name}` = {value}: not usable"),
            AnalyticError::NoSteadyState { residual_pu } => write!(
                f,
                "no steady state for the requested P_r, Q_r on this grid (power mismatch {residual_pu:.3e} pu)"
            ),
            AnalyticError::Saturated { signal, value, limit } => write!(
                f,
                "steady state needs {signal} = {value} beyond its limit {limit}: the linear model does not apply"
            ),
        }
    }
}

impl std::error::Error for AnalyticError {}

fn check_delay(tau_d_s: f64) -> Result<f64, AnalyticError> {
    if tau_d_s.is_finite() && tau_d_s >= 0.0 {
        Ok(tau_d_s)
    } else {
        Err(AnalyticError::InvalidDelay { tau_d_s })
    }
}

/// dq matrix of the complex-vector transfer function `g` at `s`.
fn dq(g: impl Fn(Complex64) -> Complex64, s: Complex64) -> Matrix2<Complex64> {
    mat2::complex_vector_to_dq(g(s), g(s.conj()))
}

/// A dq 2-vector (column) of a complex vector `x_d + j x_q`.
fn col(x: Complex64) -> Vector2<Complex64> {
    Vector2::new(Complex64::new(x.re, 0.0), Complex64::new(x.im, 0.0))
}

fn nan_matrix() -> Matrix2<Complex64> {
    Matrix2::from_element(Complex64::new(f64::NAN, f64::NAN))
}

/// The blocks of Fig. 1(c) as dq matrices at one `s` \[SI units\].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InnerBlocks {
    /// `G_Lf = s L_f + R_f + j omega_1 L_f` \[Ohm\], eq. (GLf).
    pub g_lf: Matrix2<Complex64>,
    /// `G_del = exp(-(s + j omega_1) tau_d + j omega_1 tau_c)`, eq. (Gdel);
    /// `tau_c = 1.5 T_s` with the firmware's output-angle delay
    /// compensation, else 0.
    pub g_del: Matrix2<Complex64>,
    /// `G_ireg = k_p + k_i/s` \[Ohm\], eq. (Gireg).
    pub g_ireg: Matrix2<Complex64>,
    /// `G_dec = -j omega_g L_f` \[Ohm\], eq. (Gdec) (the firmware adds
    /// `-G_dec i = +j omega_g L_f i`).
    pub g_dec: Matrix2<Complex64>,
    /// `G_ff`, eq. (Gff), from `Feedforward::eval`.
    pub g_ff: Matrix2<Complex64>,
    /// `G_va` \[S\] of the design, from `VaContinuous::eval` (eq. Gvreg_conv
    /// or Gvreg_prop).
    pub g_va: Matrix2<Complex64>,
}

impl InnerBlocks {
    /// `G = G_Lf + G_del (G_dec + G_ireg)` \[Ohm\].
    pub fn g(&self) -> Matrix2<Complex64> {
        self.g_lf + self.g_del * (self.g_dec + self.g_ireg)
    }

    /// `N = I + G_del G_ireg G_va - G_del G_ff`, the right factor of eq. (y).
    pub fn n(&self) -> Matrix2<Complex64> {
        Matrix2::identity() + self.g_del * self.g_ireg * self.g_va - self.g_del * self.g_ff
    }

    /// `Y_o = G^-1 (I - G_del G_ff)` \[S\], eq. (yo).
    pub fn y_o(&self) -> Matrix2<Complex64> {
        mat2::inverse(&self.g()).map_or_else(nan_matrix, |gi| {
            gi * (Matrix2::identity() - self.g_del * self.g_ff)
        })
    }

    /// `H_iref = G^-1 G_del G_ireg`, eq. (hiref).
    pub fn h_iref(&self) -> Matrix2<Complex64> {
        mat2::inverse(&self.g()).map_or_else(nan_matrix, |gi| gi * self.g_del * self.g_ireg)
    }
}

/// The inner loops of Fig. 1(b): VA, PI current control with decoupling,
/// voltage feedforward, delay and the filter inductor, without the power
/// loops (`theta_hat = 0`, `v_r_hat = 0`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InnerLoops {
    design: Design<f64>,
    va: VaContinuous<f64>,
    tau_d_s: f64,
    tau_c_s: f64,
    omega_1_rad_s: f64,
}

impl InnerLoops {
    /// The inner loops of `design` (its VA design and feedforward) with the
    /// delay `tau_d_s` \[s\] (`0`: `G_del = I`; the firmware's is
    /// `1.5 T_s`), in a frame at `design.omega_g_rad_s`.
    pub fn new(design: &Design<f64>, tau_d_s: f64) -> Result<Self, AnalyticError> {
        Ok(Self::at_frame_frequency(
            design,
            check_delay(tau_d_s)?,
            design.omega_g_rad_s,
        ))
    }

    /// As [`InnerLoops::new`], the plant and the delay's rotation at the
    /// frame frequency `omega_1_rad_s` (the grid's) instead of the
    /// controller's nominal `omega_g` (the decoupling and `G_va` keep
    /// `omega_g`, as in the firmware). No validation.
    fn at_frame_frequency(design: &Design<f64>, tau_d_s: f64, omega_1_rad_s: f64) -> Self {
        Self {
            design: *design,
            va: VaContinuous::new(design),
            tau_d_s,
            tau_c_s: if design.delay_compensation {
                1.5 * design.ts_s
            } else {
                0.0
            },
            omega_1_rad_s,
        }
    }

    /// The design the model was built from.
    pub fn design(&self) -> &Design<f64> {
        &self.design
    }

    /// The delay `tau_d` \[s\].
    pub fn tau_d_s(&self) -> f64 {
        self.tau_d_s
    }

    /// Every block at `s` (complex-vector transfer functions mapped to dq
    /// matrices).
    pub fn blocks(&self, s: Complex64) -> InnerBlocks {
        let d = &self.design;
        let w1 = self.omega_1_rad_s;
        let (tau, tau_c) = (self.tau_d_s, self.tau_c_s);
        InnerBlocks {
            g_lf: dq(|s| s * d.l_f_h + Complex64::new(d.r_f_ohm, w1 * d.l_f_h), s),
            g_del: dq(|s| (-(s + J * w1) * tau + J * (w1 * tau_c)).exp(), s),
            g_ireg: dq(|s| d.k_i / s + d.k_p, s),
            g_dec: dq(|_| Complex64::new(0.0, -d.omega_g_rad_s * d.l_f_h), s),
            g_ff: dq(|s| d.feedforward.eval(s), s),
            g_va: dq(|s| self.va.eval(s), s),
        }
    }

    /// `Y_inner(s)` of eq. (y) \[S\]:
    /// `(G_Lf + G_del (G_dec + G_ireg))^-1 (I + G_del G_ireg G_va - G_del G_ff)`.
    /// Non-finite at a pole (`s = 0` is one: the PI integrator).
    pub fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        let b = self.blocks(s);
        mat2::inverse(&b.g()).map_or_else(nan_matrix, |gi| gi * b.n())
    }
}

impl Admittance for InnerLoops {
    fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        InnerLoops::y(self, s)
    }
}

/// `Y_inner(s)` of eq. (y) \[S\] for `design` with delay `tau_d_s` \[s\]
/// (`0` gives `G_del = I`). A negative or non-finite delay gives NaN.
///
/// ```
/// use gfm_firmware::{y_v, TABLE_I};
/// use num_complex::Complex64;
/// use plant_sim::admittance::{s_of_hz, y_inner};
/// // Table I uses the IMC design: without delay Y_inner is the target Y_v.
/// let d = TABLE_I.design().unwrap();
/// let s = s_of_hz(300.0);
/// let y = y_inner(&d, 0.0, s);
/// let target = y_v(&d, s); // complex-vector form: Y_dd = (Y_v(s) + conj Y_v(conj s))/2
/// let y_dd = (target + y_v(&d, s.conj()).conj()) * 0.5;
/// assert!((y[(0, 0)] - y_dd).norm() < 1e-12 * y_dd.norm());
/// ```
pub fn y_inner(design: &Design<f64>, tau_d_s: f64, s: Complex64) -> Matrix2<Complex64> {
    match check_delay(tau_d_s) {
        Ok(tau) => InnerLoops::at_frame_frequency(design, tau, design.omega_g_rad_s).y(s),
        Err(_) => nan_matrix(),
    }
}

/// Grid admittance seen from the PCC \[S\] of the L filter, `i_g = Y_g v`
/// (current into the grid: the shunt `C_g` plus the `R_g`-`L_g` branch to
/// the source, source voltage held), in the dq frame at the grid frequency
/// `omega_1 = 2 pi f_hz`:
///
/// ```text
/// Y_g(s) = (s + j omega_1) C_g + 1 / ((s + j omega_1) L_g + R_g)
/// ```
///
/// [`y_grid_dq`] for any topology (seen from the node the controller
/// measures).
pub fn y_grid(grid: &GridParams, s: Complex64) -> Matrix2<Complex64> {
    y_grid_dq(&Topology::L, grid, s)
}

impl Admittance for GridParams {
    fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        y_grid(self, s)
    }
}

/// A steady state of converter, virtual admittance and grid, about which
/// [`OuterLoops`] is linearised. SI units; complex values are dq vectors
/// `d + j q` in the controller frame, whose d axis carries `v_r = E + j0`
/// (at the operating point the controller frame is the grid dq frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatingPoint {
    /// Frame (grid) frequency `omega_1` \[rad/s\]: the controller's steady `omega`.
    pub omega_1_rad_s: f64,
    /// PCC voltage `v0` \[V, peak phase\].
    pub v_v: Complex64,
    /// Converter current `i0` \[A, peak\].
    pub i_a: Complex64,
    /// Converter (switched-node, averaged) voltage `e0 = v0 + (R_f + j omega_1 L_f) i0` \[V\].
    pub e_v: Complex64,
    /// Back-EMF `E` \[pu\] (`v_r = E V_base + j0`).
    pub e_pu: f64,
    /// Active power `P = v_d i_d + v_q i_q` \[pu\].
    pub p_pu: f64,
    /// Reactive power `Q = v_q i_d - v_d i_q` \[pu\].
    pub q_pu: f64,
    /// Grid source voltage in the controller frame \[V\], when solved from a grid.
    pub v_source_v: Option<Complex64>,
}

impl OperatingPoint {
    /// The operating point with PCC voltage `v_v` and converter current
    /// `i_a` given in **any** dq frame at the frame frequency `omega_1_rad_s`;
    /// rotated into the controller frame, where the VA's steady state
    /// `i0 = G_va(0) (E V_base - v0)` puts `E` on the d axis.
    ///
    /// Checks that the firmware holds this point without clamping: `E` in
    /// `(E_min, E_max)`, `|omega_1 - omega_0|` below the frequency clamp
    /// (the integrator then holds `omega_1 - omega_0`), `|i0|` below the
    /// current-reference limit. (The modulator limit needs `V_dc` and is not
    /// checked.)
    pub fn from_pcc(
        design: &Design<f64>,
        v_v: Complex64,
        i_a: Complex64,
        omega_1_rad_s: f64,
    ) -> Result<Self, AnalyticError> {
        for (name, x) in [
            ("v_v.re", v_v.re),
            ("v_v.im", v_v.im),
            ("i_a.re", i_a.re),
            ("i_a.im", i_a.im),
        ] {
            if !x.is_finite() {
                return Err(AnalyticError::InvalidInput { name, value: x });
            }
        }
        if !(omega_1_rad_s.is_finite() && omega_1_rad_s > 0.0) {
            return Err(AnalyticError::InvalidInput {
                name: "omega_1_rad_s",
                value: omega_1_rad_s,
            });
        }
        let y_va0 = VaContinuous::new(design).eval(Complex64::new(0.0, 0.0));
        let emf = v_v + i_a / y_va0;
        if emf.norm() == 0.0 {
            return Err(AnalyticError::InvalidInput {
                name: "|v_r|",
                value: 0.0,
            });
        }
        let rot = emf.conj() / emf.norm();
        let (v, i) = (v_v * rot, i_a * rot);
        let b = &design.bases;
        let e_pu = emf.norm() / b.v_peak_v;
        let s_pu = v * i.conj() / (b.v_peak_v * b.i_peak_a);
        let g = &design.power;
        let sat = |signal, value: f64, lo: f64, hi: f64| {
            if value > lo && value < hi {
                Ok(())
            } else {
                let limit = if value <= lo { lo } else { hi };
                Err(AnalyticError::Saturated {
                    signal,
                    value,
                    limit,
                })
            }
        };
        sat("E", e_pu, g.e_min_pu, g.e_max_pu)?;
        let dw = omega_1_rad_s - g.omega0_rad_s;
        sat(
            "omega - omega_0",
            dw,
            -g.d_omega_max_rad_s,
            g.d_omega_max_rad_s,
        )?;
        sat("|i_r|", i.norm(), f64::NEG_INFINITY, design.limits.i_ref_a)?;
        Ok(Self {
            omega_1_rad_s,
            v_v: v,
            i_a: i,
            e_v: v + i * Complex64::new(design.r_f_ohm, omega_1_rad_s * design.l_f_h),
            e_pu,
            p_pu: s_pu.re,
            q_pu: s_pu.im,
            v_source_v: None,
        })
    }

    /// Solves the steady state of converter and grid for the power
    /// references `p_r_pu`, `q_r_pu` (the integral actions of both power
    /// loops make `P = P_r`, `Q = Q_r`; the PI current loop makes `i = i_r`).
    ///
    /// Unknowns `E` and the source angle `phi` (`v_s = V_s e^{j phi}` in the
    /// controller frame); for given `(E, phi)` the network is linear:
    ///
    /// ```text
    /// i0 = Y_va (E V_base - v0),   Y_va = G_va(0) = Y_v(0) = 1/(R_v + j omega_g L_v)
    /// i0 = (v0 - v_s)/Z_g + j omega_1 C_g v0,   Z_g = R_g + j omega_1 L_g
    /// => v0 = (Y_va E V_base + v_s/Z_g) / (Y_va + 1/Z_g + j omega_1 C_g)
    /// ```
    ///
    /// for the L filter (`v0` the PCC voltage); with another topology `Z_g`
    /// and `j omega_1 C_g` are its series branch and shunt seen from the
    /// node the controller measures ([`solve_network`](Self::solve_network),
    /// [`Topology::closure`]); and Newton's method on `S(E, phi) = v0 conj(i0) = P_r + j Q_r` (analytic
    /// Jacobian, steps limited) from `E = E_0`, `phi = 0` finds the
    /// high-voltage (stable) solution. The frame frequency is the grid's
    /// (`omega_1 = 2 pi grid.f_hz`).
    ///
    /// ```
    /// use gfm_firmware::TABLE_I;
    /// use plant_sim::admittance::OperatingPoint;
    /// use plant_sim::plant::GridParams;
    /// let d = TABLE_I.design().unwrap();
    /// let grid = GridParams { l_g_h: 0.282, r_g_ohm: 4.44, c_g_f: 3.5e-6, v_ll_rms_v: 400e3, f_hz: 50.0, phase_rad: 0.0 };
    /// let op = OperatingPoint::solve(&d, &grid, 0.5, 0.3).unwrap();
    /// assert!((op.p_pu - 0.5).abs() < 1e-9 && (op.q_pu - 0.3).abs() < 1e-9);
    /// ```
    pub fn solve(
        design: &Design<f64>,
        grid: &GridParams,
        p_r_pu: f64,
        q_r_pu: f64,
    ) -> Result<Self, AnalyticError> {
        Self::solve_network(design, &Topology::L, grid, p_r_pu, q_r_pu)
    }

    /// [`solve`](Self::solve) with `topology` after the converter-side
    /// inductor; `v_v` is then the voltage the controller measures.
    pub fn solve_network(
        design: &Design<f64>,
        topology: &Topology,
        grid: &GridParams,
        p_r_pu: f64,
        q_r_pu: f64,
    ) -> Result<Self, AnalyticError> {
        let checks = [
            ("l_g_h", grid.l_g_h, grid.l_g_h > 0.0),
            ("r_g_ohm", grid.r_g_ohm, grid.r_g_ohm >= 0.0),
            ("c_g_f", grid.c_g_f, grid.c_g_f >= 0.0),
            ("v_ll_rms_v", grid.v_ll_rms_v, grid.v_ll_rms_v > 0.0),
            ("f_hz", grid.f_hz, grid.f_hz > 0.0),
            ("p_r_pu", p_r_pu, true),
            ("q_r_pu", q_r_pu, true),
        ];
        for (name, value, ok) in checks {
            if !(ok && value.is_finite()) {
                return Err(AnalyticError::InvalidInput { name, value });
            }
        }
        let b = &design.bases;
        let w1 = 2.0 * std::f64::consts::PI * grid.f_hz;
        let y_va = VaContinuous::new(design).eval(Complex64::new(0.0, 0.0));
        let (y_g, y_sh) = topology.closure(grid, w1);
        let den = y_va + y_g + y_sh;
        let v_s_mag = grid.v_ll_rms_v * PEAK_PER_LL_RMS;
        let s_base = b.v_peak_v * b.i_peak_a;
        let target = Complex64::new(p_r_pu, q_r_pu);
        // v0, i0 and their derivatives with respect to E and phi.
        let network = |e_pu: f64, phi: f64| {
            let v_s = Complex64::from_polar(v_s_mag, phi);
            let v0 = (y_va * (e_pu * b.v_peak_v) + v_s * y_g) / den;
            let i0 = y_va * (e_pu * b.v_peak_v - v0);
            let dv_de = y_va * b.v_peak_v / den;
            let dv_dphi = J * v_s * y_g / den;
            let di_de = y_va * (b.v_peak_v - dv_de);
            let di_dphi = -y_va * dv_dphi;
            let s = v0 * i0.conj() / s_base;
            let ds_de = (dv_de * i0.conj() + v0 * di_de.conj()) / s_base;
            let ds_dphi = (dv_dphi * i0.conj() + v0 * di_dphi.conj()) / s_base;
            (v0, i0, s, ds_de, ds_dphi)
        };
        let (mut e_pu, mut phi) = (design.power.e0_pu, 0.0_f64);
        let mut residual = f64::INFINITY;
        for _ in 0..100 {
            let (v0, i0, s, ds_de, ds_dphi) = network(e_pu, phi);
            let r = s - target;
            residual = r.norm();
            if residual < 1e-13 {
                let mut op = Self::from_pcc(design, v0, i0, w1)?;
                // from_pcc's rotation onto the v_r axis (the identity up to
                // rounding, as v_r = E V_base is real here).
                let rot = op.v_v / v0;
                op.v_source_v = Some(Complex64::from_polar(v_s_mag, phi) * rot);
                return Ok(op);
            }
            // [Re ds/dE  Re ds/dphi; Im ds/dE  Im ds/dphi] [dE; dphi] = -[Re r; Im r]
            let det = ds_de.re * ds_dphi.im - ds_dphi.re * ds_de.im;
            if det == 0.0 || !det.is_finite() {
                break;
            }
            let d_e = (-r.re * ds_dphi.im + r.im * ds_dphi.re) / det;
            let d_phi = (-ds_de.re * r.im + ds_de.im * r.re) / det;
            let k = (0.2 / d_e.abs()).min(0.3 / d_phi.abs()).min(1.0);
            e_pu += k * d_e;
            phi += k * d_phi;
        }
        Err(AnalyticError::NoSteadyState {
            residual_pu: residual,
        })
    }
}

/// Inner and outer loops linearised at an operating point: `Y_outer` (see
/// the module docs for the equations).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OuterLoops {
    inner: InnerLoops,
    op: OperatingPoint,
    /// Continuous pre-image of the optional P/Q low-pass.
    h_pq: Option<FirstOrder<f64>>,
}

/// The continuous section whose plain-Tustin image (at `ts_s`) is `sec`:
/// `p = c (a - 1)/(a + 1)`, `r = g (c - p)`, `c = 2/T_s`.
fn tustin_pre_image(sec: &Section<f64>, ts_s: f64) -> FirstOrder<f64> {
    let c = Complex64::new(2.0 / ts_s, 0.0);
    let p = c * (sec.a - ONE) / (sec.a + ONE);
    FirstOrder {
        p,
        r: sec.g * (c - p),
    }
}

impl OuterLoops {
    /// The loops of `design` (its `power` gains and optional P/Q filter)
    /// at `op`, with the delay `tau_d_s` \[s\].
    pub fn new(
        design: &Design<f64>,
        op: &OperatingPoint,
        tau_d_s: f64,
    ) -> Result<Self, AnalyticError> {
        let tau = check_delay(tau_d_s)?;
        Ok(Self {
            inner: InnerLoops::at_frame_frequency(design, tau, op.omega_1_rad_s),
            op: *op,
            h_pq: design
                .power
                .filter
                .map(|f| tustin_pre_image(&f, design.power.ts_s)),
        })
    }

    /// The operating point.
    pub fn operating_point(&self) -> &OperatingPoint {
        &self.op
    }

    /// The inner loops (plant at the operating point's frame frequency).
    pub fn inner(&self) -> &InnerLoops {
        &self.inner
    }

    /// `Y_outer(s)` \[S\]: `A^-1 B` of the module docs. Non-finite at a pole.
    pub fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        let d = &self.inner.design;
        let g = &d.power;
        let b = self.inner.blocks(s);
        let op = &self.op;
        let (v_base, s_base) = (d.bases.v_peak_v, d.bases.v_peak_v * d.bases.i_peak_a);
        let w1 = op.omega_1_rad_s;
        // Controller output at the operating point, before the delay:
        // e0 = exp(-j omega_1 (tau_d - tau_c)) e_r0.
        let e_r0 = op.e_v * (J * (w1 * (self.inner.tau_d_s - self.inner.tau_c_s))).exp();
        let jv0 = col(J * op.v_v);
        let ji0 = col(J * op.i_a);
        // Frame effects: v_c = v + G_thv theta, i_c = i + G_thi theta, and
        // the inverse Park output rotates by G_the theta.
        let g_thv = -jv0;
        let g_thi = -ji0;
        let g_the = col(J * e_r0) * (ONE + s * self.inner.tau_c_s);
        let m_th =
            g_the + b.g_ff * g_thv - (b.g_ireg + b.g_dec) * g_thi - b.g_ireg * b.g_va * g_thv;
        let m_e = b.g_ireg * b.g_va * col(Complex64::new(v_base, 0.0));
        // Power measurement rows [pu per V, pu per A].
        let per_s_base = Complex64::new(1.0 / s_base, 0.0);
        let g_vp = col(op.i_a).transpose() * per_s_base;
        let g_ip = col(op.v_v).transpose() * per_s_base;
        let g_vq = ji0.transpose() * per_s_base;
        let g_iq = -jv0.transpose() * per_s_base;
        // theta = -G_p P,  E = -G_q Q.
        let h = self.h_pq.map_or(ONE, |f| f.eval(s));
        let g_p = h * (g.k_ip / s + g.k_pp + g.r_a_p) / s;
        let g_q = h * g.k_iq / s;
        let a = b.g() + b.g_del * (m_th * g_ip * g_p + m_e * g_iq * g_q);
        let bb = b.n() + b.g_del * (m_th * g_vp * g_p + m_e * g_vq * g_q);
        mat2::inverse(&a).map_or_else(nan_matrix, |ai| ai * bb)
    }
}

impl Admittance for OuterLoops {
    fn y(&self, s: Complex64) -> Matrix2<Complex64> {
        OuterLoops::y(self, s)
    }
}

/// `Y_outer(s)` \[S\] for `design` at `op` with the delay `tau_d_s` \[s\]
/// ([`OuterLoops::y`]). A negative or non-finite delay gives NaN.
pub fn y_outer(
    design: &Design<f64>,
    op: &OperatingPoint,
    tau_d_s: f64,
    s: Complex64,
) -> Matrix2<Complex64> {
    OuterLoops::new(design, op, tau_d_s).map_or_else(|_| nan_matrix(), |m| m.y(s))
}

/// The sweep over the delay: `Y_inner` (or `Y_outer`, given an operating
/// point) per unit at `f_hz`, one sweep per `tau_d` in `taus_s`.
pub fn delay_sweep(
    design: &Design<f64>,
    outer: Option<&OperatingPoint>,
    taus_s: &[f64],
    f_hz: &[f64],
) -> Result<Vec<(f64, Vec<SweepRow>)>, AnalyticError> {
    let z_base = design.bases.z_ohm;
    taus_s
        .iter()
        .map(|&tau| {
            let rows = match outer {
                Some(op) => sweep_at(&OuterLoops::new(design, op, tau)?, z_base, f_hz),
                None => sweep_at(&InnerLoops::new(design, tau)?, z_base, f_hz),
            };
            Ok((tau, rows))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::admittance::{s_of_hz, sweep, to_pu};
    use crate::analysis::mat2::anti_isotropic_norm;
    use crate::analysis::nyquist::log_space;
    use crate::analysis::passivity::lambda_min;
    use gfm_firmware::{Feedforward, Params, VaDesign, TABLE_I, TABLE_II_5KW};
    use nalgebra::DMatrix;
    use std::f64::consts::PI;

    type M2 = Matrix2<Complex64>;

    /// Table I with the given VA design and feedforward. `f_ff` may reach
    /// 2 kHz = f_s/2 (the paper's sweep), which the firmware refuses, so it
    /// is set after validation: the analytic model is continuous.
    fn table_i(va: VaDesign, ff: Feedforward<f64>) -> Design<f64> {
        let mut p = TABLE_I;
        p.va = va;
        let mut d = p.design().unwrap();
        d.feedforward = ff;
        d
    }

    fn low_pass(f_ff_hz: f64) -> Feedforward<f64> {
        Feedforward::LowPass { f_ff_hz }
    }

    /// The Fig. scenario grid: SCR 18, C_g = 1.75 pu, R_g = 0.05 X_g
    /// (L_g = 282 mH, C_g = 3.5 uF, R_g = 4.44 Ohm at 400 kV, 100 MW).
    fn scr18_grid(f_hz: f64) -> GridParams {
        GridParams {
            l_g_h: 0.282,
            r_g_ohm: 4.44,
            c_g_f: 3.5e-6,
            v_ll_rms_v: 400e3,
            f_hz,
            phase_rad: 0.0,
        }
    }

    /// The grids the outer-loop operating points are solved on: the Fig.
    /// scenario's (its 1.75 pu capacitor lifts the PCC to 1.13 pu at
    /// P = 0.5, Q = 0.3) and the same SCR-18 branch without capacitor (the
    /// paper does not say which grid its admittance figures used).
    fn grids() -> [GridParams; 2] {
        let g = scr18_grid(50.0);
        [g, GridParams { c_g_f: 0.0, ..g }]
    }

    fn rel_diff(a: &M2, b: &M2) -> f64 {
        (a - b).norm() / b.norm()
    }

    /// eq. (yv) written out as a matrix and inverted.
    fn y_v_matrix(d: &Design<f64>, s: Complex64) -> M2 {
        let z = s * d.l_v_h + d.r_v_ohm;
        let x = Complex64::new(d.omega_g_rad_s * d.l_v_h, 0.0);
        mat2::inverse(&Matrix2::new(z, -x, x, z)).unwrap()
    }

    const FEEDFORWARDS: [Feedforward<f64>; 5] = [
        Feedforward::Off,
        Feedforward::LowPass { f_ff_hz: 5.0 },
        Feedforward::LowPass { f_ff_hz: 50.0 },
        Feedforward::LowPass { f_ff_hz: 1500.0 },
        Feedforward::Unfiltered,
    ];

    #[test]
    fn imc_inner_admittance_without_delay_is_the_target_and_the_conventional_is_far_from_it() {
        for ff in FEEDFORWARDS {
            let imc = InnerLoops::new(&table_i(VaDesign::Imc, ff), 0.0).unwrap();
            let conv = InnerLoops::new(&table_i(VaDesign::Conventional, ff), 0.0).unwrap();
            let mut worst_imc: f64 = 0.0;
            let mut worst_conv: f64 = 0.0;
            for f in log_space(1.0, 2000.0, 400) {
                let target = y_v_matrix(imc.design(), s_of_hz(f));
                worst_imc = worst_imc.max(rel_diff(&imc.y(s_of_hz(f)), &target));
                worst_conv = worst_conv.max(rel_diff(&conv.y(s_of_hz(f)), &target));
            }
            assert!(worst_imc < 1e-9, "IMC {ff:?}: {worst_imc}");
            assert!(worst_conv > 0.1, "conventional {ff:?}: {worst_conv}");
        }
    }

    #[test]
    fn inner_admittance_is_the_sum_of_y_o_and_h_iref_g_va() {
        // eq. (y_yo_hiref), with the delay.
        for va in [VaDesign::Conventional, VaDesign::Imc] {
            let m = InnerLoops::new(&table_i(va, low_pass(1500.0)), 375e-6).unwrap();
            for f in log_space(1.0, 2000.0, 50) {
                let b = m.blocks(s_of_hz(f));
                let sum = b.y_o() + b.h_iref() * b.g_va;
                assert!(rel_diff(&sum, &m.y(s_of_hz(f))) < 1e-12);
            }
        }
    }

    #[test]
    fn imc_inner_admittance_does_not_depend_on_the_feedforward_even_with_delay() {
        // With G_ireg G_va = G_ff - I + (G_Lf + G_ireg + G_dec) Y_v, eq. (y)'s
        // N = I - G_del + G_del (G_Lf + G_ireg + G_dec) Y_v: G_ff cancels for
        // any G_del (the IMC "inverts" the feedforward, Section IV-B).
        let reference = InnerLoops::new(&table_i(VaDesign::Imc, Feedforward::Off), 375e-6).unwrap();
        for ff in FEEDFORWARDS {
            let m = InnerLoops::new(&table_i(VaDesign::Imc, ff), 375e-6).unwrap();
            for f in log_space(1.0, 2000.0, 100) {
                assert!(
                    rel_diff(&m.y(s_of_hz(f)), &reference.y(s_of_hz(f))) < 1e-10,
                    "{ff:?} at {f} Hz"
                );
            }
        }
    }

    fn lambda_min_pu(m: &impl Admittance, d: &Design<f64>, f_hz: f64) -> f64 {
        lambda_min(&to_pu(&m.y(s_of_hz(f_hz)), d.bases.z_ohm))
    }

    #[test]
    fn table_i_conventional_is_active_at_the_grid_anti_resonance_only_with_the_fast_feedforward() {
        // Fig. lamda_ap12(a): f_gres -+ 50 Hz = 110 Hz and 210 Hz (dq), tau_d = 375 us.
        // Inner loops (eq. y), and with the outer loops at P_r = 0.5, Q_r = 0.3.
        for f in [110.0, 210.0] {
            for (f_ff, negative) in [(1500.0, true), (50.0, false)] {
                let d = table_i(VaDesign::Conventional, low_pass(f_ff));
                let l_in = lambda_min_pu(&InnerLoops::new(&d, 375e-6).unwrap(), &d, f);
                assert_eq!(l_in < 0.0, negative, "f_ff = {f_ff} Hz at {f} Hz: {l_in}");
                let l_out = grids().map(|g| lambda_min_pu(&outer(&d, &g, 0.5, 0.3, 375e-6), &d, f));
                eprintln!(
                    "conventional f_ff = {f_ff} Hz, {f} Hz: lambda_min = {l_in:+.5} pu (inner), \
                     {:+.5} / {:+.5} pu (outer, with / without C_g)",
                    l_out[0], l_out[1]
                );
                for l in l_out {
                    assert_eq!(
                        l < 0.0,
                        negative,
                        "f_ff = {f_ff} Hz at {f} Hz, outer loops: {l}"
                    );
                }
            }
        }
    }

    #[test]
    fn table_i_imc_is_passive_from_100_hz_to_1_khz_for_every_feedforward_of_the_sweep() {
        // Figs. sweep_2(b), lamda_ap12(b): 25 f_ff log-spaced over 1-2000 Hz.
        let mut lowest = (f64::INFINITY, 0.0, 0.0);
        for f_ff in log_space(1.0, 2000.0, 25) {
            let d = table_i(VaDesign::Imc, low_pass(f_ff));
            let inner = InnerLoops::new(&d, 375e-6).unwrap();
            let [with_c, without_c] = grids().map(|g| outer(&d, &g, 0.5, 0.3, 375e-6));
            for m in [&inner as &dyn Admittance, &with_c, &without_c] {
                for r in sweep(m, d.bases.z_ohm, 100.0, 1000.0, 400) {
                    let (l, f) = (r.lambda_min_pu, r.f_hz);
                    assert!(l > 0.0, "f_ff = {f_ff} Hz: lambda_min = {l} pu at {f} Hz");
                    if l < lowest.0 {
                        lowest = (l, f, f_ff);
                    }
                }
            }
        }
        eprintln!(
            "IMC: lowest lambda_min over 100-1000 Hz = {:+.5} pu at {:.0} Hz (f_ff = {:.1} Hz)",
            lowest.0, lowest.1, lowest.2
        );
        for f in [110.0, 210.0] {
            for f_ff in [1500.0, 50.0] {
                let d = table_i(VaDesign::Imc, low_pass(f_ff));
                let l_in = lambda_min_pu(&InnerLoops::new(&d, 375e-6).unwrap(), &d, f);
                let l_out = grids().map(|g| lambda_min_pu(&outer(&d, &g, 0.5, 0.3, 375e-6), &d, f));
                eprintln!(
                    "IMC f_ff = {f_ff} Hz, {f} Hz: lambda_min = {l_in:+.5} pu (inner), \
                     {:+.5} / {:+.5} pu (outer, with / without C_g)",
                    l_out[0], l_out[1]
                );
            }
        }
    }

    fn outer(d: &Design<f64>, grid: &GridParams, p: f64, q: f64, tau: f64) -> OuterLoops {
        OuterLoops::new(d, &OperatingPoint::solve(d, grid, p, q).unwrap(), tau).unwrap()
    }

    #[test]
    fn outer_admittance_with_zero_outer_gains_is_the_inner_admittance() {
        for va in [VaDesign::Conventional, VaDesign::Imc] {
            for tau in [0.0, 375e-6] {
                let mut d = table_i(va, low_pass(1500.0));
                let op = OperatingPoint::solve(&d, &scr18_grid(50.0), 0.5, 0.3).unwrap();
                d.power.k_pp = 0.0;
                d.power.r_a_p = 0.0;
                d.power.k_ip = 0.0;
                d.power.k_iq = 0.0;
                let (o, i) = (
                    OuterLoops::new(&d, &op, tau).unwrap(),
                    InnerLoops::new(&d, tau).unwrap(),
                );
                for f in log_space(0.01, 2000.0, 100) {
                    let err = rel_diff(&o.y(s_of_hz(f)), &i.y(s_of_hz(f)));
                    assert!(err < 1e-13, "{va:?} tau {tau} at {f} Hz: {err}");
                }
            }
        }
    }

    #[test]
    fn outer_admittance_joins_the_inner_above_100_hz_as_one_over_f() {
        // Fig. y_ap1 / y_ap2: P_r = 0.5, Q_r = 0.3, 5 Hz outer loops. The
        // outer loops' leading term at high f is the angle loop's
        // proportional-plus-damping path (k_pp + R_a^p)/s, so the relative
        // difference falls (at least) like 1/f: about 11 % at 100 Hz, 2.5 %
        // at 200 Hz, 0.1-0.3 % at 1 kHz for Table I.
        for va in [VaDesign::Conventional, VaDesign::Imc] {
            for f_ff in [50.0, 1500.0] {
                for (k, grid) in grids().iter().enumerate() {
                    let d = table_i(va, low_pass(f_ff));
                    let o = outer(&d, grid, 0.5, 0.3, 375e-6);
                    let i = InnerLoops::new(&d, 375e-6).unwrap();
                    let rel = |f: f64| rel_diff(&o.y(s_of_hz(f)), &i.y(s_of_hz(f)));
                    let worst_f_times_rel = log_space(100.0, 2000.0, 200)
                        .into_iter()
                        .map(|f| rel(f) * f / 100.0)
                        .fold(0.0, f64::max);
                    eprintln!(
                        "{va:?} f_ff {f_ff} grid {k}: |Y_outer - Y_inner|/|Y_inner| = {:.3} at 1 Hz, \
                         {:.4} at 100 Hz, {:.4} at 200 Hz, {:.4} at 1 kHz",
                        rel(1.0),
                        rel(100.0),
                        rel(200.0),
                        rel(1000.0)
                    );
                    assert!(
                        worst_f_times_rel < 0.12,
                        "{va:?} f_ff {f_ff} grid {k}: {worst_f_times_rel}"
                    );
                    assert!(
                        rel(1.0) > 0.3,
                        "{va:?} f_ff {f_ff} grid {k}: outer loops invisible at 1 Hz"
                    );
                }
            }
        }
    }

    #[test]
    fn outer_admittance_at_low_frequency_is_the_constant_power_admittance() {
        // Both power loops integrate, so at DC S = v conj(i) is held:
        // v_hat conj(i0) + v0 conj(i_hat) = 0  =>  i_hat = -(i0 / conj v0) conj(v_hat),
        // i.e. Y = [[k_r, k_i], [k_i, -k_r]] with k = i0 / conj(v0).
        for va in [VaDesign::Conventional, VaDesign::Imc] {
            for (p, q) in [(0.5, 0.3), (-0.4, 0.1), (0.8, -0.2)] {
                let d = table_i(va, low_pass(50.0));
                let o = outer(&d, &scr18_grid(50.0), p, q, 375e-6);
                let op = o.operating_point();
                let k = op.i_a / op.v_v.conj();
                let c = |x: f64| Complex64::new(x, 0.0);
                let y_cp = Matrix2::new(c(k.re), c(k.im), c(k.im), c(-k.re));
                let err = rel_diff(&o.y(s_of_hz(1e-4)), &y_cp);
                assert!(err < 1e-3, "{va:?} P {p} Q {q}: {err}");
            }
        }
    }

    #[test]
    fn inner_admittance_is_isotropic_the_outer_is_not_and_both_are_real_systems() {
        let d = table_i(VaDesign::Conventional, low_pass(1500.0));
        let i = InnerLoops::new(&d, 375e-6).unwrap();
        let o = outer(&d, &scr18_grid(50.0), 0.5, 0.3, 375e-6);
        for f in [0.5, 3.0, 50.0, 400.0] {
            let s = s_of_hz(f);
            assert!(anti_isotropic_norm(&i.y(s)) < 1e-12 * i.y(s).norm());
            // Y(conj s) = conj Y(s): real-coefficient dq matrices.
            for m in [&i as &dyn Admittance, &o] {
                assert!(rel_diff(&m.y(s.conj()), &m.y(s).map(|z| z.conj())) < 1e-12);
            }
        }
        let s = s_of_hz(3.0);
        assert!(anti_isotropic_norm(&o.y(s)) > 0.05 * o.y(s).norm());
    }

    #[test]
    fn grid_admittance_is_the_capacitor_in_parallel_with_the_branch() {
        let g = scr18_grid(50.0);
        let w = 2.0 * PI * 50.0;
        let c = |x: f64| Complex64::new(x, 0.0);
        for f in [1.0, 110.0, 210.0, 1000.0] {
            let s = s_of_hz(f);
            let y_c = Matrix2::new(s * g.c_g_f, c(-w * g.c_g_f), c(w * g.c_g_f), s * g.c_g_f);
            let z = s * g.l_g_h + g.r_g_ohm;
            let y_l = mat2::inverse(&Matrix2::new(z, c(-w * g.l_g_h), c(w * g.l_g_h), z)).unwrap();
            assert!(rel_diff(&y_grid(&g, s), &(y_c + y_l)) < 1e-14);
        }
        // The anti-resonance (parallel L_g C_g at 160 Hz stationary) shows at
        // 160 -+ 50 Hz in dq as a minimum of |det Y_g|.
        let f_res = 1.0 / (2.0 * PI * (g.l_g_h * g.c_g_f).sqrt());
        assert!((f_res - 160.0).abs() < 1.0, "{f_res}");
    }

    #[test]
    fn operating_point_satisfies_references_network_and_firmware_steady_state() {
        for va in [VaDesign::Conventional, VaDesign::Imc] {
            for f_grid in [50.0, 50.2] {
                let d = table_i(va, low_pass(50.0));
                let g = scr18_grid(f_grid);
                let op = OperatingPoint::solve(&d, &g, 0.5, 0.3).unwrap();
                let w1 = 2.0 * PI * f_grid;
                assert!((op.p_pu - 0.5).abs() < 1e-12 && (op.q_pu - 0.3).abs() < 1e-12);
                assert_eq!(op.omega_1_rad_s, w1);
                // The grid: v0 - v_s = Z_g (i0 - j omega_1 C_g v0).
                let v_s = op.v_source_v.unwrap();
                assert!((v_s.norm() - 400e3 * PEAK_PER_LL_RMS).abs() < 1e-6);
                let i_g = op.i_a - J * w1 * g.c_g_f * op.v_v;
                let kvl = op.v_v - v_s - Complex64::new(g.r_g_ohm, w1 * g.l_g_h) * i_g;
                assert!(kvl.norm() < 1e-9 * v_s.norm(), "{kvl}");
                // The VA with v_r = E + j0: i0 = Y_v(0) (E V_base - v0).
                let i_r = gfm_firmware::y_v(&d, Complex64::new(0.0, 0.0))
                    * (op.e_pu * d.bases.v_peak_v - op.v_v);
                assert!((i_r - op.i_a).norm() < 1e-9 * op.i_a.norm());
                // Exporting P: v_r leads the source.
                assert!(v_s.arg() < 0.0);
                // Given in a rotated frame, the same point comes back.
                let rot = Complex64::from_polar(1.0, 0.7);
                let again = OperatingPoint::from_pcc(&d, op.v_v * rot, op.i_a * rot, w1).unwrap();
                assert!((again.v_v - op.v_v).norm() < 1e-9 * op.v_v.norm());
                assert!(
                    (again.e_pu - op.e_pu).abs() < 1e-12 && (again.q_pu - op.q_pu).abs() < 1e-12
                );
            }
        }
    }

    #[test]
    fn operating_points_the_firmware_cannot_hold_linearly_are_refused() {
        let d = table_i(VaDesign::Imc, low_pass(50.0));
        let g = scr18_grid(50.0);
        // Beyond the current limit of 1.2 pu.
        assert!(matches!(
            OperatingPoint::solve(&d, &g, 1.5, 0.3),
            Err(AnalyticError::Saturated {
                signal: "|i_r|",
                ..
            })
        ));
        // Frequency offset beyond the 5 Hz clamp.
        let e = OperatingPoint::solve(&d, &scr18_grid(56.0), 0.5, 0.0).unwrap_err();
        assert!(
            matches!(
                e,
                AnalyticError::Saturated {
                    signal: "omega - omega_0",
                    ..
                }
            ),
            "{e}"
        );
        // More power than a very weak grid can carry.
        let weak = GridParams {
            l_g_h: 20.0,
            c_g_f: 0.0,
            ..g
        };
        let e = OperatingPoint::solve(&d, &weak, 1.0, 0.0).unwrap_err();
        assert!(
            matches!(
                e,
                AnalyticError::NoSteadyState { .. } | AnalyticError::Saturated { .. }
            ),
            "{e}"
        );
        assert!(matches!(
            OperatingPoint::solve(&d, &g, f64::NAN, 0.0),
            Err(AnalyticError::InvalidInput { name: "p_r_pu", .. })
        ));
        assert!(matches!(
            InnerLoops::new(&d, -1e-6),
            Err(AnalyticError::InvalidDelay { .. })
        ));
        assert!(y_inner(&d, f64::NAN, s_of_hz(10.0))[(0, 0)].re.is_nan());
    }

    #[test]
    fn ten_thousand_point_sweep_takes_milliseconds() {
        let d = table_i(VaDesign::Imc, low_pass(1500.0));
        let o = outer(&d, &scr18_grid(50.0), 0.5, 0.3, 375e-6);
        let i = InnerLoops::new(&d, 375e-6).unwrap();
        for (what, m) in [("inner", &i as &dyn Admittance), ("outer", &o)] {
            let t0 = std::time::Instant::now();
            let rows = sweep(m, d.bases.z_ohm, 0.1, 2000.0, 10_000);
            let dt = t0.elapsed();
            eprintln!("10 000-point analytic {what} sweep: {dt:?}");
            assert_eq!(rows.len(), 10_000);
            assert!(rows.iter().all(|r| r.lambda_min_pu.is_finite()));
            assert!(dt.as_secs_f64() < 2.0, "{dt:?}");
        }
    }

    // ------------------------------------------------------------------
    // An independent check of Y_outer: the nonlinear continuous-time loops
    // (Park rotations, power products, the VA/PI/filter states as the
    // firmware realises them, a 4th-order Pade delay), linearised by
    // central differences, Y = -C (sI - A)^-1 B.
    // ------------------------------------------------------------------

    const N_PADE: usize = 4;
    // Complex states (two reals each), then real ones.
    const X_I: usize = 0; // converter current, grid frame [A]
    const X_PI: usize = 2; // PI integrator [V]
    const X_VFF: usize = 4; // feedforward filter of v [V]
    const X_ZX: usize = 6; // VA: feedforward filter of x = v_r - v [V]
    const X_ZA: usize = 8; // VA: real-pole section [A]
    const X_ZC: usize = 10; // VA: complex-pole section [A]
    const X_DELTA: usize = 12; // theta - omega_1 t [rad]
    const X_WINT: usize = 13; // k_ip int (P_r - P) [rad/s]
    const X_EINT: usize = 14; // k_iq int (Q_r - Q) [pu]
    const X_PF: usize = 15; // filtered P [pu]
    const X_QF: usize = 16; // filtered Q [pu]
    const X_PADE: usize = 17; // Pade states (complex)
    const N_X: usize = X_PADE + 2 * N_PADE;

    struct Nonlinear {
        d: Design<f64>,
        va: VaContinuous<f64>,
        w1: f64,
        tau: f64,
        tau_c: f64,
        p_r: f64,
        q_r: f64,
        /// P/Q filter cut-off \[rad/s\] as given to the firmware.
        w_pq: Option<f64>,
        /// Monic Pade denominator (tau = 1), lowest power first, and output row.
        pade_a: [f64; N_PADE],
        pade_c: [f64; N_PADE],
        pade_d: f64,
    }

    fn cx(x: &[f64], k: usize) -> Complex64 {
        Complex64::new(x[k], x[k + 1])
    }

    fn put(dx: &mut [f64], k: usize, z: Complex64) {
        dx[k] = z.re;
        dx[k + 1] = z.im;
    }

    fn factorial(n: usize) -> f64 {
        (1..=n).map(|k| k as f64).product()
    }

    impl Nonlinear {
        fn new(d: &Design<f64>, op: &OperatingPoint, tau: f64, f_pq_filter_hz: f64) -> Self {
            let n = N_PADE;
            let c: Vec<f64> = (0..=n)
                .map(|k| {
                    factorial(2 * n - k) * factorial(n)
                        / (factorial(2 * n) * factorial(k) * factorial(n - k))
                })
                .collect();
            let mut pade_a = [0.0; N_PADE];
            let mut pade_c = [0.0; N_PADE];
            let b_n = if n % 2 == 0 { 1.0 } else { -1.0 };
            for k in 0..n {
                pade_a[k] = c[k] / c[n];
                let b_k = if k % 2 == 0 { 1.0 } else { -1.0 } * c[k] / c[n];
                pade_c[k] = b_k - b_n * pade_a[k];
            }
            Self {
                d: *d,
                va: VaContinuous::new(d),
                w1: op.omega_1_rad_s,
                tau,
                tau_c: if d.delay_compensation {
                    1.5 * d.ts_s
                } else {
                    0.0
                },
                p_r: op.p_pu,
                q_r: op.q_pu,
                w_pq: (f_pq_filter_hz > 0.0).then_some(2.0 * PI * f_pq_filter_hz),
                pade_a,
                pade_c,
                pade_d: b_n,
            }
        }

        fn w_ff(&self) -> f64 {
            match self.d.feedforward {
                Feedforward::LowPass { f_ff_hz } => 2.0 * PI * f_ff_hz,
                _ => 0.0,
            }
        }

        /// dx/dt for state `x` and PCC voltage `v` (grid frame).
        fn f(&self, x: &[f64], v: Complex64) -> Vec<f64> {
            let d = &self.d;
            let g = &d.power;
            let va = &self.va;
            let mut dx = vec![0.0; N_X];
            let i = cx(x, X_I);
            let delta = x[X_DELTA];
            let park = Complex64::from_polar(1.0, -delta);
            let (v_c, i_c) = (v * park, i * park);
            let s_base = d.bases.v_peak_v * d.bases.i_peak_a;
            let pq = v_c * i_c.conj() / s_base;
            let (p_f, q_f) = match self.w_pq {
                Some(w) => {
                    dx[X_PF] = w * (pq.re - x[X_PF]);
                    dx[X_QF] = w * (pq.im - x[X_QF]);
                    (x[X_PF], x[X_QF])
                }
                None => {
                    dx[X_PF] = -x[X_PF];
                    dx[X_QF] = -x[X_QF];
                    (pq.re, pq.im)
                }
            };
            let omega = g.omega0_rad_s + (g.k_pp + g.r_a_p) * (self.p_r - p_f) + x[X_WINT];
            dx[X_DELTA] = omega - self.w1;
            dx[X_WINT] = g.k_ip * (self.p_r - p_f);
            dx[X_EINT] = g.k_iq * (self.q_r - q_f);
            let e_pu = g.e0_pu + x[X_EINT];
            // VA on x = v_r - v_c.
            let xe = Complex64::new(e_pu * d.bases.v_peak_v, 0.0) - v_c;
            let w_ff = self.w_ff();
            let z_x = cx(x, X_ZX);
            let g_e = match d.feedforward {
                Feedforward::Off => -xe,
                Feedforward::LowPass { .. } => z_x - xe,
                Feedforward::Unfiltered => Complex64::new(0.0, 0.0),
            };
            put(
                &mut dx,
                X_ZX,
                if w_ff > 0.0 { (xe - z_x) * w_ff } else { -z_x },
            );
            let z_c = cx(x, X_ZC);
            put(&mut dx, X_ZC, va.c.p * z_c + va.c.r * xe);
            let i_r = match va.design {
                VaDesign::Conventional => {
                    put(&mut dx, X_ZA, -cx(x, X_ZA));
                    z_c
                }
                VaDesign::Imc => {
                    let z_a = cx(x, X_ZA);
                    put(
                        &mut dx,
                        X_ZA,
                        -z_a * va.a + va.r_a * xe - g_e * (va.a * va.inv_k_p),
                    );
                    xe * va.d + g_e * va.inv_k_p + z_a + z_c
                }
            };
            // Feedforward, PI, decoupling.
            let z_v = cx(x, X_VFF);
            put(
                &mut dx,
                X_VFF,
                if w_ff > 0.0 { (v_c - z_v) * w_ff } else { -z_v },
            );
            let v_ff = match d.feedforward {
                Feedforward::Off => Complex64::new(0.0, 0.0),
                Feedforward::LowPass { .. } => z_v,
                Feedforward::Unfiltered => v_c,
            };
            let err = i_r - i_c;
            put(&mut dx, X_PI, err * d.k_i);
            let e_r = err * d.k_p + cx(x, X_PI) + J * (d.omega_g_rad_s * d.l_f_h) * i_c + v_ff;
            // Inverse Park (with the optional compensation), into the grid
            // frame, then the stationary-frame delay seen in the grid frame.
            let w =
                e_r * Complex64::from_polar(1.0, delta + self.tau_c * omega - self.w1 * self.tau);
            let e = if self.tau > 0.0 {
                let xi: Vec<Complex64> = (0..N_PADE).map(|k| cx(x, X_PADE + 2 * k)).collect();
                for k in 0..N_PADE - 1 {
                    put(&mut dx, X_PADE + 2 * k, xi[k + 1] / self.tau);
                }
                let top: Complex64 = (0..N_PADE)
                    .map(|k| xi[k] * -self.pade_a[k])
                    .sum::<Complex64>()
                    + w;
                put(&mut dx, X_PADE + 2 * (N_PADE - 1), top / self.tau);
                (0..N_PADE)
                    .map(|k| xi[k] * self.pade_c[k])
                    .sum::<Complex64>()
                    + w * self.pade_d
            } else {
                for k in 0..N_PADE {
                    put(&mut dx, X_PADE + 2 * k, -cx(x, X_PADE + 2 * k));
                }
                w
            };
            let di = (e - v - Complex64::new(d.r_f_ohm, self.w1 * d.l_f_h) * i) / d.l_f_h;
            put(&mut dx, X_I, di);
            dx
        }

        /// The equilibrium implied by the operating point.
        fn equilibrium(&self, op: &OperatingPoint) -> Vec<f64> {
            let d = &self.d;
            let va = &self.va;
            let mut x = vec![0.0; N_X];
            put(&mut x, X_I, op.i_a);
            x[X_WINT] = self.w1 - d.power.omega0_rad_s;
            x[X_EINT] = op.e_pu - d.power.e0_pu;
            x[X_PF] = if self.w_pq.is_some() { op.p_pu } else { 0.0 };
            x[X_QF] = if self.w_pq.is_some() { op.q_pu } else { 0.0 };
            let xe = Complex64::new(op.e_pu * d.bases.v_peak_v, 0.0) - op.v_v;
            let lp = matches!(d.feedforward, Feedforward::LowPass { .. });
            if lp {
                put(&mut x, X_ZX, xe);
                put(&mut x, X_VFF, op.v_v);
            }
            let g_e = if d.feedforward == Feedforward::Off {
                -xe
            } else {
                Complex64::new(0.0, 0.0)
            };
            if va.design == VaDesign::Imc {
                put(
                    &mut x,
                    X_ZA,
                    (va.r_a * xe - g_e * (va.a * va.inv_k_p)) / va.a,
                );
            }
            put(&mut x, X_ZC, -va.c.r * xe / va.c.p);
            let v_ff = d.feedforward.eval(Complex64::new(0.0, 0.0)) * op.v_v;
            let e_r0 = op.e_v * Complex64::from_polar(1.0, self.w1 * (self.tau - self.tau_c));
            put(
                &mut x,
                X_PI,
                e_r0 - J * (d.omega_g_rad_s * d.l_f_h) * op.i_a - v_ff,
            );
            if self.tau > 0.0 {
                put(&mut x, X_PADE, op.e_v / self.pade_a[0]);
            }
            x
        }

        /// Typical magnitude of each state (finite-difference steps, checks).
        fn scales(&self) -> Vec<f64> {
            let (v_b, i_b) = (self.d.bases.v_peak_v, self.d.bases.i_peak_a);
            (0..N_X)
                .map(|k| match k {
                    X_DELTA | X_EINT | X_PF | X_QF => 1.0,
                    X_WINT => self.d.power.omega0_rad_s,
                    // Currents: i and the VA's two sections.
                    k if k < X_PI || (X_ZA..X_DELTA).contains(&k) => i_b,
                    // Voltages: PI integrator, both feedforward filters, Pade.
                    _ => v_b,
                })
                .collect()
        }

        /// Y(s) of the linearisation at `x0`, `v0`.
        fn y(&self, x0: &[f64], v0: Complex64, freqs: &[f64]) -> Vec<M2> {
            let sc = self.scales();
            let mut a = DMatrix::<f64>::zeros(N_X, N_X);
            for k in 0..N_X {
                let h = 1e-7 * sc[k];
                let (mut xp, mut xm) = (x0.to_vec(), x0.to_vec());
                xp[k] += h;
                xm[k] -= h;
                let (fp, fm) = (self.f(&xp, v0), self.f(&xm, v0));
                for r in 0..N_X {
                    a[(r, k)] = (fp[r] - fm[r]) / (2.0 * h);
                }
            }
            let mut b = DMatrix::<f64>::zeros(N_X, 2);
            let h = 1e-7 * self.d.bases.v_peak_v;
            for (k, dv) in [Complex64::new(h, 0.0), Complex64::new(0.0, h)]
                .into_iter()
                .enumerate()
            {
                let (fp, fm) = (self.f(x0, v0 + dv), self.f(x0, v0 - dv));
                for r in 0..N_X {
                    b[(r, k)] = (fp[r] - fm[r]) / (2.0 * h);
                }
            }
            // Equilibrium check: the Newton step to the true equilibrium is tiny.
            let f0 = DMatrix::from_column_slice(N_X, 1, &self.f(x0, v0));
            let step = a.clone().lu().solve(&f0).expect("regular linearisation");
            for k in 0..N_X {
                assert!(
                    step[k].abs() < 1e-9 * sc[k],
                    "state {k} off equilibrium by {}",
                    step[k]
                );
            }
            let ac = a.map(|z| Complex64::new(z, 0.0));
            let bc = b.map(|z| Complex64::new(z, 0.0));
            freqs
                .iter()
                .map(|&f| {
                    let m = DMatrix::<Complex64>::identity(N_X, N_X) * s_of_hz(f) - &ac;
                    let t = m.lu().solve(&bc).expect("s not a pole");
                    -Matrix2::new(t[(X_I, 0)], t[(X_I, 1)], t[(X_I + 1, 0)], t[(X_I + 1, 1)])
                })
                .collect()
        }
    }

    #[test]
    fn outer_admittance_equals_the_numerical_linearisation_of_the_nonlinear_loops() {
        struct Case {
            base: Params<f64>,
            va: VaDesign,
            ff: Feedforward<f64>,
            tau: f64,
            f_pq_filter_hz: f64,
            compensation: bool,
            f_grid_hz: f64,
            pq: (f64, f64),
        }
        let cases = [
            Case {
                base: TABLE_I,
                va: VaDesign::Imc,
                ff: low_pass(50.0),
                tau: 0.0,
                f_pq_filter_hz: 0.0,
                compensation: false,
                f_grid_hz: 50.0,
                pq: (0.5, 0.3),
            },
            Case {
                base: TABLE_I,
                va: VaDesign::Conventional,
                ff: low_pass(1500.0),
                tau: 375e-6,
                f_pq_filter_hz: 0.0,
                compensation: false,
                f_grid_hz: 50.0,
                pq: (0.5, 0.3),
            },
            Case {
                base: TABLE_I,
                va: VaDesign::Imc,
                ff: low_pass(1500.0),
                tau: 375e-6,
                f_pq_filter_hz: 100.0,
                compensation: true,
                f_grid_hz: 50.2,
                pq: (-0.3, 0.2),
            },
            Case {
                base: TABLE_I,
                va: VaDesign::Conventional,
                ff: Feedforward::Off,
                tau: 0.0,
                f_pq_filter_hz: 60.0,
                compensation: false,
                f_grid_hz: 49.9,
                pq: (0.7, -0.1),
            },
            Case {
                base: TABLE_II_5KW,
                va: VaDesign::Imc,
                ff: Feedforward::Unfiltered,
                tau: 30e-6,
                f_pq_filter_hz: 0.0,
                compensation: false,
                f_grid_hz: 50.0,
                pq: (0.5, 0.3),
            },
        ];
        for (n, c) in cases.iter().enumerate() {
            let mut p = c.base;
            p.va = c.va;
            p.feedforward = c.ff;
            p.f_pq_filter_hz = c.f_pq_filter_hz;
            p.delay_compensation = c.compensation;
            let d = p.design().unwrap();
            let z_b = d.bases.z_ohm;
            let l_b = z_b / d.bases.omega_rad_s;
            // Table I: the SCR-18 grid; Table II: its lab grid scaled to the base.
            let grid = GridParams {
                l_g_h: 0.0554 * l_b,
                r_g_ohm: 0.05 * 0.0554 * z_b,
                c_g_f: if c.tau > 100e-6 {
                    1.75 / (z_b * d.bases.omega_rad_s)
                } else {
                    0.0
                },
                v_ll_rms_v: p.v_base_ll_rms_v,
                f_hz: c.f_grid_hz,
                phase_rad: 0.0,
            };
            let op = OperatingPoint::solve(&d, &grid, c.pq.0, c.pq.1).unwrap();
            let model = OuterLoops::new(&d, &op, c.tau).unwrap();
            let nl = Nonlinear::new(&d, &op, c.tau, c.f_pq_filter_hz);
            // The 4th-order Pade is good to ~1e-8 up to omega tau ~ 1.2.
            let f_max = if c.tau > 0.0 {
                (1.2 / (2.0 * PI * c.tau)).min(2000.0)
            } else {
                2000.0
            };
            let freqs = log_space(0.05, f_max, 80);
            let y_num = nl.y(&nl.equilibrium(&op), op.v_v, &freqs);
            let mut worst: f64 = 0.0;
            for (f, y) in freqs.iter().zip(&y_num) {
                let err = rel_diff(&model.y(s_of_hz(*f)), y);
                worst = worst.max(err);
                assert!(
                    err < 1e-6,
                    "case {n} at {f} Hz: {err}\n{}\n{}",
                    model.y(s_of_hz(*f)),
                    y
                );
            }
            eprintln!("case {n}: Y_outer vs numerical linearisation, worst relative difference {worst:.2e} up to {f_max:.0} Hz");
        }
    }

    #[test]
    fn delay_sweep_shows_the_delay_costing_the_imc_its_exact_emulation() {
        // Sec. III-A: "Digital delays also contribute to the loss of
        // admittance emulation accuracy". With the IMC VA the error
        // |Y_inner - Y_v| / |Y_v| is nil without delay and grows with it, over
        // the paper's range 0 ... 1.5 T_s (375 us). (Beyond omega tau = pi the
        // error of a pure delay, 2 sin(omega tau / 2), falls again: at 1 kHz
        // that is 2 T_s, so the sweep stops at 1.5 T_s.)
        let d = table_i(VaDesign::Imc, low_pass(1500.0));
        let ts = d.ts_s;
        let taus: Vec<f64> = (0..=3).map(|k| f64::from(k) * 0.5 * ts).collect();
        let f = [100.0, 300.0, 1000.0];
        let sweeps = delay_sweep(&d, None, &taus, &f).unwrap();
        for (k, &f_hz) in f.iter().enumerate() {
            let y_v = to_pu(
                &crate::analysis::mat2::complex_vector_to_dq(
                    gfm_firmware::y_v(&d, s_of_hz(f_hz)),
                    gfm_firmware::y_v(&d, s_of_hz(f_hz).conj()),
                ),
                d.bases.z_ohm,
            );
            let errs: Vec<f64> = sweeps
                .iter()
                .map(|(_, rows)| rel_diff(&rows[k].y_pu, &y_v))
                .collect();
            assert!(errs[0] < 1e-9, "{f_hz} Hz without delay: {}", errs[0]);
            for w in errs.windows(2) {
                assert!(
                    w[1] > w[0],
                    "{f_hz} Hz: error does not grow with the delay: {errs:?}"
                );
            }
        }
    }
}
