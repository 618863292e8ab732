//! Determinant-based generalized Nyquist criterion, eq. (Lm):
//!
//! ```text
//! L_m(j w) = det(I + Y_g^-1(j w) Y_c(j w)) - 1
//! ```
//!
//! The closed loop formed by the converter admittance `Y_c` and the grid
//! admittance `Y_g` (minor loop gain `Y_g^-1 Y_c`) is stable iff the Nyquist
//! curve of `L_m` makes `N = -P` clockwise encirclements of `-1`, where `P` is
//! the number of open-loop right-half-plane poles of the minor loop gain.
//! Equivalently, `1 + L_m = det(I + Y_g^-1 Y_c)` winds around the origin.
//!
//! # Contour and conventions
//!
//! The Nyquist contour runs up the imaginary axis from `-j inf` to `+j inf`
//! (indented to the right around poles on the axis, i.e. at `s = 0`) and
//! closes through the right half-plane, i.e. clockwise around the RHP. Then
//! `Z = N + P`, with `N` the number of **clockwise** encirclements of `-1` by
//! `L_m` (counter-clockwise ones count negative) and `Z` the number of
//! closed-loop RHP poles.
//!
//! Only positive frequencies are sampled. dq-frame transfer matrices with
//! real coefficients satisfy `Y(-j w) = conj(Y(j w))`, so the negative half
//! of the curve is the mirror image of the positive half in the real axis and
//! contributes the same phase change. The two closures are handled from the
//! behaviour at the ends of the sweep:
//!
//! * near `w = 0` the curve joins `conj(F(j w_min))` to `F(j w_min)`
//!   (`F = 1 + L_m`). If `|F| ~ w^n` there (`n = 0` regular, `n < 0` a pole
//!   of order `-n` at the origin, `n > 0` a zero), the indentation adds
//!   `n pi` plus the small correction that ends on `F(j w_min)`;
//! * at the high-frequency end, `|F| ~ w^m` (`m = 0` for a proper loop whose
//!   curve tends to a real constant; `m > 0` for an improper one, e.g. a
//!   capacitive `Y_c` against an inductive grid) and the large arc adds
//!   `-m pi` plus the correction that ends on `conj(F(j w_max))`.
//!
//! `n` and `m` are the rounded log-log slopes of `|F|` between the two
//! outermost samples at each end. On the asymptote the slope is an integer,
//! `2 arg F = n pi` (real `c`) and the phase stands still; when any of these
//! fails the sweep does not reach far enough and a
//! `{Low,High}FrequencyClosureUncertain` warning is raised.

use super::mat2;
use nalgebra::Matrix2;
use num_complex::Complex64;
use std::f64::consts::PI;
use std::fmt;

/// `n` frequencies from `f_min` to `f_max` (both included), equally spaced on
/// a logarithmic axis. Returns an empty vector unless
/// `0 < f_min <= f_max` are finite; `n == 1` gives `[f_min]`.
///
/// ```
/// use plant_sim::analysis::nyquist::log_space;
/// assert_eq!(log_space(1.0, 1000.0, 4), vec![1.0, 10.0, 100.0, 1000.0]);
/// ```
pub fn log_space(f_min: f64, f_max: f64, n: usize) -> Vec<f64> {
    if !(f_min.is_finite() && f_max.is_finite() && f_min > 0.0 && f_max >= f_min) {
        return Vec::new();
    }
    match n {
        0 => Vec::new(),
        1 => vec![f_min],
        _ => {
            let (l0, l1) = (f_min.log10(), f_max.log10());
            let step = (l1 - l0) / (n - 1) as f64;
            let mut f: Vec<f64> = (0..n).map(|k| 10f64.powf(l0 + step * k as f64)).collect();
            // Exact ends: the caller's f_min / f_max, not a rounded power.
            f[0] = f_min;
            f[n - 1] = f_max;
            f
        }
    }
}

/// `L_m` of eq. (Lm) at one frequency: `det(I + Y_g^-1 Y_c) - 1`.
///
/// Returns `None` when `Y_g` is numerically singular (see
/// [`mat2::inverse`]), e.g. an open-circuited grid.
pub fn l_m(y_g: &Matrix2<Complex64>, y_c: &Matrix2<Complex64>) -> Option<Complex64> {
    let minor_loop = mat2::inverse(y_g)? * y_c;
    Some(mat2::det(&(Matrix2::identity() + minor_loop)) - 1.0)
}

