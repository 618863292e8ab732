//! The paper's figures of Sections III–V, as data.
//!
//! One function per figure (its `\label` in the .tex, `fig:y_ap1` ->
//! [`y_ap1`]), each returning a [`Figure`]: the curves it shows (per-unit
//! admittances, `lambda_min`, Nyquist curves, time series) and the
//! [`Check`]s — the paper's claim the figure supports and the number from
//! the computed data that checks it. Nothing here draws or writes:
//! [`crate::render::draw`] renders a [`Figure`] to PNG/SVG, [`csv`] writes its data,
//! [`index`] writes `index.md`; `plant-sim reproduce` runs them all
//! (`docs/figures.md`).
//!
//! | function | paper figure | what |
//! |---|---|---|
//! | [`y_ap1`], [`y_ap2`] | Fig. y_ap1, y_ap2 | Table I admittance, conventional / IMC, `f_ff` 1500 and 50 Hz: `Y_inner`, `Y_outer` for `tau_d` 0 and 375 us, `Y_v`, simulation dots |
//! | [`sweep`] | Fig. sweep | `Y_outer` for 25 `f_ff` in 1–2000 Hz, both designs |
//! | [`sweep_2`] | Fig. sweep_2 | `lambda_min` of those |
//! | [`lamda_ap12`] | Fig. lamda_ap12 | `lambda_min` 100–1000 Hz, `f_ff` 1500 and 50 Hz, `f_gres -+ f_1` marked |
//! | [`destab_ap1`] | Fig. destab_ap1 | time domain, conventional, `f_ff` 50 -> 1500 Hz |
//! | [`stab_ap2`] | Fig. stab_ap2 | time domain, IMC, `f_ff` 50 and 1500 Hz |
//! | [`exp_ap1_y`], [`exp_ap2_y`] | Fig. exp_ap1_y, exp_ap2_y | Table II (1 kW) admittance, `f_ff` 0 and inf |
//! | [`exp_yyg`] | Fig. exp_yyg | `Y_c` (conventional, 1500 Hz) and `Y_g` of the lab grid (5 kW) |
//! | [`exp_ap1_nyq`], [`exp_ap2_nyq`] | Fig. exp_ap1_nyq, exp_ap2_nyq | Nyquist of `L_m`, eq. (Lm) |
//! | [`exp_scope`] | Fig. exp_scope | lab time domain, PCC phase currents and voltages |

pub mod admittance;
pub mod cases;
pub mod csv;
pub mod index;
pub mod nyquist;
pub mod passivity;
pub mod time;

pub use admittance::{exp_ap1_y, exp_ap2_y, exp_yyg, sweep, y_ap1, y_ap2};
pub use cases::{Inputs, Size};
pub use nyquist::{exp_ap1_nyq, exp_ap2_nyq};
pub use passivity::{lamda_ap12, sweep_2};
pub use time::{destab_ap1, exp_scope, stab_ap2};

use crate::admittance::{AnalyticError, EigenVerdict, LoopError, SweepRow};
use crate::analysis::nyquist::{NyquistDeterminant, NyquistError};
use crate::engine::summary::Summary;
use crate::engine::trace::Trace;
use crate::engine::EngineError;
use crate::render::DqFigure;
use crate::scenario::ScenarioError;
use gfm_firmware::{ParamError, VaDesign};
use num_complex::Complex64;
use std::fmt;
use std::path::PathBuf;

