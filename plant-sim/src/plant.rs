//! Switching-period-averaged three-phase plant: converter filter, optional PCC
//! capacitor and a Thevenin grid, integrated exactly over each control period.
//!
//! # Circuit (per phase; three-wire, star; averaged over the switching period)
//!
//! ```text
//!          R_f    L_f      i_f ->   PCC (v)   i_g ->    R_g    L_g
//!   e  o--/\/\/--mmmm------------------o------------------/\/\/--mmmm--o  v_s
//!  (converter, held                    |                                (ideal sinusoidal
//!   constant over T_s)                === C_g  (optional, C_g = 0: none) source: V_LL, f, phase)
//!                                      |
//!   star point o-----------------------o-------------------------------o
//! ```
//!
//! Everything is simulated in the stationary alpha-beta frame with the
//! amplitude-invariant Clarke transform
//!
//! ```text
//! x_alpha = 2/3 (x_a - (x_b + x_c)/2),   x_beta = (x_b - x_c)/sqrt(3)
//! x_a = x_alpha,  x_b = -x_alpha/2 + sqrt(3)/2 x_beta,  x_c = -x_alpha/2 - sqrt(3)/2 x_beta
//! ```
//!
//! so alpha-beta amplitudes are phase peak values and the zero sequence (which
//! a three-wire network cannot carry) is discarded.
//!
//! # Equations (identical on the alpha and the beta axis)
//!
//! Sign convention: `i_f` flows from the converter into the PCC, `i_g` from the
//! PCC into the grid source.
//!
//! ```text
//! (P1)  L_f di_f/dt = e - R_f i_f - v
//! (P2)  C_g dv/dt   = i_f - i_g
//! (P3)  L_g di_g/dt = v - R_g i_g - v_s
//! ```
//!
//! Without capacitor (`c_g_f == 0`) the PCC voltage is algebraic, `i_f = i_g = i`:
//!
//! ```text
//! (P4)  (L_f + L_g) di/dt = e - v_s - (R_f + R_g) i
//! (P5)  v = (L_g e + L_f v_s)/(L_f + L_g) + (L_f R_g - L_g R_f)/(L_f + L_g) i
//! ```
//!
//! (P5) is the inductive divider including the resistances; it has a direct
//! feedthrough from `e` (see [feedthrough](#feedthrough-without-c_g)).
//! Rotated into a dq frame at `omega_g`, (P1) is the paper's `eq. (GLf)`.
//!
//! The grid source is `v_s = V_hat (cos theta, sin theta)` with
//! `V_hat = sqrt(2/3) V_LL,rms` and `theta(t) = 2 pi f t + phase`, i.e.
//! `v_s,a = V_hat cos(theta)` and phase b lagging by 120 degrees. It is carried
//! as the exact unit oscillator
//!
//! ```text
//! (P6)  du/dt = omega J u,   J = [0 -1; 1 0],   v_s = V_hat u
//! ```
//!
//! # Exact discretisation
//!
//! With the converter voltage held constant over each period (zero-order
//! hold), the network state `x = [i_f; v; i_g]` (alpha-beta pairs, see
//! [`IDX_I_F`], [`IDX_V`], [`IDX_I_G`]) and the source oscillator `u` obey
//!
//! ```text
//! (P7)  [x; u]_{k+1} = [Phi  V_hat Psi; 0  R(omega T_s)] [x; u]_k + [Gamma; 0] e_k
//!
//!       expm([A  B_e; 0  0] T_s) = [Phi  Gamma; 0  I]
//!       expm([A  B_s; 0  omega J] T_s) = [Phi  Psi; 0  R(omega T_s)]
//! ```
//!
//! which is exact for this linear network (no truncation error at any step
//! size). The matrix exponentials are computed once per parameter change
//! ([`expm`]: scaling and squaring with a degree-13 Padé approximant); the
//! rotation `R` is filled in from `cos`/`sin` so the oscillator keeps its
//! amplitude. The plant keeps `w = [x; u; e]` (state, oscillator, held
//! converter voltage), so the step is one fixed-size 8x10 matrix-vector
//! product `[x; u]_{k+1} = [Phi V_hat Psi Gamma; 0 R 0] w_k`: no allocation,
//! no branching on the network topology.
//!
//! Without capacitor the same 6-state layout is kept (one hot path for both
//! topologies): the `v` slot stays at zero and the `i_g` slot is a copy of
//! `i_f`; [`ContinuousModel`] documents this embedding.
//!
//! # Feedthrough without `C_g`
//!
//! The plant keeps the converter voltage currently held by the zero-order hold.
//! [`Plant::step`] latches its argument and advances one period, so right after
//! `step(e_k)` the plant sits at `t_{k+1}` still holding `e_k`, and the PCC
//! voltage (P5) returned by [`Plant::measure`] is the left limit
//! `v(t_{k+1}^-)`. To sample with the voltage of the period that *starts* at
//! the sample instant, `v(t_{k+1}^+)`, latch it first with
//! [`Plant::hold_converter_voltage`] (an engine with a one-period computation
//! delay knows it): `hold_converter_voltage(e_{k+1}); measure(); ...;
//! step(e_{k+1})`. A loop without delay cannot know `e_{k+1}` before sampling
//! (that would be an algebraic loop) and gets the left limit. With a PCC
//! capacitor the two limits coincide (`v` is a state).
//!
//! # Events
//!
//! | event                          | recomputed                          | continuity                       |
//! |--------------------------------|-------------------------------------|----------------------------------|
//! | [`Plant::set_source_amplitude`] | the `V_hat Psi` block (a scale)    | source angle                      |
//! | [`Plant::jump_source_phase`]   | nothing (rotates `u`)               | source amplitude                  |
//! | [`Plant::set_source_phases`]   | source columns (one 8x8 `expm`, for `-omega`) | source angle          |
//! | [`Plant::set_source_frequency`] | source columns (one 8x8 `expm`)    | source angle and amplitude        |
//! | [`Plant::start_frequency_ramp`] | source columns, every ramp step    | source angle and amplitude        |
//! | [`Plant::set_grid_impedance`]  | everything (two 8x8 `expm`)         | inductor currents, `v` (see there) |
//! | [`Plant::set_source_perturbation`] | one 8x8 `expm` per component    | everything (superposed)           |
//!
//! # Small-signal source perturbation
//!
//! For admittance measurements (the paper's Section V-A procedure) a small
//! perturbation can be superposed on the grid source: a sum of rotating
//! alpha-beta components ([`RotatingComponent`])
//!
//! ```text
//! (P8)  v_p,alpha + j v_p,beta = sum_k c_k exp(j omega_k (t - t_0)),   omega_k of either sign
//! ```
//!
//! each carried, like the source (P6), as an exact oscillator with its own
//! `Psi_k = Psi(omega_k)` of (P7), so the response over a period is exact
//! for the continuous sinusoid (no staircase). A dq-frame sinusoid at `f`
//! along a fixed axis of a frame rotating at `omega_1` is the pair
//! `omega_1 +- 2 pi f`. Without a perturbation (the default) the step costs
//! one extra predictable branch.
//!
//! # Example
//!
//! ```
//! use num_complex::Complex64;
//! use plant_sim::plant::{FilterParams, GridParams, Plant};
//!
//! let filter = FilterParams { l_f_h: 950e-6, r_f_ohm: 0.115 };
//! let grid = GridParams {
//!     l_g_h: 1.9e-3, r_g_ohm: 0.12, c_g_f: 170e-6,
//!     v_ll_rms_v: 100.0, f_hz: 50.0, phase_rad: 0.0,
//! };
//! let mut plant = Plant::new(filter, grid, 20e-6)?;
//! // Converter EMF 5 % above the source, 3 degrees ahead of it.
//! let e = plant.source_phasor_ab() * Complex64::from_polar(1.05, 3f64.to_radians());
//! plant.set_steady_state(e)?;
//! let m = plant.measure();
//! plant.step([0.0, 0.0, 0.0]);
//! assert!(m.i_abc_a.iter().all(|i| i.is_finite()));
//! # Ok::<(), plant_sim::plant::PlantError>(())
//! ```

use core::f64::consts::{PI, TAU};
use core::fmt;

use nalgebra::{Const, DimMin, SMatrix, SVector, Vector2};
use num_complex::Complex64;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Number of network states `[i_f_alpha, i_f_beta, v_alpha, v_beta, i_g_alpha, i_g_beta]`.
pub const N_STATES: usize = 6;
/// Index of `i_f_alpha` in the network state (`i_f_beta` follows), A.
pub const IDX_I_F: usize = 0;
/// Index of `v_alpha`, the PCC (capacitor) voltage (`v_beta` follows), V.
pub const IDX_V: usize = 2;
/// Index of `i_g_alpha` (`i_g_beta` follows), A.
pub const IDX_I_G: usize = 4;

/// Network state matrix (6x6).
pub type NetworkMatrix = SMatrix<f64, N_STATES, N_STATES>;
/// Input matrix of one alpha-beta input (6x2).
pub type InputMatrix = SMatrix<f64, N_STATES, 2>;
/// Network state vector.
pub type NetworkState = SVector<f64, N_STATES>;

/// Size of `[x; u]`, the part of the plant vector that evolves.
const N_Z: usize = N_STATES + 2;
/// Size of the plant vector `w = [x; u; e_held]`.
const N_W: usize = N_Z + 2;
/// Index of the source oscillator `u_alpha` in `w`.
const IDX_U: usize = N_STATES;
/// Index of the held converter voltage `e_alpha` in `w`, V.
const IDX_E: usize = N_Z;
/// The plant vector `w = [x; u; e_held]`.
type WVector = SVector<f64, N_W>;

const SQRT_3: f64 = 1.732_050_807_568_877_2;
/// Phase peak voltage per line-line rms voltage, `sqrt(2/3)`.
pub const PEAK_PER_LL_RMS: f64 = 0.816_496_580_927_726;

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
/// per phase `p` of `a, b, c`. The grid-side channels of [`Measurements`]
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

    fn is_ideal(&self) -> bool {
        *self
            == Self {
                seed: self.seed,
                ..Self::default()
            }
    }
}

/// Phase quantities at one sample instant, in a, b, c.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Measurements {
    /// Converter (filter) current `i_f`, converter to PCC, A.
    pub i_abc_a: [f64; 3],
    /// PCC voltage `v`, V.
    pub v_abc_v: [f64; 3],
    /// Grid current `i_g`, PCC into the grid, A.
    pub i_g_abc_a: [f64; 3],
    /// Grid source voltage `v_s`, V.
    pub v_g_abc_v: [f64; 3],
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
            Self::Discretisation => write!(f, "matrix exponential of the network failed"),
        }
    }
}

impl std::error::Error for PlantError {}

fn check_finite(name: &'static str, value: f64) -> Result<f64, PlantError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(PlantError::NonFinite { name, value })
    }
}

fn check_inductance(name: &'static str, value_h: f64) -> Result<(), PlantError> {
    if check_finite(name, value_h)? > 0.0 {
        Ok(())
    } else {
        Err(PlantError::NonPositiveInductance { name, value_h })
    }
}

fn check_resistance(name: &'static str, value_ohm: f64) -> Result<(), PlantError> {
    if check_finite(name, value_ohm)? >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::NegativeResistance { name, value_ohm })
    }
}

fn check_capacitance(name: &'static str, value_f: f64) -> Result<(), PlantError> {
    if check_finite(name, value_f)? >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::NegativeCapacitance { name, value_f })
    }
}

fn check_impedance(l_g_h: f64, r_g_ohm: f64, c_g_f: f64) -> Result<(), PlantError> {
    check_inductance("l_g_h", l_g_h)?;
    check_resistance("r_g_ohm", r_g_ohm)?;
    check_capacitance("c_g_f", c_g_f)
}

fn check_amplitude(v_ll_rms_v: f64) -> Result<(), PlantError> {
    if check_finite("v_ll_rms_v", v_ll_rms_v)? >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::NegativeAmplitude { v_ll_rms_v })
    }
}

fn check_frequency(name: &'static str, f_hz: f64) -> Result<(), PlantError> {
    if check_finite(name, f_hz)? > 0.0 {
        Ok(())
    } else {
        Err(PlantError::NonPositiveFrequency { name, f_hz })
    }
}

fn check_noise(name: &'static str, value: f64) -> Result<(), PlantError> {
    if check_finite(name, value)? >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::NegativeNoise { name, value })
    }
}

// ---------------------------------------------------------------------------
// Continuous-time model
// ---------------------------------------------------------------------------

