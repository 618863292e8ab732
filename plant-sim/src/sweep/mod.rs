//! Parameter sweeps: a base scenario, axes over any key path
//! ([`crate::scenario::overrides`]), and per case the small-signal verdicts
//! (eigenvalues, generalized Nyquist, `lambda_min` over a band) and
//! optionally the time-domain run (format reference: `docs/sweeps.md`).
//!
//! ```toml
//! base = "../scenarios/sim-imc-ff50.toml"   # relative to the spec file
//! combine = "product"                        # or "zip" (equal lengths)
//! nyquist = true                             # default true
//! time_domain = false                        # default false
//! band_hz = [1.0, 2000.0]                    # lambda_min band (dq frame)
//!
//! [[axes]]
//! key = "converter.f_ff_hz"
//! log = { from = 1.0, to = 2000.0, n = 25 }  # or linear = {...}, or values = [...]
//!
//! [[axes]]
//! key = "converter.va"
//! values = ["conventional", "imc"]
//! ```
//!
//! Cases are numbered from 0 in the order of the product (the last axis
//! fastest) or of the zipped lists. A shard `K/N` takes the cases whose
//! number is `K-1` modulo `N`, so shards are deterministic, balanced and
//! disjoint; [`merge_csv`] puts their rows back in case order, which is the
//! table the unsharded sweep writes.
//!
//! Computing never draws: [`run_cases`] returns a [`Table`]; the CLI writes
//! it and draws the stability map.

mod error;
pub mod map;
pub mod table;

use crate::admittance::stability::{assess, time_domain};
use crate::admittance::{
    sweep as y_sweep, LinearisationOptions, Linearised, LoopSetup, OperatingPoint, OuterLoops,
};
use crate::analysis::nyquist::log_space;
use crate::error::CaseError;
use crate::scenario::overrides::parse_key;
use crate::scenario::{Override, Scenario, ScenarioError};
pub use error::{SweepError, TableError};
use serde::Deserialize;
use std::path::{Path, PathBuf};
pub use table::{Cell, Kind, Table};
use toml::Value;

/// How axes combine.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Combine {
    /// Every combination (the last axis fastest).
    #[default]
    Product,
    /// The `i`-th value of every axis together (equal lengths).
    Zip,
}

/// `from`, `to` and how many points (both ends included).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    /// First value.
    pub from: f64,
    /// Last value.
    pub to: f64,
    /// Number of values (at least 1).
    pub n: usize,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisFile {
    key: String,
    values: Option<Vec<Value>>,
    linear: Option<Range>,
    log: Option<Range>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    x: String,
    y: String,
    facet: Option<String>,
    z: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    description: Option<String>,
    base: String,
    #[serde(default)]
    combine: Combine,
    nyquist: Option<bool>,
    passivity: Option<bool>,
    time_domain: Option<bool>,
    band_hz: Option<[f64; 2]>,
    band_points: Option<usize>,
    axes: Vec<AxisFile>,
    map: Option<MapFile>,
}

/// One axis: a key path and its values.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// The key path (`grid.scr`).
    pub key: String,
    /// Its values, in order.
    pub values: Vec<Value>,
    /// Whether it was given as a log range (the map draws it on a log scale).
    pub log: bool,
}

/// What the stability map shows (by column names of the table).
#[derive(Clone, Debug, PartialEq)]
pub struct MapSpec {
    /// Horizontal axis (an axis key).
    pub x: String,
    /// Vertical axis (an axis key).
    pub y: String,
    /// One panel per value of this axis key, side by side.
    pub facet: Option<String>,
    /// The colour: `max_abs_z` (default) or `nyquist_min_distance`.
    pub z: String,
}

