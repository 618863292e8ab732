//! The plant's parameters, measurements and errors.

use core::fmt;

use serde::{Deserialize, Serialize};

#[cfg(doc)]
use super::Plant;

// ---------------------------------------------------------------------------
// Parameters
// ---------------------------------------------------------------------------

/// Converter output filter, per phase.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FilterParams {
    /// Filter inductance `L_f`, H (> 0).
    pub l_f_h: f64,
    /// Series resistance `R_f`, ohm (>= 0).
    pub r_f_ohm: f64,
}

impl FilterParams {
    /// Checks `l_f_h > 0`, `r_f_ohm >= 0`, both finite.
    pub fn validate(&self) -> Result<(), PlantError> {
        check_inductance("l_f_h", self.l_f_h)?;
        check_resistance("r_f_ohm", self.r_f_ohm)
    }
}

/// Grid: optional PCC capacitor and a Thevenin branch to an ideal sinusoidal
/// source, per phase (star).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridParams {
    /// Grid inductance `L_g`, H (> 0).
    pub l_g_h: f64,
    /// Grid resistance `R_g`, ohm (>= 0).
    pub r_g_ohm: f64,
    /// PCC shunt capacitance `C_g` per phase (star), F (>= 0; 0 = no capacitor).
    pub c_g_f: f64,
    /// Source amplitude, line-line rms, V (>= 0).
    pub v_ll_rms_v: f64,
    /// Source frequency, Hz (> 0). During a frequency ramp: the instantaneous
    /// frequency at the current sample instant.
    pub f_hz: f64,
    /// Source phase: `theta(t) = 2 pi f_hz t + phase_rad`, valid since the last
    /// event (kept in (-pi, pi]; not updated during a frequency ramp, when
    /// [`Plant::source_angle_rad`] is the authority).
    pub phase_rad: f64,
}

impl GridParams {
    /// Checks the impedance (`l_g_h > 0`, `r_g_ohm >= 0`, `c_g_f >= 0`) and the
    /// source (`v_ll_rms_v >= 0`, `f_hz > 0`, finite phase).
    pub fn validate(&self) -> Result<(), PlantError> {
        check_impedance(self.l_g_h, self.r_g_ohm, self.c_g_f)?;
        check_amplitude(self.v_ll_rms_v)?;
        check_frequency("f_hz", self.f_hz)?;
        check_finite("phase_rad", self.phase_rad).map(|_| ())
    }
}

/// Sensor errors applied to the converter current and PCC voltage channels
/// returned by [`Plant::measure`] (never to the true state):
///
/// ```text
/// measured_p = gain_p * true_p + offset_p + noise_std * n_p,   n_p ~ N(0, 1) i.i.d.
/// ```
///
/// per phase `p` of `a, b, c`. The grid-side channels of [`PlantMeasurements`]
/// (`i_g_abc_a`, `v_g_abc_v`) are diagnostics and always true values.
/// [`Default`] is ideal sensors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorModel {
    /// Standard deviation of the current noise, A (>= 0).
    pub noise_i_a: f64,
    /// Standard deviation of the voltage noise, V (>= 0).
    pub noise_v_v: f64,
    /// Current sensor gains per phase (1 = ideal).
    pub gain_i: [f64; 3],
    /// Voltage sensor gains per phase (1 = ideal).
    pub gain_v: [f64; 3],
    /// Current sensor offsets per phase, A.
    pub offset_i_a: [f64; 3],
    /// Voltage sensor offsets per phase, V.
    pub offset_v_v: [f64; 3],
    /// Seed of the noise generator (`StdRng::seed_from_u64`).
    pub seed: u64,
}

impl Default for SensorModel {
    fn default() -> Self {
        Self {
            noise_i_a: 0.0,
            noise_v_v: 0.0,
            gain_i: [1.0; 3],
            gain_v: [1.0; 3],
            offset_i_a: [0.0; 3],
            offset_v_v: [0.0; 3],
            seed: 0,
        }
    }
}

