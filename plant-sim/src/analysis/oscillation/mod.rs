//! Dominant oscillation of a sampled segment: frequency, exponential growth
//! rate and amplitude, and a single-bin DFT.
//!
//! # Model and method
//!
//! After the operating point (mean and linear trend) is removed, every
//! channel of the segment is modelled as a sum of damped complex exponentials
//! sharing the same poles,
//!
//! ```text
//! x_c(t) = sum_i  c_{c,i} exp(s_i t),     s_i = growth_i + j 2 pi f_i   [1/s]
//! ```
//!
//! and the poles are estimated by a multi-channel matrix pencil in its
//! LS-ESPRIT form:
//!
//! 1. **Decimation** to about `oversampling * f_max_hz` (2.5 kHz for the
//!    default 1 kHz band): an integer factor `D`, after an anti-alias filter of
//!    three cascaded `D`-sample moving averages (a CIC-3 response,
//!    `sinc^3`, about -80 dB at the frequencies that alias onto 110 Hz).
//!    A linear filter leaves the poles of a mode unchanged, only scaling its
//!    residue by the filter's gain, which is divided out exactly afterwards.
//! 2. **Signal subspace**: the Gram matrix of the Hankel data matrices,
//!    `G[i][k] = sum_c sum_n x_c[n+i] conj(x_c[n+k])` (`p x p`, pencil length
//!    `p <= max_pencil_len`, at most a third of the samples), computed in
//!    `O(N p)` by the Hankel shift recursion, and its dominant eigenvectors
//!    `E`. Its eigenvalues are the squared singular values of the stacked
//!    Hankel matrix. The model order is the number of eigenvalues above
//!    `detection_ratio` times the *noise edge* (the largest eigenvalue noise
//!    alone would give: the median eigenvalue, times the spread of the
//!    decimated noise spectrum caused by the anti-alias filter, times the
//!    Marchenko-Pastur edge `(1 + sqrt(p / rows))^2` of a finite sample) and
//!    above `1e-13` of the largest one (rounding), capped at `max_modes`.
//! 3. **Poles**: the eigenvalues `z_i` of `Psi = E_up^+ E_down` (shift
//!    invariance of the subspace; `E_up`/`E_down` drop the last/first row),
//!    `s_i = ln(z_i) / ts_dec`.
//! 4. **Residues** by least squares on the decimated data (Vandermonde in
//!    `z_i`), and each mode's **energy** over the fitted window. The
//!    dominant oscillation is the most energetic mode with
//!    `f_min_hz <= |f| <= f_max_hz` (and at least one period in the
//!    window), provided it stands above the noise floor.
//!
//! # Saturation
//!
//! An oscillation that grows and then saturates (a current limit, a limit
//! cycle) is not a sum of exponentials: over the whole segment the fit would
//! report the saturated part, with a growth near zero. So the envelope of the
//! dominant component is measured by complex demodulation at its frequency
//! and a Hann-window average over about six periods (a band-pass around it).
//! If the envelope rose by more than 8x to a maximum that is not at the end
//! of the segment, the fit is repeated on the part before the envelope first
//! came within 4x of that maximum (still in the exponential regime), and the
//! result says which window was fitted. The same envelope gives an
//! independent growth estimate (`envelope_growth_per_s`): a least-squares
//! line through `ln(envelope)` weighted by the envelope squared, so samples
//! at the noise floor hardly count.
//!
//! The segment should hold one regime (one LTI system): give the part after
//! an event, not a record spanning the event.
//!
//! # No oscillation
//!
//! A constant (or ramp) signal, or one with nothing above its noise floor in
//! the band, gives `dominant_hz = 0`, `amplitude = 0` and
//! `growth_per_s = NO_OSCILLATION_GROWTH_PER_S`, a finite value (it survives
//! JSON) far below any decay a sampled signal can show. It counts as stable:
//! [`Oscillation::is_stable`] is `growth_per_s < 0`.

use nalgebra::{DMatrix, Schur, SymmetricEigen};
use num_complex::Complex64;
use std::f64::consts::PI;
use std::fmt;

mod fit;
use fit::*;