/// Why a figure could not be computed: the typed cause, with the case (the
/// scenario's name) it was computed for.
#[derive(Clone, Debug, PartialEq)]
pub enum FigureError {
    /// A scenario or converter file was refused.
    Scenario(ScenarioError),
    /// A converter file's parameters were refused by `Params::design`.
    Param {
        /// The converter file.
        file: PathBuf,
        /// The refused field.
        source: ParamError,
    },
    /// An analytic admittance model could not be built.
    Analytic(AnalyticError),
    /// No analytic operating point for the case.
    OperatingPoint {
        /// The case.
        case: String,
        /// Why.
        source: AnalyticError,
    },
    /// The closed loop of the case could not be set up, measured or
    /// linearised.
    Loop {
        /// The case.
        case: String,
        /// What was being done.
        stage: LoopStage,
        /// Why.
        source: LoopError,
    },
    /// A time-domain run failed.
    Engine {
        /// The case.
        case: String,
        /// Why.
        source: EngineError,
    },
    /// No Nyquist analysis of the case.
    Nyquist {
        /// The case.
        case: String,
        /// Why.
        source: NyquistError,
    },
    /// A figure about the PCC capacitor, for a grid without one.
    NoCapacitor {
        /// The case.
        case: String,
    },
}

/// What a [`FigureError::Loop`] was doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LoopStage {
    /// Applying the case's loop set-up to its scenario.
    Setup,
    /// The injection measurement.
    Measurement,
    /// The z-domain linearisation.
    Linearisation,
}

impl From<ScenarioError> for FigureError {
    fn from(e: ScenarioError) -> Self {
        Self::Scenario(e)
    }
}

impl From<AnalyticError> for FigureError {
    fn from(e: AnalyticError) -> Self {
        Self::Analytic(e)
    }
}

impl fmt::Display for FigureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Scenario(e) => write!(f, "{e}"),
            Self::Param { file, source } => write!(f, "{}: {source}", file.display()),
            Self::Analytic(e) => write!(f, "{e}"),
            Self::OperatingPoint { case, source } => write!(f, "{case}: operating point: {source}"),
            Self::Loop {
                case,
                stage,
                source,
            } => match stage {
                LoopStage::Setup => write!(f, "{case}: {source}"),
                LoopStage::Measurement => write!(f, "{case}: measurement: {source}"),
                LoopStage::Linearisation => write!(f, "{case}: linearisation: {source}"),
            },
            Self::Engine { case, source } => write!(f, "{case}: {source}"),
            Self::Nyquist { case, source } => write!(f, "{case}: Nyquist: {source}"),
            Self::NoCapacitor { case } => write!(f, "{case}: the grid has no capacitor"),
        }
    }
}

impl std::error::Error for FigureError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Scenario(e) => Some(e),
            Self::Param { source, .. } => Some(source),
            Self::Analytic(e) | Self::OperatingPoint { source: e, .. } => Some(e),
            Self::Loop { source, .. } => Some(source),
            Self::Engine { source, .. } => Some(source),
            Self::Nyquist { source, .. } => Some(source),
            Self::NoCapacitor { .. } => None,
        }
    }
}

/// A figure of the paper, computed.
#[derive(Clone, Debug)]
pub struct Figure {
    /// File stem and the paper's label (`y_ap1` for `fig:y_ap1`).
    pub id: &'static str,
    /// Title drawn above it.
    pub title: String,
    /// What it shows and how it was made (for `index.md`).
    pub caption: String,
    /// The data.
    pub content: Content,
    /// The paper's claims it checks.
    pub checks: Vec<Check>,
    /// Where it departs from the paper's figure, and why.
    pub notes: Vec<String>,
}

/// The data of a figure, by kind.
#[derive(Clone, Debug)]
pub enum Content {
    /// Admittance frequency responses (magnitude and phase of the four
    /// entries).
    Bode(Bode),
    /// `lambda_min` against frequency.
    Lambda(LambdaPlot),
    /// Nyquist curves of `L_m`.
    Nyquist(NyquistPlot),
    /// Time-domain runs, dq currents and voltages.
    Dq(Vec<DqRun>),
    /// Time-domain runs, phase currents and voltages.
    Scope(Vec<ScopeRun>),
}

