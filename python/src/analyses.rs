//! The frequency-domain analyses and the sweep, for `gfm_va.admittance`,
//! `gfm_va.stability` and `gfm_va.sweep`.

use crate::errors::{self, Raised};
use crate::{f64_bytes, load, Column};
use gfm_firmware::Feedforward;
use nalgebra::Matrix2;
use num_complex::Complex64;
use plant_sim::admittance::stability::{assess, feedforward_cases};
use plant_sim::admittance::{
    analytic_pu, measured_pu, sweep_at, LinearisationOptions, Linearised, LoopError, LoopSetup,
    MeasureOptions, SweepRow,
};
use plant_sim::analysis::nyquist::log_space;
use plant_sim::analysis::passivity::lambda_min;
use plant_sim::sweep::{run_cases, Cell, Kind, Spec};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::path::PathBuf;

/// How `admittance` obtains Y (the CLI's `--method`).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Method {
    Analytic,
    Linearised,
    Measured,
}

type Rows = Vec<(f64, Matrix2<Complex64>)>;

fn rows(r: &[SweepRow]) -> Rows {
    r.iter().map(|r| (r.f_hz, r.y_pu)).collect()
}

/// The options of `gfm_va.admittance` after `method` and `f_hz` (the CLI's
/// options of the same names), as the dict the Python side passes.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct AdmittanceOptions {
    loops: String,
    tau_d_s: Option<f64>,
    f_ff_hz: Option<f64>,
    without_cg: bool,
    amplitude_pu: f64,
    multitone: bool,
    f64: Option<bool>,
}

