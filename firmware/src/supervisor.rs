//! What runs around the control chain: the synchronising SRF-PLL, the
//! reference ramp, and the supervisor's state machine with automatic
//! restart.
//!
//! ```text
//!            start()                 locked                  trip (overcurrent,
//! Disabled ---------> Synchronising --------> Running ------ voltage, dc link)
//!    ^                     ^                     |             |
//!    | reset()             | t_restart_s         | enable()    v
//!    +---- any state       +-------------- Waiting <----- restarts left
//!                                                  \---> Latched (none left,
//!                                                        or a non-finite
//!                                                        measurement/state)
//! ```
//!
//! Gates are off in every state but `Running`. See `docs/ride-through.md`.

use crate::real::{clamp, sin_cos, wrap_angle, Real};
use crate::transforms::{clarke, park, Abc};
use num_complex::Complex;

/// `t_s / ts_s` rounded up, in ticks (saturating; `t_s >= 0`, `ts_s > 0`).
pub fn ticks<T: Real>(t_s: T, ts_s: T) -> u32 {
    (t_s / ts_s).ceil().to_u32().unwrap_or(u32::MAX)
}

/// Lock: the normalised PLL error `|v_q| / |v|` stays below this ...
pub const PLL_LOCK_ERROR: f64 = 0.02;
/// ... with `|v|` inside this window \[pu\] ...
pub const PLL_LOCK_V_MIN_PU: f64 = 0.8;
/// ... (upper end) \[pu\] ...
pub const PLL_LOCK_V_MAX_PU: f64 = 1.2;
/// ... and the frequency within this of nominal \[Hz\] ...
pub const PLL_LOCK_DF_HZ: f64 = 1.0;
/// ... for this many PLL time constants `1 / (2 pi f_pll)` in a row.
pub const PLL_LOCK_TIME_CONSTANTS: f64 = 5.0;

/// SRF-PLL coefficients (`Copy`).
///
/// ```text
/// v_dq = park(clarke(v_abc), theta),   err = v_q / |v|     (sin of the angle error)
/// omega = omega_0 + k_p err + x,   x += k_i T_s err,   theta += omega T_s
/// k_p = sqrt(2) omega_n,  k_i = omega_n^2,  omega_n = 2 pi f_pll
/// ```
///
/// Linearised, `s^2 + k_p s + k_i`: damping `1/sqrt 2` at `omega_n`. The
/// amplitude normalisation makes the bandwidth independent of the
/// voltage; the integrator `x` is clamped to the frequency clamp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pll<T> {
    k_p: T,
    k_i_ts: T,
    omega0_rad_s: T,
    d_omega_max_rad_s: T,
    ts_s: T,
    lock_ticks: u32,
    v_base_v: T,
}

/// SRF-PLL state (`Clone`, not `Copy`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PllState<T> {
    /// Angle \[rad\] in `[-pi, pi)`, for this tick's measurement.
    pub theta_rad: T,
    /// Integrator (frequency deviation) \[rad/s\].
    pub x_rad_s: T,
    /// Frequency of the last tick \[rad/s\].
    pub omega_rad_s: T,
    /// Consecutive ticks inside the lock window.
    pub locked_ticks: u32,
}

impl<T: Real> Pll<T> {
    /// From the bandwidth `f_pll_hz`, the nominal frequency and its clamp
    /// \[rad/s\], the sample period and the voltage base \[V\] (all validated).
    pub fn new(f_pll_hz: T, omega0_rad_s: T, d_omega_max_rad_s: T, ts_s: T, v_base_v: T) -> Self {
        let w_n = T::lit(2.0) * T::PI() * f_pll_hz;
        let lock_s = T::lit(PLL_LOCK_TIME_CONSTANTS) / w_n;
        let lock_ticks = ticks(lock_s, ts_s).max(1);
        Self {
            k_p: T::lit(core::f64::consts::SQRT_2) * w_n,
            k_i_ts: w_n * w_n * ts_s,
            omega0_rad_s,
            d_omega_max_rad_s,
            ts_s,
            lock_ticks,
            v_base_v,
        }
    }

    /// A state starting at `theta_rad` and the nominal frequency.
    pub fn start(&self, theta_rad: T) -> PllState<T> {
        PllState {
            theta_rad: wrap_angle(theta_rad),
            x_rad_s: T::zero(),
            omega_rad_s: self.omega0_rad_s,
            locked_ticks: 0,
        }
    }

