//! Duties to the compare values of a centre-aligned (up-down) PWM timer.
//!
//! The counter runs `0 -> ARR -> 0` once per switching period, so
//! `ARR = f_timer / (2 f_pwm)`. In PWM mode 2 a channel's output (the upper
//! switch) is active while `CNT > CCR`: the duty is `(ARR - CCR) / ARR`,
//! the pulse centred on the counter's peak. The ADC samples at the valley
//! (`CNT = 0`, the update event): the middle of the lower switches' on
//! time (where low-side shunts can measure) and the instant the ripple
//! current crosses its period average. With compare preload on, a value
//! written in the control ISR takes effect at the next update event, the
//! start of the next period: see `docs/embedding.md` for the `1.5 T_s`
//! this makes.

use gfm_firmware::Output;

/// A timer configuration that cannot make the requested PWM.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PwmError {
    /// `ARR = f_timer / (2 f_pwm)` is below 2 or above 65535.
    PeriodOutOfRange {
        /// The auto-reload value it would need.
        arr: u32,
    },
}

impl core::fmt::Display for PwmError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PwmError::PeriodOutOfRange { arr } => write!(
                f,
                "auto-reload {arr} outside [2, 65535]: change the timer clock or f_pwm"
            ),
        }
    }
}

impl core::error::Error for PwmError {}

/// A centre-aligned timer's period.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CentreAlignedPwm {
    arr: u16,
}

impl CentreAlignedPwm {
    /// For a timer clocked at `f_timer_hz` switching at `f_pwm_hz` (the
    /// control rate `f_s` when the ADC samples once per period).
    ///
    /// ```
    /// use gfm_board::CentreAlignedPwm;
    /// // STM32F407 TIM1 at 168 MHz, 20 kHz: ARR = 4200.
    /// let pwm = CentreAlignedPwm::from_clock(168_000_000, 20_000).unwrap();
    /// assert_eq!(pwm.arr(), 4200);
    /// assert_eq!(pwm.compare(0.25), 3150); // PWM mode 2: active above CCR
    /// ```
    pub fn from_clock(f_timer_hz: u32, f_pwm_hz: u32) -> Result<Self, PwmError> {
        let arr = f_timer_hz
            .checked_div(f_pwm_hz.saturating_mul(2))
            .unwrap_or(0);
        match u16::try_from(arr) {
            Ok(arr) if arr >= 2 => Ok(Self { arr }),
            _ => Err(PwmError::PeriodOutOfRange { arr }),
        }
    }

    /// The auto-reload value.
    pub const fn arr(&self) -> u16 {
        self.arr
    }

    /// The compare value of a duty in `[0, 1]` for PWM mode 2,
    /// `ARR - round(duty ARR)`; out-of-range duties saturate, NaN gives 50 %.
    pub fn compare(&self, duty: f32) -> u16 {
        let arr = f32::from(self.arr);
        let d = if duty.is_nan() {
            0.5
        } else {
            duty.clamp(0.0, 1.0)
        };
        // d * arr + 0.5 lies in [0.5, arr + 0.5]: the cast truncates to
        // the rounded count, at most arr.
        let on = ((d * arr + 0.5) as u16).min(self.arr);
        self.arr - on
    }

    /// The three compare values of a tick's output; with the gates off,
    /// 50 % on every leg (the outputs are disabled anyway).
    pub fn compares(&self, out: &Output<f32>) -> [u16; 3] {
        if out.gates_enabled {
            out.duty.map(|d| self.compare(d))
        } else {
            [self.compare(0.5); 3]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compare_is_the_rounded_duty_of_the_period_and_saturates() {
        let pwm = CentreAlignedPwm::from_clock(168_000_000, 20_000).unwrap();
        let on = |c: u16| 4200 - c;
        assert_eq!(on(pwm.compare(0.0)), 0);
        assert_eq!(on(pwm.compare(1.0)), 4200);
        assert_eq!(on(pwm.compare(0.5)), 2100);
        assert_eq!(on(pwm.compare(1.0 / 4200.0 * 0.49)), 0);
        assert_eq!(on(pwm.compare(1.0 / 4200.0 * 0.51)), 1);
        assert_eq!(on(pwm.compare(-0.2)), 0);
        assert_eq!(on(pwm.compare(7.0)), 4200);
        assert_eq!(on(pwm.compare(f32::NAN)), 2100);
        // Every count is reachable and the map is monotonic.
        let mut last = 0;
        for k in 0..=4200u16 {
            let c = on(pwm.compare(f32::from(k) / 4200.0));
            assert_eq!(c, k);
            assert!(c >= last);
            last = c;
        }
    }

    #[test]
    fn impossible_periods_are_refused() {
        assert_eq!(
            CentreAlignedPwm::from_clock(168_000_000, 1000),
            Err(PwmError::PeriodOutOfRange { arr: 84_000 })
        );
        assert_eq!(
            CentreAlignedPwm::from_clock(168_000_000, 0),
            Err(PwmError::PeriodOutOfRange { arr: 0 })
        );
        assert!(CentreAlignedPwm::from_clock(6, 2).is_err());
        assert_eq!(CentreAlignedPwm::from_clock(8, 2).map(|p| p.arr()), Ok(2));
    }

    #[test]
    fn gates_off_gives_half_duty_on_every_leg() {
        let pwm = CentreAlignedPwm::from_clock(168_000_000, 20_000).unwrap();
        let out = Output {
            duty: [0.1, 0.2, 0.9],
            gates_enabled: false,
            e_ref_dq_v: gfm_firmware::Complex::new(0.0, 0.0),
            status: gfm_firmware::Status::Disabled,
        };
        assert_eq!(pwm.compares(&out), [2100; 3]);
        let on = Output {
            gates_enabled: true,
            ..out
        };
        assert_eq!(pwm.compares(&on), [3780, 3360, 420]);
    }
}