/// A sweep, read and checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    /// Name (the spec file's stem).
    pub name: String,
    /// What it is.
    pub description: String,
    /// The base scenario file.
    pub base: PathBuf,
    /// How axes combine.
    pub combine: Combine,
    /// The axes.
    pub axes: Vec<Axis>,
    /// Run the generalized Nyquist test (and the `f32` eigenvalues).
    pub nyquist: bool,
    /// Compute `lambda_min` of the analytic `Y_outer` over `band_hz`.
    pub passivity: bool,
    /// Run the scenario in the time domain too.
    pub time_domain: bool,
    /// The `lambda_min` band \[Hz, dq frame\].
    pub band_hz: [f64; 2],
    /// Log-spaced points in the band.
    pub band_points: usize,
    /// The stability map, if one is drawn.
    pub map: Option<MapSpec>,
}

/// The most cases one spec may hold. The case list and the table are held
/// in memory (a few hundred bytes a case), and at about 1 ms a case
/// (eigenvalues and Nyquist) ten million cases are a few hours on a
/// laptop's two cores; larger studies are several specs, each sharded.
pub const MAX_CASES: usize = 10_000_000;

/// The most frequencies of the `lambda_min` band.
pub const MAX_BAND_POINTS: usize = 100_000;

impl Spec {
    /// Reads a sweep spec file.
    pub fn load(path: &Path) -> Result<Self, SweepError> {
        let at = |field: &str, m: String| SweepError::Spec(ScenarioError::invalid(path, field, m));
        let text = std::fs::read_to_string(path)
            .map_err(|e| SweepError::Spec(ScenarioError::io(path, &e)))?;
        let f: SpecFile =
            toml::from_str(&text).map_err(|e| SweepError::Spec(ScenarioError::syntax(path, &e)))?;
        let mut axes = Vec::new();
        for (i, a) in f.axes.iter().enumerate() {
            let field = format!("axes[{i}]");
            parse_key(&a.key).map_err(|e| at(&format!("{field}.key"), e.to_string()))?;
            let range = |r: &Range, log: bool| -> Result<Vec<Value>, SweepError> {
                if r.n > MAX_CASES {
                    return Err(at(
                        &field,
                        format!(
                            "n = {} is more than the {MAX_CASES} cases a spec may hold",
                            r.n
                        ),
                    ));
                }
                let ok = r.n >= 1
                    && r.from.is_finite()
                    && r.to.is_finite()
                    && (!log || (r.from > 0.0 && r.to > 0.0));
                if !ok {
                    return Err(at(
                        &field,
                        "a range needs finite ends (positive for log) and n >= 1".into(),
                    ));
                }
                let xs = if log {
                    log_space(r.from, r.to, r.n)
                } else if r.n == 1 {
                    vec![r.from]
                } else {
                    (0..r.n)
                        .map(|k| r.from + (r.to - r.from) * k as f64 / (r.n - 1) as f64)
                        .collect()
                };
                Ok(xs.into_iter().map(Value::Float).collect())
            };
            let (values, log) = match (&a.values, &a.linear, &a.log) {
                (Some(v), None, None) if !v.is_empty() => (v.clone(), false),
                (None, Some(r), None) => (range(r, false)?, false),
                (None, None, Some(r)) => (range(r, true)?, true),
                _ => {
                    return Err(at(
                        &field,
                        "give exactly one of `values` (a non-empty list), `linear` or `log`".into(),
                    ))
                }
            };
            if axes.iter().any(|x: &Axis| x.key == a.key) {
                return Err(at(&field, format!("`{}` is swept twice", a.key)));
            }
            axes.push(Axis {
                key: a.key.clone(),
                values,
                log,
            });
        }
        if axes.is_empty() {
            return Err(at("axes", "no [[axes]]".into()));
        }
        if f.combine == Combine::Product {
            let n = axes
                .iter()
                .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
                .filter(|&n| n <= MAX_CASES);
            if n.is_none() {
                let sizes: Vec<String> = axes.iter().map(|a| a.values.len().to_string()).collect();
                return Err(at(
                    "axes",
                    format!(
                        "the product of the axes ({}) is more than the {MAX_CASES} cases a spec \
                         may hold: split the study into several specs",
                        sizes.join(" x ")
                    ),
                ));
            }
        }
        if let Some(n) = f.band_points.filter(|&n| n > MAX_BAND_POINTS) {
            return Err(at(
                "band_points",
                format!("{n} is more than {MAX_BAND_POINTS}"),
            ));
        }
        if f.combine == Combine::Zip && axes.iter().any(|a| a.values.len() != axes[0].values.len())
        {
            return Err(at("combine", "\"zip\" needs axes of equal length".into()));
        }
        let band_hz = f.band_hz.unwrap_or([1.0, 2000.0]);
        if !(band_hz[0] > 0.0 && band_hz[1] >= band_hz[0] && band_hz[1].is_finite()) {
            return Err(at("band_hz", "need 0 < from <= to".into()));
        }
        let numeric: Vec<&Axis> = axes
            .iter()
            .filter(|a| {
                a.values
                    .iter()
                    .all(|v| v.as_float().or(v.as_integer().map(|i| i as f64)).is_some())
            })
            .collect();
        let map = match f.map {
            Some(m) => {
                for k in [Some(&m.x), Some(&m.y), m.facet.as_ref()]
                    .into_iter()
                    .flatten()
                {
                    if !axes.iter().any(|a| &a.key == k) {
                        return Err(at("map", format!("`{k}` is not an axis")));
                    }
                }
                let z = m.z.unwrap_or_else(|| "max_abs_z".into());
                if !["max_abs_z", "nyquist_min_distance"].contains(&z.as_str()) {
                    return Err(at(
                        "map.z",
                        format!("`{z}`: max_abs_z or nyquist_min_distance"),
                    ));
                }
                Some(MapSpec {
                    x: m.x,
                    y: m.y,
                    facet: m.facet,
                    z,
                })
            }
            None if axes.len() == 2 && numeric.len() == 2 => Some(MapSpec {
                x: axes[0].key.clone(),
                y: axes[1].key.clone(),
                facet: None,
                z: "max_abs_z".into(),
            }),
            None => None,
        };
        Ok(Spec {
            name: path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            description: f.description.unwrap_or_default(),
            base: path.parent().unwrap_or(Path::new("")).join(&f.base),
            combine: f.combine,
            axes,
            nyquist: f.nyquist.unwrap_or(true),
            passivity: f.passivity.unwrap_or(true),
            time_domain: f.time_domain.unwrap_or(false),
            band_hz,
            band_points: f.band_points.unwrap_or(200).max(2),
            map,
        })
    }

