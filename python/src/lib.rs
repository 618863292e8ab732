//! `gfm_va._native`: the Python extension module under the `gfm_va`
//! package (`python/gfm_va/__init__.py` wraps it into numpy arrays and
//! result objects).
//!
//! - `run`: a scenario in the time domain, the `plant-sim run` engine
//!   (`plant_sim::engine`, `engine::summary`);
//! - `admittance`: the converter's dq admittance by the three methods of
//!   `plant_sim::admittance`;
//! - `stability`: `plant_sim::admittance::stability::assess` per
//!   feedforward in force;
//! - `sweep`: `plant_sim::sweep::run_cases` over a spec;
//! - `Controller` (module `controller`): `gfm_firmware::Controller<f32>`.
//!
//! Every computation runs with the GIL released (`Python::detach`), so
//! Python threads run cases in parallel. Errors go through `errors`, the
//! one mapping to the Python exceptions.

mod analyses;
mod controller;
mod errors;
mod overrides;

use errors::{Raise, Raised};
use gfm_firmware::Real;
use plant_sim::engine::summary::{Summary, SummaryBuilder};
use plant_sim::engine::{Engine, EngineError};
use plant_sim::output::{sample_numbers, CSV_COLUMNS};
use plant_sim::scenario::Scenario;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::path::PathBuf;
use std::time::Instant;

/// A column for Python: its name, `"f64"` / `"i64"` (little-endian bytes),
/// `"bool"` or `"object"` (a list), and the payload.
type Column = (String, &'static str, Py<PyAny>);

/// `f64`s as little-endian bytes (numpy reads them with `frombuffer`).
fn f64_bytes<'py>(py: Python<'py>, xs: impl IntoIterator<Item = f64>) -> Bound<'py, PyBytes> {
    let bytes: Vec<u8> = xs.into_iter().flat_map(f64::to_le_bytes).collect();
    PyBytes::new(py, &bytes)
}

/// Loads `path` with the `set` overrides: the scenario every function
/// starts from.
fn load(py: Python<'_>, path: &PathBuf, set: &[(String, Bound<'_, PyAny>)]) -> PyResult<Scenario> {
    let sets = overrides::from_python(py, set)?;
    Scenario::load_with(path, &sets).raise(py)
}

/// Bytes kept in memory per row of the columns (23 numbers and a status).
const ROW_BYTES: u64 = 24 * 8;

/// One run: the summary and every `decimate`-th sample's columns.
struct Run {
    summary: Summary,
    numbers: Vec<Vec<f64>>,
    status: Vec<&'static str>,
    wall_s: f64,
}

fn simulate<T: Real>(scenario: &Scenario, decimate: u64, float: &str) -> Result<Run, EngineError> {
    let started = Instant::now();
    let mut engine = Engine::<T>::new(scenario)?;
    let rows = (engine.ticks_total() / decimate + 1) as usize;
    let mut numbers = vec![Vec::with_capacity(rows); CSV_COLUMNS.len() - 1];
    let mut status = Vec::with_capacity(rows);
    let mut summary = SummaryBuilder::new(scenario, float);
    engine.run(|e| {
        let s = e.sample();
        summary.push(&s);
        if (e.ticks_done() - 1) % decimate == 0 {
            for (col, x) in numbers.iter_mut().zip(sample_numbers(&s)) {
                col.push(x);
            }
            status.push(s.status.name());
        }
    })?;
    Ok(Run {
        summary: summary.finish(),
        numbers,
        status,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// `gfm_va.run`'s native half: the summary as the JSON text of `run
/// --json` (with `wall_s`, without `outputs`) and the columns.
#[pyfunction]
fn run(
    py: Python<'_>,
    path: PathBuf,
    set: Vec<(String, Bound<'_, PyAny>)>,
    duration_s: Option<f64>,
    decimate: u64,
    double: bool,
) -> PyResult<(String, Vec<Column>)> {
    let mut scenario = load(py, &path, &set)?;
    if let Some(d) = duration_s {
        scenario = scenario.with_duration(d).raise(py)?;
    }
    if decimate == 0 {
        return Err(
            Raised::argument("decimate", "must be at least 1 (1 = every period)").into_pyerr(py),
        );
    }
    let rows = scenario.ticks() / decimate + 1;
    let need = rows.saturating_mul(ROW_BYTES);
    if plant_sim::resources::available_memory_bytes()
        .is_some_and(|have| need as f64 > 0.8 * have as f64)
    {
        let reason = format!(
            "{rows} rows of columns need about {:.2} GiB, more than the memory available: \
             keep fewer with decimate=N, or shorten the run",
            need as f64 / f64::from(1u32 << 30)
        );
        return Err(Raised::argument("decimate", reason).into_pyerr(py));
    }
    let result = py.detach(|| {
        if double {
            simulate::<f64>(&scenario, decimate, "f64")
        } else {
            simulate::<f32>(&scenario, decimate, "f32")
        }
    });
    let r = result.map_err(|e| errors::engine(&scenario.file, &e).into_pyerr(py))?;
    let mut summary = serde_json::to_value(&r.summary)
        .map_err(|e| Raised::simulation(&scenario.file, e).into_pyerr(py))?;
    if let Some(obj) = summary.as_object_mut() {
        obj.insert("wall_s".into(), serde_json::json!(r.wall_s));
    }
    let mut columns: Vec<Column> = CSV_COLUMNS
        .iter()
        .zip(r.numbers)
        .map(|(name, xs)| {
            (
                (*name).to_owned(),
                "f64",
                f64_bytes(py, xs).into_any().unbind(),
            )
        })
        .collect();
    let status = r.status.into_pyobject(py)?.into_any().unbind();
    columns.push(("status".to_owned(), "object", status));
    Ok((summary.to_string(), columns))
}

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(analyses::admittance, m)?)?;
    m.add_function(wrap_pyfunction!(analyses::stability, m)?)?;
    m.add_function(wrap_pyfunction!(analyses::sweep, m)?)?;
    m.add_class::<controller::Controller>()?;
    m.add_class::<controller::TickOutput>()?;
    Ok(())
}
