//! The phase-peak limit: a per-period correction of the current limit so
//! that the *phase* currents, not only the dq magnitude, stay within
//! `i_ref_limit` under unbalanced faults.
//!
//! The current limiter bounds the tracked dq current `|i_t| <= s I_lim`
//! (`crate::controller`, step 4). For amplitude-invariant Clarke every
//! phase current is a projection of the space vector,
//! `i_k = Re(i_ab e^{-j 2 pi k/3})`, so `|i_k| <= |i_ab| = |i_dq|`: a bound
//! on the *measured* dq magnitude bounds every phase. What exceeds it under
//! unbalance is the part the dq PI loop does not track: the negative
//! sequence of the PCC voltage is a `2 omega` disturbance in the dq frame,
//! which a loop of bandwidth `omega_ireg` rejects only partly, and the
//! current overshoots `i_t` on the limit circle twice a period.
//!
//! Each tick the largest sampled phase current `p = max_k |i_k[n]|` is
//! compared with the target `I_lim`; while the current is limited, a
//! sample above it cuts the scale `s` of the limit at once, deadbeat. Over
//! each fundamental period (`N = round(f_s / f_base)` ticks) the largest
//! sample `P` is kept; at the end of a period the scale rises back the same
//! way if `P` stayed within the target, and returns to 1 after a period in
//! which the current was not limited at all:
//!
//! ```text
//! s <- max(s (I_lim / p), s_min)    (limited tick, p > I_lim)
//! s <- min(s (I_lim / P), 1)        (period end, limited in it, 0 < P <= I_lim)
//! s <- 1                            (period end, not limited in it)
//! ```
//!
//! A cut only lowers the scale (`I_lim / p < 1`) and a rise only raises it
//! (`I_lim / P >= 1`, also after rounding), so each needs one side of
//! `clamp(., s_min, 1)`. (A peak below the smallest normal number, 1e-38
//! A, counts as no current: the scale stays.)
//!
//! Under an unbalanced fault the current can be limited in bursts, about
//! half of each period: the cut is kept through them, so a burst does not
//! start from `s = 1` and overshoot over the loop's 1.5 `T_s` delay before
//! the first cut acts.
//!
//! The excess is the loop's tracking error and scales with the limit in
//! force, so after the cut the peaks sit on the target; the cut follows a
//! fault within the sample that first exceeds it. Below the limit `s = 1`
//! exactly and the control law is unchanged bit for bit
//! (`I_lim * 1 = I_lim`). Per tick: an integer max of the magnitudes
//! (shared with the measurement check), two counters and integer compares;
//! a division only in a tick that cuts and at a period's end (by
//! `p > I_lim > 0` or `P > 0`).
//!
//! ```
//! use gfm_firmware::peak_limit::{PhasePeakLimit, PhasePeakState};
//! let lim = PhasePeakLimit::new(80, 100.0f32);
//! let mut st = PhasePeakState::default();
//! // A period limited throughout, the phase peaks 25 % over the limit:
//! for n in 0..80 {
//!     let i = if n == 10 { [125.0, -60.0, -65.0] } else { [90.0, -45.0, -45.0] };
//!     lim.tick(&mut st, &i, true);
//! }
//! assert!((st.scale() - 0.8).abs() < 1e-6);
//! ```

use crate::real::{max2, min2, Real};
use crate::transforms::Abc;

/// Smallest scale of the limit: at most a 50 % cut, whatever was measured
/// (a transient overshoot, not unbalance, must not starve the converter).
pub const SCALE_MIN: f64 = 0.5;

/// Ticks per fundamental period, `round(2 pi / (omega_base T_s))` (at
/// least 1).
pub fn period_ticks<T: Real>(omega_base_rad_s: T, ts_s: T) -> u32 {
    let n = (T::lit(core::f64::consts::TAU) / (omega_base_rad_s * ts_s) + T::lit(0.5)).floor();
    n.to_u32().unwrap_or(1).max(1)
}

/// The largest phase-current magnitude `max_k |i_k|` of a sample \[A\], by
/// integer compares of the bit patterns ([`Real::max_abs`]: exact for
/// finite values, NaN if one is NaN).
#[inline(always)]
pub fn peak_of<T: Real>(i_abc: &Abc<T>) -> T {
    i_abc[0].max_abs(i_abc[1]).max_abs(i_abc[2])
}

/// Coefficients (`Copy`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhasePeakLimit<T> {
    /// Ticks per fundamental period (at least 1).
    pub period_ticks: u32,
    /// The phase-current target `I_lim` \[A\] (`i_ref_limit`).
    pub i_lim_a: T,
}

/// State (`Clone`, not `Copy`); the default is `s = 1`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PhasePeakState<T> {
    /// The cut `1 - s` of the current limit, in `[0, 1 - SCALE_MIN]`.
    pub cut: T,
    /// Largest phase current so far in this period \[A\].
    pub peak_a: T,
    /// Ticks of this period so far.
    pub ticks: u32,
    /// Of them, ticks in which the current was limited.
    pub limited_ticks: u32,
}

impl<T: Real> PhasePeakState<T> {
    /// The scale `s = 1 - cut` of the current limit.
    #[inline(always)]
    pub fn scale(&self) -> T {
        T::one() - self.cut
    }
}

