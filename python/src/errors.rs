//! The one mapping from the Rust error types to the Python exceptions of
//! `gfm_va._errors` (`ScenarioError`, `ParamError`, `SweepError`,
//! `SimulationError`, all subclasses of `gfm_va.Error`), each carrying the
//! file and the field path the Rust error names.

use gfm_firmware::ParamError;
use plant_sim::admittance::LoopError;
use plant_sim::engine::EngineError;
use plant_sim::scenario::{OverrideError, ScenarioError, ScenarioErrorKind};
use plant_sim::sweep::SweepError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::Path;

/// An error on its way to Python: the exception class (in
/// `gfm_va._errors`), its message and its attributes.
pub struct Raised {
    class: &'static str,
    message: String,
    file: Option<String>,
    field: Option<String>,
    reason: String,
    extra: Vec<(&'static str, Extra)>,
}

/// A class-specific attribute.
enum Extra {
    Text(String),
    Number(f64),
}

impl Raised {
    fn new(class: &'static str, message: String, reason: String) -> Self {
        Self {
            class,
            message,
            file: None,
            field: None,
            reason,
            extra: Vec::new(),
        }
    }

    pub fn file(mut self, file: &Path) -> Self {
        self.file = Some(file.display().to_string());
        self
    }

    /// A failure of a valid input's computation, in `file`.
    pub fn simulation(file: &Path, e: impl std::fmt::Display) -> Self {
        Self::new(
            "SimulationError",
            format!("{}: {e}", file.display()),
            e.to_string(),
        )
        .file(file)
    }

    /// A refused argument of a Python call (not from a file).
    pub fn argument(field: &str, reason: impl Into<String>) -> Self {
        let reason = reason.into();
        let mut r = Self::new("ScenarioError", format!("`{field}`: {reason}"), reason);
        r.field = Some(field.to_owned());
        r.extra.push(("kind", Extra::Text("invalid".into())));
        r
    }

    /// A firmware parameter error, with the file it came from if any.
    pub fn param(file: Option<&Path>, e: &ParamError) -> Self {
        let message = match file {
            Some(f) => format!("{}: {e}", f.display()),
            None => e.to_string(),
        };
        let mut r = Self::new("ParamError", message, e.to_string());
        r.file = file.map(|f| f.display().to_string());
        r.field = Some(e.param.name().to_owned());
        r.extra.push(("value", Extra::Number(e.value)));
        r
    }

    /// The Python exception.
    pub fn into_pyerr(self, py: Python<'_>) -> PyErr {
        match self.build(py) {
            Ok(e) => e,
            Err(e) => e,
        }
    }

    fn build(self, py: Python<'_>) -> PyResult<PyErr> {
        let class = py.import("gfm_va._errors")?.getattr(self.class)?;
        let kwargs = PyDict::new(py);
        kwargs.set_item("file", self.file)?;
        kwargs.set_item("field", self.field)?;
        kwargs.set_item("reason", self.reason)?;
        for (k, v) in self.extra {
            match v {
                Extra::Text(t) => kwargs.set_item(k, t)?,
                Extra::Number(x) => kwargs.set_item(k, x)?,
            }
        }
        let value = class.call((self.message,), Some(&kwargs))?;
        Ok(PyErr::from_value(value))
    }
}

impl From<ScenarioError> for Raised {
    fn from(e: ScenarioError) -> Self {
        let kind = match e.kind {
            ScenarioErrorKind::Io => "io",
            ScenarioErrorKind::Syntax => "syntax",
            ScenarioErrorKind::Invalid => "invalid",
        };
        let mut r = Self::new("ScenarioError", e.to_string(), e.reason.clone()).file(&e.file);
        r.field = e.field;
        r.extra.push(("kind", Extra::Text(kind.into())));
        r
    }
}

impl From<OverrideError> for Raised {
    fn from(e: OverrideError) -> Self {
        let mut r = Self::new("ScenarioError", e.to_string(), e.reason.clone());
        r.field = Some(e.given);
        r.extra.push(("kind", Extra::Text("invalid".into())));
        r
    }
}

impl From<SweepError> for Raised {
    fn from(e: SweepError) -> Self {
        match e {
            SweepError::Spec(e) => {
                let mut r = Self::new("SweepError", e.to_string(), e.reason.clone()).file(&e.file);
                r.field = e.field;
                r
            }
            e => Self::new("SweepError", e.to_string(), e.to_string()),
        }
    }
}

/// A run's error: the engine refusing an event names the parameter.
pub fn engine(file: &Path, e: &EngineError) -> Raised {
    match e {
        EngineError::Controller { error, .. } => {
            let mut r = Raised::param(Some(file), error);
            r.message = format!("{}: {e}", file.display());
            r
        }
        EngineError::Plant { .. } => Raised::simulation(file, e),
    }
}

/// An analysis' error: a parameter or delay is bad input, the rest a
/// failure of the computation.
pub fn analysis(file: &Path, e: &LoopError) -> Raised {
    match e {
        LoopError::Parameter(p) => Raised::param(Some(file), p),
        LoopError::Delay { .. } => {
            let mut r = Raised::argument("tau_d_s", e.to_string()).file(file);
            r.message = format!("{}: {e}", file.display());
            r
        }
        LoopError::Engine(en) => engine(file, en),
        _ => Raised::simulation(file, e),
    }
}

/// `Result<T, Raised>` -> `PyResult<T>`.
pub trait Raise<T> {
    /// Raises the error as its Python exception.
    fn raise(self, py: Python<'_>) -> PyResult<T>;
}

impl<T, E: Into<Raised>> Raise<T> for Result<T, E> {
    fn raise(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| e.into().into_pyerr(py))
    }
}