/// The linear continuous-time network in alpha-beta,
///
/// ```text
/// dx/dt = A x + B_e e + B_s v_s
///     y = C x + D_e e + D_s v_s,     x, y = [i_f; v; i_g]   (alpha-beta pairs)
/// ```
///
/// with the converter voltage `e` and the source voltage `v_s` (V, alpha-beta)
/// as inputs and `y` the physical converter current, PCC voltage and grid
/// current. With a capacitor this is (P1)-(P3), `C = I`, `D = 0`.
///
/// Without capacitor the state keeps the same layout as an embedding of (P4):
/// the `i_f` rows are (P4), the `i_g` rows copy them (so `i_g` stays equal to
/// `i_f` when started equal), the `v` rows are zero, and the output maps
/// `y_i_f = y_i_g = x_i_f` and `y_v` = (P5). The extra states are uncontrollable
/// or unobservable modes at `s = 0` and do not appear in any transfer function
/// `C (sI - A)^-1 B + D`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousModel {
    /// State matrix, 1/s.
    pub a: NetworkMatrix,
    /// Converter-voltage input matrix.
    pub b_e: InputMatrix,
    /// Source-voltage input matrix.
    pub b_s: InputMatrix,
    /// Output matrix.
    pub c: NetworkMatrix,
    /// Converter-voltage feedthrough (non-zero only without capacitor).
    pub d_e: InputMatrix,
    /// Source-voltage feedthrough (non-zero only without capacitor).
    pub d_s: InputMatrix,
    /// Whether the PCC capacitor is present (`c_g_f > 0`).
    pub has_capacitor: bool,
}

/// Builds the continuous-time model (P1)-(P5) of `filter` and the impedance
/// part of `grid` (the source fields are not used). Errors name the offending
/// impedance parameter.
pub fn continuous_model(
    filter: &FilterParams,
    grid: &GridParams,
) -> Result<ContinuousModel, PlantError> {
    filter.validate()?;
    check_impedance(grid.l_g_h, grid.r_g_ohm, grid.c_g_f)?;
    Ok(build_model(filter, grid.l_g_h, grid.r_g_ohm, grid.c_g_f))
}

/// (P1)-(P5) for validated parameters.
fn build_model(filter: &FilterParams, l_g_h: f64, r_g_ohm: f64, c_g_f: f64) -> ContinuousModel {
    let (l_f, r_f) = (filter.l_f_h, filter.r_f_ohm);
    let (l_g, r_g) = (l_g_h, r_g_ohm);
    let mut m = ContinuousModel {
        a: NetworkMatrix::zeros(),
        b_e: InputMatrix::zeros(),
        b_s: InputMatrix::zeros(),
        c: NetworkMatrix::zeros(),
        d_e: InputMatrix::zeros(),
        d_s: InputMatrix::zeros(),
        has_capacitor: c_g_f > 0.0,
    };
    for ax in 0..2 {
        let (f, v, g) = (IDX_I_F + ax, IDX_V + ax, IDX_I_G + ax);
        if m.has_capacitor {
            // (P1)
            m.a[(f, f)] = -r_f / l_f;
            m.a[(f, v)] = -1.0 / l_f;
            m.b_e[(f, ax)] = 1.0 / l_f;
            // (P2)
            m.a[(v, f)] = 1.0 / c_g_f;
            m.a[(v, g)] = -1.0 / c_g_f;
            // (P3)
            m.a[(g, v)] = 1.0 / l_g;
            m.a[(g, g)] = -r_g / l_g;
            m.b_s[(g, ax)] = -1.0 / l_g;
            m.c[(f, f)] = 1.0;
            m.c[(v, v)] = 1.0;
            m.c[(g, g)] = 1.0;
        } else {
            let l = l_f + l_g;
            // (P4), in the i_f rows and copied to the i_g rows.
            for row in [f, g] {
                m.a[(row, f)] = -(r_f + r_g) / l;
                m.b_e[(row, ax)] = 1.0 / l;
                m.b_s[(row, ax)] = -1.0 / l;
            }
            m.c[(f, f)] = 1.0;
            m.c[(g, f)] = 1.0;
            // (P5)
            m.c[(v, f)] = (l_f * r_g - l_g * r_f) / l;
            m.d_e[(v, ax)] = l_g / l;
            m.d_s[(v, ax)] = l_f / l;
        }
    }
    m
}

// ---------------------------------------------------------------------------
// Numerics
// ---------------------------------------------------------------------------

/// Matrix exponential `e^A` by scaling and squaring with the degree-13 Padé
/// approximant (Higham, SIAM J. Matrix Anal. Appl. 26(4), 2005, Alg. 2.3):
///
/// ```text
/// s = max(0, ceil(log2(||A||_1 / theta_13))),  theta_13 = 5.37
/// r_13(A/2^s) = (V - U)^-1 (V + U),            e^A = r_13(A/2^s)^(2^s)
/// ```
///
/// Returns `None` for a non-finite input or a singular denominator. Fixed
/// size: nothing is allocated.
pub fn expm<const N: usize>(a: &SMatrix<f64, N, N>) -> Option<SMatrix<f64, N, N>>
where
    Const<N>: DimMin<Const<N>, Output = Const<N>>,
{
    const B: [f64; 14] = [
        64_764_752_532_480_000.0,
        32_382_376_266_240_000.0,
        7_771_770_303_897_600.0,
        1_187_353_796_428_800.0,
        129_060_195_264_000.0,
        10_559_470_521_600.0,
        670_442_572_800.0,
        33_522_128_640.0,
        1_323_241_920.0,
        40_840_800.0,
        960_960.0,
        16_380.0,
        182.0,
        1.0,
    ];
    const THETA_13: f64 = 5.371_920_351_148_152;

    if !a.iter().all(|x| x.is_finite()) {
        return None;
    }
    let norm = one_norm(a);
    if !norm.is_finite() {
        return None;
    }
    // norm is finite, so the exponent is below 1100 and the cast is exact.
    let s = if norm > THETA_13 {
        (norm / THETA_13).log2().ceil() as i32
    } else {
        0
    };
    let a = a * 2f64.powi(-s);
    let id = SMatrix::<f64, N, N>::identity();
    let a2 = a * a;
    let a4 = a2 * a2;
    let a6 = a4 * a2;
    let u = a
        * (a6 * (a6 * B[13] + a4 * B[11] + a2 * B[9])
            + a6 * B[7]
            + a4 * B[5]
            + a2 * B[3]
            + id * B[1]);
    let v =
        a6 * (a6 * B[12] + a4 * B[10] + a2 * B[8]) + a6 * B[6] + a4 * B[4] + a2 * B[2] + id * B[0];
    let mut r = (v - u).lu().solve(&(v + u))?;
    for _ in 0..s {
        r = r * r;
    }
    Some(r)
}

/// Maximum absolute column sum.
fn one_norm<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>) -> f64 {
    a.column_iter()
        .map(|c| c.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// Counter-clockwise rotation by `angle_rad`: `[cos -sin; sin cos]`.
fn rotation(angle_rad: f64) -> SMatrix<f64, 2, 2> {
    let (s, c) = angle_rad.sin_cos();
    SMatrix::<f64, 2, 2>::new(c, -s, s, c)
}

/// Wraps an angle into (-pi, pi].
fn wrap_angle(angle_rad: f64) -> f64 {
    let w = angle_rad.rem_euclid(TAU);
    if w > PI {
        w - TAU
    } else {
        w
    }
}

/// Amplitude-invariant Clarke transform, abc to alpha-beta (zero sequence dropped).
fn clarke(abc: [f64; 3]) -> Vector2<f64> {
    let [a, b, c] = abc;
    Vector2::new((2.0 * a - b - c) * (1.0 / 3.0), (b - c) * (1.0 / SQRT_3))
}

/// Inverse amplitude-invariant Clarke transform, alpha-beta to abc.
fn inverse_clarke(ab: Vector2<f64>) -> [f64; 3] {
    let (al, be) = (ab[0], ab[1]);
    let h = 0.5 * SQRT_3 * be;
    [al, -0.5 * al + h, -0.5 * al - h]
}

/// Zero-order-hold discretisation of the converter input (P7):
/// `expm([A B_e; 0 0] T_s) = [Phi Gamma; 0 I]`.
fn discretise_converter_input(
    model: &ContinuousModel,
    ts_s: f64,
) -> Result<(NetworkMatrix, InputMatrix), PlantError> {
    let mut f = SMatrix::<f64, N_Z, N_Z>::zeros();
    f.fixed_view_mut::<N_STATES, N_STATES>(0, 0)
        .copy_from(&(model.a * ts_s));
    f.fixed_view_mut::<N_STATES, 2>(0, N_STATES)
        .copy_from(&(model.b_e * ts_s));
    let ex = expm(&f).ok_or(PlantError::Discretisation)?;
    Ok((
        ex.fixed_view::<N_STATES, N_STATES>(0, 0).into_owned(),
        ex.fixed_view::<N_STATES, 2>(0, N_STATES).into_owned(),
    ))
}

/// Response of the network over one period to the rotating source (P6), (P7):
/// `expm([A B_s; 0 omega J] T_s) = [Phi Psi; 0 R]`; returns `Psi` (per volt of
/// `V_hat`).
fn discretise_source(
    model: &ContinuousModel,
    omega_rad_s: f64,
    ts_s: f64,
) -> Result<InputMatrix, PlantError> {
    let mut f = SMatrix::<f64, N_Z, N_Z>::zeros();
    f.fixed_view_mut::<N_STATES, N_STATES>(0, 0)
        .copy_from(&(model.a * ts_s));
    f.fixed_view_mut::<N_STATES, 2>(0, N_STATES)
        .copy_from(&(model.b_s * ts_s));
    let w = omega_rad_s * ts_s;
    f[(IDX_U, IDX_U + 1)] = -w;
    f[(IDX_U + 1, IDX_U)] = w;
    let ex = expm(&f).ok_or(PlantError::Discretisation)?;
    Ok(ex.fixed_view::<N_STATES, 2>(0, N_STATES).into_owned())
}

/// Phasor (sinusoidal steady-state) gains of the network for rotating
/// alpha-beta inputs at `omega_rad_s`: the solution `X` of the Sylvester
/// equation `A X - X (omega J) = -B`, returned as the complex vector
/// `z = X_col1 + j X_col2 = -(A + j omega I)^-1 (b_1 + j b_2)` for `B = B_e`
/// (column 0) and `B = B_s` (column 1). For an input `w(t)` rotating at
/// `omega` the steady state is `x(t) = Re(z) w_alpha(t) + Im(z) w_beta(t)`.
fn phasor_gains(
    model: &ContinuousModel,
    omega_rad_s: f64,
) -> Option<SMatrix<Complex64, N_STATES, 2>> {
    let jw = Complex64::new(0.0, omega_rad_s);
    let m = model.a.map(|x| Complex64::new(x, 0.0))
        + SMatrix::<Complex64, N_STATES, N_STATES>::identity() * jw;
    let mut rhs = SMatrix::<Complex64, N_STATES, 2>::zeros();
    for r in 0..N_STATES {
        rhs[(r, 0)] = -Complex64::new(model.b_e[(r, 0)], model.b_e[(r, 1)]);
        rhs[(r, 1)] = -Complex64::new(model.b_s[(r, 0)], model.b_s[(r, 1)]);
    }
    let z = m.lu().solve(&rhs)?;
    z.iter().all(|c| c.is_finite()).then_some(z)
}

// ---------------------------------------------------------------------------
// Discretisation (coefficients)
// ---------------------------------------------------------------------------

/// The source as a linear map of the unit oscillator `u` of (P6),
/// `v_s = S u` (V, alpha-beta).
///
/// A balanced source is `S = V_hat I`. Any other three-wire source (per-phase
/// amplitudes and angles, zero sequence dropped) is a general real 2x2 `S`,
/// split into the part that commutes with `J` (`pos = a I + b J`: the
/// positive sequence, rotating with `u`) and the part that anticommutes
/// with it (`neg`: the negative sequence, `neg R(omega t) = R(-omega t) neg`,
/// rotating against `u`). Each part has its own exact response over a
/// period, `Psi(omega)` and `Psi(-omega)` of (P7), so the step stays one
/// matrix-vector product.
#[derive(Debug, Clone, Copy, PartialEq)]
enum SourceMap {
    /// `S = V_hat I`, V peak.
    Balanced { v_peak_v: f64 },
    /// `S = pos + neg`, V.
    Unbalanced {
        pos: SMatrix<f64, 2, 2>,
        neg: SMatrix<f64, 2, 2>,
    },
}

impl SourceMap {
    /// From per-phase peak voltages (V) and angles (rad):
    /// `v_x(t) = amplitude_x cos(theta(t) + angle_x)`, with the zero
    /// sequence dropped.
    fn from_phases(v_peak_abc_v: [f64; 3], angle_abc_rad: [f64; 3]) -> Self {
        // v_x = amplitude_x (cos angle_x cos theta - sin angle_x sin theta):
        // the columns of the 3x2 map from u, each taken to alpha-beta.
        let col = |f: fn(f64) -> f64, sign: f64| {
            clarke(core::array::from_fn(|x| {
                sign * v_peak_abc_v[x] * f(angle_abc_rad[x])
            }))
        };
        let s = SMatrix::<f64, 2, 2>::from_columns(&[col(f64::cos, 1.0), col(f64::sin, -1.0)]);
        let (a, b) = (0.5 * (s[(0, 0)] + s[(1, 1)]), 0.5 * (s[(1, 0)] - s[(0, 1)]));
        let pos = SMatrix::<f64, 2, 2>::new(a, -b, b, a);
        SourceMap::Unbalanced { pos, neg: s - pos }
    }

    /// `S` itself.
    fn matrix(&self) -> SMatrix<f64, 2, 2> {
        match *self {
            SourceMap::Balanced { v_peak_v } => SMatrix::<f64, 2, 2>::identity() * v_peak_v,
            SourceMap::Unbalanced { pos, neg } => pos + neg,
        }
    }

    /// The positive-sequence gain `a + j b` (`pos = a I + b J`), V.
    fn positive_sequence(&self) -> Complex64 {
        match *self {
            SourceMap::Balanced { v_peak_v } => Complex64::new(v_peak_v, 0.0),
            SourceMap::Unbalanced { pos, .. } => Complex64::new(pos[(0, 0)], pos[(1, 0)]),
        }
    }

    fn is_balanced(&self) -> bool {
        matches!(self, SourceMap::Balanced { .. })
    }
}

/// Coefficients of (P7): what the discrete plant *is*, apart from its state.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Discretisation {
    /// `[Phi S_Psi Gamma; 0 R 0]`: `[x; u]_{k+1} = m [x; u; e]_k`, with
    /// `S_Psi = V_hat Psi(omega)` (balanced) or `Psi(omega) pos + Psi(-omega) neg`.
    m: SMatrix<f64, N_Z, N_W>,
    /// `Psi(omega)` per volt of source amplitude, kept for amplitude changes.
    psi_s: InputMatrix,
    /// `Psi(-omega)` per volt (only kept up to date while unbalanced).
    psi_neg: InputMatrix,
    source: SourceMap,
    has_capacitor: bool,
}

impl Discretisation {
    /// Full discretisation: the matrix exponentials of (P7) (one more for
    /// an unbalanced source).
    fn new(
        model: &ContinuousModel,
        omega_rad_s: f64,
        ts_s: f64,
        source: SourceMap,
    ) -> Result<Self, PlantError> {
        let (phi, gamma) = discretise_converter_input(model, ts_s)?;
        let psi_s = discretise_source(model, omega_rad_s, ts_s)?;
        let psi_neg = if source.is_balanced() {
            InputMatrix::zeros()
        } else {
            discretise_source(model, -omega_rad_s, ts_s)?
        };
        let mut m = SMatrix::<f64, N_Z, N_W>::zeros();
        m.fixed_view_mut::<N_STATES, N_STATES>(0, 0).copy_from(&phi);
        m.fixed_view_mut::<N_STATES, 2>(0, IDX_E).copy_from(&gamma);
        let mut d = Self {
            m,
            psi_s,
            psi_neg,
            source,
            has_capacitor: model.has_capacitor,
        };
        d.set_source(psi_s, psi_neg, omega_rad_s * ts_s);
        Ok(d)
    }

    /// Installs the source columns for a new frequency (`Psi(+-omega)`, `R`).
    fn set_source(&mut self, psi_s: InputMatrix, psi_neg: InputMatrix, angle_per_step_rad: f64) {
        self.psi_s = psi_s;
        self.psi_neg = psi_neg;
        self.m
            .fixed_view_mut::<2, 2>(IDX_U, IDX_U)
            .copy_from(&rotation(angle_per_step_rad));
        self.install_source();
    }

    /// A balanced source of a new peak amplitude, V.
    fn set_amplitude(&mut self, v_peak_v: f64) {
        self.source = SourceMap::Balanced { v_peak_v };
        self.install_source();
    }

    /// Writes the source columns of `m` from `source` and `Psi(+-omega)`.
    fn install_source(&mut self) {
        let block = match self.source {
            SourceMap::Balanced { v_peak_v } => self.psi_s * v_peak_v,
            SourceMap::Unbalanced { pos, neg } => self.psi_s * pos + self.psi_neg * neg,
        };
        self.m
            .fixed_view_mut::<N_STATES, 2>(0, IDX_U)
            .copy_from(&block);
        if !self.has_capacitor {
            // Bit-exact embedding: the i_g slot is computed by the same row as
            // i_f, the v slot stays zero.
            for ax in 0..2 {
                let row_f = self.m.row(IDX_I_F + ax).into_owned();
                self.m.set_row(IDX_I_G + ax, &row_f);
                self.m.row_mut(IDX_V + ax).fill(0.0);
            }
        }
    }
}

/// A linear frequency ramp in progress, counted in control periods.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FrequencyRamp {
    f_start_hz: f64,
    rocof_hz_s: f64,
    n_steps: u64,
    /// Ramp steps completed.
    k: u64,
}