impl SensorModel {
    /// Checks non-negative finite noise levels and finite gains and offsets.
    pub fn validate(&self) -> Result<(), PlantError> {
        check_noise("noise_i_a", self.noise_i_a)?;
        check_noise("noise_v_v", self.noise_v_v)?;
        for (name, values) in [
            ("gain_i", &self.gain_i),
            ("gain_v", &self.gain_v),
            ("offset_i_a", &self.offset_i_a),
            ("offset_v_v", &self.offset_v_v),
        ] {
            for &x in values {
                check_finite(name, x)?;
            }
        }
        Ok(())
    }

    pub(super) fn is_ideal(&self) -> bool {
        *self
            == Self {
                seed: self.seed,
                ..Self::default()
            }
    }
}

/// Phase quantities at one sample instant, in a, b, c.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlantMeasurements {
    /// Converter (filter) current `i_f`, converter to PCC, A.
    pub i_abc_a: [f64; 3],
    /// The voltage the controller measures, V: the PCC voltage (L filter)
    /// or the filter-capacitor node (LCL filter).
    pub v_abc_v: [f64; 3],
    /// Grid current `i_g`, PCC into the grid (LCL: the grid-side filter current), A.
    pub i_g_abc_a: [f64; 3],
    /// Grid source voltage `v_s`, V.
    pub v_g_abc_v: [f64; 3],
    /// PCC voltage, between the filter and the grid's `R_g`-`L_g`, V: the
    /// same node as `v_abc_v` for the L filter, the grid side of `L_fg`
    /// for the LCL filter. Ideal (the sensor model acts on the
    /// controller's channels only).
    pub v_pcc_abc_v: [f64; 3],
}

// ---------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------

