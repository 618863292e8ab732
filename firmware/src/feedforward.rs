//! Voltage feedforward `G_ff` (eq. Gff): the measured PCC voltage, low-pass
//! filtered, added to the current controller's output.
//!
//! ```text
//! G_ff(s) = omega_ff / (s + omega_ff),  omega_ff = 2 pi f_ff   (both axes)
//! ```
//!
//! Tustin-discretised as one section (see [`crate::discretise`]). The state
//! is the filtered voltage itself, so changing `f_ff` while running is
//! bumpless.

use crate::discretise::{FirstOrder, RealSection, SectionState, Tustin};
use crate::real::{cold, Real};
use num_complex::Complex;

/// Which feedforward: the paper's `f_ff = 0` (none), a finite cut-off, or
/// `f_ff = inf` (unfiltered).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Feedforward<T> {
    /// No voltage feedforward (`f_ff = 0`, `G_ff = 0`).
    Off,
    /// First-order low-pass with cut-off `f_ff_hz` (`0 < f_ff_hz < f_s/2`).
    LowPass {
        /// Cut-off frequency `f_ff` \[Hz\].
        f_ff_hz: T,
    },
    /// Unfiltered feedforward (`f_ff = inf`, `G_ff = 1`).
    Unfiltered,
}

impl<T: Real> Feedforward<T> {
    /// From the paper's single number: `0` = off, `inf` = unfiltered.
    pub fn from_f_ff_hz(f_ff_hz: T) -> Self {
        if f_ff_hz == T::zero() {
            Feedforward::Off
        } else if f_ff_hz.is_infinite() && f_ff_hz > T::zero() {
            Feedforward::Unfiltered
        } else {
            Feedforward::LowPass { f_ff_hz }
        }
    }

    /// The paper's single number (`0`, finite, or `inf`).
    pub fn f_ff_hz(&self) -> T {
        match *self {
            Feedforward::Off => T::zero(),
            Feedforward::LowPass { f_ff_hz } => f_ff_hz,
            Feedforward::Unfiltered => T::infinity(),
        }
    }

    /// Converts the scalar type.
    pub fn cast<U: Real>(&self) -> Feedforward<U> {
        match *self {
            Feedforward::Off => Feedforward::Off,
            Feedforward::LowPass { f_ff_hz } => Feedforward::LowPass {
                f_ff_hz: U::lit(f_ff_hz.to_f64_lossless()),
            },
            Feedforward::Unfiltered => Feedforward::Unfiltered,
        }
    }

    /// `G_ff(s)` (eq. Gff).
    pub fn eval(&self, s: Complex<T>) -> Complex<T> {
        match *self {
            Feedforward::Off => Complex::new(T::zero(), T::zero()),
            Feedforward::LowPass { f_ff_hz } => {
                FirstOrder::lag(T::lit(2.0) * T::PI() * f_ff_hz).eval(s)
            }
            Feedforward::Unfiltered => Complex::new(T::one(), T::zero()),
        }
    }
}

/// Discrete `G_ff`: coefficients (`Copy`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeedforwardFilter<T> {
    pub(crate) mode: Feedforward<T>,
    pub(crate) section: RealSection<T>,
}

impl<T: Real> FeedforwardFilter<T> {
    /// Builds the Tustin-discretised filter (the cut-off must already be
    /// validated below Nyquist).
    pub fn new(mode: Feedforward<T>, tustin: &Tustin<T>) -> Self {
        let omega = match mode {
            Feedforward::LowPass { f_ff_hz } => T::lit(2.0) * T::PI() * f_ff_hz,
            _ => T::one(),
        };
        Self {
            mode,
            section: tustin.real_section(-omega, omega),
        }
    }

    /// The feedforward it implements.
    pub fn mode(&self) -> Feedforward<T> {
        self.mode
    }

    /// One step: the feedforward voltage for the measured PCC voltage `v`.
    #[inline(always)]
    pub fn tick(&self, state: &mut SectionState<T>, v: Complex<T>) -> Complex<T> {
        // The filter runs in every mode so that a switch to `LowPass` starts
        // from the present voltage, not from zero.
        let filtered = self.section.tick(state, v);
        // The filtered mode is the usual path: one compare and a branch
        // not taken; the other two are laid out behind it (`cold`).
        if let Feedforward::LowPass { .. } = self.mode {
            filtered
        } else {
            cold();
            if self.mode == Feedforward::Off {
                Complex::new(T::zero(), T::zero())
            } else {
                v
            }
        }
    }

    /// Frequency response at `z` (for tests and analysis).
    pub fn eval_z(&self, z: Complex<T>) -> Complex<T> {
        match self.mode {
            Feedforward::Off => Complex::new(T::zero(), T::zero()),
            Feedforward::LowPass { .. } => self.section.eval_z(z),
            Feedforward::Unfiltered => Complex::new(T::one(), T::zero()),
        }
    }

    /// State at steady state for a constant `v`.
    pub fn steady_state(&self, v: Complex<T>) -> SectionState<T> {
        self.section.steady_state(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_numbers_zero_and_infinity_mean_off_and_unfiltered() {
        assert_eq!(Feedforward::from_f_ff_hz(0.0_f64), Feedforward::Off);
        assert_eq!(
            Feedforward::from_f_ff_hz(f64::INFINITY),
            Feedforward::Unfiltered
        );
        assert_eq!(Feedforward::from_f_ff_hz(150.0_f64).f_ff_hz(), 150.0);
    }

    #[test]
    fn lowpass_is_minus_3_db_at_its_cut_off_when_prewarped() {
        let ts = 1.0 / 4000.0;
        let f = FeedforwardFilter::new(
            Feedforward::LowPass { f_ff_hz: 1500.0 },
            &Tustin::prewarped(ts, 1500.0),
        );
        let z = Complex::new(0.0, 2.0 * core::f64::consts::PI * 1500.0 * ts).exp();
        assert!((f.eval_z(z).norm() - core::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    }

    #[test]
    fn retuning_the_cut_off_at_steady_state_is_bumpless() {
        let t = Tustin::new(1.0 / 4000.0);
        let v = Complex::new(320e3, -5e3);
        let slow = FeedforwardFilter::new(Feedforward::LowPass { f_ff_hz: 50.0 }, &t);
        let fast = FeedforwardFilter::new(Feedforward::LowPass { f_ff_hz: 1500.0 }, &t);
        let mut st = slow.steady_state(v);
        let before = slow.tick(&mut st, v);
        let after = fast.tick(&mut st, v);
        assert!((after - before).norm() < 1e-9 * v.norm());
    }
}