    /// One step on the measured PCC phase voltages \[V\]; returns whether
    /// the PLL is locked (see the `PLL_LOCK_*` constants). Afterwards
    /// `state.theta_rad` is the angle for the next tick.
    #[inline(always)]
    pub fn tick(&self, st: &mut PllState<T>, v_abc_v: &Abc<T>) -> bool {
        let v = park(clarke(v_abc_v), sin_cos(st.theta_rad)) * (T::one() / self.v_base_v);
        let v2 = v.norm_sqr();
        let v_lo = T::lit(PLL_LOCK_V_MIN_PU);
        let v_hi = T::lit(PLL_LOCK_V_MAX_PU);
        // Below 0.1 pu there is no angle to follow: the PLL coasts.
        let floor = T::lit(0.01);
        let err = if v2 > floor {
            // v2 > 0.01, so the root is positive.
            v.im * v2.recip_sqrt()
        } else {
            T::zero()
        };
        let dw = self.d_omega_max_rad_s;
        let d_omega = clamp(self.k_p * err + st.x_rad_s, -dw, dw);
        st.x_rad_s = clamp(st.x_rad_s + self.k_i_ts * err, -dw, dw);
        st.omega_rad_s = self.omega0_rad_s + d_omega;
        st.theta_rad = wrap_angle(st.theta_rad + st.omega_rad_s * self.ts_s);
        let df_max = T::lit(2.0 * core::f64::consts::PI * PLL_LOCK_DF_HZ);
        let inside = v2 >= v_lo * v_lo
            && v2 <= v_hi * v_hi
            && err.abs() < T::lit(PLL_LOCK_ERROR)
            && d_omega.abs() < df_max;
        st.locked_ticks = if inside {
            st.locked_ticks.saturating_add(1)
        } else {
            0
        };
        st.locked_ticks >= self.lock_ticks
    }
}

/// Rate limiter on the power references (`Copy` coefficients).
///
/// ```text
/// y[n] = y[n-1] + clamp(r - y[n-1], -ramp T_s, ramp T_s)
/// ```
///
/// Within one step of the target the output is the target itself (bit for
/// bit), so references a caller already ramps more slowly pass unchanged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ramp<T> {
    step_pu: T,
}

impl<T: Real> Ramp<T> {
    /// `ramp_pu_per_s > 0` \[pu/s\], `ts_s` \[s\].
    pub fn new(ramp_pu_per_s: T, ts_s: T) -> Self {
        Self {
            step_pu: ramp_pu_per_s * ts_s,
        }
    }

    /// One step of `y` towards `target` (both axes: `re` = P, `im` = Q).
    #[inline(always)]
    pub fn tick(&self, y: Complex<T>, target: Complex<T>) -> Complex<T> {
        let s = self.step_pu;
        let axis = |y: T, r: T| {
            let d = r - y;
            // Within one step (the usual case): one integer compare.
            if d.abs_within_bits(s) {
                r
            } else if d > s {
                y + s
            } else {
                y - s
            }
        };
        Complex::new(axis(y.re, target.re), axis(y.im, target.im))
    }
}

/// Where the supervisor is (visible through `Controller::supervisor` and
/// `Status`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Supervisor {
    /// Not started: gates off.
    Disabled,
    /// The PLL is locking onto the PCC voltage: gates off.
    Synchronising,
    /// Control running, gates on.
    Running,
    /// Tripped on a restartable fault; restart after `t_restart_s`: gates off.
    Waiting {
        /// The trip's cause.
        fault: crate::controller::Fault,
    },
    /// Latched fault (no restart left, or not restartable): gates off until
    /// `reset()`.
    Latched {
        /// The cause.
        fault: crate::controller::Fault,
    },
}

/// Restart budget: at most `max` restarts in a window of `window_ticks`
/// that starts at the first restart of a series.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RestartBudget {
    /// Restarts in the present window.
    pub used: u32,
    /// Ticks left in the present window (0: no window open). The
    /// controller counts it down tick by tick while the gates are off, and
    /// by a fundamental period at the end of each while running (where a
    /// trip loses the ticks of the period it ends: the window is then at
    /// most one period longer).
    pub window_left: u32,
}