impl<T: Real> PhasePeakLimit<T> {
    /// `period_ticks` ticks per fundamental period (0 is read as 1),
    /// `i_lim_a` the phase-current target \[A\].
    pub const fn new(period_ticks: u32, i_lim_a: T) -> Self {
        Self {
            period_ticks: if period_ticks == 0 { 1 } else { period_ticks },
            i_lim_a,
        }
    }

    /// Takes this tick's measured phase currents `i_abc` \[A\] and whether
    /// the current was limited, and updates the scale (module docs).
    #[inline(always)]
    pub fn tick(&self, st: &mut PhasePeakState<T>, i_abc: &Abc<T>, limited: bool) {
        self.tick_peak(st, peak_of(i_abc), limited);
    }

    /// [`Self::tick`] with the sample's largest phase current
    /// `p = max_k |i_k|` \[A\] already at hand (finite), as the
    /// controller's measurement check computes it. On a tick that is not
    /// limited and ends no period: an integer max, two counters and two
    /// compares. Returns whether the tick ended a period.
    #[inline(always)]
    pub fn tick_peak(&self, st: &mut PhasePeakState<T>, p_a: T, limited: bool) -> bool {
        st.peak_a = st.peak_a.max_abs(p_a);
        st.ticks += 1;
        if limited {
            st.limited_ticks += 1;
            // p > i_lim (both non-negative): one integer compare.
            if !p_a.abs_within_bits(self.i_lim_a) {
                // p > i_lim > 0, so I_lim / p <= 1 after rounding, and the
                // scale, at most 1, only falls: clamped at `s_min`.
                let s = st.scale() * (self.i_lim_a / p_a);
                st.cut = T::one() - max2(s, T::lit(SCALE_MIN));
            }
        }
        if st.ticks >= self.period_ticks {
            self.end_period(st);
            true
        } else {
            false
        }
    }

    /// A period's end: the rise (or the return to 1) of the scale, and a
    /// new period.
    #[inline(always)]
    fn end_period(&self, st: &mut PhasePeakState<T>) {
        if st.limited_ticks == 0 {
            st.cut = T::zero();
        } else if st.peak_a.within_bits(T::min_positive_value(), self.i_lim_a) {
            // 0 < P <= I_lim, so I_lim / P >= 1 after rounding, and the
            // scale, at least `s >= s_min`, only rises: clamped at 1.
            let s = st.scale() * (self.i_lim_a / st.peak_a);
            st.cut = T::one() - min2(s, T::one());
        }
        st.peak_a = T::zero();
        st.ticks = 0;
        st.limited_ticks = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outside_limiting_the_scale_stays_exactly_one() {
        let lim = PhasePeakLimit::new(80, 100.0f64);
        let mut st = PhasePeakState::default();
        for n in 0..800 {
            // Peaks far above the target, but never limited: a transient.
            let x = 300.0 * (n as f64 * 0.3).sin();
            lim.tick(&mut st, &[x, -x, 0.0], false);
            assert_eq!(st.scale(), 1.0);
        }
    }

    #[test]
    fn a_limited_sample_over_the_target_cuts_at_once_and_the_cut_recovers() {
        let lim = PhasePeakLimit::new(80, 100.0f64);
        let mut st = PhasePeakState::default();
        // The loop overshoots the limit in force by r = 1.2 once a period.
        let period = |st: &mut PhasePeakState<f64>, limited: bool| {
            let mut peak = 0.0f64;
            for n in 0..80 {
                let i = if n == 40 {
                    1.2 * 100.0 * st.scale()
                } else {
                    50.0
                };
                peak = peak.max(i);
                lim.tick(st, &[i, -i / 2.0, -i / 2.0], limited);
                if n == 40 && limited {
                    // Cut in the tick that exceeded.
                    assert!((st.scale() - 1.0 / 1.2).abs() < 1e-12);
                }
            }
            peak
        };
        assert!((period(&mut st, true) - 120.0).abs() < 1e-9);
        // From then on the peaks sit on the target and the cut holds.
        for _ in 0..3 {
            assert!((period(&mut st, true) - 100.0).abs() < 1e-9);
            assert!((st.scale() - 1.0 / 1.2).abs() < 1e-12);
        }
        // The fault is over: the peak drops and the scale returns to 1.
        period(&mut st, false);
        assert_eq!(st.scale(), 1.0);
    }

    #[test]
    fn within_the_target_the_cut_rises_back_deadbeat() {
        let lim = PhasePeakLimit::new(10, 100.0f64);
        let mut st = PhasePeakState {
            cut: 0.3,
            ..Default::default()
        };
        // Peaks of 80 A at s = 0.7: s rises to 0.7 * 100 / 80.
        for _ in 0..10 {
            lim.tick(&mut st, &[80.0, -40.0, -40.0], true);
        }
        assert!((st.scale() - 0.875).abs() < 1e-12);
    }

    #[test]
    fn the_scale_is_floored() {
        let lim = PhasePeakLimit::new(4, 100.0f64);
        let mut st = PhasePeakState::default();
        for _ in 0..40 {
            lim.tick(&mut st, &[1e6, 0.0, 0.0], true);
        }
        assert_eq!(st.scale(), SCALE_MIN);
    }
}