// ---------------------------------------------------------------------------
// Source perturbation (P8)
// ---------------------------------------------------------------------------

/// One rotating component of a source perturbation (P8): the alpha-beta
/// voltage `phasor_ab_v * exp(j omega_rad_s (t - t_0))` (complex form
/// `alpha + j beta`, V peak), `omega_rad_s` of either sign (negative: a
/// negative-sequence component).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotatingComponent {
    /// Angular frequency in the stationary frame, rad/s (any sign).
    pub omega_rad_s: f64,
    /// Value at `t_0` (when it is set), complex alpha-beta, V.
    pub phasor_ab_v: Complex64,
}

/// The response over one period of the network to a unit rotating input
/// on the source terminals, (P7): `expm([A B_s; 0 omega J] T_s) = [Phi Psi;
/// 0 R]`, returns `Psi` (6x2, per volt of the input's alpha-beta value at
/// the start of the period). Exact for the continuous sinusoid. Errors name
/// a non-finite frequency or period.
pub fn rotating_input_response(
    model: &ContinuousModel,
    omega_rad_s: f64,
    ts_s: f64,
) -> Result<InputMatrix, PlantError> {
    check_finite("omega_rad_s", omega_rad_s)?;
    if check_finite("ts_s", ts_s)? <= 0.0 {
        return Err(PlantError::NonPositiveSamplePeriod { ts_s });
    }
    discretise_source(model, omega_rad_s, ts_s)
}

/// The perturbation's oscillators and their exact responses.
#[derive(Debug, Clone, PartialEq)]
struct SourcePerturbation {
    omega_rad_s: Vec<f64>,
    /// `Psi(omega_k)` per volt (6x2); without capacitor in the embedding of
    /// [`ContinuousModel`] (`i_g` rows copied from `i_f`, `v` rows zero).
    psi: Vec<InputMatrix>,
    /// `R(omega_k T_s)`.
    rot: Vec<SMatrix<f64, 2, 2>>,
    /// The components' alpha-beta values now, V.
    u: Vec<Vector2<f64>>,
}

impl SourcePerturbation {
    fn new(
        model: &ContinuousModel,
        ts_s: f64,
        components: &[RotatingComponent],
    ) -> Result<Self, PlantError> {
        let mut p = Self {
            omega_rad_s: components.iter().map(|c| c.omega_rad_s).collect(),
            psi: Vec::with_capacity(components.len()),
            rot: components
                .iter()
                .map(|c| rotation(c.omega_rad_s * ts_s))
                .collect(),
            u: components
                .iter()
                .map(|c| Vector2::new(c.phasor_ab_v.re, c.phasor_ab_v.im))
                .collect(),
        };
        p.discretise(model, ts_s)?;
        Ok(p)
    }

    /// The same oscillators (values kept) for a new network.
    fn rediscretise(&self, model: &ContinuousModel, ts_s: f64) -> Result<Self, PlantError> {
        let mut p = self.clone();
        p.discretise(model, ts_s)?;
        Ok(p)
    }

    fn discretise(&mut self, model: &ContinuousModel, ts_s: f64) -> Result<(), PlantError> {
        self.psi.clear();
        for &w in &self.omega_rad_s {
            let mut psi = discretise_source(model, w, ts_s)?;
            if !model.has_capacitor {
                for ax in 0..2 {
                    let row_f = psi.row(IDX_I_F + ax).into_owned();
                    psi.set_row(IDX_I_G + ax, &row_f);
                    psi.row_mut(IDX_V + ax).fill(0.0);
                }
            }
            self.psi.push(psi);
        }
        Ok(())
    }

    /// Sum of the components now, alpha-beta, V.
    fn value(&self) -> Vector2<f64> {
        self.u.iter().sum()
    }

    /// The network response over the coming period; advances the oscillators.
    fn advance(&mut self) -> NetworkState {
        let mut dx = NetworkState::zeros();
        for ((psi, rot), u) in self.psi.iter().zip(&self.rot).zip(self.u.iter_mut()) {
            dx += psi * *u;
            *u = rot * *u;
        }
        dx
    }
}

// ---------------------------------------------------------------------------
// Plant
// ---------------------------------------------------------------------------

/// The averaged three-phase plant, stepped once per control period `T_s`
/// with the exact discretisation (P7). See the [module docs](self) for the
/// circuit, conventions and events.
#[derive(Debug, Clone)]
pub struct Plant {
    filter: FilterParams,
    grid: GridParams,
    ts_s: f64,
    model: ContinuousModel,
    coeffs: Discretisation,
    /// `[i_f; v; i_g; u; e_held]`, alpha-beta (A, V, A, unit oscillator, V):
    /// the network, the source oscillator and the converter voltage held by
    /// the zero-order hold.
    w: WVector,
    steps: u64,
    ramp: Option<FrequencyRamp>,
    sensor: SensorModel,
    rng: StdRng,
    /// Superposed source perturbation (P8); `None` in normal runs.
    perturbation: Option<Box<SourcePerturbation>>,
}

impl Plant {
    /// Builds the plant at `t = 0` with zero currents and capacitor voltage,
    /// zero held converter voltage, the source at `grid.phase_rad`, and ideal
    /// sensors. `ts_s` is the control period, s (> 0).
    pub fn new(filter: FilterParams, grid: GridParams, ts_s: f64) -> Result<Self, PlantError> {
        filter.validate()?;
        grid.validate()?;
        if check_finite("ts_s", ts_s)? <= 0.0 {
            return Err(PlantError::NonPositiveSamplePeriod { ts_s });
        }
        let model = build_model(&filter, grid.l_g_h, grid.r_g_ohm, grid.c_g_f);
        let coeffs = Discretisation::new(
            &model,
            TAU * grid.f_hz,
            ts_s,
            SourceMap::Balanced {
                v_peak_v: PEAK_PER_LL_RMS * grid.v_ll_rms_v,
            },
        )?;
        let mut w = WVector::zeros();
        let (s, c) = grid.phase_rad.sin_cos();
        w[IDX_U] = c;
        w[IDX_U + 1] = s;
        let sensor = SensorModel::default();
        Ok(Self {
            filter,
            grid: GridParams {
                phase_rad: wrap_angle(grid.phase_rad),
                ..grid
            },
            ts_s,
            model,
            coeffs,
            w,
            steps: 0,
            ramp: None,
            sensor,
            rng: StdRng::seed_from_u64(sensor.seed),
            perturbation: None,
        })
    }

    /// Sets the network state to the sinusoidal steady state reached when the
    /// converter applies the continuous balanced voltage
    ///
    /// ```text
    /// e_alpha(t) + j e_beta(t) = e_phasor_ab * exp(j omega t)
    /// ```
    ///
    /// with `t` = [`Plant::time_s`] (absolute plant time) and `omega` the
    /// current source frequency: `|e_phasor_ab|` is the phase peak voltage, V.
    /// The source in the same convention is [`Plant::source_phasor_ab`], so
    /// `source_phasor_ab() * k` is an EMF `k` relative to the grid. The held
    /// converter voltage becomes `e(t)`. Phasor analysis of (P1)-(P5), see
    /// `phasor_gains`.
    ///
    /// A zero-order-held staircase of this sinusoid is not the sinusoid (it
    /// lags by `T_s/2`, is scaled by `sinc(omega T_s/2)` and carries images at
    /// `omega + m 2 pi/T_s`), so stepping from here with sampled `e` drifts
    /// slightly to the discrete periodic steady state (see the tests).
    ///
    /// Errors with [`PlantError::NoSteadyState`] if an undamped resonance sits at
    /// the source frequency; the state is then unchanged.
    pub fn set_steady_state(&mut self, e_phasor_ab: Complex64) -> Result<(), PlantError> {
        let omega = TAU * self.grid.f_hz;
        let gains = phasor_gains(&self.model, omega).ok_or(PlantError::NoSteadyState {
            f_hz: self.grid.f_hz,
        })?;
        let e_now = e_phasor_ab * Complex64::from_polar(1.0, omega * self.time_s());
        let e_ab = Vector2::new(e_now.re, e_now.im);
        let v_s = self.source_ab_v();
        for r in 0..N_STATES {
            let (ge, gs) = (gains[(r, 0)], gains[(r, 1)]);
            self.w[r] = ge.re * e_ab[0] + ge.im * e_ab[1] + gs.re * v_s[0] + gs.im * v_s[1];
        }
        if let SourceMap::Unbalanced { pos, neg } = self.coeffs.source {
            // Each sequence through the gains at its own frequency, +-omega.
            let gains_neg = phasor_gains(&self.model, -omega).ok_or(PlantError::NoSteadyState {
                f_hz: self.grid.f_hz,
            })?;
            let u = self.w.fixed_rows::<2>(IDX_U).into_owned();
            let (v_pos, v_neg) = (pos * u, neg * u);
            for r in 0..N_STATES {
                let (ge, gp, gn) = (gains[(r, 0)], gains[(r, 1)], gains_neg[(r, 1)]);
                self.w[r] = ge.re * e_ab[0]
                    + ge.im * e_ab[1]
                    + gp.re * v_pos[0]
                    + gp.im * v_pos[1]
                    + gn.re * v_neg[0]
                    + gn.im * v_neg[1];
            }
        }
        self.w.fixed_rows_mut::<2>(IDX_E).copy_from(&e_ab);
        Ok(())
    }

