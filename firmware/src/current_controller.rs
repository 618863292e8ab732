//! The dq PI current controller `G_ireg` (eq. Gireg) with cross-coupling
//! decoupling `G_dec` (eq. Gdec), output limiting and anti-windup.
//!
//! Converter voltage reference, in complex-vector form (`x = x_d + j x_q`):
//!
//! ```text
//! e_r = G_ireg (i_r - i) - G_dec i + v_ff
//! G_ireg(s) = k_p + k_i / s,   k_p = omega_ireg L_f,  k_i = omega_ireg R_f
//! G_dec = [[0, omega_g L_f], [-omega_g L_f, 0]]  ->  -G_dec i = j omega_g L_f i
//! ```
//!
//! The sign of the decoupling is the one that makes the paper's eq. (y)
//! hold: the plant is `e - v = (s L_f + R_f + j omega_g L_f) i` (eq. GLf),
//! and `-G_dec i = +j omega_g L_f i` cancels its cross-coupling
//! (`G_Lf + G_dec = s L_f + R_f`).
//!
//! The integrator is Tustin-discretised:
//! `I[n] = I[n-1] + (k_i T_s / 2)(err[n] + err[n-1])`. When `|e_r|` exceeds
//! the limit `e_max` the output is scaled back onto the limit circle and the
//! integrator is neither advanced (conditional integration) nor allowed to
//! hold more than the limit itself: `I + v_dec + v_ff` is projected onto the
//! disc `|.| <= e_max` and written back. The integrator therefore never winds
//! up, also when the limit itself shrinks (a sagging dc link), and the
//! output leaves the limit the tick the error reverses.
//!
//! ## The current the loop drives the filter to
//!
//! Writing the Tustin integrator out, `e_r = k_pe (i_r - i) + X + j omega_g L_f i`
//! with `k_pe = k_p + k_i T_s / 2` and `X = I[n-1] + (k_i T_s / 2) err[n-1] + v_ff`
//! (everything the loop adds that does not depend on this tick's `i_r`).
//! With the decoupling cancelling the cross-coupling, the filter obeys
//!
//! ```text
//! L_f di/dt = e_r - v - R_f i = (k_pe + R_f) (i_t - i)
//! i_t = (k_pe i_r + X - v) / (k_pe + R_f)                 (tracked current)
//! ```
//!
//! so the measured current converges to `i_t` at the loop's bandwidth,
//! whatever `v_ff` is (off, filtered or unfiltered): the integrator takes
//! the part of `v` the feedforward does not carry. At steady state
//! (`err = 0`) `i_t = i_r` exactly. [`CurrentController::tracked`] gives
//! `i_t` for an `i_r`, [`CurrentController::reference_for`] the `i_r` that
//! gives a chosen `i_t`; the controller limits `|i_t|`, which bounds what
//! the current really does.

use crate::real::Real;
use num_complex::Complex;

/// PI current-controller coefficients (`Copy`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurrentController<T> {
    /// `k_p` \[Ohm\].
    pub k_p: T,
    /// `k_i T_s / 2` \[Ohm\].
    pub k_i_half_ts: T,
    /// `omega_g L_f` \[Ohm\].
    pub omega_l_f: T,
    /// `k_pe = k_p + k_i T_s / 2` \[Ohm\].
    pub k_pe: T,
    /// `1 / (k_pe + R_f)` \[1/Ohm\].
    pub inv_k_pe_r: T,
    /// `(k_pe + R_f) / k_pe`.
    pub k_pe_r_over_k_pe: T,
    /// `1 / k_pe` \[1/Ohm\].
    pub inv_k_pe: T,
}

/// PI state: integrator and previous error (`Clone`, not `Copy`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CurrentControllerState<T> {
    /// Integrator output `I` \[V\].
    pub integ: Complex<T>,
    /// `err[n-1]` \[A\].
    pub err_prev: Complex<T>,
}

impl<T: Real> CurrentController<T> {
    /// From the gains and the sample period (`k_p > 0`, `k_i >= 0`,
    /// `R_f = k_i L_f / k_p`, as `k_p = omega_ireg L_f`, `k_i = omega_ireg R_f`).
    pub fn new(k_p: T, k_i: T, omega_g_rad_s: T, l_f_h: T, ts_s: T) -> Self {
        let k_i_half_ts = k_i * ts_s / T::lit(2.0);
        let k_pe = k_p + k_i_half_ts;
        let r_f = k_i * l_f_h / k_p;
        Self {
            k_p,
            k_i_half_ts,
            omega_l_f: omega_g_rad_s * l_f_h,
            k_pe,
            inv_k_pe_r: T::one() / (k_pe + r_f),
            k_pe_r_over_k_pe: (k_pe + r_f) / k_pe,
            inv_k_pe: T::one() / k_pe,
        }
    }

    /// `X - v`: what the loop adds to `k_pe i_r` apart from the decoupling,
    /// less the PCC voltage (see the module docs).
    #[inline(always)]
    fn offset(
        &self,
        state: &CurrentControllerState<T>,
        v_ff: Complex<T>,
        v: Complex<T>,
    ) -> Complex<T> {
        state.integ + state.err_prev * self.k_i_half_ts + v_ff - v
    }