/// Tuning of the encirclement count.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NyquistOptions {
    /// The curve is said to touch `-1` (verdict [`NyquistVerdict::Marginal`])
    /// when its distance to `-1` is below this (dimensionless, like `L_m`).
    pub touch_tolerance: f64,
    /// A phase step of `1 + L_m` between neighbouring samples above this
    /// (rad) raises [`NyquistWarning::PhaseStepTooLarge`]: the unwrapping
    /// assumes every true step is below `pi`.
    pub max_phase_step_rad: f64,
}

impl Default for NyquistOptions {
    fn default() -> Self {
        Self {
            touch_tolerance: 1e-3,
            max_phase_step_rad: PI / 2.0,
        }
    }
}

/// Stability verdict of [`NyquistDeterminant`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum NyquistVerdict {
    /// `Z = N + P = 0` and the curve keeps clear of `-1`.
    Stable,
    /// `Z > 0` closed-loop RHP poles.
    Unstable,
    /// The curve passes within `touch_tolerance` of `-1`: a closed-loop pole
    /// on (or numerically next to) the imaginary axis; the count is not
    /// trustworthy.
    Marginal,
    /// `Z < 0`: impossible, so the given `P` (or the sweep) is wrong.
    Inconsistent,
    /// The sweep does not support a count: it is too coarse somewhere or
    /// does not reach the asymptotes at its ends (see `warnings`).
    Uncertain,
}

/// Something that makes the count less trustworthy than it looks.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum NyquistWarning {
    /// The curve comes within `touch_tolerance` of `-1` near `f_hz`.
    TouchesCriticalPoint { f_hz: f64, distance: f64 },
    /// `1 + L_m` turned by `step_rad` between two neighbouring samples:
    /// refine the grid there (or use [`determinant_nyquist_adaptive`]).
    PhaseStepTooLarge {
        f_lo_hz: f64,
        f_hi_hz: f64,
        step_rad: f64,
    },
    /// At `f_min_hz` the curve has not reached its low-frequency asymptote
    /// (`slope` is the log-log slope of `|1 + L_m|`, `phase_error_rad` the
    /// misfit of the closure direction): lower `f_min`.
    LowFrequencyClosureUncertain {
        f_min_hz: f64,
        slope: f64,
        phase_error_rad: f64,
    },
    /// Same at the high-frequency end: raise `f_max`.
    HighFrequencyClosureUncertain {
        f_max_hz: f64,
        slope: f64,
        phase_error_rad: f64,
    },
    /// [`determinant_nyquist_adaptive`] stopped refining at its point budget.
    RefinementBudgetExhausted { n_points: usize },
}

/// Why no Nyquist analysis could be made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NyquistError {
    /// `f_hz`, `y_g` and `y_c` differ in length.
    LengthMismatch {
        n_f: usize,
        n_y_g: usize,
        n_y_c: usize,
    },
    /// At least two frequencies are needed.
    TooFewPoints { n: usize },
    /// Frequencies must be finite, positive and strictly increasing.
    BadFrequencyGrid { index: usize, f_hz: f64 },
    /// `Y_g` is singular (or non-finite) at `f_hz`, so `L_m` is undefined.
    SingularGridAdmittance { f_hz: f64 },
    /// `L_m` is non-finite at `f_hz`.
    NonFinite { f_hz: f64 },
}

impl fmt::Display for NyquistError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::LengthMismatch { n_f, n_y_g, n_y_c } => write!(
                f,
                "{n_f} frequencies but {n_y_g} grid and {n_y_c} converter admittances"
            ),
            Self::TooFewPoints { n } => write!(f, "{n} frequency points; need at least 2"),
            Self::BadFrequencyGrid { index, f_hz } => write!(
                f,
                "frequency {f_hz} Hz at index {index} is not positive, finite and increasing"
            ),
            Self::SingularGridAdmittance { f_hz } => {
                write!(f, "grid admittance is singular at {f_hz} Hz")
            }
            Self::NonFinite { f_hz } => write!(f, "L_m is not finite at {f_hz} Hz"),
        }
    }
}

impl std::error::Error for NyquistError {}

