//! The outer (PQ) loops of Fig. 1(a): they set the synchronisation angle
//! `theta` and the back-EMF `v_r = E + j0` from the measured powers.
//!
//! ```text
//! P = v_d i_d + v_q i_q,   Q = v_q i_d - v_d i_q                 [pu]
//! omega = omega_0 + (k_pp + R_a^p)(P_r - P) + k_ip int (P_r - P) dt   [rad/s]
//! theta = int omega dt   (wrapped to [-pi, pi))
//! E     = E_0 + k_iq int (Q_r - Q) dt                              [pu]
//! ```
//!
//! While the converter is current-limited, or the grid voltage has sagged
//! below [`V_SAG_PU`], both loops run on the powers of the virtual source
//! into the direction of the estimated grid voltage
//! `v_g = v - j X_g,est i` instead (see [`PowerLoopGains::tick`]). Integrators are forward-Euler at `T_s`; the frequency deviation
//! `omega - omega_0` is clamped to `+-2 pi f_dev_max`, and `E` to
//! `[E_min, E_max]`, by clamping the integrators (no windup).
//!
//! ## Gains from the requested bandwidth (`docs/outer-loops.md`)
//!
//! Around the operating point the power transfer through the virtual
//! impedance `Z_v = R_v + j X_v` (pu, at `omega_base`) is
//! `dP/d delta = dQ/dE = K = E_0 V_0 X_v / |Z_v|^2` with `V_0 = 1 pu`.
//! With `alpha = 2 pi f_pqreg`:
//!
//! * active power: `s^2 + K (k_pp + R_a^p) s + K k_ip = (s + alpha)^2`, i.e. a
//!   critically damped double pole at `-alpha`: `k_pp + R_a^p = 2 alpha / K`,
//!   split equally between the proportional gain and the active damping,
//!   `k_ip = alpha^2 / K`;
//! * reactive power: `s + K k_iq = s + alpha`: `k_iq = alpha / K`.
//!
//! The grid impedance adds to `Z_v` and slows both loops somewhat on weak
//! grids; that is the conservative side.

use crate::discretise::{RealSection, SectionState, Tustin};
use crate::real::{clamp, clamp_sym, wrap_angle, Real};
use num_complex::Complex;

/// Outer-loop gains and limits (`Copy`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerLoopGains<T> {
    /// Proportional gain `k_pp` [rad/s per pu].
    pub k_pp: T,
    /// Active damping `R_a^p` [rad/s per pu].
    pub r_a_p: T,
    /// Integral gain `k_ip` [rad/s^2 per pu].
    pub k_ip: T,
    /// Reactive-power integral gain `k_iq` [1/s].
    pub k_iq: T,
    /// Nominal frequency `omega_0` [rad/s].
    pub omega0_rad_s: T,
    /// `E_0` \[pu\].
    pub e0_pu: T,
    /// `E` clamp \[pu\].
    pub e_min_pu: T,
    /// `E` clamp \[pu\].
    pub e_max_pu: T,
    /// Clamp of `|omega - omega_0|` [rad/s].
    pub d_omega_max_rad_s: T,
    /// Sample period \[s\].
    pub ts_s: T,
    /// Optional low-pass on P and Q (`None`: unfiltered).
    pub filter: Option<RealSection<T>>,
    /// The virtual admittance at `omega_base`, `1 / (R_v + j X_v)` \[pu\]:
    /// the power-angle curve the angle loop follows while current-limited.
    pub y_v_pu: Complex<T>,
    /// Combined at design time, so that a tick neither adds nor multiplies
    /// constants: `k_pp + R_a^p`, `k_ip T_s`, `k_iq T_s`, and `E`'s
    /// integrator clamp `[E_min - E_0, E_max - E_0]`.
    k_omega: T,
    k_ip_ts: T,
    k_iq_ts: T,
    e_int_min_pu: T,
    e_int_max_pu: T,
    /// The grid reactance the synchronisation assumes, `X_g,est` \[pu\]:
    /// the grid-voltage estimate is `v_g = v - j X_g,est i`.
    pub x_g_est_pu: T,
}