impl RestartBudget {
    /// One tick passes.
    #[inline(always)]
    pub fn tick(&mut self) {
        self.elapse(1);
    }

    /// `ticks` ticks pass.
    #[inline(always)]
    pub fn elapse(&mut self, ticks: u32) {
        if self.window_left > 0 {
            self.window_left = self.window_left.saturating_sub(ticks);
            if self.window_left == 0 {
                self.used = 0;
            }
        }
    }

    /// Takes one restart if the budget allows; opens a window at the first.
    pub fn take(&mut self, max: u32, window_ticks: u32) -> bool {
        if self.used >= max {
            return false;
        }
        if self.used == 0 {
            self.window_left = window_ticks.max(1);
        }
        self.used += 1;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transforms::inv_clarke;

    fn pll() -> Pll<f64> {
        let w0 = 2.0 * core::f64::consts::PI * 50.0;
        Pll::new(
            20.0,
            w0,
            2.0 * core::f64::consts::PI * 5.0,
            1.0 / 4000.0,
            1.0,
        )
    }

    #[test]
    fn pll_locks_onto_the_voltage_angle_and_frequency() {
        let p = pll();
        for (f_hz, theta0) in [(50.0, 2.5), (50.8, -1.0), (49.3, 0.3)] {
            let mut st = p.start(0.0);
            let w = 2.0 * core::f64::consts::PI * f_hz;
            let mut locked_at = None;
            for n in 0..4000u32 {
                let th = theta0 + w * f64::from(n) / 4000.0;
                let v = inv_clarke(Complex::from_polar(1.05, th));
                let next = wrap_angle(th + w / 4000.0);
                if p.tick(&mut st, &v) && locked_at.is_none() {
                    locked_at = Some(n);
                }
                if n == 3999 {
                    let err = wrap_angle(st.theta_rad - next);
                    assert!(err.abs() < 1e-3, "{f_hz} Hz: angle off by {err}");
                    assert!((st.omega_rad_s - w).abs() < 1e-3, "{f_hz} Hz");
                }
            }
            // Locks within 0.5 s, not before it could have: 5 time constants.
            let n = locked_at.expect("never locked");
            assert!(
                n + 1 >= p.lock_ticks && n < 2000,
                "{f_hz} Hz: locked at tick {n}"
            );
        }
    }

    #[test]
    fn pll_does_not_lock_on_a_sagged_or_absent_voltage() {
        let p = pll();
        for amp in [0.0, 0.05, 0.5] {
            let mut st = p.start(0.0);
            for n in 0..4000u32 {
                let th = 2.0 * core::f64::consts::PI * 50.0 * f64::from(n) / 4000.0;
                assert!(
                    !p.tick(&mut st, &inv_clarke(Complex::from_polar(amp, th))),
                    "{amp} pu"
                );
            }
        }
    }

    #[test]
    fn ramp_limits_the_rate_and_passes_slow_references_bit_for_bit() {
        let r = Ramp::new(2.0, 1e-3);
        let mut y = Complex::new(0.0f64, 0.0);
        let target = Complex::new(0.5, -0.3);
        let mut n = 0;
        while y != target {
            let next = r.tick(y, target);
            assert!(
                (next.re - y.re).abs() <= 2e-3 + 1e-15 && (next.im - y.im).abs() <= 2e-3 + 1e-15
            );
            y = next;
            n += 1;
        }
        assert_eq!(n, 250);
        // A target moving by less than one step per tick is followed exactly.
        let slow = Complex::new(0.5 + 1.234e-4, -0.3);
        assert_eq!(r.tick(y, slow), slow);
    }

    #[test]
    fn restart_budget_allows_max_in_a_window_and_renews_after_it() {
        let mut b = RestartBudget::default();
        assert!(b.take(2, 10) && b.take(2, 10));
        assert!(!b.take(2, 10));
        for _ in 0..10 {
            b.tick();
        }
        assert!(b.take(2, 10));
        // A period's ticks at once: still open after 9, renewed by 10.
        let mut b = RestartBudget::default();
        assert!(b.take(1, 10) && !b.take(1, 10));
        b.elapse(9);
        assert!(!b.take(1, 10));
        b.elapse(4);
        assert!(b.window_left == 0 && b.take(1, 10));
        assert!(!RestartBudget::default().take(0, 10));
    }
}