/// Result of the determinant Nyquist test: the curve and what it says.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NyquistDeterminant {
    /// Positive frequencies of the sweep, ascending, Hz.
    pub f_hz: Vec<f64>,
    /// `L_m(j 2 pi f)` at `f_hz` (eq. (Lm)). The negative-frequency half is
    /// `conj` of this; [`NyquistDeterminant::closed_curve`] assembles both.
    /// Serialised as `[re, im]` pairs.
    #[serde(with = "complex_pairs")]
    pub l_m: Vec<Complex64>,
    /// `N`: clockwise encirclements of `-1` by the closed curve
    /// (counter-clockwise counted negative).
    pub encirclements_cw: i64,
    /// `P`: open-loop RHP poles of `Y_g^-1 Y_c`, as given by the caller.
    pub open_loop_rhp_poles: usize,
    /// `Z = N + P`: closed-loop RHP poles.
    pub closed_loop_rhp_poles: i64,
    /// Smallest distance from `-1` to the sampled curve (the polyline
    /// between samples, not just the samples).
    pub min_distance_to_critical: f64,
    /// Frequency of that closest approach (interpolated), Hz.
    pub f_closest_hz: f64,
    /// `n`: `|1 + L_m| ~ f^n` as `f -> 0` (0 regular, negative: pole at `s = 0`).
    pub low_frequency_order: i32,
    /// `m`: `|1 + L_m| ~ f^m` as `f -> inf` (0 for a proper minor loop gain).
    pub high_frequency_order: i32,
    pub verdict: NyquistVerdict,
    pub warnings: Vec<NyquistWarning>,
}

impl NyquistDeterminant {
    /// The closed curve for plotting: `(signed frequency in Hz, L_m)` from
    /// `-f_max` up to `-f_min` (the mirror image), then `f_min` to `f_max`.
    pub fn closed_curve(&self) -> Vec<(f64, Complex64)> {
        let negative = self
            .f_hz
            .iter()
            .zip(&self.l_m)
            .rev()
            .map(|(&f, &l)| (-f, l.conj()));
        let positive = self.f_hz.iter().zip(&self.l_m).map(|(&f, &l)| (f, l));
        negative.chain(positive).collect()
    }
}

/// Determinant Nyquist test, eq. (Lm), from sampled frequency responses.
///
/// * `f_hz`: positive, strictly increasing frequencies (Hz), dq frame; e.g.
///   [`log_space`]`(0.1, 10e3, 4000)`. The sweep should start low enough for
///   the curve to be near its `w -> 0` asymptote and end high enough for it
///   to have settled (warnings say when not).
/// * `y_g`, `y_c`: grid and converter admittances (2x2, any consistent
///   unit) at those frequencies; `Y(-j w) = conj(Y(j w))` is assumed.
/// * `open_loop_rhp_poles`: `P`, the number of RHP poles of `Y_g^-1 Y_c`
///   (0 when both the grid impedance and the converter admittance are
///   stable, the usual case and the paper's).
///
/// See the module doc for the contour and sign conventions.
pub fn determinant_nyquist(
    f_hz: &[f64],
    y_g: &[Matrix2<Complex64>],
    y_c: &[Matrix2<Complex64>],
    open_loop_rhp_poles: usize,
    options: &NyquistOptions,
) -> Result<NyquistDeterminant, NyquistError> {
    if f_hz.len() != y_g.len() || f_hz.len() != y_c.len() {
        return Err(NyquistError::LengthMismatch {
            n_f: f_hz.len(),
            n_y_g: y_g.len(),
            n_y_c: y_c.len(),
        });
    }
    let l = f_hz
        .iter()
        .zip(y_g.iter().zip(y_c))
        .map(|(&f, (g, c))| l_m(g, c).ok_or(NyquistError::SingularGridAdmittance { f_hz: f }))
        .collect::<Result<Vec<_>, _>>()?;
    nyquist_from_l_m(f_hz.to_vec(), l, open_loop_rhp_poles, options)
}

/// Options of [`determinant_nyquist_adaptive`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdaptiveOptions {
    pub nyquist: NyquistOptions,
    /// Points of the initial log-spaced grid.
    pub n_initial: usize,
    /// Refine an interval while `1 + L_m` turns by more than this (rad).
    pub target_phase_step_rad: f64,
    /// ... or while `|1 + L_m|` changes by more than this factor.
    pub target_magnitude_ratio: f64,
    /// Stop refining at this many points (raises a warning).
    pub max_points: usize,
}