/// Below this estimated grid voltage `|v_g|` \[pu\] its angle is no
/// reference: while synchronising (limited or in a sag) the loops then
/// hold (frequency and `E`), as a PLL freezes its frequency in a fault.
/// What `X_g,est` does not remove of the converter's own voltage drop
/// across the grid, `|X_g - X_g,est| i_ref_limit`, turns with the
/// controller's frame; synchronising on it is positive feedback. Half the
/// nominal voltage keeps that part (0.3 pu on SCR 2 with the default
/// `X_g,est`) from dominating (`docs/ride-through.md`).
pub const V_SYNC_MIN_PU: f64 = 0.5;

/// Below this estimated grid voltage `|v_g|` \[pu\] the loops synchronise
/// whether or not the current is limited. In a sag to `V_g` the converter
/// can deliver at most about `E V_g / (X_v + X_g)` (0.25 pu at `V_g` =
/// 0.2 pu on SCR 2, against `P_r` up to 1 pu): the loop on the measured
/// power then has no equilibrium and winds the angle away within the sag
/// (`docs/ride-through.md`).
pub const V_SAG_PU: f64 = 0.7;

/// What the outer loops are designed from, validated by
/// [`Params::design`](crate::Params::design).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerLoopDesign<T> {
    /// Requested bandwidth `alpha = 2 pi f_pqreg` [rad/s].
    pub alpha_rad_s: T,
    /// Virtual inductance `L_v` (= `X_v` at `omega_base`) \[pu\].
    pub l_v_pu: T,
    /// Virtual resistance `R_v` \[pu\].
    pub r_v_pu: T,
    /// Back-EMF set point `E_0` \[pu\].
    pub e0_pu: T,
    /// Lower clamp of `E` \[pu\].
    pub e_min_pu: T,
    /// Upper clamp of `E` \[pu\].
    pub e_max_pu: T,
    /// Clamp of `|omega - omega_0|` [rad/s].
    pub d_omega_max_rad_s: T,
    /// Nominal frequency `omega_0` [rad/s].
    pub omega0_rad_s: T,
    /// Cut-off of the low-pass on P and Q \[Hz\]; `0` = none.
    pub f_filter_hz: T,
    /// Sample period \[s\].
    pub ts_s: T,
    /// The grid reactance the synchronisation assumes \[pu\].
    pub x_g_est_pu: T,
}

impl<T: Real> PowerLoopGains<T> {
    /// Gains from the bandwidth rule above.
    pub fn design(d: &PowerLoopDesign<T>) -> Self {
        let PowerLoopDesign {
            alpha_rad_s,
            l_v_pu,
            r_v_pu,
            e0_pu,
            e_min_pu,
            e_max_pu,
            d_omega_max_rad_s,
            omega0_rad_s,
            f_filter_hz,
            ts_s,
            x_g_est_pu,
        } = *d;
        let z2 = r_v_pu * r_v_pu + l_v_pu * l_v_pu;
        let k = e0_pu * l_v_pu / z2;
        let filter = if f_filter_hz > T::zero() {
            let w = T::lit(2.0) * T::PI() * f_filter_hz;
            Some(Tustin::new(ts_s).real_section(-w, w))
        } else {
            None
        };
        let (k_pp, r_a_p) = (alpha_rad_s / k, alpha_rad_s / k);
        let (k_ip, k_iq) = (alpha_rad_s * alpha_rad_s / k, alpha_rad_s / k);
        Self {
            k_pp,
            r_a_p,
            k_ip,
            k_iq,
            k_omega: k_pp + r_a_p,
            k_ip_ts: k_ip * ts_s,
            k_iq_ts: k_iq * ts_s,
            e_int_min_pu: e_min_pu - e0_pu,
            e_int_max_pu: e_max_pu - e0_pu,
            omega0_rad_s,
            e0_pu,
            e_min_pu,
            e_max_pu,
            d_omega_max_rad_s,
            ts_s,
            filter,
            y_v_pu: Complex::new(r_v_pu / z2, -l_v_pu / z2),
            x_g_est_pu,
        }
    }
}