/// `gfm_va.admittance`'s native half: `(f_hz, Y, lambda_min)` as bytes
/// (`Y` row-major complex128, four entries per frequency).
#[pyfunction]
pub fn admittance<'py>(
    py: Python<'py>,
    path: PathBuf,
    method: &str,
    f_hz: Option<Vec<u8>>,
    set: Vec<(String, Bound<'py, PyAny>)>,
    options: AdmittanceOptions,
) -> PyResult<(
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
)> {
    let AdmittanceOptions {
        loops,
        tau_d_s,
        f_ff_hz,
        without_cg,
        amplitude_pu,
        multitone,
        f64: double,
    } = options;
    let arg = |field: &str, reason: String| Raised::argument(field, reason).into_pyerr(py);
    let method = match method {
        "analytic" => Method::Analytic,
        "linearised" | "linearized" => Method::Linearised,
        "measured" => Method::Measured,
        m => {
            return Err(arg(
                "method",
                format!("{m:?}: one of \"analytic\", \"linearised\", \"measured\""),
            ))
        }
    };
    let outer = match loops.as_str() {
        "outer" => true,
        "inner" => false,
        l => return Err(arg("loops", format!("{l:?}: \"outer\" or \"inner\""))),
    };
    let scenario = load(py, &path, &set)?;
    let ts = scenario.ts_s();
    let sampled = method != Method::Analytic;
    if sampled && !outer {
        return Err(arg(
            "loops",
            "\"inner\" is for method=\"analytic\": the implemented loop (linearised, measured) always runs its outer loops".into(),
        ));
    }
    let f_nyq = 0.5 / ts;
    let f_hz: Vec<f64> = match f_hz {
        Some(b) => b
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect(),
        None => log_space(
            1.0,
            if sampled {
                2000f64.min(0.95 * f_nyq)
            } else {
                2000.0
            },
            100,
        ),
    };
    if let Some(f) = f_hz.iter().find(|f| !(f.is_finite() && **f > 0.0)) {
        return Err(arg(
            "f_hz",
            format!("{f} Hz: frequencies must be finite and positive"),
        ));
    }
    if let Some(f) = f_hz.iter().find(|f| sampled && **f >= f_nyq) {
        return Err(arg(
            "f_hz",
            format!("{f} Hz: the sampled loop's admittance is defined below f_s/2 = {f_nyq} Hz"),
        ));
    }
    if !(amplitude_pu.is_finite() && amplitude_pu > 0.0 && amplitude_pu <= 0.2) {
        return Err(arg(
            "amplitude_pu",
            format!("{amplitude_pu} pu: need 0 < a <= 0.2"),
        ));
    }
    if let Some(f) = f_ff_hz.filter(|f| f.is_nan() || *f < 0.0) {
        return Err(arg(
            "f_ff_hz",
            format!("{f}: need 0 (off), a cut-off below f_s/2, or inf"),
        ));
    }
    if let Some(tau) = tau_d_s.filter(|t| !(t.is_finite() && *t >= 0.0)) {
        return Err(arg("tau_d_s", format!("{tau} s: need a finite delay >= 0")));
    }
    let mut setup = LoopSetup {
        feedforward: f_ff_hz.map(Feedforward::from_f_ff_hz),
        computation_delay_periods: None,
        without_capacitor: without_cg,
    };
    if let (true, Some(tau)) = (sampled, tau_d_s) {
        setup.computation_delay_periods = Some(
            LoopSetup::delay_periods_for(tau, ts)
                .map_err(|e| errors::analysis(&scenario.file, &e).into_pyerr(py))?,
        );
    }
    let rows: Result<Rows, LoopError> = py.detach(|| match method {
        Method::Analytic => analytic_pu(&scenario, &setup, outer, tau_d_s, &f_hz).map(|r| rows(&r)),
        Method::Linearised => {
            let opts = LinearisationOptions::default();
            let lin = if double.unwrap_or(true) {
                Linearised::new::<f64>(&scenario, &setup, &opts)
            } else {
                Linearised::new::<f32>(&scenario, &setup, &opts)
            }?;
            Ok(sweep_at(&lin, lin.z_base_ohm, &f_hz)
                .iter()
                .map(|r| (r.f_hz, r.y_pu))
                .collect())
        }
        Method::Measured => {
            let opts = MeasureOptions {
                amplitude_pu,
                ..MeasureOptions::default()
            };
            let points = if double.unwrap_or(false) {
                measured_pu::<f64>(&scenario, &setup, &opts, multitone, &f_hz, &|| ())
            } else {
                measured_pu::<f32>(&scenario, &setup, &opts, multitone, &f_hz, &|| ())
            }?;
            Ok(points.iter().map(|(r, _)| (r.f_hz, r.y_pu)).collect())
        }
    });
    let rows = rows.map_err(|e| errors::analysis(&scenario.file, &e).into_pyerr(py))?;
    let y = rows.iter().flat_map(|(_, y)| {
        [y[(0, 0)], y[(0, 1)], y[(1, 0)], y[(1, 1)]]
            .into_iter()
            .flat_map(|v| [v.re, v.im])
    });
    Ok((
        f64_bytes(py, rows.iter().map(|r| r.0)),
        f64_bytes(py, y),
        f64_bytes(py, rows.iter().map(|r| lambda_min(&r.1))),
    ))
}

/// Leading modes in a case's `modes` (the CLI's `--modes` default).
const MODES: usize = 6;