/// What a curve is (the drawing layer chooses colour and line style from
/// it, so that the same thing looks the same in every figure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Curve {
    /// The target `Y_v`, eq. (yv).
    Target,
    /// The grid admittance `Y_g`.
    Grid,
    /// Analytic `Y_inner`, eq. (y).
    Inner {
        /// Delay \[s\].
        tau_d_s: f64,
    },
    /// Analytic `Y_outer` (inner and power loops).
    Outer {
        /// Delay \[s\].
        tau_d_s: f64,
    },
    /// The simulation dots ([`cases::FigureCase::simulation`]).
    Simulation {
        /// Delay of the sampled loop \[s\].
        tau_d_s: f64,
    },
}

/// How a figure colours its curves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Colouring {
    /// By VA design (conventional vs IMC) and `f_ff` (fast vs slow); the
    /// delay-free models in grey.
    Design,
    /// By `f_ff` on a continuous map over `[f_min, f_max]` \[Hz\] (sweeps).
    FeedforwardMap {
        /// Lowest `f_ff` \[Hz\].
        f_min_hz: f64,
        /// Highest `f_ff` \[Hz\].
        f_max_hz: f64,
    },
}

/// One curve of per-unit admittances.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text (`_{..}` marks a subscript).
    pub label: String,
    /// What it is.
    pub curve: Curve,
    /// The VA design, if the curve is a converter's.
    pub va: Option<VaDesign>,
    /// The paper's `f_ff` number (0 off, inf unfiltered), if it matters.
    pub f_ff_hz: Option<f64>,
    /// The samples.
    pub rows: Vec<SweepRow>,
}

/// One panel ((a), (b)) of a Bode figure.
#[derive(Clone, Debug)]
pub struct BodePanel {
    /// Panel title (`(a) f_ff = 1500 Hz`).
    pub title: String,
    /// Curves.
    pub series: Vec<Series>,
}

/// Admittance frequency responses.
#[derive(Clone, Debug)]
pub struct Bode {
    /// Panels, drawn top to bottom.
    pub panels: Vec<BodePanel>,
    /// Frequency axis \[Hz\].
    pub f_range_hz: (f64, f64),
    /// Colours.
    pub colouring: Colouring,
}

/// One `lambda_min` curve.
#[derive(Clone, Debug)]
pub struct LambdaSeries {
    /// Legend text.
    pub label: String,
    /// What it is.
    pub curve: Curve,
    /// VA design.
    pub va: Option<VaDesign>,
    /// `f_ff` number.
    pub f_ff_hz: Option<f64>,
    /// `(f_hz, lambda_min_pu)`.
    pub points: Vec<(f64, f64)>,
}

/// One panel of a `lambda_min` figure.
#[derive(Clone, Debug)]
pub struct LambdaPanel {
    /// Title.
    pub title: String,
    /// Curves.
    pub series: Vec<LambdaSeries>,
    /// Vertical markers `(f_hz, label)` (the paper's dash-dotted lines).
    pub markers: Vec<(f64, String)>,
}

/// `lambda_min` against frequency.
#[derive(Clone, Debug)]
pub struct LambdaPlot {
    /// Panels, top to bottom.
    pub panels: Vec<LambdaPanel>,
    /// Frequency axis \[Hz\].
    pub f_range_hz: (f64, f64),
    /// Colours.
    pub colouring: Colouring,
}

/// One Nyquist curve of `L_m` (eq. Lm).
#[derive(Clone, Debug)]
pub struct NyquistCase {
    /// Legend text.
    pub label: String,
    /// VA design.
    pub va: VaDesign,
    /// `f_ff` number.
    pub f_ff_hz: f64,
    /// The analytic determinant Nyquist test (the curve and its count).
    pub result: NyquistDeterminant,
    /// `(f_hz, L_m)` from the simulation dots' `Y_c`.
    pub dots: Vec<(f64, Complex64)>,
    /// Eigenvalue verdict of the same closed loop (with `C_g`).
    pub eigen: EigenVerdict,
    /// Its least damped mode above 100 Hz (the grid resonance's).
    pub harmonic: Option<crate::admittance::Mode>,
}

/// Nyquist curves.
#[derive(Clone, Debug)]
pub struct NyquistPlot {
    /// The curves.
    pub cases: Vec<NyquistCase>,
    /// Half-width of the zoomed view around `-1`.
    pub zoom_half_width: f64,
}