impl Default for AdaptiveOptions {
    fn default() -> Self {
        Self {
            nyquist: NyquistOptions::default(),
            n_initial: 400,
            target_phase_step_rad: PI / 16.0,
            target_magnitude_ratio: 1.25,
            max_points: 50_000,
        }
    }
}

/// Determinant Nyquist test on a grid refined where the curve moves fast.
///
/// `eval(f_hz)` returns `(Y_g, Y_c)` at `j 2 pi f_hz`. Starting from
/// [`log_space`]`(f_min_hz, f_max_hz, n_initial)`, intervals are bisected (in
/// log frequency) until `1 + L_m` turns by at most `target_phase_step_rad`
/// and changes magnitude by at most `target_magnitude_ratio` across each, or
/// until `max_points`. Lightly damped resonances, and passes close to `-1`,
/// where the phase of `1 + L_m` swings fastest, get the points they need.
/// Refinement only sees what the samples show: `n_initial` must be dense
/// enough that every feature (a resonance, a pass near `-1`) moves the curve
/// at least between two initial samples. Otherwise as
/// [`determinant_nyquist`].
pub fn determinant_nyquist_adaptive<E>(
    mut eval: E,
    f_min_hz: f64,
    f_max_hz: f64,
    open_loop_rhp_poles: usize,
    options: &AdaptiveOptions,
) -> Result<NyquistDeterminant, NyquistError>
where
    E: FnMut(f64) -> (Matrix2<Complex64>, Matrix2<Complex64>),
{
    let mut eval_l = |f: f64| {
        let (g, c) = eval(f);
        l_m(&g, &c).ok_or(NyquistError::SingularGridAdmittance { f_hz: f })
    };
    let mut f = log_space(f_min_hz, f_max_hz, options.n_initial.max(2));
    if f.len() < 2 || f_max_hz <= f_min_hz {
        return Err(NyquistError::TooFewPoints { n: f.len() });
    }
    let mut l = f
        .iter()
        .map(|&x| eval_l(x))
        .collect::<Result<Vec<_>, _>>()?;
    let needs_refinement = |l0: Complex64, l1: Complex64| {
        let (a, b) = (l0 + 1.0, l1 + 1.0);
        let ratio = b.norm() / a.norm();
        (b / a).arg().abs() > options.target_phase_step_rad
            || ratio > options.target_magnitude_ratio
            || ratio < 1.0 / options.target_magnitude_ratio
            || !ratio.is_finite()
    };
    let mut exhausted = false;
    loop {
        let mut new_f = Vec::with_capacity(f.len() * 2);
        let mut new_l = Vec::with_capacity(f.len() * 2);
        let mut refined = false;
        for k in 0..f.len() {
            new_f.push(f[k]);
            new_l.push(l[k]);
            if k + 1 < f.len() && needs_refinement(l[k], l[k + 1]) {
                let mid = (f[k] * f[k + 1]).sqrt();
                // Stop at floating-point resolution of the frequency axis.
                if mid > f[k] && mid < f[k + 1] {
                    if new_f.len() + (f.len() - k) >= options.max_points {
                        exhausted = true;
                        continue;
                    }
                    new_f.push(mid);
                    new_l.push(eval_l(mid)?);
                    refined = true;
                }
            }
        }
        f = new_f;
        l = new_l;
        if !refined || exhausted {
            break;
        }
    }
    let mut result = nyquist_from_l_m(f, l, open_loop_rhp_poles, &options.nyquist)?;
    if exhausted {
        result
            .warnings
            .push(NyquistWarning::RefinementBudgetExhausted {
                n_points: result.f_hz.len(),
            });
        if result.verdict != NyquistVerdict::Marginal {
            result.verdict = NyquistVerdict::Uncertain;
        }
    }
    Ok(result)
}