/// Outer-loop state (`Clone`, not `Copy`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PowerLoopState<T> {
    /// Synchronisation angle `theta` \[rad\], in `[-pi, pi)`.
    pub theta_rad: T,
    /// `k_ip int (P_r - P) dt` [rad/s].
    pub omega_int_rad_s: T,
    /// `k_iq int (Q_r - Q) dt` \[pu\].
    pub e_int_pu: T,
    /// Power filter (`re` = P, `im` = Q).
    pub filter: SectionState<T>,
}

/// What the outer loops decided this tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PowerLoopOutput<T> {
    /// Angle for this tick's transforms \[rad\].
    pub theta_rad: T,
    /// Controller frequency `omega` [rad/s].
    pub omega_rad_s: T,
    /// Back-EMF magnitude `E` \[pu\].
    pub e_pu: T,
    /// Measured (and filtered) active power \[pu\].
    pub p_pu: T,
    /// Measured (and filtered) reactive power \[pu\].
    pub q_pu: T,
}

impl<T: Real> PowerLoopGains<T> {
    /// Powers \[pu\] from dq voltage and current \[pu\].
    #[inline(always)]
    pub fn powers(v: Complex<T>, i: Complex<T>) -> (T, T) {
        (v.re * i.re + v.im * i.im, v.im * i.re - v.re * i.im)
    }

    /// The grid-voltage estimate `v_g = v - j X_g,est i` \[pu\] from the
    /// PCC voltage and the converter current in the controller's frame: the
    /// PCC voltage without the converter's own drop across the grid
    /// reactance.
    #[inline(always)]
    pub fn grid_voltage(&self, v: Complex<T>, i: Complex<T>) -> Complex<T> {
        let x = self.x_g_est_pu;
        Complex::new(v.re + x * i.im, v.im - x * i.re)
    }

    /// The power `P_s + j Q_s` the voltage source `E + j0` behind the
    /// virtual impedance would deliver into a 1 pu voltage in the direction
    /// of `v` (the [grid-voltage estimate](Self::grid_voltage)) \[pu\]:
    /// `P_s + j Q_s = u conj((E - u) y_v)`, `u = v/|v|`.
    /// For an inductive `Z_v` and `u = e^{-j delta}`, `P_s = E sin(delta)/X_v`:
    /// its slope at small `delta` is the `K` of the gain rule, so the angle
    /// loop synchronising on it keeps its designed double pole at `-alpha`.
    /// `None` below [`V_SYNC_MIN_PU`].
    #[inline(always)]
    pub fn synchronising_power(&self, v: Complex<T>, e_pu: T) -> Option<Complex<T>> {
        let v2 = v.norm_sqr();
        let v_min = T::lit(V_SYNC_MIN_PU);
        if v2 > v_min * v_min {
            // v2 > 0.25, so the root is positive.
            let u = v * v2.recip_sqrt();
            let i_s = (Complex::new(e_pu, T::zero()) - u) * self.y_v_pu;
            let (p_s, q_s) = Self::powers(u, i_s);
            Some(Complex::new(p_s, q_s))
        } else {
            None
        }
    }

