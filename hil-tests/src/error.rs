//! [`SuiteError`]: why a row or a helper of the suite could not produce its
//! numbers (as opposed to a number that missed its bound, which is a failed
//! check of a row that ran).

use plant_sim::admittance::{AnalyticError, LoopError};
use plant_sim::engine::EngineError;
use plant_sim::scenario::ScenarioError;
use std::fmt;
use std::path::PathBuf;

/// Why a row, a run or a tool the suite needs could not be made.
#[derive(Clone, Debug, PartialEq)]
pub enum SuiteError {
    /// A scenario file was refused.
    Scenario(ScenarioError),
    /// A run of `file` could not start or go on.
    Engine {
        /// The scenario file.
        file: PathBuf,
        /// Why.
        source: EngineError,
    },
    /// An analytic model or operating point could not be built.
    Analytic(AnalyticError),
    /// The closed loop could not be set up, measured or linearised.
    Loop(LoopError),
    /// The eigenvalue and Nyquist assessment at a feedforward failed.
    Assessment {
        /// The feedforward's `f_ff` \[Hz\].
        f_ff_hz: f64,
        /// Why.
        source: LoopError,
    },
    /// The row's scenario does not have what the row examines (an event,
    /// a PCC capacitor, the IMC design, ...).
    Unsuitable(String),
    /// A tool (cargo, QEMU) could not be run, or failed.
    Tool {
        /// What was run.
        what: String,
        /// What went wrong.
        reason: String,
    },
}

impl SuiteError {
    /// A row's scenario that lacks what the row examines.
    pub fn unsuitable(why: impl Into<String>) -> Self {
        Self::Unsuitable(why.into())
    }

    /// A tool that could not be run or failed.
    pub fn tool(what: impl Into<String>, reason: impl fmt::Display) -> Self {
        Self::Tool {
            what: what.into(),
            reason: reason.to_string(),
        }
    }
}

impl From<ScenarioError> for SuiteError {
    fn from(e: ScenarioError) -> Self {
        Self::Scenario(e)
    }
}

impl From<AnalyticError> for SuiteError {
    fn from(e: AnalyticError) -> Self {
        Self::Analytic(e)
    }
}

impl From<LoopError> for SuiteError {
    fn from(e: LoopError) -> Self {
        Self::Loop(e)
    }
}

impl fmt::Display for SuiteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Scenario(e) => write!(f, "{e}"),
            Self::Engine { file, source } => write!(f, "{}: {source}", file.display()),
            Self::Analytic(e) => write!(f, "{e}"),
            Self::Loop(e) => write!(f, "{e}"),
            Self::Assessment { f_ff_hz, source } => write!(
                f,
                "assessment at f_ff {} Hz: {source}",
                crate::check::num(*f_ff_hz)
            ),
            Self::Unsuitable(why) => f.write_str(why),
            Self::Tool { what, reason } => write!(f, "{what}: {reason}"),
        }
    }
}

impl std::error::Error for SuiteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Scenario(e) => Some(e),
            Self::Engine { source, .. } => Some(source),
            Self::Analytic(e) => Some(e),
            Self::Loop(e) | Self::Assessment { source: e, .. } => Some(e),
            Self::Unsuitable(_) | Self::Tool { .. } => None,
        }
    }
}