/// An end of the sweep is off its asymptote `F ~ c (j w)^n` (and its
/// closure uncertain) when `2 arg F` misses `n pi` by more than this ...
const CLOSURE_MISFIT_LIMIT_RAD: f64 = PI / 2.0;
/// ... or the log-log slope of `|F|` misses the integer `n` by more than this ...
const SLOPE_MISFIT_LIMIT: f64 = 0.3;
/// ... or the phase still turns faster than this per e-fold of frequency.
const PHASE_RATE_LIMIT_RAD: f64 = 0.2;

/// Serde adapter: `Vec<Complex64>` as a list of `[re, im]` (num-complex is
/// built without its serde feature here).
mod complex_pairs {
    use num_complex::Complex64;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[Complex64], s: S) -> Result<S::Ok, S::Error> {
        let pairs: Vec<[f64; 2]> = v.iter().map(|z| [z.re, z.im]).collect();
        pairs.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Complex64>, D::Error> {
        let pairs = Vec::<[f64; 2]>::deserialize(d)?;
        Ok(pairs
            .into_iter()
            .map(|[re, im]| Complex64::new(re, im))
            .collect())
    }
}

/// Distance from the origin to segment `[a, b]` and the segment parameter
/// (0 at `a`, 1 at `b`) of the closest point.
fn origin_to_segment(a: Complex64, b: Complex64) -> (f64, f64) {
    let ab = b - a;
    let len2 = ab.norm_sqr();
    let t = if len2 > 0.0 {
        (-(a.re * ab.re + a.im * ab.im) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((a + ab * t).norm(), t)
}

/// Wrap an angle into `(-pi, pi]`: [`gfm_firmware::wrap_angle`] (which
/// lands in `[-pi, pi)`) mirrored.
fn wrap_pi(x: f64) -> f64 {
    -gfm_firmware::wrap_angle(-x)
}

/// Closure of the curve at one end of the sweep, where `F ~ c (j w)^order`.
///
/// `slope` is the log-log slope of `|F|` there (rounded, it is the order),
/// `two_theta` is `+2 arg F` at the low end (the closure runs from `conj F`
/// to `F`) or `-2 arg F` at the high end (from `F` to `conj F`); `sign` is
/// `+1` at the low end (the indentation adds `+order pi`) and `-1` at the
/// high end (the large arc adds `-order pi`). The phase change is the value
/// congruent to `two_theta` (mod 2 pi) nearest to that arc contribution; the
/// misfit is their distance, zero when `F` sits exactly on its asymptote
/// (real `c` makes `2 arg F = order pi`). Returns `(order, change, misfit)`.
fn closure(slope: f64, two_theta: f64, sign: f64) -> (i32, f64, f64) {
    let order = if slope.is_finite() {
        slope.round().clamp(-64.0, 64.0)
    } else {
        0.0
    };
    let arc = sign * order * PI;
    let correction = wrap_pi(two_theta - arc);
    (order as i32, arc + correction, correction.abs())
}

fn nyquist_from_l_m(
    f_hz: Vec<f64>,
    l_m: Vec<Complex64>,
    open_loop_rhp_poles: usize,
    options: &NyquistOptions,
) -> Result<NyquistDeterminant, NyquistError> {
    let n = f_hz.len();
    if n < 2 {
        return Err(NyquistError::TooFewPoints { n });
    }
    for (index, &f) in f_hz.iter().enumerate() {
        let increasing = index == 0 || f > f_hz[index - 1];
        if !(f.is_finite() && f > 0.0 && increasing) {
            return Err(NyquistError::BadFrequencyGrid { index, f_hz: f });
        }
    }
    if let Some((&f, _)) = f_hz
        .iter()
        .zip(&l_m)
        .find(|(_, l)| !(l.re.is_finite() && l.im.is_finite()))
    {
        return Err(NyquistError::NonFinite { f_hz: f });
    }

    let big_f: Vec<Complex64> = l_m.iter().map(|l| l + 1.0).collect();
    let mut warnings = Vec::new();

    // Closest approach to -1 (origin for F) along the polyline, including
    // the mirror half (same distances) and the closures (at their ends).
    let mut min_distance = big_f[0].norm();
    let mut f_closest_hz = f_hz[0];
    for k in 0..n - 1 {
        let (d, t) = origin_to_segment(big_f[k], big_f[k + 1]);
        if d < min_distance {
            min_distance = d;
            f_closest_hz = f_hz[k] * (f_hz[k + 1] / f_hz[k]).powf(t);
        }
    }

    // Phase change of F over the positive half, from ratios of neighbours
    // (each in (-pi, pi]); samples exactly at the origin are skipped.
    let nonzero: Vec<(f64, Complex64)> = f_hz
        .iter()
        .zip(&big_f)
        .filter(|(_, v)| v.norm() > 0.0)
        .map(|(&f, &v)| (f, v))
        .collect();
    let mut phase_positive = 0.0;
    for pair in nonzero.windows(2) {
        let step = (pair[1].1 / pair[0].1).arg();
        if step.abs() > options.max_phase_step_rad {
            warnings.push(NyquistWarning::PhaseStepTooLarge {
                f_lo_hz: pair[0].0,
                f_hi_hz: pair[1].0,
                step_rad: step,
            });
        }
        phase_positive += step;
    }

    let slope_at =
        |i: usize, j: usize| (big_f[j].norm() / big_f[i].norm()).ln() / (f_hz[j] / f_hz[i]).ln();
    // On an asymptote F ~ c (j w)^n the phase stands still.
    let phase_rate_at =
        |i: usize, j: usize| ((big_f[j] / big_f[i]).arg() / (f_hz[j] / f_hz[i]).ln()).abs();
    let (low_slope, high_slope) = (slope_at(0, 1), slope_at(n - 2, n - 1));
    let (low_order, low_phase, low_misfit) = closure(low_slope, 2.0 * big_f[0].arg(), 1.0);
    let (high_order, high_phase, high_misfit) =
        closure(high_slope, -2.0 * big_f[n - 1].arg(), -1.0);
    let off_asymptote = |slope: f64, order: i32, misfit: f64, phase_rate: f64| {
        misfit > CLOSURE_MISFIT_LIMIT_RAD
            || (slope - order as f64).abs() > SLOPE_MISFIT_LIMIT
            || phase_rate > PHASE_RATE_LIMIT_RAD
            || phase_rate.is_nan()
    };
    if off_asymptote(low_slope, low_order, low_misfit, phase_rate_at(0, 1)) {
        warnings.push(NyquistWarning::LowFrequencyClosureUncertain {
            f_min_hz: f_hz[0],
            slope: low_slope,
            phase_error_rad: low_misfit,
        });
    }
    if off_asymptote(
        high_slope,
        high_order,
        high_misfit,
        phase_rate_at(n - 2, n - 1),
    ) {
        warnings.push(NyquistWarning::HighFrequencyClosureUncertain {
            f_max_hz: f_hz[n - 1],
            slope: high_slope,
            phase_error_rad: high_misfit,
        });
    }

    // Counter-clockwise total: mirror half + positive half + closures. By
    // construction it is a multiple of 2 pi up to rounding.
    let total_ccw = 2.0 * phase_positive + low_phase + high_phase;
    let encirclements_cw = -(total_ccw / (2.0 * PI)).round() as i64;
    let closed_loop_rhp_poles = encirclements_cw + open_loop_rhp_poles as i64;

    if min_distance < options.touch_tolerance {
        warnings.push(NyquistWarning::TouchesCriticalPoint {
            f_hz: f_closest_hz,
            distance: min_distance,
        });
    }
    let sweep_inadequate = warnings.iter().any(|w| {
        matches!(
            w,
            NyquistWarning::PhaseStepTooLarge { .. }
                | NyquistWarning::LowFrequencyClosureUncertain { .. }
                | NyquistWarning::HighFrequencyClosureUncertain { .. }
        )
    });
    let verdict = if min_distance < options.touch_tolerance {
        NyquistVerdict::Marginal
    } else if sweep_inadequate {
        NyquistVerdict::Uncertain
    } else if closed_loop_rhp_poles < 0 {
        NyquistVerdict::Inconsistent
    } else if closed_loop_rhp_poles == 0 {
        NyquistVerdict::Stable
    } else {
        NyquistVerdict::Unstable
    };

    Ok(NyquistDeterminant {
        f_hz,
        l_m,
        encirclements_cw,
        open_loop_rhp_poles,
        closed_loop_rhp_poles,
        min_distance_to_critical: min_distance,
        f_closest_hz,
        low_frequency_order: low_order,
        high_frequency_order: high_order,
        verdict,
        warnings,
    })
}

#[cfg(test)]
mod tests;
