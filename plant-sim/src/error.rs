//! Why one case of a campaign (a sweep's case, a ride-through case, a
//! sensor-fault case) could not be run: the typed cause, whichever layer
//! refused it.

use crate::admittance::{AnalyticError, LoopError};
use crate::engine::EngineError;
use crate::scenario::{OverrideError, ScenarioError};
use std::fmt;

/// Why a case could not be run.
#[derive(Clone, Debug, PartialEq)]
pub enum CaseError {
    /// An override of the case (a sweep's axis value) was malformed.
    Override(OverrideError),
    /// The case's scenario was refused.
    Scenario(ScenarioError),
    /// The engine stopped.
    Engine(EngineError),
    /// The closed loop could not be set up, linearised or assessed.
    Loop(LoopError),
    /// No analytic operating point or outer-loop model.
    Analytic(AnalyticError),
}

impl fmt::Display for CaseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Override(e) => write!(f, "{e}"),
            Self::Scenario(e) => write!(f, "{e}"),
            Self::Engine(e) => write!(f, "{e}"),
            Self::Loop(e) => write!(f, "{e}"),
            Self::Analytic(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CaseError {}

impl From<OverrideError> for CaseError {
    fn from(e: OverrideError) -> Self {
        Self::Override(e)
    }
}

impl From<ScenarioError> for CaseError {
    fn from(e: ScenarioError) -> Self {
        Self::Scenario(e)
    }
}

impl From<EngineError> for CaseError {
    fn from(e: EngineError) -> Self {
        Self::Engine(e)
    }
}

impl From<LoopError> for CaseError {
    fn from(e: LoopError) -> Self {
        Self::Loop(e)
    }
}

impl From<AnalyticError> for CaseError {
    fn from(e: AnalyticError) -> Self {
        Self::Analytic(e)
    }
}