/// `gfm_va.stability`'s native half: the JSON of `stability --json`, each
/// case with `all_modes` (every mode, largest `|z|` first) beside.
#[pyfunction]
pub fn stability(
    py: Python<'_>,
    path: PathBuf,
    set: Vec<(String, Bound<'_, PyAny>)>,
    f_ff_hz: Option<f64>,
    without_cg: bool,
) -> PyResult<String> {
    let scenario = load(py, &path, &set)?;
    let cases = match f_ff_hz {
        Some(f) if f.is_nan() || f < 0.0 => {
            return Err(Raised::argument(
                "f_ff_hz",
                format!("{f}: need 0 (off), a cut-off below f_s/2, or inf"),
            )
            .into_pyerr(py))
        }
        Some(f) => vec![(0.0, Feedforward::from_f_ff_hz(f))],
        None => feedforward_cases(&scenario),
    };
    let assessed = py.detach(|| {
        cases
            .iter()
            .map(|&(t0, ff)| {
                let setup = LoopSetup {
                    feedforward: Some(ff),
                    without_capacitor: without_cg,
                    ..LoopSetup::default()
                };
                assess(&scenario, &setup, usize::MAX).map(|a| (t0, a))
            })
            .collect::<Result<Vec<_>, _>>()
    });
    let assessed = assessed.map_err(|e| errors::analysis(&scenario.file, &e).into_pyerr(py))?;
    let all_agree = assessed.iter().all(|(_, a)| a.agree);
    let cases: Vec<serde_json::Value> = assessed
        .into_iter()
        .map(|(t0, mut a)| {
            let all = serde_json::json!(a.modes);
            a.modes.truncate(MODES);
            let mut case = a.case_json(t0);
            if let Some(obj) = case.as_object_mut() {
                obj.insert("all_modes".into(), all);
            }
            case
        })
        .collect();
    Ok(serde_json::json!({
        "scenario": scenario.name,
        "file": scenario.file.display().to_string(),
        "ts_s": scenario.ts_s(),
        "cases": cases,
        "all_agree": all_agree,
    })
    .to_string())
}

/// `gfm_va.sweep`'s native half: the spec's name and the table's columns.
#[pyfunction]
pub fn sweep(
    py: Python<'_>,
    spec: PathBuf,
    jobs: Option<usize>,
) -> PyResult<(String, Vec<Column>)> {
    let s = Spec::load(&spec).map_err(|e| Raised::from(e).file(&spec).into_pyerr(py))?;
    let cases = s.cases(None);
    let table = py.detach(|| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(jobs.unwrap_or(0))
            .build()
            .map(|pool| pool.install(|| run_cases(&s, &cases, || ())))
    });
    let table = table.map_err(|e| Raised::simulation(&spec, e).into_pyerr(py))?;
    let mut columns = Vec::with_capacity(table.columns.len());
    for (i, (name, kind)) in table.columns.iter().enumerate() {
        let cells = table.rows.iter().map(|r| r.get(i).unwrap_or(&Cell::Null));
        let has_null = cells.clone().any(|c| *c == Cell::Null);
        let column: Column = match kind {
            Kind::Float => {
                let xs = cells.map(|c| match c {
                    Cell::Float(x) => *x,
                    Cell::Int(i) => *i as f64,
                    _ => f64::NAN,
                });
                (name.clone(), "f64", f64_bytes(py, xs).into_any().unbind())
            }
            Kind::Int if !has_null => {
                let bytes: Vec<u8> = cells
                    .flat_map(|c| {
                        match c {
                            Cell::Int(i) => *i,
                            _ => 0,
                        }
                        .to_le_bytes()
                    })
                    .collect();
                (
                    name.clone(),
                    "i64",
                    PyBytes::new(py, &bytes).into_any().unbind(),
                )
            }
            Kind::Bool if !has_null => {
                let bs: Vec<bool> = cells.map(|c| *c == Cell::Bool(true)).collect();
                (
                    name.clone(),
                    "bool",
                    bs.into_pyobject(py)?.into_any().unbind(),
                )
            }
            _ => {
                let objs: Vec<Py<PyAny>> = cells.map(|c| cell(py, c)).collect::<PyResult<_>>()?;
                (
                    name.clone(),
                    "object",
                    objs.into_pyobject(py)?.into_any().unbind(),
                )
            }
        };
        columns.push(column);
    }
    Ok((s.name.clone(), columns))
}

fn cell(py: Python<'_>, c: &Cell) -> PyResult<Py<PyAny>> {
    Ok(match c {
        Cell::Int(i) => i.into_pyobject(py)?.into_any().unbind(),
        Cell::Float(x) => x.into_pyobject(py)?.into_any().unbind(),
        Cell::Bool(b) => b.into_pyobject(py)?.to_owned().into_any().unbind(),
        Cell::Text(t) => t.into_pyobject(py)?.into_any().unbind(),
        Cell::Null => py.None(),
    })
}