    /// Measurements at the current sample instant through the sensor model
    /// (advances the noise generator when noise is configured). Without
    /// capacitor the PCC voltage uses the held converter voltage, see
    /// [feedthrough](self#feedthrough-without-c_g).
    pub fn measure(&mut self) -> Measurements {
        let truth = self.true_state();
        if self.sensor.is_ideal() {
            return truth;
        }
        let s = self.sensor;
        let mut m = truth;
        for p in 0..3 {
            m.i_abc_a[p] = s.gain_i[p] * truth.i_abc_a[p] + s.offset_i_a[p];
            m.v_abc_v[p] = s.gain_v[p] * truth.v_abc_v[p] + s.offset_v_v[p];
        }
        if s.noise_i_a > 0.0 {
            for i in &mut m.i_abc_a {
                *i += s.noise_i_a * self.rng.sample::<f64, _>(StandardNormal);
            }
        }
        if s.noise_v_v > 0.0 {
            for v in &mut m.v_abc_v {
                *v += s.noise_v_v * self.rng.sample::<f64, _>(StandardNormal);
            }
        }
        m
    }

    /// True values at the current sample instant, `y = C x + D_e e_held + D_s v_s`.
    pub fn true_state(&self) -> Measurements {
        let v_s = self.source_ab_v() + self.source_perturbation_ab_v();
        let x = self.w.fixed_rows::<N_STATES>(0);
        let e = self.w.fixed_rows::<2>(IDX_E);
        let y = self.model.c * x + self.model.d_e * e + self.model.d_s * v_s;
        let pair = |i: usize| inverse_clarke(Vector2::new(y[i], y[i + 1]));
        Measurements {
            i_abc_a: pair(IDX_I_F),
            v_abc_v: pair(IDX_V),
            i_g_abc_a: pair(IDX_I_G),
            v_g_abc_v: inverse_clarke(v_s),
        }
    }

    /// Advances one control period with the converter phase voltages
    /// `e_abc_v` (V) held constant (zero-order hold; the zero sequence is
    /// ignored: three-wire). Exact, (P7). The caller decides the delay between
    /// computing and applying `e`. Non-finite `e` propagates into the state.
    #[inline]
    pub fn step(&mut self, e_abc_v: [f64; 3]) {
        if self.ramp.is_some() {
            self.ramp_retune_for_step();
        }
        self.w
            .fixed_rows_mut::<2>(IDX_E)
            .copy_from(&clarke(e_abc_v));
        let z = self.coeffs.m * self.w;
        self.w.fixed_rows_mut::<N_Z>(0).copy_from(&z);
        if self.perturbation.is_some() {
            self.perturbation_step();
        }
        self.steps += 1;
        if self.ramp.is_some() {
            self.ramp_finish_step();
        }
    }

    /// Latches `e_abc_v` (V) into the zero-order hold for the period starting
    /// now, without advancing time; only the PCC voltage without capacitor
    /// depends on it (see [feedthrough](self#feedthrough-without-c_g)).
    pub fn hold_converter_voltage(&mut self, e_abc_v: [f64; 3]) {
        self.w
            .fixed_rows_mut::<2>(IDX_E)
            .copy_from(&clarke(e_abc_v));
    }

