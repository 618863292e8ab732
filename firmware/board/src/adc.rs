//! ADC counts to SI units.
//!
//! Each channel is affine, `x = (counts - offset_counts) * si_per_count`,
//! from its front end: a sensor (`si_per_v`: amperes or volts of the
//! measured quantity per volt at the ADC pin), a bias (`offset_v` at the
//! pin for a zero quantity) and the converter (`v_ref_v`, `bits`). A reading
//! on either rail (0 or full scale) means the quantity is outside the
//! sensor's range and converts to NaN, which the controller latches as
//! `Fault::NonFiniteMeasurement` with the gates off: an over-range current
//! must trip, not be clipped to a plausible value.

use gfm_firmware::Measurements;

/// One ADC channel's conversion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdcChannel {
    /// Counts of a zero quantity.
    pub offset_counts: f32,
    /// SI units (A or V) per count; negative for an inverting front end.
    pub si_per_count: f32,
    /// Full-scale count (`2^bits - 1`).
    pub full_scale: u16,
}

impl AdcChannel {
    /// From the front end: `si_per_v` of the quantity per volt at the pin,
    /// `offset_v` at the pin for zero, reference `v_ref_v`, `bits` of
    /// resolution (at most 16).
    ///
    /// ```
    /// use gfm_board::AdcChannel;
    /// // A current sensor of 40 mV/A biased at 1.65 V, 12-bit ADC at 3.3 V.
    /// let ch = AdcChannel::from_front_end(1.0 / 0.040, 1.65, 3.3, 12);
    /// // Mid-scale is 2047.5 counts: 2048 reads half a count, 0.01 A.
    /// assert!((ch.convert(2048) - 0.0101).abs() < 1e-4);
    /// assert!(ch.convert(4095).is_nan()); // on the rail: out of range
    /// ```
    pub fn from_front_end(si_per_v: f32, offset_v: f32, v_ref_v: f32, bits: u32) -> Self {
        let bits = bits.clamp(1, 16);
        let full_scale = ((1u32 << bits) - 1) as u16;
        let v_per_count = v_ref_v / f32::from(full_scale);
        Self {
            offset_counts: offset_v / v_per_count,
            si_per_count: si_per_v * v_per_count,
            full_scale,
        }
    }

    /// The quantity in SI units; NaN on either rail.
    pub fn convert(&self, counts: u16) -> f32 {
        if counts == 0 || counts >= self.full_scale {
            return f32::NAN;
        }
        (f32::from(counts) - self.offset_counts) * self.si_per_count
    }

    /// The offset measured with the quantity at zero (e.g. the mean of a
    /// few hundred samples with the gates off), keeping the gain.
    pub fn with_offset_counts(self, offset_counts: f32) -> Self {
        Self {
            offset_counts,
            ..self
        }
    }
}

/// One sampling instant's raw conversions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AdcSample {
    /// Phase currents a, b, c.
    pub i_abc: [u16; 3],
    /// PCC phase voltages a, b, c (to the neutral).
    pub v_abc: [u16; 3],
    /// Dc-link voltage.
    pub v_dc: u16,
}

/// The seven channels of a three-phase converter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdcScaling {
    /// Phase currents, positive out of the converter towards the PCC.
    pub i_abc: [AdcChannel; 3],
    /// PCC phase-to-neutral voltages.
    pub v_abc: [AdcChannel; 3],
    /// Dc-link voltage.
    pub v_dc: AdcChannel,
}

impl AdcScaling {
    /// The controller's measurements.
    pub fn measurements(&self, s: &AdcSample) -> Measurements<f32> {
        let conv = |ch: &[AdcChannel; 3], c: &[u16; 3]| {
            [
                ch[0].convert(c[0]),
                ch[1].convert(c[1]),
                ch[2].convert(c[2]),
            ]
        };
        Measurements {
            i_abc_a: conv(&self.i_abc, &s.i_abc),
            v_abc_v: conv(&self.v_abc, &s.v_abc),
            v_dc_v: self.v_dc.convert(s.v_dc),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn front_end_maps_pin_voltage_back_to_the_quantity() {
        // 400 V dc link through a 1/200 divider: 2 V at the pin.
        let ch = AdcChannel::from_front_end(200.0, 0.0, 3.3, 12);
        let counts = (2.0 / 3.3 * 4095.0_f32).round() as u16;
        assert!((ch.convert(counts) - 400.0).abs() < 200.0 * 3.3 / 4095.0);
        // Bipolar current sensor: a count below the bias is a negative current.
        let i = AdcChannel::from_front_end(25.0, 1.65, 3.3, 12);
        assert!(i.convert(2000) < 0.0 && i.convert(2100) > 0.0);
        assert_eq!(i.with_offset_counts(2000.0).convert(2000), 0.0);
    }

    #[test]
    fn a_rail_reading_is_nan_so_the_controller_trips() {
        let ch = AdcChannel::from_front_end(25.0, 1.65, 3.3, 12);
        assert!(ch.convert(0).is_nan() && ch.convert(4095).is_nan());
        assert!(ch.convert(u16::MAX).is_nan());
        assert!(ch.convert(1).is_finite() && ch.convert(4094).is_finite());
        let scaling = AdcScaling {
            i_abc: [ch; 3],
            v_abc: [ch; 3],
            v_dc: ch,
        };
        let mut s = AdcSample {
            i_abc: [2048; 3],
            v_abc: [2048; 3],
            v_dc: 3000,
        };
        assert!(scaling
            .measurements(&s)
            .i_abc_a
            .iter()
            .all(|x| x.is_finite()));
        s.i_abc[2] = 4095;
        assert!(scaling.measurements(&s).i_abc_a[2].is_nan());
    }
}