    /// Number of cases.
    pub fn len(&self) -> usize {
        match self.combine {
            Combine::Product => self.axes.iter().map(|a| a.values.len()).product(),
            Combine::Zip => self.axes.first().map_or(0, |a| a.values.len()),
        }
    }

    /// Whether there are no cases.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The axis values of case `i` (one per axis).
    pub fn case(&self, i: usize) -> Vec<Value> {
        match self.combine {
            Combine::Zip => self.axes.iter().map(|a| a.values[i].clone()).collect(),
            Combine::Product => {
                let mut rest = i;
                let mut out = vec![Value::Boolean(false); self.axes.len()];
                for (k, a) in self.axes.iter().enumerate().rev() {
                    out[k] = a.values[rest % a.values.len()].clone();
                    rest /= a.values.len();
                }
                out
            }
        }
    }

    /// The cases of shard `k` of `n` (1-based `k`), or all.
    pub fn cases(&self, shard: Option<Shard>) -> Vec<usize> {
        (0..self.len())
            .filter(|i| shard.is_none_or(|s| i % s.n == s.k - 1))
            .collect()
    }

    /// The table's columns.
    pub fn columns(&self) -> Vec<(String, Kind)> {
        let mut c = vec![("case".to_owned(), Kind::Int)];
        for a in &self.axes {
            let numeric = a.values.iter().all(|v| v.is_float() || v.is_integer());
            c.push((
                a.key.clone(),
                if numeric { Kind::Float } else { Kind::Text },
            ));
        }
        let f = |n: &str, k| (n.to_owned(), k);
        c.extend([
            f("eigen_stable", Kind::Bool),
            f("max_abs_z", Kind::Float),
            f("dominant_hz", Kind::Float),
            f("dominant_growth_per_s", Kind::Float),
            f("nyquist_verdict", Kind::Text),
            f("nyquist_min_distance", Kind::Float),
            f("lambda_min_pu", Kind::Float),
            f("lambda_min_hz", Kind::Float),
        ]);
        if self.time_domain {
            c.extend([
                f("td_stable", Kind::Bool),
                f("final_p_pu", Kind::Float),
                f("final_q_pu", Kind::Float),
            ]);
        }
        c.extend([f("warnings", Kind::Text), f("error", Kind::Text)]);
        c
    }
}