    /// The current the loop will drive the filter to for the reference
    /// `i_r`: `i_t = (k_pe i_r + X - v) / (k_pe + R_f)` \[A\] (module docs).
    #[inline(always)]
    pub fn tracked(
        &self,
        state: &CurrentControllerState<T>,
        i_r: Complex<T>,
        v_ff: Complex<T>,
        v: Complex<T>,
    ) -> Complex<T> {
        (i_r * self.k_pe + self.offset(state, v_ff, v)) * self.inv_k_pe_r
    }

    /// The reference `i_r` whose tracked current is `i_t`:
    /// `i_r = ((k_pe + R_f) i_t - X + v) / k_pe` \[A\], the inverse of
    /// [`Self::tracked`].
    #[inline(always)]
    pub fn reference_for(
        &self,
        state: &CurrentControllerState<T>,
        i_t: Complex<T>,
        v_ff: Complex<T>,
        v: Complex<T>,
    ) -> Complex<T> {
        i_t * self.k_pe_r_over_k_pe - self.offset(state, v_ff, v) * self.inv_k_pe
    }

    /// One step. `e_max` is the largest `|e_r|` the modulator can make
    /// (`V_dc / sqrt 3`). Returns the reference and whether it was limited.
    #[inline(always)]
    pub fn tick(
        &self,
        state: &mut CurrentControllerState<T>,
        i_r: Complex<T>,
        i: Complex<T>,
        v_ff: Complex<T>,
        e_max: T,
    ) -> (Complex<T>, bool) {
        let err = i_r - i;
        let integ = state.integ + (err + state.err_prev) * self.k_i_half_ts;
        let decoupling = Complex::new(-self.omega_l_f * i.im, self.omega_l_f * i.re);
        let e_r = err * self.k_p + integ + decoupling + v_ff;
        let (e_out, limited) = limit_norm(e_r, e_max);
        state.integ = if limited {
            clamp_norm(state.integ + decoupling + v_ff, e_max) - decoupling - v_ff
        } else {
            integ
        };
        state.err_prev = err;
        (e_out, limited)
    }
}

/// Scales `x` onto the disc `|x| <= max` (`max >= 0`).
#[inline(always)]
pub fn clamp_norm<T: Real>(x: Complex<T>, max: T) -> Complex<T> {
    limit_norm(x, max).0
}

/// [`clamp_norm`], and whether it scaled `x` (`|x| > max`).
#[inline(always)]
pub fn limit_norm<T: Real>(x: Complex<T>, max: T) -> (Complex<T>, bool) {
    let mag2 = x.norm_sqr();
    if mag2 > max * max {
        // mag2 > max^2 >= 0, so the root is positive.
        (x * (max * mag2.recip_sqrt()), true)
    } else {
        (x, false)
    }
}

#[cfg(feature = "state-vector")]
impl<T> crate::state_vector::StateVector<T> for CurrentControllerState<T> {
    const LEN: usize = 4;

    fn visit<V: crate::state_vector::Visitor<T>>(&mut self, v: &mut V) {
        use crate::state_vector::Quantity;
        let Self { integ, err_prev } = self;
        v.complex("integ", Quantity::Voltage, integ);
        v.complex("err_prev", Quantity::Current, err_prev);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pi() -> CurrentController<f64> {
        CurrentController::new(10.0, 300.0, 314.0, 0.03, 1e-4)
    }

    #[test]
    fn integrator_advances_by_the_trapezoid_rule() {
        let c = pi();
        let mut st = CurrentControllerState::default();
        let err = Complex::new(1.0, 0.0);
        let (e1, _) = c.tick(&mut st, err, Complex::default(), Complex::default(), 1e9);
        let (e2, _) = c.tick(&mut st, err, Complex::default(), Complex::default(), 1e9);
        // Tustin: first step adds k_i T/2, then k_i T per step.
        assert!((e1.re - (10.0 + 0.015)).abs() < 1e-12);
        assert!((e2.re - e1.re - 0.03).abs() < 1e-12);
    }

    #[test]
    fn decoupling_adds_j_omega_l_f_i() {
        let c = pi();
        let mut st = CurrentControllerState::default();
        let i = Complex::new(2.0, 1.0);
        let (e, _) = c.tick(&mut st, i, i, Complex::default(), 1e9);
        let w = 314.0 * 0.03;
        assert!((e - Complex::new(-w * 1.0, w * 2.0)).norm() < 1e-12);
    }

    #[test]
    fn pi_output_clamped_does_not_wind_up() {
        let c = pi();
        let mut st = CurrentControllerState::default();
        let e_max = 5.0;
        for _ in 0..10_000 {
            let (e, limited) = c.tick(
                &mut st,
                Complex::new(100.0, 0.0),
                Complex::default(),
                Complex::default(),
                e_max,
            );
            assert!(limited && e.norm() <= e_max * (1.0 + 1e-12));
        }
        // The integrator holds no more than the limit ...
        assert!(st.integ.norm() <= e_max * (1.0 + 1e-12));
        // ... so when the error reverses the output leaves the limit at once
        // instead of waiting for a wound-up integrator to discharge.
        let (e, limited) = c.tick(
            &mut st,
            Complex::new(-0.2, 0.0),
            Complex::default(),
            Complex::default(),
            e_max,
        );
        assert!(!limited && e.re < e_max - 10.0 * 0.2 + 1e-9, "output {e}");
    }
}