/// `growth_per_s` reported when no oscillation is found: `-1e9 1/s`.
pub const NO_OSCILLATION_GROWTH_PER_S: f64 = -1.0e9;

/// The dominant oscillation of a segment,
/// `x(t) ~ amplitude * exp(growth_per_s * t) * cos(2 pi dominant_hz t + phi)`
/// with `t` from the first sample.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Oscillation {
    /// Frequency of the dominant mode, Hz. Non-negative for real channels;
    /// signed for complex (dq) channels: positive when the vector
    /// `x_d + j x_q` rotates counter-clockwise. 0 when none is found.
    pub dominant_hz: f64,
    /// Exponential growth rate, 1/s: positive grows, negative decays;
    /// [`NO_OSCILLATION_GROWTH_PER_S`] when none is found.
    pub growth_per_s: f64,
    /// Amplitude at the first sample (`t = 0`) in the largest channel, in
    /// that channel's units: the cosine amplitude for real channels, the
    /// radius of the rotating vector for complex ones.
    pub amplitude: f64,
    /// Same, per channel, in each channel's units.
    pub channel_amplitudes: Vec<f64>,
    /// Growth rate from the slope of the demodulated envelope (a cross-check
    /// of `growth_per_s` by an independent method); `None` if too few
    /// envelope points.
    pub envelope_growth_per_s: Option<f64>,
    /// Time span (from the first sample) that the final fit used, s.
    pub fit_start_s: f64,
    pub fit_end_s: f64,
    /// Number of modes (signal-subspace dimension) of the final fit.
    pub model_order: usize,
}

impl Oscillation {
    /// `true` unless the estimator found no oscillation.
    pub fn is_detected(&self) -> bool {
        self.growth_per_s > NO_OSCILLATION_GROWTH_PER_S
    }

    /// `true` when the dominant oscillation decays, or there is none.
    pub fn is_stable(&self) -> bool {
        self.growth_per_s < 0.0
    }

    fn none(n_channels: usize, fit_end_s: f64) -> Self {
        Self {
            dominant_hz: 0.0,
            growth_per_s: NO_OSCILLATION_GROWTH_PER_S,
            amplitude: 0.0,
            channel_amplitudes: vec![0.0; n_channels],
            envelope_growth_per_s: None,
            fit_start_s: 0.0,
            fit_end_s,
            model_order: 0,
        }
    }
}

/// Tuning of [`estimate_oscillation`]; the defaults suit dq-frame signals of
/// a converter (oscillations from 1 Hz to 1 kHz).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OscillationOptions {
    /// Slowest frequency that counts as an oscillation, Hz (slower modes are
    /// trend). The fitted window must also hold one period.
    pub f_min_hz: f64,
    /// Fastest frequency of interest, Hz (clamped to the Nyquist frequency).
    pub f_max_hz: f64,
    /// Decimated sample rate over `f_max_hz` (at least 2).
    pub oversampling: f64,
    /// Largest pencil length `p` (Hankel columns); `p ts_dec` is the
    /// time span that separates close modes (256 at 2.5 kHz: 0.1 s).
    pub max_pencil_len: usize,
    /// Largest model order (modes; a real oscillation takes two).
    pub max_modes: usize,
    /// A mode must stand this factor (a power ratio) above the largest
    /// Gram eigenvalue noise alone would produce to count.
    pub detection_ratio: f64,
    /// Fit only the growing part of an oscillation that saturates.
    pub trim_saturation: bool,
    /// Scale each channel to unit RMS before the joint fit, so channels in
    /// different units (A, V) weigh the same. Otherwise they are used as
    /// given.
    pub normalise_channels: bool,
}

impl Default for OscillationOptions {
    fn default() -> Self {
        Self {
            f_min_hz: 1.0,
            f_max_hz: 1000.0,
            oversampling: 2.5,
            max_pencil_len: 256,
            max_modes: 24,
            detection_ratio: 3.0,
            trim_saturation: true,
            normalise_channels: true,
        }
    }
}