/// A slice of a sweep: shard `k` (1-based) of `n`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// Which, `1..=n`.
    pub k: usize,
    /// Of how many.
    pub n: usize,
}

impl std::str::FromStr for Shard {
    type Err = SweepError;
    fn from_str(s: &str) -> Result<Self, SweepError> {
        let bad = || SweepError::Shard {
            given: s.to_owned(),
        };
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (k, n): (usize, usize) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if k >= 1 && k <= n {
            Ok(Shard { k, n })
        } else {
            Err(bad())
        }
    }
}

fn cell_of(v: &Value, kind: Kind) -> Cell {
    match (v, kind) {
        (Value::Float(x), Kind::Float) => Cell::Float(*x),
        (Value::Integer(i), Kind::Float) => Cell::Float(*i as f64),
        (Value::String(s), _) => Cell::Text(s.clone()),
        (other, _) => Cell::Text(other.to_string()),
    }
}

/// Evaluates case `i` of `spec`: one table row.
pub fn evaluate(spec: &Spec, i: usize) -> Vec<Cell> {
    let columns = spec.columns();
    let values = spec.case(i);
    let mut row = vec![Cell::Int(i as i64)];
    row.extend(
        values
            .iter()
            .zip(&columns[1..])
            .map(|(v, (_, k))| cell_of(v, *k)),
    );
    let n_results = columns.len() - row.len();
    let mut results = vec![Cell::Null; n_results];
    let mut warnings: Vec<String> = Vec::new();
    let error = match analyse_case(spec, &values, &mut results, &mut warnings) {
        Ok(()) => Cell::Null,
        Err(e) => Cell::Text(e.to_string()),
    };
    let n = results.len();
    results[n - 2] = if warnings.is_empty() {
        Cell::Null
    } else {
        Cell::Text(warnings.join("; "))
    };
    results[n - 1] = error;
    row.extend(results);
    row
}