    /// One step: uses `v`, `i` \[pu\] measured in the frame of the present
    /// angle, returns that angle with the new `omega` and `E`, and advances
    /// the angle to the next tick.
    ///
    /// With `limited` (the converter is current-limited), or with the
    /// [grid-voltage estimate](Self::grid_voltage) below [`V_SAG_PU`], the
    /// measured powers say nothing about the angle: a current-limited converter
    /// cannot deliver `P_r`, and on the limit circle `P` falls as the angle
    /// grows, so a loop on `P_r - P` runs away and slips poles, and a loop
    /// frozen at its last frequency stays wherever a phase jump left it.
    /// Instead the angle loop, with its own gains and integrator, runs on
    /// `P_r - P_s` with the [synchronising power](Self::synchronising_power)
    /// `P_s` of the estimated grid-voltage direction: it keeps the power angle
    /// the voltage source would have, follows phase jumps and frequency
    /// changes of the grid, and brings the converter back to the angle at
    /// which its VA current is below the limit, where limiting ends. `E`
    /// runs on `Q_r - Q_s` likewise: a sag does not wind it (the voltage is
    /// normalised to 1 pu), and an `E` that a sag without limiting wound
    /// down to `E_min` returns to where the source delivers `Q_r`, so
    /// limiting that its low `E` causes ends. In a sag the converter cannot
    /// deliver `P_r` either, limited or not. With the grid-voltage estimate
    /// below [`V_SYNC_MIN_PU`] both loops hold. The estimate removes the
    /// converter's own drop across the grid, which turns with the
    /// controller's frame: synchronising on it would be positive feedback.
    #[inline(always)]
    pub fn tick(
        &self,
        st: &mut PowerLoopState<T>,
        p_r: T,
        q_r: T,
        v: Complex<T>,
        i: Complex<T>,
        limited: bool,
    ) -> PowerLoopOutput<T> {
        let (p_raw, q_raw) = Self::powers(v, i);
        let pq = match &self.filter {
            Some(f) => f.tick(&mut st.filter, Complex::new(p_raw, q_raw)),
            None => Complex::new(p_raw, q_raw),
        };
        let (p, q) = (pq.re, pq.im);
        // In [E_min, E_max]: the integrator is clamped to
        // [E_min - E_0, E_max - E_0] below.
        let e = self.e0_pu + st.e_int_pu;
        let v_g = self.grid_voltage(v, i);
        let (e_p, e_q) = if limited || v_g.norm_sqr() < T::lit(V_SAG_PU * V_SAG_PU) {
            match self.synchronising_power(v_g, e) {
                Some(s) => (p_r - s.re, q_r - s.im),
                None => (T::zero(), T::zero()),
            }
        } else {
            (p_r - p, q_r - q)
        };
        let dw_max = self.d_omega_max_rad_s;
        let d_omega = clamp_sym(self.k_omega * e_p + st.omega_int_rad_s, dw_max);
        let omega = self.omega0_rad_s + d_omega;
        let out = PowerLoopOutput {
            theta_rad: st.theta_rad,
            omega_rad_s: omega,
            e_pu: e,
            p_pu: p,
            q_pu: q,
        };
        st.omega_int_rad_s = clamp_sym(st.omega_int_rad_s + self.k_ip_ts * e_p, dw_max);
        st.e_int_pu = clamp(
            st.e_int_pu + self.k_iq_ts * e_q,
            self.e_int_min_pu,
            self.e_int_max_pu,
        );
        st.theta_rad = wrap_angle(st.theta_rad + omega * self.ts_s);
        out
    }
}

#[cfg(feature = "state-vector")]
impl<T> crate::state_vector::StateVector<T> for PowerLoopState<T> {
    const LEN: usize = 3 + SectionState::<T>::LEN;