/// One time-domain run with its dq views (`render::draw_dq`'s figures).
#[derive(Clone, Debug)]
pub struct DqRun {
    /// Scenario name.
    pub scenario: String,
    /// The record.
    pub trace: Trace,
    /// Its summary (segments, verdicts).
    pub summary: Summary,
    /// The views drawn, top to bottom (whole run, zoom).
    pub views: Vec<DqFigure>,
}

/// One time-domain run shown as an oscilloscope would: PCC phase currents
/// and voltages.
#[derive(Clone, Debug)]
pub struct ScopeRun {
    /// Panel title.
    pub title: String,
    /// Scenario name.
    pub scenario: String,
    /// Sample times \[s\].
    pub t_s: Vec<f64>,
    /// Phase currents \[A\].
    pub i_abc_a: Vec<[f64; 3]>,
    /// PCC phase voltages \[V\].
    pub v_abc_v: Vec<[f64; 3]>,
    /// Events `(t_s, label)`.
    pub events: Vec<(f64, String)>,
    /// The zoomed window `(t_start, t_end)` \[s\].
    pub zoom_s: (f64, f64),
    /// The grid's fundamental period \[s\] (the envelope's window).
    pub period_s: f64,
    /// Its summary.
    pub summary: Summary,
}

/// A claim of the paper and the number from this reproduction that checks it.
#[derive(Clone, Debug, PartialEq)]
pub struct Check {
    /// Stable key (`lamda_ap12/conventional/1500Hz/110Hz`), for tests.
    pub key: String,
    /// The paper's claim, in words.
    pub claim: String,
    /// The number, with what it is (`lambda_min(110 Hz) = -0.174 pu`).
    pub evidence: String,
    /// The value itself (sign and size are what the claim is about).
    pub value: f64,
    /// Whether the number supports the claim.
    pub holds: bool,
}

impl Check {
    /// A check.
    pub fn new(
        key: impl Into<String>,
        claim: impl Into<String>,
        evidence: impl Into<String>,
        value: f64,
        holds: bool,
    ) -> Self {
        Self {
            key: key.into(),
            claim: claim.into(),
            evidence: evidence.into(),
            value,
            holds,
        }
    }
}

/// A figure function.
pub type FigureFn = fn(&Inputs) -> Result<Figure, FigureError>;

/// Every figure, in the paper's order.
pub const ALL: [(&str, FigureFn); 13] = [
    ("y_ap1", y_ap1),
    ("sweep", sweep),
    ("sweep_2", sweep_2),
    ("lamda_ap12", lamda_ap12),
    ("destab_ap1", destab_ap1),
    ("y_ap2", y_ap2),
    ("stab_ap2", stab_ap2),
    ("exp_ap1_y", exp_ap1_y),
    ("exp_ap2_y", exp_ap2_y),
    ("exp_yyg", exp_yyg),
    ("exp_ap1_nyq", exp_ap1_nyq),
    ("exp_ap2_nyq", exp_ap2_nyq),
    ("exp_scope", exp_scope),
];

/// Figures of Sections III–V the simulator cannot make, and why (listed in
/// `index.md`).
pub const NOT_MADE: [(&str, &str); 3] = [
    (
        "bd",
        "block diagram of the control (Fig. 1): a drawing, not a result",
    ),
    (
        "scenario",
        "circuit of the grid-connected test scenario: a drawing (the circuit is params/grids/table-i-scr18.toml)",
    ),
    (
        "setup",
        "photograph and block diagram of the laboratory set-up: hardware (its grid is params/grids/lab.toml)",
    ),
];

/// Log-spaced frequencies `[f_lo, f_hi]`, `n` of them.
pub(crate) fn freqs(f_lo: f64, f_hi: f64, n: usize) -> Vec<f64> {
    crate::analysis::nyquist::log_space(f_lo, f_hi, n.max(2))
}