/// Fills `out` (the result columns after the axes) for one case.
fn analyse_case(
    spec: &Spec,
    values: &[Value],
    out: &mut [Cell],
    warnings: &mut Vec<String>,
) -> Result<(), CaseError> {
    let sets: Vec<Override> = spec
        .axes
        .iter()
        .zip(values)
        .map(|(a, v)| Override::new(&a.key, v.clone()))
        .collect::<Result<_, _>>()?;
    let scenario = Scenario::load_with(&spec.base, &sets)?;
    let setup = LoopSetup::default();
    let eigen = if spec.nyquist {
        let a = assess(&scenario, &setup, 0)?;
        out[4] = Cell::Text(format!("{:?}", a.nyquist.verdict).to_lowercase());
        out[5] = Cell::Float(a.nyquist.min_distance_to_critical);
        warnings.extend(a.nyquist.warnings.iter().map(|w| format!("nyquist: {w:?}")));
        if !a.agree {
            warnings.push("eigenvalue, f32 and Nyquist verdicts disagree".into());
        }
        a.eigen
    } else {
        Linearised::new::<f64>(&scenario, &setup, &LinearisationOptions::default())?.verdict()
    };
    out[0] = Cell::Bool(eigen.stable);
    out[1] = Cell::Float(eigen.dominant.abs_z);
    out[2] = Cell::Float(eigen.dominant.f_hz);
    out[3] = Cell::Float(eigen.dominant.growth_per_s);
    if spec.passivity {
        let s = setup.apply(&scenario)?;
        let op = OperatingPoint::solve_network(
            &s.design,
            &s.topology,
            &s.grid,
            s.operating_point.p_r_pu,
            s.operating_point.q_r_pu,
        )?;
        let outer = OuterLoops::new(&s.design, &op, setup.tau_d_s(&s))?;
        let rows = y_sweep(
            &outer,
            s.design.bases.z_ohm,
            spec.band_hz[0],
            spec.band_hz[1],
            spec.band_points,
        );
        if let Some(r) = rows
            .iter()
            .filter(|r| r.lambda_min_pu.is_finite())
            .min_by(|a, b| a.lambda_min_pu.total_cmp(&b.lambda_min_pu))
        {
            out[6] = Cell::Float(r.lambda_min_pu);
            out[7] = Cell::Float(r.f_hz);
        }
    }
    if spec.time_domain {
        let td = time_domain(&scenario, false)?;
        out[8] = Cell::Bool(td.all_stable());
        out[9] = Cell::Float(td.final_.p_pu);
        out[10] = Cell::Float(td.final_.q_pu);
        if td.all_stable() != eigen.stable {
            warnings.push("time-domain and eigenvalue verdicts disagree".into());
        }
    }
    Ok(())
}

/// Runs `cases` of `spec` on rayon's pool, calling `done` after each one
/// (for a progress bar); rows in case order.
pub fn run_cases(spec: &Spec, cases: &[usize], done: impl Fn() + Sync) -> Table {
    use rayon::prelude::*;
    let rows = cases
        .par_iter()
        .map(|&i| {
            let row = evaluate(spec, i);
            done();
            row
        })
        .collect();
    Table {
        columns: spec.columns(),
        rows,
    }
}

/// Joins the CSV texts of shards into the table the unsharded sweep writes:
/// the same header (refused otherwise), the rows in case order, each case
/// exactly once and none missing (up to `expected` cases when given, else
/// up to the largest).
pub fn merge_csv(
    shards: &[(String, String)],
    expected: Option<usize>,
) -> Result<String, SweepError> {
    let mut header: Option<&str> = None;
    let mut rows: Vec<(usize, &str)> = Vec::new();
    for (name, text) in shards {
        let records = table::csv_records(text);
        let Some((&h, body)) = records.split_first() else {
            return Err(SweepError::EmptyShard {
                shard: name.clone(),
            });
        };
        match header {
            None => header = Some(h),
            Some(first) if first != h => {
                return Err(SweepError::OtherColumns {
                    shard: name.clone(),
                })
            }
            Some(_) => {}
        }
        for r in body {
            let case = r
                .split(',')
                .next()
                .and_then(|c| c.parse::<usize>().ok())
                .ok_or_else(|| SweepError::NoCaseNumber {
                    shard: name.clone(),
                    row: (*r).to_owned(),
                })?;
            rows.push((case, r));
        }
    }
    rows.sort_by_key(|r| r.0);
    for (want, (got, _)) in rows.iter().enumerate() {
        if *got != want {
            return Err(if *got < want {
                SweepError::CaseTwice { case: *got }
            } else {
                SweepError::CaseMissing { case: want }
            });
        }
    }
    if let Some(n) = expected {
        if rows.len() != n {
            return Err(SweepError::CaseCount {
                held: rows.len(),
                expected: n,
            });
        }
    }
    let mut out = String::new();
    out.push_str(header.unwrap_or(""));
    out.push('\n');
    for (_, r) in rows {
        out.push_str(r);
        out.push('\n');
    }
    Ok(out)
}