    fn visit<V: crate::state_vector::Visitor<T>>(&mut self, v: &mut V) {
        use crate::state_vector::Quantity;
        let Self {
            theta_rad,
            omega_int_rad_s,
            e_int_pu,
            filter,
        } = self;
        v.real("theta", Quantity::Angle, theta_rad);
        v.real("omega_int", Quantity::AngularFrequency, omega_int_rad_s);
        v.real("e_int", Quantity::PerUnit, e_int_pu);
        filter.visit_as(v, "filter", Quantity::PowerPu, Quantity::PowerPu);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> PowerLoopGains<f64> {
        let w0 = 2.0 * core::f64::consts::PI * 50.0;
        PowerLoopGains::design(&PowerLoopDesign {
            alpha_rad_s: 2.0 * core::f64::consts::PI * 5.0,
            l_v_pu: 0.3,
            r_v_pu: 0.15,
            e0_pu: 1.0,
            e_min_pu: 0.5,
            e_max_pu: 1.5,
            d_omega_max_rad_s: 2.0 * core::f64::consts::PI * 5.0,
            omega0_rad_s: w0,
            f_filter_hz: 0.0,
            ts_s: 2.5e-4,
            x_g_est_pu: 0.25,
        })
    }

    #[test]
    fn powers_follow_the_paper_sign_convention() {
        // Inductive output with E > V: current lags, Q > 0.
        let (p, q) = PowerLoopGains::<f64>::powers(Complex::new(1.0, 0.0), Complex::new(0.5, -0.3));
        assert!((p - 0.5).abs() < 1e-15 && (q - 0.3).abs() < 1e-15);
    }

    #[test]
    fn bandwidth_rule_gives_a_critically_damped_double_pole() {
        let g = gains();
        let k = 0.3 / (0.15 * 0.15 + 0.3 * 0.3);
        let alpha = 2.0 * core::f64::consts::PI * 5.0;
        assert!((k * (g.k_pp + g.r_a_p) - 2.0 * alpha).abs() < 1e-9);
        assert!((k * g.k_ip - alpha * alpha).abs() < 1e-6);
        assert!((k * g.k_iq - alpha).abs() < 1e-9);
    }

    #[test]
    fn linearised_angle_loop_settles_at_the_requested_bandwidth() {
        // Close the loop on the small-signal model P = K delta: the error
        // decays like (1 + alpha t) e^{-alpha t}.
        let g = gains();
        let k = 0.3 / (0.15 * 0.15 + 0.3 * 0.3);
        let mut st = PowerLoopState::default();
        let mut delta = 0.0;
        let t_end = 1.0;
        let n = (t_end / g.ts_s) as usize;
        for _ in 0..n {
            let out = g.tick(
                &mut st,
                0.1,
                0.0,
                Complex::new(1.0, 0.0),
                Complex::new(k * delta, 0.0),
                false,
            );
            delta += (out.omega_rad_s - g.omega0_rad_s) * g.ts_s;
        }
        let alpha = 2.0 * core::f64::consts::PI * 5.0;
        let expected_err = (1.0 + alpha * t_end) * (-alpha * t_end).exp();
        let err = (0.1 - k * delta) / 0.1;
        assert!((err - expected_err).abs() < 0.01, "{err} vs {expected_err}");
    }

    #[test]
    fn integrators_are_clamped() {
        let g = gains();
        let mut st = PowerLoopState::default();
        let mut out = PowerLoopOutput::default();
        for _ in 0..100_000 {
            out = g.tick(
                &mut st,
                10.0,
                10.0,
                Complex::new(1.0, 0.0),
                Complex::default(),
                false,
            );
        }
        assert!((out.omega_rad_s - g.omega0_rad_s - g.d_omega_max_rad_s).abs() < 1e-9);
        assert!((out.e_pu - g.e_max_pu).abs() < 1e-12);
        assert!(st.omega_int_rad_s <= g.d_omega_max_rad_s && st.e_int_pu <= g.e_max_pu - g.e0_pu);
        assert!((-core::f64::consts::PI..core::f64::consts::PI).contains(&st.theta_rad));
    }

    #[test]
    fn synchronising_power_is_the_voltage_source_behind_z_v_into_1_pu() {
        let g = gains();
        let z = Complex::new(0.15, 0.3);
        for deg in [-120.0f64, -30.0, 0.0, 10.0, 45.0, 90.0, 170.0] {
            let u = Complex::from_polar(1.0, -deg.to_radians());
            // Any magnitude: only the direction counts.
            let s = g.synchronising_power(u * 0.73, 1.1).unwrap();
            let i = (Complex::new(1.1, 0.0) - u) / z;
            // P + jQ = u conj(i) in the paper's sign convention.
            let expected = u * i.conj();
            assert!(
                (s - expected).norm() < 1e-12,
                "{deg} deg: {s} vs {expected}"
            );
        }
        assert_eq!(g.synchronising_power(Complex::new(0.3, 0.3), 1.0), None);
    }

    /// The angle `delta` between the controller frame and a stiff 1 pu grid
    /// that jumps by `jump_deg` while the converter stays current-limited;
    /// returns `delta` and the frequency deviation after `t_s`.
    fn limited_after_a_jump(v_pu: f64, jump_deg: f64, t_s: f64) -> (f64, f64, f64) {
        let g = gains();
        let mut st = PowerLoopState::default();
        let mut delta = 0.0;
        let mut out = PowerLoopOutput::default();
        let p_r = 0.9;
        for n in 0..(t_s / g.ts_s) as usize {
            if n == 1 {
                delta -= jump_deg.to_radians();
            }
            let v = Complex::from_polar(v_pu, -delta);
            out = g.tick(&mut st, p_r, 0.0, v, Complex::new(0.0, 0.0), true);
            delta += (out.omega_rad_s - g.omega0_rad_s) * g.ts_s;
        }
        (delta, out.omega_rad_s - g.omega0_rad_s, out.e_pu)
    }

    #[test]
    fn while_limited_the_loops_synchronise_to_the_pcc_voltage_direction() {
        let g = gains();
        for jump in [-60.0, -30.0, 30.0, 60.0] {
            // A sagged voltage: only its direction counts.
            let (delta, d_omega, e) = limited_after_a_jump(0.6, jump, 2.0);
            // Settled where the voltage source behind Z_v delivers P_r and
            // Q_r = 0 into 1 pu, at the grid's frequency.
            let s = g
                .synchronising_power(Complex::from_polar(1.0, -delta), e)
                .unwrap();
            assert!((s.re - 0.9).abs() < 1e-3, "{jump} deg: P_s = {}", s.re);
            assert!(s.im.abs() < 1e-3, "{jump} deg: Q_s = {}", s.im);
            assert!(
                delta.abs() < core::f64::consts::FRAC_PI_2,
                "{jump} deg: delta = {delta}"
            );
            assert!(d_omega.abs() < 1e-2, "{jump} deg: {d_omega} rad/s off");
        }
    }

    #[test]
    fn with_too_little_pcc_voltage_the_limited_loops_hold() {
        let g = gains();
        let (delta, d_omega, e) = limited_after_a_jump(0.45, 30.0, 0.5);
        assert_eq!(d_omega, 0.0);
        assert_eq!(e, g.e0_pu);
        assert!((delta + 30f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn grid_voltage_removes_the_converters_own_drop_across_x_g_est() {
        let g = gains();
        let v_g = Complex::from_polar(0.2, -0.4);
        let i = Complex::from_polar(1.2, -1.1);
        let v = v_g + Complex::new(0.0, g.x_g_est_pu) * i;
        assert!((g.grid_voltage(v, i) - v_g).norm() < 1e-15);
    }

    /// A sag to `v_g_pu` on a grid of reactance `X_g,est`, unlimited, with a
    /// converter current the sag leaves far below `P_r` (a fixed 0.3 pu at
    /// -60 deg in the controller's frame): returns `delta` to the grid
    /// voltage, the frequency deviation and `E` after `t_s`.
    fn sagged(v_g_pu: f64, t_s: f64) -> (f64, f64, f64) {
        let g = gains();
        let mut st = PowerLoopState::default();
        let mut delta = 0.2;
        let mut out = PowerLoopOutput::default();
        let i = Complex::from_polar(0.3, -60f64.to_radians());
        for _ in 0..(t_s / g.ts_s) as usize {
            let v_g = Complex::from_polar(v_g_pu, -delta);
            let v = v_g + Complex::new(0.0, g.x_g_est_pu) * i;
            out = g.tick(&mut st, 0.9, 0.0, v, i, false);
            delta += (out.omega_rad_s - g.omega0_rad_s) * g.ts_s;
        }
        (delta, out.omega_rad_s - g.omega0_rad_s, out.e_pu)
    }

    #[test]
    fn in_a_sag_the_loops_synchronise_to_the_grid_voltage_estimate_unlimited() {
        let g = gains();
        // P = Re(v conj i) is about 0.15 pu against P_r = 0.9: on the
        // measured power the angle would wind away; synchronising on the
        // estimated grid voltage it settles where P_s = P_r.
        let (delta, d_omega, e) = sagged(0.6, 2.0);
        let s = g
            .synchronising_power(Complex::from_polar(1.0, -delta), e)
            .unwrap();
        assert!((s.re - 0.9).abs() < 1e-3, "P_s = {}", s.re);
        assert!(
            delta.abs() < core::f64::consts::FRAC_PI_2,
            "delta = {delta}"
        );
        assert!(d_omega.abs() < 1e-2, "{d_omega} rad/s off");
        // Deeper, the loops hold: frequency and E where they were.
        let (delta, d_omega, e) = sagged(0.3, 0.5);
        assert_eq!((delta, d_omega, e), (0.2, 0.0, g.e0_pu));
    }
}