/// Why a plant parameter or event was rejected; names the offending parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantError {
    /// A parameter is NaN or infinite.
    NonFinite { name: &'static str, value: f64 },
    /// An inductance is zero or negative.
    NonPositiveInductance { name: &'static str, value_h: f64 },
    /// A resistance is negative.
    NegativeResistance { name: &'static str, value_ohm: f64 },
    /// A capacitance is negative.
    NegativeCapacitance { name: &'static str, value_f: f64 },
    /// The control period is zero or negative.
    NonPositiveSamplePeriod { ts_s: f64 },
    /// The source amplitude is negative.
    NegativeAmplitude { v_ll_rms_v: f64 },
    /// A source frequency (set, or reached at the end of a ramp) is zero or negative.
    NonPositiveFrequency { name: &'static str, f_hz: f64 },
    /// A ramp duration is negative.
    NegativeDuration { duration_s: f64 },
    /// A noise standard deviation is negative.
    NegativeNoise { name: &'static str, value: f64 },
    /// No sinusoidal steady state: an undamped network resonance at the source frequency.
    NoSteadyState { f_hz: f64 },
    /// A parameter the topology does not allow (e.g. a PCC capacitor
    /// `c_g_f` with the LCL filter), or a required part set to zero.
    NotInTopology {
        name: &'static str,
        value: f64,
        topology: &'static str,
    },
    /// The matrix exponential failed (singular Padé denominator); not expected
    /// for parameters that pass validation.
    Discretisation,
}

impl fmt::Display for PlantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NonFinite { name, value } => write!(f, "`{name}` must be finite, got {value}"),
            Self::NonPositiveInductance { name, value_h } => {
                write!(f, "inductance `{name}` must be positive, got {value_h} H")
            }
            Self::NegativeResistance { name, value_ohm } => {
                write!(f, "resistance `{name}` must not be negative, got {value_ohm} ohm")
            }
            Self::NegativeCapacitance { name, value_f } => {
                write!(f, "capacitance `{name}` must not be negative, got {value_f} F")
            }
            Self::NonPositiveSamplePeriod { ts_s } => {
                write!(f, "control period `ts_s` must be positive, got {ts_s} s")
            }
            Self::NegativeAmplitude { v_ll_rms_v } => {
                write!(f, "source amplitude `v_ll_rms_v` must not be negative, got {v_ll_rms_v} V")
            }
            Self::NonPositiveFrequency { name, f_hz } => {
                write!(f, "frequency `{name}` must be positive, got {f_hz} Hz")
            }
            Self::NegativeDuration { duration_s } => {
                write!(f, "ramp `duration_s` must not be negative, got {duration_s} s")
            }
            Self::NegativeNoise { name, value } => {
                write!(f, "noise standard deviation `{name}` must not be negative, got {value}")
            }
            Self::NoSteadyState { f_hz } => write!(
                f,
                "no sinusoidal steady state: undamped network resonance at the source frequency {f_hz} Hz"
            ),
            Self::NotInTopology {
                name,
                value,
                topology,
            } => write!(
                f,
                "`{name}` = {value} is not allowed with the `{topology}` network topology"
            ),
            Self::Discretisation => write!(f, "matrix exponential of the network failed"),
        }
    }
}

impl PlantError {
    /// The field the error is about, named as in [`FilterParams`],
    /// [`GridParams`] or [`SensorModel`] (`l_g_h`, `f_hz`, `gain_i`), when
    /// it is about one.
    pub fn field(&self) -> Option<&'static str> {
        match *self {
            Self::NonFinite { name, .. }
            | Self::NonPositiveInductance { name, .. }
            | Self::NegativeResistance { name, .. }
            | Self::NegativeCapacitance { name, .. }
            | Self::NonPositiveFrequency { name, .. }
            | Self::NegativeNoise { name, .. }
            | Self::NotInTopology { name, .. } => Some(name),
            Self::NonPositiveSamplePeriod { .. } => Some("ts_s"),
            Self::NegativeAmplitude { .. } => Some("v_ll_rms_v"),
            Self::NegativeDuration { .. } => Some("duration_s"),
            Self::NoSteadyState { .. } | Self::Discretisation => None,
        }
    }
}

impl std::error::Error for PlantError {}

pub(super) fn check_finite(name: &'static str, value: f64) -> Result<f64, PlantError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(PlantError::NonFinite { name, value })
    }
}

pub(super) fn check_inductance(name: &'static str, value_h: f64) -> Result<(), PlantError> {
    if check_finite(name, value_h)? > 0.0 {
        Ok(())
    } else {
        Err(PlantError::NonPositiveInductance { name, value_h })
    }
}

pub(super) fn check_resistance(name: &'static str, value_ohm: f64) -> Result<(), PlantError> {
    if check_finite(name, value_ohm)? >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::NegativeResistance { name, value_ohm })
    }
}

pub(super) fn check_capacitance(name: &'static str, value_f: f64) -> Result<(), PlantError> {
    if check_finite(name, value_f)? >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::NegativeCapacitance { name, value_f })
    }
}

pub(super) fn check_impedance(l_g_h: f64, r_g_ohm: f64, c_g_f: f64) -> Result<(), PlantError> {
    check_inductance("l_g_h", l_g_h)?;
    check_resistance("r_g_ohm", r_g_ohm)?;
    check_capacitance("c_g_f", c_g_f)
}

pub(super) fn check_amplitude(v_ll_rms_v: f64) -> Result<(), PlantError> {
    if check_finite("v_ll_rms_v", v_ll_rms_v)? >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::NegativeAmplitude { v_ll_rms_v })
    }
}

pub(super) fn check_frequency(name: &'static str, f_hz: f64) -> Result<(), PlantError> {
    if check_finite(name, f_hz)? > 0.0 {
        Ok(())
    } else {
        Err(PlantError::NonPositiveFrequency { name, f_hz })
    }
}

pub(super) fn check_noise(name: &'static str, value: f64) -> Result<(), PlantError> {
    if check_finite(name, value)? >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::NegativeNoise { name, value })
    }
}