    /// Time of the current sample instant, `k T_s`, s.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.ts_s
    }

    /// Control period `T_s`, s.
    pub fn ts_s(&self) -> f64 {
        self.ts_s
    }

    /// Angle `theta` of the grid source now (`v_s,a = V_hat cos theta`), in (-pi, pi].
    pub fn source_angle_rad(&self) -> f64 {
        self.w[IDX_U + 1].atan2(self.w[IDX_U])
    }

    /// The source as a phasor in the convention of [`Plant::set_steady_state`]:
    /// `v_s,alpha + j v_s,beta = source_phasor_ab() * exp(j omega t)`, V peak.
    ///
    /// With an unbalanced source ([`Plant::set_source_phases`]) this is its
    /// positive sequence.
    pub fn source_phasor_ab(&self) -> Complex64 {
        let angle = self.source_angle_rad() - TAU * self.grid.f_hz * self.time_s();
        match self.coeffs.source {
            SourceMap::Balanced { .. } => {
                Complex64::from_polar(PEAK_PER_LL_RMS * self.grid.v_ll_rms_v, angle)
            }
            unbalanced => unbalanced.positive_sequence() * Complex64::from_polar(1.0, angle),
        }
    }

    /// Sets the source amplitude, line-line rms, V (>= 0), keeping its angle.
    /// Rescales the source columns only. The source is balanced afterwards
    /// (this ends an unbalance set by [`Plant::set_source_phases`]).
    pub fn set_source_amplitude(&mut self, v_ll_rms_v: f64) -> Result<(), PlantError> {
        check_amplitude(v_ll_rms_v)?;
        self.grid.v_ll_rms_v = v_ll_rms_v;
        self.coeffs.set_amplitude(PEAK_PER_LL_RMS * v_ll_rms_v);
        self.renormalise_oscillator();
        Ok(())
    }

    /// Sets the source phase voltages one by one (an asymmetrical fault):
    /// `v_x(t) = v_peak_abc_v[x] cos(theta(t) + angle_abc_rad[x])` for
    /// `x = a, b, c`, peak V (>= 0) and rad, `theta` the source angle
    /// ([`Plant::source_angle_rad`], which runs on unchanged). Balanced is
    /// `[V, V, V]` at `[0, -2 pi/3, 2 pi/3]`; a bolted phase-a-to-ground
    /// fault `[0, V, V]`; a bolted b-c fault `[V, V/2, V/2]` at `[0, pi, pi]`.
    /// The network is three-wire, so the zero sequence of these voltages
    /// does not act (the measured source voltages are without it).
    ///
    /// Phase jumps, frequency steps and ramps act on all three phases
    /// alike; [`Plant::set_source_amplitude`] makes the source balanced
    /// again. While unbalanced, `grid().v_ll_rms_v` is the amplitude of the
    /// positive sequence (line-line rms) and the step needs the source's
    /// response at `-omega` too (one more 8x8 matrix exponential here, and
    /// per ramp step).
    pub fn set_source_phases(
        &mut self,
        v_peak_abc_v: [f64; 3],
        angle_abc_rad: [f64; 3],
    ) -> Result<(), PlantError> {
        for v in v_peak_abc_v {
            check_amplitude(v)?;
        }
        for a in angle_abc_rad {
            check_finite("angle_abc_rad", a)?;
        }
        let source = SourceMap::from_phases(v_peak_abc_v, angle_abc_rad);
        let omega = TAU * self.grid.f_hz;
        let psi_neg = discretise_source(&self.model, -omega, self.ts_s)?;
        self.coeffs.source = source;
        self.coeffs
            .set_source(self.coeffs.psi_s, psi_neg, omega * self.ts_s);
        self.grid.v_ll_rms_v = source.positive_sequence().norm() / PEAK_PER_LL_RMS;
        self.renormalise_oscillator();
        Ok(())
    }

    /// Whether the source is balanced (no [`Plant::set_source_phases`] in
    /// force).
    pub fn source_is_balanced(&self) -> bool {
        self.coeffs.source.is_balanced()
    }

    /// Advances the source angle by `delta_rad` (a phase jump), keeping its
    /// amplitude and frequency. Recomputes nothing.
    pub fn jump_source_phase(&mut self, delta_rad: f64) -> Result<(), PlantError> {
        check_finite("delta_rad", delta_rad)?;
        let u = rotation(delta_rad) * self.w.fixed_rows::<2>(IDX_U);
        self.w.fixed_rows_mut::<2>(IDX_U).copy_from(&u);
        self.renormalise_oscillator();
        self.grid.phase_rad = wrap_angle(self.grid.phase_rad + delta_rad);
        Ok(())
    }

    /// Sets the source frequency, Hz (> 0), continuing from the present angle
    /// (phase continuous). Cancels a running frequency ramp. Recomputes the
    /// source columns (one 8x8 matrix exponential).
    pub fn set_source_frequency(&mut self, f_hz: f64) -> Result<(), PlantError> {
        check_frequency("f_hz", f_hz)?;
        self.retune_source(f_hz)?;
        self.ramp = None;
        self.grid.f_hz = f_hz;
        self.update_phase_rad();
        Ok(())
    }

    /// Ramps the source frequency linearly at `rocof_hz_s` (Hz/s) for
    /// `duration_s` (s, >= 0; rounded to whole control periods), starting from
    /// the present frequency, phase continuous. Replaces a running ramp.
    ///
    /// Each ramp step uses the frequency at its midpoint, so the source angle
    /// at every sample instant is exact, `theta_k = theta_0 + omega_0 t +
    /// pi rocof t^2`; within a step the angle error is at most
    /// `pi rocof T_s^2 / 4` (e.g. 5e-8 rad at 1 Hz/s and 250 us). The source
    /// columns are recomputed (one 8x8 matrix exponential, some microseconds)
    /// on every ramp step and once more at its end.
    pub fn start_frequency_ramp(
        &mut self,
        rocof_hz_s: f64,
        duration_s: f64,
    ) -> Result<(), PlantError> {
        check_finite("rocof_hz_s", rocof_hz_s)?;
        if check_finite("duration_s", duration_s)? < 0.0 {
            return Err(PlantError::NegativeDuration { duration_s });
        }
        let n_steps = (duration_s / self.ts_s).round() as u64;
        let f_end_hz = self.grid.f_hz + rocof_hz_s * n_steps as f64 * self.ts_s;
        check_frequency("frequency at the end of the ramp", f_end_hz)?;
        self.ramp = (n_steps > 0 && rocof_hz_s != 0.0).then_some(FrequencyRamp {
            f_start_hz: self.grid.f_hz,
            rocof_hz_s,
            n_steps,
            k: 0,
        });
        Ok(())
    }

    /// Changes the grid impedance (`l_g_h > 0` H, `r_g_ohm >= 0` ohm,
    /// `c_g_f >= 0` F, 0 = no capacitor) and recomputes the discretisation.
    ///
    /// Continuity: inductor currents are kept. Removing the capacitor forces
    /// `i_f = i_g`; the impulsive PCC voltage this takes conserves the flux
    /// linkage, `i = (L_f i_f + L_g i_g)/(L_f + L_g)` (new `L_g`). Adding a
    /// capacitor connects it precharged to the PCC voltage just before the
    /// event (the divider (P5) with the held converter voltage), so the PCC
    /// voltage is continuous; an uncharged connection would be an inrush
    /// impulse the averaged model does not represent. A capacitor voltage
    /// stays as it is when the capacitor remains.
    pub fn set_grid_impedance(
        &mut self,
        l_g_h: f64,
        r_g_ohm: f64,
        c_g_f: f64,
    ) -> Result<(), PlantError> {
        check_impedance(l_g_h, r_g_ohm, c_g_f)?;
        let model = build_model(&self.filter, l_g_h, r_g_ohm, c_g_f);
        let coeffs =
            Discretisation::new(&model, TAU * self.grid.f_hz, self.ts_s, self.coeffs.source)?;
        let before = self.true_state();
        let l_f = self.filter.l_f_h;
        for ax in 0..2 {
            let (f, v, g) = (IDX_I_F + ax, IDX_V + ax, IDX_I_G + ax);
            match (self.model.has_capacitor, model.has_capacitor) {
                (true, false) => {
                    let i = (l_f * self.w[f] + l_g_h * self.w[g]) / (l_f + l_g_h);
                    self.w[f] = i;
                    self.w[g] = i;
                    self.w[v] = 0.0;
                }
                (false, true) => {
                    self.w[v] = clarke(before.v_abc_v)[ax];
                }
                _ => {}
            }
        }
        let perturbation = match &self.perturbation {
            Some(p) => Some(Box::new(p.rediscretise(&model, self.ts_s)?)),
            None => None,
        };
        self.model = model;
        self.coeffs = coeffs;
        self.perturbation = perturbation;
        self.grid.l_g_h = l_g_h;
        self.grid.r_g_ohm = r_g_ohm;
        self.grid.c_g_f = c_g_f;
        Ok(())
    }

    /// Replaces the sensor model and reseeds its noise generator with `s.seed`.
    pub fn set_sensor_model(&mut self, s: SensorModel) -> Result<(), PlantError> {
        s.validate()?;
        self.sensor = s;
        self.rng = StdRng::seed_from_u64(s.seed);
        Ok(())
    }

    /// Grid parameters now (events update them).
    pub fn grid(&self) -> &GridParams {
        &self.grid
    }

    /// Filter parameters.
    pub fn filter(&self) -> &FilterParams {
        &self.filter
    }

    /// The continuous-time model currently simulated.
    pub fn model(&self) -> &ContinuousModel {
        &self.model
    }

    /// Sensor model in use.
    pub fn sensor_model(&self) -> &SensorModel {
        &self.sensor
    }

    /// The network state `x = [i_f; v; i_g]` now (alpha-beta pairs, A, V, A;
    /// see [`IDX_I_F`], [`IDX_V`], [`IDX_I_G`]).
    pub fn network_state(&self) -> NetworkState {
        self.w.fixed_rows::<N_STATES>(0).into_owned()
    }

    /// Overwrites the network state (for analysis tools, e.g. a numerical
    /// linearisation; the caller keeps it consistent: without capacitor the
    /// `v` slot is unused and the `i_g` slot should equal `i_f`).
    /// Non-finite values propagate.
    pub fn set_network_state(&mut self, x: &NetworkState) {
        self.w.fixed_rows_mut::<N_STATES>(0).copy_from(x);
    }

    /// The converter voltage held by the zero-order hold now, alpha-beta, V.
    pub fn held_converter_voltage_ab(&self) -> Vector2<f64> {
        self.w.fixed_rows::<2>(IDX_E).into_owned()
    }

    /// Superposes the perturbation (P8) on the grid source from now on,
    /// replacing any previous one; an empty slice removes it. Each component
    /// costs one 8x8 matrix exponential here and one 6x2 product per step.
    /// The phasors are the components' values now (`t_0` = [`Plant::time_s`]).
    pub fn set_source_perturbation(
        &mut self,
        components: &[RotatingComponent],
    ) -> Result<(), PlantError> {
        if components.is_empty() {
            self.perturbation = None;
            return Ok(());
        }
        for c in components {
            check_finite("omega_rad_s", c.omega_rad_s)?;
            check_finite("phasor_ab_v.re", c.phasor_ab_v.re)?;
            check_finite("phasor_ab_v.im", c.phasor_ab_v.im)?;
        }
        let p = SourcePerturbation::new(&self.model, self.ts_s, components)?;
        self.perturbation = Some(Box::new(p));
        Ok(())
    }

    /// Removes the source perturbation.
    pub fn clear_source_perturbation(&mut self) {
        self.perturbation = None;
    }

    /// Whether a source perturbation is active.
    pub fn has_source_perturbation(&self) -> bool {
        self.perturbation.is_some()
    }

    /// The source perturbation's value now, alpha-beta, V (zero without one).
    pub fn source_perturbation_ab_v(&self) -> Vector2<f64> {
        match &self.perturbation {
            Some(p) => p.value(),
            None => Vector2::zeros(),
        }
    }

    /// Adds the perturbation's exact response over the period just stepped
    /// and advances its oscillators.
    fn perturbation_step(&mut self) {
        if let Some(p) = self.perturbation.as_deref_mut() {
            let dx = p.advance();
            let mut x = self.w.fixed_rows_mut::<N_STATES>(0);
            x += dx;
        }
    }

    /// Source voltage now, V, alpha-beta.
    fn source_ab_v(&self) -> Vector2<f64> {
        match self.coeffs.source {
            SourceMap::Balanced { .. } => {
                self.w.fixed_rows::<2>(IDX_U) * (PEAK_PER_LL_RMS * self.grid.v_ll_rms_v)
            }
            unbalanced => unbalanced.matrix() * self.w.fixed_rows::<2>(IDX_U),
        }
    }

    /// Recomputes the source columns for `f_hz` (one matrix exponential).
    fn retune_source(&mut self, f_hz: f64) -> Result<(), PlantError> {
        let omega = TAU * f_hz;
        let psi_s = discretise_source(&self.model, omega, self.ts_s)?;
        let psi_neg = if self.coeffs.source.is_balanced() {
            self.coeffs.psi_neg
        } else {
            discretise_source(&self.model, -omega, self.ts_s)?
        };
        self.coeffs.set_source(psi_s, psi_neg, omega * self.ts_s);
        Ok(())
    }

    /// Resets the oscillator to unit length (removes rounding drift).
    fn renormalise_oscillator(&mut self) {
        let angle = self.source_angle_rad();
        let (s, c) = angle.sin_cos();
        self.w[IDX_U] = c;
        self.w[IDX_U + 1] = s;
    }

    /// `phase_rad` such that `theta(t) = 2 pi f t + phase_rad` from now on.
    fn update_phase_rad(&mut self) {
        self.grid.phase_rad =
            wrap_angle(self.source_angle_rad() - TAU * self.grid.f_hz * self.time_s());
    }

    /// Before a ramp step: source columns at the step's midpoint frequency.
    #[cold]
    fn ramp_retune_for_step(&mut self) {
        if let Some(r) = self.ramp {
            let f_mid_hz = r.f_start_hz + r.rocof_hz_s * (r.k as f64 + 0.5) * self.ts_s;
            // Validated parameters cannot fail here; on failure the previous
            // columns (one step's frequency increment off) are kept.
            let _ = self.retune_source(f_mid_hz);
        }
    }

    /// After a ramp step: update the frequency, end the ramp when done.
    #[cold]
    fn ramp_finish_step(&mut self) {
        if let Some(mut r) = self.ramp {
            r.k += 1;
            self.grid.f_hz = r.f_start_hz + r.rocof_hz_s * r.k as f64 * self.ts_s;
            if r.k >= r.n_steps {
                self.ramp = None;
                let _ = self.retune_source(self.grid.f_hz);
                self.renormalise_oscillator();
                self.update_phase_rad();
            } else {
                self.ramp = Some(r);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Paper Table I (100 MW, 400 kV, 50 Hz; Z_base = 1600 ohm) and the
    // Sec. III scenario grid (SCR 18, C_g = 1.75 pu).
    fn table_i_filter() -> FilterParams {
        FilterParams {
            l_f_h: 0.15 * 1600.0 / (TAU * 50.0),
            r_f_ohm: 0.015 * 1600.0,
        }
    }

    fn table_i_grid(c_g_f: f64) -> GridParams {
        GridParams {
            l_g_h: 0.282,
            r_g_ohm: 4.44,
            c_g_f,
            v_ll_rms_v: 400e3,
            f_hz: 50.0,
            phase_rad: 0.4,
        }
    }

    const TABLE_I_TS_S: f64 = 250e-6;
    const TABLE_I_C_G_F: f64 = 3.5e-6;

    // Paper Table II lab setup and its grid.
    fn lab_filter() -> FilterParams {
        FilterParams {
            l_f_h: 950e-6,
            r_f_ohm: 0.115,
        }
    }

    fn lab_grid() -> GridParams {
        GridParams {
            l_g_h: 1.9e-3,
            r_g_ohm: 0.12,
            c_g_f: 170e-6,
            v_ll_rms_v: 100.0,
            f_hz: 50.0,
            phase_rad: -1.0,
        }
    }

    const LAB_TS_S: f64 = 20e-6;

    fn network(p: &Plant) -> NetworkState {
        p.w.fixed_rows::<N_STATES>(0).into_owned()
    }

    fn ab(v: Complex64) -> Vector2<f64> {
        Vector2::new(v.re, v.im)
    }

    fn abc(v: Vector2<f64>) -> [f64; 3] {
        inverse_clarke(v)
    }

    /// Fine-step RK4 of `dx/dt = A x + B_e e(k, t) + B_s v_s(t)` over `n`
    /// periods of `n_sub` steps each, `k` the period index (for a held `e`);
    /// returns the states at the period boundaries.
    fn rk4(
        model: &ContinuousModel,
        x0: NetworkState,
        ts_s: f64,
        n: usize,
        n_sub: usize,
        e: impl Fn(usize, f64) -> Vector2<f64>,
        v_s: impl Fn(f64) -> Vector2<f64>,
    ) -> Vec<NetworkState> {
        let h = ts_s / n_sub as f64;
        let mut x = x0;
        let mut out = vec![x];
        for k in 0..n {
            let f =
                |t: f64, x: &NetworkState| model.a * x + model.b_e * e(k, t) + model.b_s * v_s(t);
            for j in 0..n_sub {
                let t = k as f64 * ts_s + j as f64 * h;
                let k1 = f(t, &x);
                let k2 = f(t + h / 2.0, &(x + k1 * (h / 2.0)));
                let k3 = f(t + h / 2.0, &(x + k2 * (h / 2.0)));
                let k4 = f(t + h, &(x + k3 * h));
                x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            }
            out.push(x);
        }
        out
    }

    /// Largest error relative to the largest reference value, per physical
    /// quantity (i_f, v, i_g pairs), over a trajectory.
    fn relative_errors(got: &[NetworkState], want: &[NetworkState]) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (q, idx) in [IDX_I_F, IDX_V, IDX_I_G].into_iter().enumerate() {
            let (mut err, mut scale) = (0.0f64, 0.0f64);
            for (g, w) in got.iter().zip(want) {
                for r in idx..idx + 2 {
                    err = err.max((g[r] - w[r]).abs());
                    scale = scale.max(w[r].abs());
                }
            }
            out[q] = if scale > 0.0 { err / scale } else { err };
        }
        out
    }

    /// Continuous source of a plant built from `grid`: V_hat (cos, sin)(omega t + phase).
    fn source_of(grid: &GridParams) -> impl Fn(f64) -> Vector2<f64> {
        let (v_peak, w, ph) = (
            PEAK_PER_LL_RMS * grid.v_ll_rms_v,
            TAU * grid.f_hz,
            grid.phase_rad,
        );
        move |t| Vector2::new(v_peak * (w * t + ph).cos(), v_peak * (w * t + ph).sin())
    }

    /// An arbitrary converter voltage: positive sequence at 50 Hz plus a
    /// negative-sequence 5th harmonic, sampled at `t`.
    fn arbitrary_e(v_peak: f64) -> impl Fn(f64) -> Vector2<f64> {
        move |t| {
            let p = Complex64::from_polar(1.05 * v_peak, TAU * 50.0 * t + 0.9);
            let n = Complex64::from_polar(0.04 * v_peak, -TAU * 250.0 * t - 0.3);
            ab(p + n)
        }
    }

    fn exact_step_vs_rk4(filter: FilterParams, grid: GridParams, ts_s: f64, n: usize) -> [f64; 3] {
        let mut plant = Plant::new(filter, grid, ts_s).unwrap();
        let e = arbitrary_e(PEAK_PER_LL_RMS * grid.v_ll_rms_v);
        let mut got = vec![network(&plant)];
        for k in 0..n {
            plant.step(abc(e(k as f64 * ts_s)));
            got.push(network(&plant));
        }
        let model = continuous_model(&filter, &grid).unwrap();
        let want = rk4(
            &model,
            NetworkState::zeros(),
            ts_s,
            n,
            32,
            |k, _| e(k as f64 * ts_s),
            source_of(&grid),
        );
        relative_errors(&got, &want)
    }

    #[test]
    fn exact_step_matches_fine_rk4_with_pcc_capacitor() {
        // 0.2 s of Table I from rest: excites the 160 Hz anti-resonance.
        let err = exact_step_vs_rk4(
            table_i_filter(),
            table_i_grid(TABLE_I_C_G_F),
            TABLE_I_TS_S,
            800,
        );
        assert!(err.iter().all(|&e| e < 1e-6), "relative errors {err:?}");
    }

    #[test]
    fn exact_step_matches_fine_rk4_without_pcc_capacitor() {
        let err = exact_step_vs_rk4(table_i_filter(), table_i_grid(0.0), TABLE_I_TS_S, 800);
        assert!(err[0] < 1e-6 && err[2] < 1e-6, "relative errors {err:?}");
    }

    #[test]
    fn exact_step_matches_fine_rk4_on_the_lab_grid() {
        // 0.2 s at 50 kHz.
        let err = exact_step_vs_rk4(lab_filter(), lab_grid(), LAB_TS_S, 10_000);
        assert!(err.iter().all(|&e| e < 1e-6), "relative errors {err:?}");
    }

    #[test]
    fn continuous_model_is_kirchhoffs_laws() {
        let (filter, grid) = (table_i_filter(), table_i_grid(TABLE_I_C_G_F));
        let m = continuous_model(&filter, &grid).unwrap();
        let x = NetworkState::from_column_slice(&[310.0, -95.0, 3.1e5, 1.2e5, 280.0, -60.0]);
        let (e, v_s) = (Vector2::new(3.3e5, -2.0e4), Vector2::new(3.2e5, 1.0e4));
        let dx = m.a * x + m.b_e * e + m.b_s * v_s;
        for ax in 0..2 {
            let (i_f, v, i_g) = (x[ax], x[2 + ax], x[4 + ax]);
            let di_f = (e[ax] - filter.r_f_ohm * i_f - v) / filter.l_f_h;
            let dv = (i_f - i_g) / grid.c_g_f;
            let di_g = (v - grid.r_g_ohm * i_g - v_s[ax]) / grid.l_g_h;
            assert!((dx[ax] - di_f).abs() <= 1e-12 * di_f.abs());
            assert!((dx[2 + ax] - dv).abs() <= 1e-12 * dv.abs());
            assert!((dx[4 + ax] - di_g).abs() <= 1e-12 * di_g.abs());
        }
    }

    #[test]
    fn pcc_voltage_without_capacitor_is_the_inductive_divider() {
        let (filter, grid) = (table_i_filter(), table_i_grid(0.0));
        let mut plant = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
        let e = arbitrary_e(PEAK_PER_LL_RMS * grid.v_ll_rms_v);
        for k in 0..37 {
            plant.step(abc(e(k as f64 * TABLE_I_TS_S)));
        }
        // Sample with the voltage of the period that starts now.
        let e_next = e(37.0 * TABLE_I_TS_S);
        plant.hold_converter_voltage(abc(e_next));
        let m = plant.measure();
        let (i, v, i_g, v_s) = (
            clarke(m.i_abc_a),
            clarke(m.v_abc_v),
            clarke(m.i_g_abc_a),
            clarke(m.v_g_abc_v),
        );
        let (l, r) = (filter.l_f_h + grid.l_g_h, filter.r_f_ohm + grid.r_g_ohm);
        for ax in 0..2 {
            let di_dt = (e_next[ax] - v_s[ax] - r * i[ax]) / l;
            // KVL from the converter side and from the grid side.
            let v_conv = e_next[ax] - filter.r_f_ohm * i[ax] - filter.l_f_h * di_dt;
            let v_grid = v_s[ax] + grid.r_g_ohm * i[ax] + grid.l_g_h * di_dt;
            assert!(
                (v[ax] - v_conv).abs() < 1e-9 * v_s.norm(),
                "{} {}",
                v[ax],
                v_conv
            );
            assert!(
                (v[ax] - v_grid).abs() < 1e-9 * v_s.norm(),
                "{} {}",
                v[ax],
                v_grid
            );
            assert_eq!(i[ax], i_g[ax]);
        }
    }

    /// Complex phasor of the state for an input rotating at `omega`: the
    /// state at time `t` is `x = Re(z) w_alpha(t) + Im(z) w_beta(t)`.
    fn respond(z: &SMatrix<Complex64, N_STATES, 2>, col: usize, w: Vector2<f64>) -> NetworkState {
        NetworkState::from_fn(|r, _| z[(r, col)].re * w[0] + z[(r, col)].im * w[1])
    }

    fn energy_norm(x: &NetworkState, filter: &FilterParams, grid: &GridParams) -> f64 {
        let w = if grid.c_g_f > 0.0 {
            [filter.l_f_h, grid.c_g_f, grid.l_g_h]
        } else {
            [filter.l_f_h + grid.l_g_h, 0.0, 0.0]
        };
        (0..N_STATES)
            .map(|r| w[r / 2] * x[r] * x[r])
            .sum::<f64>()
            .sqrt()
    }

    #[test]
    fn steady_state_is_a_periodic_orbit_of_the_continuous_network() {
        // Independent of the discretisation: fine RK4 of the continuous ODE
        // with the continuous sinusoidal e, over one fundamental period.
        for c_g_f in [TABLE_I_C_G_F, 0.0] {
            let (filter, grid) = (table_i_filter(), table_i_grid(c_g_f));
            let mut plant = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
            for _ in 0..123 {
                plant.step([0.0; 3]);
            }
            let t0 = plant.time_s();
            let e_phasor = plant.source_phasor_ab() * Complex64::from_polar(1.08, 0.35);
            plant.set_steady_state(e_phasor).unwrap();
            let x0 = network(&plant);
            let w = TAU * grid.f_hz;
            let e = |t: f64| ab(e_phasor * Complex64::from_polar(1.0, w * t));
            let v_s = source_of(&grid);
            // One period of 20 ms in 10 us RK4 steps.
            let traj = rk4(
                plant.model(),
                x0,
                0.02,
                1,
                2000,
                |_, t| e(t0 + t),
                |t| v_s(t0 + t),
            );
            let err = relative_errors(&traj[1..], &[x0]);
            assert!(err[0] < 1e-6 && err[2] < 1e-6, "C_g = {c_g_f}: {err:?}");
            if c_g_f > 0.0 {
                assert!(err[1] < 1e-6, "{err:?}");
            }
        }
    }

    #[test]
    fn steady_state_survives_a_fundamental_matched_zoh_input_within_the_aliasing_bound() {
        // Applying e_k = E^ exp(j omega t_k) with E^ = E exp(j omega T/2)/sinc(omega T/2)
        // makes the staircase's fundamental exactly E exp(j omega t); its images are
        // E omega/Omega_m exp(j Omega_m t), Omega_m = omega + m omega_s. Sampled, they alias
        // onto omega, so the discrete periodic steady state is
        //   x_d(t_k) = x_c(t_k) + sum_{m != 0} H(j Omega_m) E omega/Omega_m exp(j omega t_k),
        // computed here from the continuous model only. The deviation from x_c is the
        // constant aliasing offset plus the decaying response to the initial mismatch,
        // which the passive network cannot amplify in the energy norm:
        //   ||x_k - x_c(t_k)||_W <= ||x_d - x_c||_W(t_0) + ||x_d - x_c||_W(t_k).
        for c_g_f in [TABLE_I_C_G_F, 0.0] {
            let (filter, grid) = (table_i_filter(), table_i_grid(c_g_f));
            let ts = TABLE_I_TS_S;
            let mut plant = Plant::new(filter, grid, ts).unwrap();
            let e_phasor = plant.source_phasor_ab() * Complex64::from_polar(1.1, 0.2);
            plant.set_steady_state(e_phasor).unwrap();
            let model = *plant.model();
            let w = TAU * grid.f_hz;
            let w_s = TAU / ts;
            let half = w * ts / 2.0;
            let e_hat = e_phasor * Complex64::from_polar(half / half.sin(), half);
            let gain_c = phasor_gains(&model, w).unwrap();
            // Images |m| <= 20 000; the i_f terms fall as 1/m^2, so the tail left
            // off is ~1e-4 of the first image.
            let (mut alias_cos, mut alias_sin) = (NetworkState::zeros(), NetworkState::zeros());
            for m in (1..=20_000i32).flat_map(|m| [m, -m]) {
                let big_w = w + m as f64 * w_s;
                let g = phasor_gains(&model, big_w).unwrap();
                let c = e_phasor * (w / big_w);
                alias_cos += respond(&g, 0, ab(c));
                alias_sin += respond(&g, 0, ab(c * Complex64::i()));
            }
            let aliasing = |t: f64| alias_cos * (w * t).cos() + alias_sin * (w * t).sin();
            let v_s = source_of(&grid);
            let continuous = |t: f64| {
                respond(&gain_c, 0, ab(e_phasor * Complex64::from_polar(1.0, w * t)))
                    + respond(&gain_c, 1, v_s(t))
            };
            let scale = energy_norm(&continuous(0.0), &filter, &grid);
            let offset_0 = energy_norm(&aliasing(0.0), &filter, &grid);
            assert!(
                offset_0 < 1e-2 * scale,
                "ZOH aliasing offset {offset_0} vs {scale}"
            );
            let n = 8000; // 2 s: the slowest network mode has decayed by > 1e-6.
            let mut worst_ratio = 0.0f64;
            for k in 0..n {
                let t = k as f64 * ts;
                let x = network(&plant);
                let offset_k = energy_norm(&aliasing(t), &filter, &grid);
                let dev = energy_norm(&(x - continuous(t)), &filter, &grid);
                worst_ratio = worst_ratio.max(dev / (offset_0 + offset_k));
                let e_k = e_hat * Complex64::from_polar(1.0, w * t);
                plant.step(abc(ab(e_k)));
            }
            // The truncated image sum underestimates the offsets by ~1e-4 of themselves.
            assert!(
                worst_ratio <= 1.0 + 1e-3,
                "C_g = {c_g_f}: bound exceeded {worst_ratio}"
            );
            // And it settles exactly on the aliased phasor sum.
            let t = n as f64 * ts;
            let x_d = continuous(t) + aliasing(t);
            let err = energy_norm(&(network(&plant) - x_d), &filter, &grid);
            assert!(err < 1e-6 * scale, "C_g = {c_g_f}: {err} vs {scale}");
        }
    }

    #[test]
    fn phase_jump_keeps_amplitude_and_currents() {
        let (filter, grid) = (lab_filter(), lab_grid());
        let mut plant = Plant::new(filter, grid, LAB_TS_S).unwrap();
        plant
            .set_steady_state(plant.source_phasor_ab() * Complex64::from_polar(1.05, 0.05))
            .unwrap();
        for _ in 0..100 {
            plant.step([0.0; 3]);
        }
        let before = plant.true_state();
        let theta_0 = plant.source_angle_rad();
        plant.jump_source_phase(0.5).unwrap();
        let after = plant.true_state();
        let (vb, va) = (clarke(before.v_g_abc_v), clarke(after.v_g_abc_v));
        assert!((va.norm() - vb.norm()).abs() < 1e-12 * vb.norm());
        assert!((wrap_angle(plant.source_angle_rad() - theta_0 - 0.5)).abs() < 1e-12);
        assert_eq!(before.i_abc_a, after.i_abc_a);
        assert_eq!(before.i_g_abc_a, after.i_g_abc_a);
        assert_eq!(before.v_abc_v, after.v_abc_v);
        // The oscillator keeps amplitude and frequency afterwards.
        let n = 100_000;
        for _ in 0..n {
            plant.step([0.0; 3]);
        }
        let v = clarke(plant.true_state().v_g_abc_v);
        assert!((v.norm() - vb.norm()).abs() < 1e-10 * vb.norm());
        let expected = theta_0 + 0.5 + TAU * grid.f_hz * n as f64 * LAB_TS_S;
        assert!(wrap_angle(plant.source_angle_rad() - expected).abs() < 1e-9);
        // grid().phase_rad still describes the source.
        let g = plant.grid();
        assert!(
            wrap_angle(TAU * g.f_hz * plant.time_s() + g.phase_rad - plant.source_angle_rad())
                .abs()
                < 1e-9
        );
    }

    #[test]
    fn currents_decay_without_sources() {
        // Passivity: with e = 0 and the source off the stored energy
        // (1/2) L_f i_f^2 + (1/2) C_g v^2 + (1/2) L_g i_g^2 never grows and dies out.
        for (filter, grid, ts) in [
            (table_i_filter(), table_i_grid(TABLE_I_C_G_F), TABLE_I_TS_S),
            (table_i_filter(), table_i_grid(0.0), TABLE_I_TS_S),
            (lab_filter(), lab_grid(), LAB_TS_S),
        ] {
            let mut plant = Plant::new(filter, grid, ts).unwrap();
            plant
                .set_steady_state(plant.source_phasor_ab() * Complex64::from_polar(1.2, 0.3))
                .unwrap();
            plant.set_source_amplitude(0.0).unwrap();
            let w0 = energy_norm(&network(&plant), &filter, &grid);
            let mut w_prev = w0;
            for _ in 0..(3.0 / ts) as usize {
                plant.step([0.0; 3]);
                let w = energy_norm(&network(&plant), &filter, &grid);
                assert!(w <= w_prev * (1.0 + 1e-12), "energy grew: {w} > {w_prev}");
                w_prev = w;
            }
            assert!(w_prev < 1e-6 * w0, "energy did not decay: {w_prev} of {w0}");
        }
    }

    #[test]
    fn frequency_ramp_is_phase_continuous_and_matches_a_chirp_source() {
        let (filter, grid, ts) = (table_i_filter(), table_i_grid(TABLE_I_C_G_F), TABLE_I_TS_S);
        let mut plant = Plant::new(filter, grid, ts).unwrap();
        let e = arbitrary_e(PEAK_PER_LL_RMS * grid.v_ll_rms_v);
        let (rocof, n_ramp, n) = (-2.5, 600, 800);
        let mut got = vec![network(&plant)];
        for k in 0..n {
            if k == 100 {
                plant
                    .start_frequency_ramp(rocof, n_ramp as f64 * ts)
                    .unwrap();
            }
            plant.step(abc(e(k as f64 * ts)));
            got.push(network(&plant));
        }
        assert!(plant.ramp.is_none());
        let f_end = grid.f_hz + rocof * n_ramp as f64 * ts;
        assert!((plant.grid().f_hz - f_end).abs() < 1e-12);
        // theta(t) of the chirp: 50 Hz until t_1, then f_0 + rocof (t - t_1) until t_2.
        let (t1, t2) = (100.0 * ts, (100 + n_ramp) as f64 * ts);
        let theta = move |t: f64| {
            let (tr, ta) = (t.clamp(t1, t2) - t1, (t - t2).max(0.0));
            grid.phase_rad
                + TAU
                    * (grid.f_hz * t.min(t1) + grid.f_hz * tr + 0.5 * rocof * tr * tr + f_end * ta)
        };
        let expected_angle = theta(n as f64 * ts);
        assert!(wrap_angle(plant.source_angle_rad() - expected_angle).abs() < 1e-9);
        let g = plant.grid();
        assert!(
            wrap_angle(TAU * g.f_hz * plant.time_s() + g.phase_rad - expected_angle).abs() < 1e-9
        );
        let v_peak = PEAK_PER_LL_RMS * grid.v_ll_rms_v;
        let model = continuous_model(&filter, &grid).unwrap();
        let want = rk4(
            &model,
            NetworkState::zeros(),
            ts,
            n,
            32,
            |k, _| e(k as f64 * ts),
            |t| Vector2::new(v_peak * theta(t).cos(), v_peak * theta(t).sin()),
        );
        let err = relative_errors(&got, &want);
        assert!(err.iter().all(|&e| e < 1e-6), "relative errors {err:?}");
    }

    #[test]
    fn frequency_change_is_phase_continuous() {
        let mut plant = Plant::new(lab_filter(), lab_grid(), LAB_TS_S).unwrap();
        for _ in 0..333 {
            plant.step([10.0, -5.0, -5.0]);
        }
        let theta = plant.source_angle_rad();
        let before = plant.true_state();
        plant.set_source_frequency(49.5).unwrap();
        assert_eq!(plant.source_angle_rad(), theta);
        assert_eq!(plant.true_state(), before);
        plant.step([10.0, -5.0, -5.0]);
        let advance = wrap_angle(plant.source_angle_rad() - theta);
        assert!((advance - TAU * 49.5 * LAB_TS_S).abs() < 1e-12);
        // The new coefficients equal those of a plant built at 49.5 Hz.
        let fresh = Plant::new(
            lab_filter(),
            GridParams {
                f_hz: 49.5,
                ..lab_grid()
            },
            LAB_TS_S,
        )
        .unwrap();
        assert!((plant.coeffs.m - fresh.coeffs.m).abs().max() < 1e-15);
    }

    #[test]
    fn impedance_change_keeps_inductor_currents_and_pcc_voltage() {
        let filter = table_i_filter();
        let mut plant = Plant::new(filter, table_i_grid(TABLE_I_C_G_F), TABLE_I_TS_S).unwrap();
        let e = arbitrary_e(PEAK_PER_LL_RMS * 400e3);
        let mut k = 0;
        let mut run = |p: &mut Plant, n: usize| {
            for _ in 0..n {
                p.step(abc(e(k as f64 * TABLE_I_TS_S)));
                k += 1;
            }
        };
        run(&mut plant, 77);

        // Capacitor stays: the whole state is kept.
        let x = network(&plant);
        plant.set_grid_impedance(0.2, 3.0, 5e-6).unwrap();
        assert_eq!(network(&plant), x);
        let fresh = Plant::new(
            filter,
            GridParams {
                l_g_h: 0.2,
                r_g_ohm: 3.0,
                c_g_f: 5e-6,
                ..table_i_grid(0.0)
            },
            TABLE_I_TS_S,
        )
        .unwrap();
        assert_eq!(plant.coeffs.m, fresh.coeffs.m);
        run(&mut plant, 50);

        // Capacitor removed: flux linkage L_f i_f + L_g i_g is conserved.
        let x = network(&plant);
        plant.set_grid_impedance(0.3, 4.0, 0.0).unwrap();
        let y = network(&plant);
        for ax in 0..2 {
            let flux = filter.l_f_h * x[IDX_I_F + ax] + 0.3 * x[IDX_I_G + ax];
            assert!((flux - (filter.l_f_h + 0.3) * y[IDX_I_F + ax]).abs() < 1e-12 * flux.abs());
            assert_eq!(y[IDX_I_G + ax], y[IDX_I_F + ax]);
            assert_eq!(y[IDX_V + ax], 0.0);
        }
        run(&mut plant, 50);
        let y = network(&plant);
        assert_eq!(y.fixed_rows::<2>(IDX_I_F), y.fixed_rows::<2>(IDX_I_G));

        // Capacitor added: precharged to the PCC voltage just before.
        let before = plant.true_state();
        plant.set_grid_impedance(0.282, 4.44, 3.5e-6).unwrap();
        let after = plant.true_state();
        for p in 0..3 {
            assert!((after.v_abc_v[p] - before.v_abc_v[p]).abs() < 1e-9 * 4e5);
        }
        assert_eq!(after.i_abc_a, before.i_abc_a);
        assert_eq!(after.i_g_abc_a, before.i_g_abc_a);
    }

    #[test]
    fn source_amplitude_change_keeps_angle_and_scales_voltage() {
        let mut plant = Plant::new(lab_filter(), lab_grid(), LAB_TS_S).unwrap();
        for _ in 0..10 {
            plant.step([0.0; 3]);
        }
        let theta = plant.source_angle_rad();
        plant.set_source_amplitude(0.0).unwrap();
        assert_eq!(plant.true_state().v_g_abc_v, [0.0; 3]);
        for _ in 0..10 {
            plant.step([0.0; 3]);
        }
        plant.set_source_amplitude(90.0).unwrap();
        let v = clarke(plant.true_state().v_g_abc_v);
        assert!((v.norm() - 90.0 * PEAK_PER_LL_RMS).abs() < 1e-12);
        let advance = wrap_angle(plant.source_angle_rad() - theta);
        assert!((advance - TAU * 50.0 * 10.0 * LAB_TS_S).abs() < 1e-12);
        let fresh = Plant::new(
            lab_filter(),
            GridParams {
                v_ll_rms_v: 90.0,
                ..lab_grid()
            },
            LAB_TS_S,
        )
        .unwrap();
        assert!((plant.coeffs.m - fresh.coeffs.m).abs().max() < 1e-15);
    }

    #[test]
    fn sensor_errors_reach_measurements_only() {
        let s = SensorModel {
            gain_i: [1.01, 0.99, 1.0],
            gain_v: [1.0, 1.02, 0.97],
            offset_i_a: [0.1, 0.0, -0.2],
            offset_v_v: [0.5, -0.5, 0.0],
            ..SensorModel::default()
        };
        let mut ideal = Plant::new(lab_filter(), lab_grid(), LAB_TS_S).unwrap();
        let mut plant = ideal.clone();
        plant.set_sensor_model(s).unwrap();
        for _ in 0..500 {
            ideal.step([60.0, -10.0, -50.0]);
            plant.step([60.0, -10.0, -50.0]);
        }
        let truth = plant.true_state();
        assert_eq!(truth, ideal.measure());
        let m = plant.measure();
        for p in 0..3 {
            assert_eq!(
                m.i_abc_a[p],
                s.gain_i[p] * truth.i_abc_a[p] + s.offset_i_a[p]
            );
            assert_eq!(
                m.v_abc_v[p],
                s.gain_v[p] * truth.v_abc_v[p] + s.offset_v_v[p]
            );
        }
        assert_eq!(m.i_g_abc_a, truth.i_g_abc_a);
        assert_eq!(m.v_g_abc_v, truth.v_g_abc_v);
    }

    #[test]
    fn seeded_noise_is_reproducible_and_has_the_set_deviation() {
        let s = SensorModel {
            noise_i_a: 0.05,
            noise_v_v: 0.3,
            seed: 42,
            ..SensorModel::default()
        };
        let mut a = Plant::new(lab_filter(), lab_grid(), LAB_TS_S).unwrap();
        let mut b = a.clone();
        let mut c = a.clone();
        a.set_sensor_model(s).unwrap();
        b.set_sensor_model(s).unwrap();
        c.set_sensor_model(SensorModel { seed: 43, ..s }).unwrap();
        let truth = a.true_state();
        let n = 20_000;
        let (mut sum_i2, mut sum_v2) = (0.0, 0.0);
        for _ in 0..n {
            let (ma, mb) = (a.measure(), b.measure());
            assert_eq!(ma, mb);
            assert_ne!(ma, c.measure());
            sum_i2 += (ma.i_abc_a[1] - truth.i_abc_a[1]).powi(2);
            sum_v2 += (ma.v_abc_v[2] - truth.v_abc_v[2]).powi(2);
        }
        assert_eq!(a.true_state(), truth);
        let (std_i, std_v) = ((sum_i2 / n as f64).sqrt(), (sum_v2 / n as f64).sqrt());
        // 3 % is about six standard errors of a 20 000-sample estimate.
        assert!((std_i / 0.05 - 1.0).abs() < 0.03, "{std_i}");
        assert!((std_v / 0.3 - 1.0).abs() < 0.03, "{std_v}");
    }

    #[test]
    fn invalid_parameters_are_named_in_the_error() {
        let (f, g, ts) = (lab_filter(), lab_grid(), LAB_TS_S);
        let cases: [(Result<Plant, PlantError>, PlantError); 9] = [
            (
                Plant::new(FilterParams { l_f_h: 0.0, ..f }, g, ts),
                PlantError::NonPositiveInductance {
                    name: "l_f_h",
                    value_h: 0.0,
                },
            ),
            (
                Plant::new(FilterParams { r_f_ohm: -1.0, ..f }, g, ts),
                PlantError::NegativeResistance {
                    name: "r_f_ohm",
                    value_ohm: -1.0,
                },
            ),
            (
                Plant::new(f, GridParams { l_g_h: -1e-3, ..g }, ts),
                PlantError::NonPositiveInductance {
                    name: "l_g_h",
                    value_h: -1e-3,
                },
            ),
            (
                Plant::new(f, GridParams { r_g_ohm: -0.1, ..g }, ts),
                PlantError::NegativeResistance {
                    name: "r_g_ohm",
                    value_ohm: -0.1,
                },
            ),
            (
                Plant::new(f, GridParams { c_g_f: -1e-6, ..g }, ts),
                PlantError::NegativeCapacitance {
                    name: "c_g_f",
                    value_f: -1e-6,
                },
            ),
            (
                Plant::new(f, GridParams { f_hz: 0.0, ..g }, ts),
                PlantError::NonPositiveFrequency {
                    name: "f_hz",
                    f_hz: 0.0,
                },
            ),
            (
                Plant::new(
                    f,
                    GridParams {
                        v_ll_rms_v: -1.0,
                        ..g
                    },
                    ts,
                ),
                PlantError::NegativeAmplitude { v_ll_rms_v: -1.0 },
            ),
            (
                Plant::new(f, g, 0.0),
                PlantError::NonPositiveSamplePeriod { ts_s: 0.0 },
            ),
            (
                Plant::new(f, g, f64::INFINITY),
                PlantError::NonFinite {
                    name: "ts_s",
                    value: f64::INFINITY,
                },
            ),
        ];
        for (got, want) in cases {
            assert_eq!(got.unwrap_err(), want);
        }
        let nan = Plant::new(
            FilterParams {
                l_f_h: f64::NAN,
                ..f
            },
            g,
            ts,
        )
        .unwrap_err();
        assert!(matches!(nan, PlantError::NonFinite { name: "l_f_h", .. }));
        assert!(nan.to_string().contains("l_f_h"));

        let mut p = Plant::new(f, g, ts).unwrap();
        assert!(matches!(
            p.set_grid_impedance(0.0, 0.1, 0.0),
            Err(PlantError::NonPositiveInductance { name: "l_g_h", .. })
        ));
        assert!(matches!(
            p.start_frequency_ramp(-10.0, 6.0),
            Err(PlantError::NonPositiveFrequency { .. })
        ));
        assert!(matches!(
            p.start_frequency_ramp(1.0, -1.0),
            Err(PlantError::NegativeDuration { .. })
        ));
        assert!(matches!(
            p.set_sensor_model(SensorModel {
                noise_v_v: -1.0,
                ..SensorModel::default()
            }),
            Err(PlantError::NegativeNoise {
                name: "noise_v_v",
                ..
            })
        ));
        assert!(matches!(
            p.jump_source_phase(f64::NAN),
            Err(PlantError::NonFinite {
                name: "delta_rad",
                ..
            })
        ));
        // A rejected event leaves the plant untouched.
        assert_eq!(
            p.grid(),
            &GridParams {
                phase_rad: wrap_angle(g.phase_rad),
                ..g
            }
        );
    }

    #[test]
    fn lossless_resonance_at_the_source_frequency_has_no_steady_state() {
        // Undamped L_f-C_g-L_g network tuned to 50 Hz seen from both sources.
        let filter = FilterParams {
            l_f_h: 0.1,
            r_f_ohm: 0.0,
        };
        let l_g = 0.1;
        let l_par = filter.l_f_h * l_g / (filter.l_f_h + l_g);
        let c = 1.0 / ((TAU * 50.0).powi(2) * l_par);
        let grid = GridParams {
            l_g_h: l_g,
            r_g_ohm: 0.0,
            c_g_f: c,
            ..lab_grid()
        };
        let mut plant = Plant::new(filter, grid, LAB_TS_S).unwrap();
        match plant.set_steady_state(Complex64::new(50.0, 0.0)) {
            Err(PlantError::NoSteadyState { .. }) => {}
            // Rounding may leave a tiny pivot: then the response is enormous.
            Ok(()) => assert!(network(&plant).amax() > 1e9),
            Err(e) => panic!("unexpected {e}"),
        }
    }

    #[test]
    fn source_perturbation_is_exact_for_the_continuous_sinusoids() {
        // A dq-frame 110 Hz perturbation of the source (the pair 50 +- 110 Hz
        // in alpha-beta) plus a third component, against fine RK4 of the
        // continuous network driven by the continuous sinusoids; with and
        // without the PCC capacitor, and across an impedance change.
        for c_g_f in [TABLE_I_C_G_F, 0.0] {
            let (filter, grid) = (table_i_filter(), table_i_grid(c_g_f));
            let ts = TABLE_I_TS_S;
            let mut plant = Plant::new(filter, grid, ts).unwrap();
            let e = arbitrary_e(PEAK_PER_LL_RMS * grid.v_ll_rms_v);
            for k in 0..40 {
                plant.step(abc(e(k as f64 * ts)));
            }
            let t0 = plant.time_s();
            let comps = [
                RotatingComponent {
                    omega_rad_s: TAU * (50.0 + 110.0),
                    phasor_ab_v: Complex64::from_polar(3e3, 0.3),
                },
                RotatingComponent {
                    omega_rad_s: TAU * (50.0 - 110.0),
                    phasor_ab_v: Complex64::from_polar(3e3, 0.3),
                },
                RotatingComponent {
                    omega_rad_s: -TAU * 700.0,
                    phasor_ab_v: Complex64::from_polar(1e3, -1.0),
                },
            ];
            plant.set_source_perturbation(&comps).unwrap();
            let x0 = network(&plant);
            let v_p = |t: f64| {
                let z: Complex64 = comps
                    .iter()
                    .map(|c| c.phasor_ab_v * Complex64::from_polar(1.0, c.omega_rad_s * (t - t0)))
                    .sum();
                ab(z)
            };
            let m = plant.true_state();
            assert!((clarke(m.v_g_abc_v) - source_of(&grid)(t0) - v_p(t0)).norm() < 1e-6);
            let n = 400;
            let mut got = vec![x0];
            for k in 0..n {
                plant.step(abc(e(t0 + k as f64 * ts)));
                got.push(network(&plant));
            }
            let src = source_of(&grid);
            let want = rk4(
                plant.model(),
                x0,
                ts,
                n,
                32,
                |k, _| e(t0 + k as f64 * ts),
                |t| src(t0 + t) + v_p(t0 + t),
            );
            let err = relative_errors(&got, &want);
            assert!(err[0] < 1e-6 && err[2] < 1e-6, "C_g = {c_g_f}: {err:?}");
            if c_g_f > 0.0 {
                assert!(err[1] < 1e-6, "{err:?}");
            }
            // Kept across an impedance change (the same network here).
            plant
                .set_grid_impedance(grid.l_g_h, grid.r_g_ohm, c_g_f)
                .unwrap();
            assert!(plant.has_source_perturbation());
            let before = plant.source_perturbation_ab_v();
            plant.clear_source_perturbation();
            assert_eq!(plant.source_perturbation_ab_v(), Vector2::zeros());
            assert!(before.norm() > 0.0);
        }
    }

    #[test]
    fn network_state_round_trips_and_leaves_the_step_unchanged() {
        let (filter, grid) = (table_i_filter(), table_i_grid(TABLE_I_C_G_F));
        let mut a = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
        let e = arbitrary_e(PEAK_PER_LL_RMS * grid.v_ll_rms_v);
        for k in 0..50 {
            a.step(abc(e(k as f64 * TABLE_I_TS_S)));
        }
        let mut b = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
        for _ in 0..50 {
            b.step([0.0; 3]);
        }
        b.set_network_state(&a.network_state());
        assert_eq!(
            a.held_converter_voltage_ab(),
            clarke(abc(e(49.0 * TABLE_I_TS_S)))
        );
        a.step(abc(e(0.0)));
        b.step(abc(e(0.0)));
        assert_eq!(a.network_state(), b.network_state());
    }

    #[test]
    fn time_counts_control_periods() {
        let mut plant = Plant::new(lab_filter(), lab_grid(), LAB_TS_S).unwrap();
        for _ in 0..50_000 {
            plant.step([0.0; 3]);
        }
        assert_eq!(plant.time_s(), 50_000.0 * LAB_TS_S);
        assert_eq!(plant.ts_s(), LAB_TS_S);
    }

    #[test]
    fn clarke_round_trips_and_drops_the_zero_sequence() {
        let abc_in = [3.0, -1.0, -2.0];
        let back = inverse_clarke(clarke(abc_in));
        assert!(back.iter().zip(abc_in).all(|(x, y)| (x - y).abs() < 1e-15));
        let with_zero = clarke([3.0 + 7.0, -1.0 + 7.0, -2.0 + 7.0]);
        assert!((with_zero - clarke(abc_in)).norm() < 1e-14);
        // Amplitude invariance: a balanced set of peak 1 maps to |alpha-beta| = 1.
        let th = 0.7f64;
        let bal = [th.cos(), (th - TAU / 3.0).cos(), (th + TAU / 3.0).cos()];
        let v = clarke(bal);
        assert!((v[0] - th.cos()).abs() < 1e-15 && (v[1] - th.sin()).abs() < 1e-15);
    }

    #[test]
    fn expm_matches_closed_forms_and_nalgebra() {
        // Rotation generator, with and without scaling and squaring.
        for angle in [0.3, 40.0] {
            let j = SMatrix::<f64, 2, 2>::new(0.0, -angle, angle, 0.0);
            let got = expm(&j).unwrap();
            assert!((got - rotation(angle)).abs().max() < 1e-13 * angle.max(1.0));
        }
        // Nilpotent: e^N = I + N + N^2/2.
        let n = SMatrix::<f64, 3, 3>::new(0.0, 2.0, -1.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0);
        let want = SMatrix::<f64, 3, 3>::identity() + n + n * n * 0.5;
        assert!((expm(&n).unwrap() - want).abs().max() < 1e-14);
        // Stiff diagonal.
        let d = SMatrix::<f64, 2, 2>::new(-50.0, 0.0, 0.0, 3.0);
        let ed = expm(&d).unwrap();
        assert!((ed[(0, 0)] / (-50f64).exp() - 1.0).abs() < 1e-12);
        assert!((ed[(1, 1)] / 3f64.exp() - 1.0).abs() < 1e-13);
        // The augmented network matrix of Table I against nalgebra's expm.
        let model = continuous_model(&table_i_filter(), &table_i_grid(TABLE_I_C_G_F)).unwrap();
        let mut f = SMatrix::<f64, N_Z, N_Z>::zeros();
        f.fixed_view_mut::<N_STATES, N_STATES>(0, 0)
            .copy_from(&(model.a * TABLE_I_TS_S));
        f.fixed_view_mut::<N_STATES, 2>(0, N_STATES)
            .copy_from(&(model.b_e * TABLE_I_TS_S));
        // Normwise: entries far below the norm (Gamma ~ 3e-4 next to Phi ~ 70)
        // carry the absolute, not the relative, rounding error.
        let (mine, theirs) = (expm(&f).unwrap(), f.exp());
        let err = (mine - theirs).abs().max();
        assert!(err <= 1e-14 * theirs.abs().max(), "{err}");
        assert!(expm(&SMatrix::<f64, 2, 2>::new(f64::NAN, 0.0, 0.0, 0.0)).is_none());
    }
    // ---- Unbalanced source ------------------------------------------------

    /// The three source phase voltages written out per phase,
    /// `v_x = a_x cos(omega t + phase + angle_x)`, less their mean (a
    /// three-wire network has no zero sequence), then alpha-beta by the
    /// textbook formula: independent of the plant's sequence split.
    fn abc_source(
        grid: &GridParams,
        v_peak_abc: [f64; 3],
        angle_abc: [f64; 3],
    ) -> impl Fn(f64) -> Vector2<f64> {
        let (w, ph) = (TAU * grid.f_hz, grid.phase_rad);
        move |t| {
            let v: [f64; 3] =
                core::array::from_fn(|x| v_peak_abc[x] * (w * t + ph + angle_abc[x]).cos());
            let mean = (v[0] + v[1] + v[2]) / 3.0;
            let (a, b, c) = (v[0] - mean, v[1] - mean, v[2] - mean);
            Vector2::new(a, (b - c) / 3f64.sqrt())
        }
    }

    /// The two faults of the ride-through suite, per unit of the peak
    /// phase voltage: phase a to ground, and b to c.
    fn faults(v_peak: f64) -> [([f64; 3], [f64; 3]); 2] {
        let balanced = [0.0, -TAU / 3.0, TAU / 3.0];
        [
            ([0.0, v_peak, v_peak], balanced),
            ([v_peak, 0.5 * v_peak, 0.5 * v_peak], [0.0, PI, PI]),
        ]
    }

    #[test]
    fn unbalanced_source_voltages_are_the_phase_cosines_without_zero_sequence() {
        let grid = table_i_grid(TABLE_I_C_G_F);
        let v_peak = PEAK_PER_LL_RMS * grid.v_ll_rms_v;
        for (amp, ang) in faults(v_peak) {
            let mut plant = Plant::new(table_i_filter(), grid, TABLE_I_TS_S).unwrap();
            plant.set_source_phases(amp, ang).unwrap();
            let want = abc_source(&grid, amp, ang);
            for k in 0..200 {
                let got = plant.true_state().v_g_abc_v;
                let w = abc(want(k as f64 * TABLE_I_TS_S));
                for x in 0..3 {
                    assert!(
                        (got[x] - w[x]).abs() < 1e-9 * v_peak,
                        "k {k} phase {x}: {got:?} vs {w:?}"
                    );
                }
                plant.step([0.0; 3]);
            }
            // A balanced amplitude ends the fault.
            plant.set_source_amplitude(grid.v_ll_rms_v).unwrap();
            assert!(plant.source_is_balanced());
        }
    }

    #[test]
    fn unbalanced_source_phase_jump_and_frequency_step_move_all_three_phases() {
        let grid = table_i_grid(TABLE_I_C_G_F);
        let v_peak = PEAK_PER_LL_RMS * grid.v_ll_rms_v;
        let (amp, ang) = faults(v_peak)[1];
        let mut plant = Plant::new(table_i_filter(), grid, TABLE_I_TS_S).unwrap();
        plant.set_source_phases(amp, ang).unwrap();
        plant.jump_source_phase(0.7).unwrap();
        plant.set_source_frequency(51.0).unwrap();
        let (t0, th0) = (plant.time_s(), plant.source_angle_rad());
        for _ in 0..100 {
            plant.step([0.0; 3]);
        }
        let theta = th0 + TAU * 51.0 * (plant.time_s() - t0);
        let shifted = GridParams {
            f_hz: 51.0,
            phase_rad: theta - TAU * 51.0 * plant.time_s(),
            ..grid
        };
        let want = abc(abc_source(&shifted, amp, ang)(plant.time_s()));
        let got = plant.true_state().v_g_abc_v;
        for x in 0..3 {
            assert!(
                (got[x] - want[x]).abs() < 1e-9 * v_peak,
                "{got:?} vs {want:?}"
            );
        }
    }

    #[test]
    fn unbalanced_exact_step_matches_fine_rk4() {
        for c_g_f in [TABLE_I_C_G_F, 0.0] {
            let (filter, grid) = (table_i_filter(), table_i_grid(c_g_f));
            let v_peak = PEAK_PER_LL_RMS * grid.v_ll_rms_v;
            for (amp, ang) in faults(v_peak) {
                let n = 800;
                let mut plant = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
                plant.set_source_phases(amp, ang).unwrap();
                let e = arbitrary_e(v_peak);
                let mut got = vec![network(&plant)];
                for k in 0..n {
                    plant.step(abc(e(k as f64 * TABLE_I_TS_S)));
                    got.push(network(&plant));
                }
                let model = continuous_model(&filter, &grid).unwrap();
                let want = rk4(
                    &model,
                    NetworkState::zeros(),
                    TABLE_I_TS_S,
                    n,
                    32,
                    |k, _| e(k as f64 * TABLE_I_TS_S),
                    abc_source(&grid, amp, ang),
                );
                let err = relative_errors(&got, &want);
                assert!(
                    err.iter().all(|&e| e < 1e-6),
                    "C_g {c_g_f}: relative errors {err:?}"
                );
            }
        }
    }

    #[test]
    fn unbalanced_steady_state_is_the_per_phase_phasor_solution() {
        // Per phase, with the zero sequence removed from the source, the
        // network is one single-phase circuit: the PCC voltage is the
        // nodal solution V = (E/Z_f + V_s/Z_g) / (1/Z_f + 1/Z_g + j w C_g).
        for (filter, grid) in [
            (table_i_filter(), table_i_grid(TABLE_I_C_G_F)),
            (lab_filter(), lab_grid()),
        ] {
            let w = TAU * grid.f_hz;
            let v_peak = PEAK_PER_LL_RMS * grid.v_ll_rms_v;
            let z_f = Complex64::new(filter.r_f_ohm, w * filter.l_f_h);
            let z_g = Complex64::new(grid.r_g_ohm, w * grid.l_g_h);
            let y_c = Complex64::new(0.0, w * grid.c_g_f);
            for (amp, ang) in faults(v_peak) {
                let mut plant = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
                for _ in 0..37 {
                    plant.step([0.0; 3]);
                }
                plant.set_source_phases(amp, ang).unwrap();
                let e_ab = Complex64::from_polar(1.02 * v_peak, grid.phase_rad + 0.2);
                plant.set_steady_state(e_ab).unwrap();
                let t = plant.time_s();
                let v_s: [Complex64; 3] = core::array::from_fn(|x| {
                    Complex64::from_polar(amp[x], grid.phase_rad + ang[x])
                });
                let v0 = (v_s[0] + v_s[1] + v_s[2]) / 3.0;
                let got = plant.true_state().v_abc_v;
                for x in 0..3 {
                    let e_x = e_ab * Complex64::from_polar(1.0, -TAU * x as f64 / 3.0);
                    let v = (e_x / z_f + (v_s[x] - v0) / z_g) / (1.0 / z_f + 1.0 / z_g + y_c);
                    let want = (v * Complex64::from_polar(1.0, w * t)).re;
                    assert!(
                        (got[x] - want).abs() < 1e-9 * v_peak,
                        "phase {x}: {got:?}, want {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn unbalanced_source_is_refused_with_a_negative_or_non_finite_value() {
        let mut plant = Plant::new(table_i_filter(), table_i_grid(0.0), TABLE_I_TS_S).unwrap();
        assert!(plant.set_source_phases([1.0, -1.0, 1.0], [0.0; 3]).is_err());
        assert!(plant
            .set_source_phases([1.0, 1.0, 1.0], [0.0, f64::NAN, 0.0])
            .is_err());
        assert!(plant.source_is_balanced());
    }
}
