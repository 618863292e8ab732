//! [`SuiteError`]: why a row or a helper of the suite could not produce its
//! numbers (as opposed to a number that missed its bound, which is a failed
//! check of a row that ran); [`PilError`]: why a processor-in-the-loop
//! session or recording could not be made.

use crate::pil::protocol::{Record, Request};
use plant_sim::admittance::{AnalyticError, LoopError};
use plant_sim::engine::EngineError;
use plant_sim::scenario::{OverrideError, ScenarioError};
use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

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
    /// A processor-in-the-loop session or recording failed.
    Pil(PilError),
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

impl From<PilError> for SuiteError {
    fn from(e: PilError) -> Self {
        Self::Pil(e)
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
            Self::Pil(e) => write!(f, "{e}"),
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
            Self::Pil(e) => Some(e),
            Self::Unsuitable(_) | Self::Tool { .. } => None,
        }
    }
}

/// Why a PIL session (QEMU on the image), its build or a closed-loop
/// recording could not be made. QEMU's console output, where there is one,
/// is carried along: it holds the image's panic message, if any.
#[derive(Clone, Debug, PartialEq)]
pub enum PilError {
    /// Tools the PIL needs are not installed (with how to install each).
    ToolsMissing(Vec<String>),
    /// A program could not be started.
    Spawn {
        /// The program.
        program: PathBuf,
        /// The operating system's reason.
        reason: String,
    },
    /// Building the image failed.
    Build {
        /// Cargo's standard error.
        stderr: String,
    },
    /// A session file or pipe could not be created, written or read.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        reason: String,
    },
    /// QEMU overran the session's time limit and was killed.
    Timeout {
        /// The limit.
        limit: Duration,
        /// QEMU's output.
        log: String,
    },
    /// QEMU exited with a failure status.
    QemuFailed {
        /// The exit status.
        status: String,
        /// QEMU's output.
        log: String,
    },
    /// The image gave another number of replies than it got requests.
    ReplyCount {
        /// Requests sent.
        requests: usize,
        /// Replies received.
        replies: usize,
        /// QEMU's output.
        log: String,
    },
    /// The lock-step channel broke.
    LockStep {
        /// Requests carried out before.
        requests: usize,
        /// The first request of the exchange that broke.
        at: Option<Request>,
        /// The read or write error.
        reason: String,
        /// How QEMU ended, and its output.
        qemu: String,
    },
    /// A lock-step session was used after it was closed.
    Closed,
    /// A request was refused, or answered with another operation, by the
    /// controller on the other end of the link.
    Refused {
        /// Ticks carried out before it.
        tick: usize,
        /// The request.
        request: Request,
        /// The reply.
        reply: Record,
    },
    /// The link ran another number of ticks than the engine.
    TickCount {
        /// Ticks the link reported at `END`.
        link: u64,
        /// Ticks of the engine.
        engine: u64,
    },
    /// A `--set`-style override of a row's scenario was malformed.
    Override(OverrideError),
    /// A row's scenario was refused.
    Scenario(ScenarioError),
    /// The engine could not start or go on.
    Engine(EngineError),
}

impl PilError {
    /// An I/O failure on `path`.
    pub fn io(path: impl Into<PathBuf>, e: &std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            reason: e.to_string(),
        }
    }
}

impl From<OverrideError> for PilError {
    fn from(e: OverrideError) -> Self {
        Self::Override(e)
    }
}

impl From<ScenarioError> for PilError {
    fn from(e: ScenarioError) -> Self {
        Self::Scenario(e)
    }
}

impl From<EngineError> for PilError {
    fn from(e: EngineError) -> Self {
        Self::Engine(e)
    }
}

impl fmt::Display for PilError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ToolsMissing(what) => write!(f, "PIL: missing {}", what.join(" and ")),
            Self::Spawn { program, reason } => {
                write!(f, "cannot start {}: {reason}", program.display())
            }
            Self::Build { stderr } => write!(f, "building the PIL image failed:\n{stderr}"),
            Self::Io { path, reason } => write!(f, "{}: {reason}", path.display()),
            Self::Timeout { limit, log } => {
                write!(
                    f,
                    "QEMU did not finish within {limit:?}; its output:\n{log}"
                )
            }
            Self::QemuFailed { status, log } => {
                write!(f, "QEMU exited with {status}; its output:\n{log}")
            }
            Self::ReplyCount {
                requests,
                replies,
                log,
            } => write!(
                f,
                "{requests} requests but {replies} replies; QEMU said:\n{log}"
            ),
            Self::LockStep {
                requests,
                at,
                reason,
                qemu,
            } => write!(
                f,
                "lock step broke after {requests} requests (at {at:?}): {reason}; {qemu}"
            ),
            Self::Closed => f.write_str("the lock-step session is closed"),
            Self::Refused {
                tick,
                request,
                reply,
            } => write!(f, "after {tick} ticks: {request:?} got {reply:08x?}"),
            Self::TickCount { link, engine } => {
                write!(f, "the link ran {link} ticks, the engine {engine}")
            }
            Self::Override(e) => write!(f, "{e}"),
            Self::Scenario(e) => write!(f, "{e}"),
            Self::Engine(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for PilError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Override(e) => Some(e),
            Self::Scenario(e) => Some(e),
            Self::Engine(e) => Some(e),
            _ => None,
        }
    }
}