/// Why a segment could not be analysed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OscillationError {
    /// `ts_s` must be finite and positive.
    InvalidSamplePeriod { ts_s: f64 },
    /// At least one channel is needed.
    NoChannels,
    /// All channels must have the same length as channel 0.
    LengthMismatch {
        channel: usize,
        len: usize,
        expected: usize,
    },
    /// A sample is NaN or infinite.
    NonFinite { channel: usize, index: usize },
    /// Too few samples after decimation.
    TooShort { n_decimated: usize, needed: usize },
    /// `0 <= f_min_hz < f_max_hz` must hold, `oversampling >= 2`.
    InvalidOptions,
    /// The eigenvalue or least-squares solver failed (should not happen
    /// for finite data).
    SolverFailed,
}

impl fmt::Display for OscillationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::InvalidSamplePeriod { ts_s } => {
                write!(f, "sample period {ts_s} s is not positive")
            }
            Self::NoChannels => write!(f, "no channels given"),
            Self::LengthMismatch {
                channel,
                len,
                expected,
            } => write!(
                f,
                "channel {channel} has {len} samples, channel 0 has {expected}"
            ),
            Self::NonFinite { channel, index } => {
                write!(f, "channel {channel} sample {index} is not finite")
            }
            Self::TooShort {
                n_decimated,
                needed,
            } => write!(f, "{n_decimated} samples after decimation; need {needed}"),
            Self::InvalidOptions => write!(f, "invalid oscillation options"),
            Self::SolverFailed => write!(f, "eigenvalue or least-squares solver failed"),
        }
    }
}

impl std::error::Error for OscillationError {}

/// Dominant oscillation of one or more real channels sampled every `ts_s`
/// seconds (e.g. `&[&i_d, &i_q, &v_d, &v_q]`), fitted jointly: the channels
/// share the poles, each has its own residues. See the module doc.
///
/// ```
/// use plant_sim::analysis::oscillation::{estimate_oscillation, OscillationOptions};
/// let ts_s = 1.0 / 4000.0;
/// let x: Vec<f64> = (0..4000)
///     .map(|n| {
///         let t = n as f64 * ts_s;
///         10.0 + (-20.0 * t).exp() * (2.0 * std::f64::consts::PI * 110.0 * t).cos()
///     })
///     .collect();
/// let osc = estimate_oscillation(ts_s, &[&x], &OscillationOptions::default()).unwrap();
/// assert!((osc.dominant_hz - 110.0).abs() < 0.1);
/// assert!((osc.growth_per_s + 20.0).abs() < 0.1);
/// assert!((osc.amplitude - 1.0).abs() < 0.01);
/// ```
pub fn estimate_oscillation(
    ts_s: f64,
    channels: &[&[f64]],
    options: &OscillationOptions,
) -> Result<Oscillation, OscillationError> {
    validate(
        ts_s,
        channels
            .iter()
            .map(|c| (c.len(), c.iter().map(|&v| v.is_finite()))),
    )?;
    let data = channels
        .iter()
        .map(|c| c.iter().map(|&v| Complex64::new(v, 0.0)).collect())
        .collect();
    estimate(ts_s, data, true, options)
}

/// Dominant oscillation of one or more complex channels (`x_d + j x_q`),
/// where positive and negative frequencies are distinct modes: the result's
/// `dominant_hz` is signed. Otherwise as [`estimate_oscillation`].
pub fn estimate_oscillation_complex(
    ts_s: f64,
    channels: &[&[Complex64]],
    options: &OscillationOptions,
) -> Result<Oscillation, OscillationError> {
    validate(
        ts_s,
        channels.iter().map(|c| {
            (
                c.len(),
                c.iter().map(|v| v.re.is_finite() && v.im.is_finite()),
            )
        }),
    )?;
    let data = channels.iter().map(|c| c.to_vec()).collect();
    estimate(ts_s, data, false, options)
}

/// Single-frequency DFT of a real signal,
/// `X = (2/N) sum_n x[n] exp(-j 2 pi f_hz n ts_s)`.
///
/// Normalised so that `x = A cos(2 pi f_hz t + phi)` over an integer number
/// of periods gives `X = A exp(j phi)`. Empty input gives 0. The phase is
/// evaluated per sample (no recursive rotation), so long records keep full
/// accuracy.
///
/// ```
/// use plant_sim::analysis::oscillation::dft_bin;
/// let ts_s = 1.0 / 4000.0;
/// // 110 Hz over 0.1 s: 11 whole periods.
/// let x: Vec<f64> = (0..400)
///     .map(|n| 2.0 * (2.0 * std::f64::consts::PI * 110.0 * n as f64 * ts_s + 0.5).cos())
///     .collect();
/// let bin = dft_bin(&x, ts_s, 110.0);
/// assert!((bin.norm() - 2.0).abs() < 1e-12 && (bin.arg() - 0.5).abs() < 1e-12);
/// ```
pub fn dft_bin(x: &[f64], ts_s: f64, f_hz: f64) -> Complex64 {
    if x.is_empty() {
        return Complex64::new(0.0, 0.0);
    }
    dft_sum(x, ts_s, f_hz) * (2.0 / x.len() as f64)
}

/// Single-frequency DFT of a complex signal,
/// `X = (1/N) sum_n x[n] exp(-j 2 pi f_hz n ts_s)`.
///
/// `x = A exp(j (2 pi f_hz t + phi))` over an integer number of periods
/// gives `X = A exp(j phi)`; the same signal gives 0 at `-f_hz`, so for dq
/// signals the sign of `f_hz` selects the rotation sense. Empty input gives
/// 0.
///
/// ```
/// use num_complex::Complex64;
/// use plant_sim::analysis::oscillation::dft_bin_complex;
/// let ts_s = 1.0 / 4000.0;
/// let x: Vec<Complex64> = (0..400)
///     .map(|n| Complex64::from_polar(1.0, 2.0 * std::f64::consts::PI * 110.0 * n as f64 * ts_s))
///     .collect();
/// assert!((dft_bin_complex(&x, ts_s, 110.0).norm() - 1.0).abs() < 1e-12);
/// assert!(dft_bin_complex(&x, ts_s, -110.0).norm() < 1e-12);
/// ```
pub fn dft_bin_complex(x: &[Complex64], ts_s: f64, f_hz: f64) -> Complex64 {
    if x.is_empty() {
        return Complex64::new(0.0, 0.0);
    }
    dft_sum(x, ts_s, f_hz) / x.len() as f64
}

/// `sum_n x[n] exp(-j 2 pi f_hz n ts_s)`, unscaled, for real or complex `x`.
fn dft_sum<T: Copy>(x: &[T], ts_s: f64, f_hz: f64) -> Complex64
where
    Complex64: std::ops::Mul<T, Output = Complex64>,
{
    x.iter()
        .enumerate()
        .map(|(n, &v)| rotor(-f_hz * ts_s, n) * v)
        .sum()
}

/// `exp(j 2 pi cycles_per_sample n)`, with the phase reduced to one turn
/// before the `sin_cos` so it stays accurate for large `n`.
fn rotor(cycles_per_sample: f64, n: usize) -> Complex64 {
    let turns = (cycles_per_sample * n as f64).fract();
    let (sin, cos) = (2.0 * PI * turns).sin_cos();
    Complex64::new(cos, sin)
}

fn validate<I, F>(ts_s: f64, channels: I) -> Result<(), OscillationError>
where
    I: Iterator<Item = (usize, F)>,
    F: Iterator<Item = bool>,
{
    if !(ts_s.is_finite() && ts_s > 0.0) {
        return Err(OscillationError::InvalidSamplePeriod { ts_s });
    }
    let mut expected = None;
    for (channel, (len, finite)) in channels.enumerate() {
        let expected = *expected.get_or_insert(len);
        if len != expected {
            return Err(OscillationError::LengthMismatch {
                channel,
                len,
                expected,
            });
        }
        if let Some(index) = finite.into_iter().position(|ok| !ok) {
            return Err(OscillationError::NonFinite { channel, index });
        }
    }
    if expected.is_none() {
        return Err(OscillationError::NoChannels);
    }
    Ok(())
}

#[cfg(test)]
mod tests;
