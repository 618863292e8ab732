//! Scenarios as data: a converter, a grid, an operating point and timed
//! events, read from TOML files in `params/` and checked before anything
//! runs (format reference: `docs/scenarios.md`).
//!
//! A scenario file names a converter file and a grid file (paths relative to
//! the file that names them) and may override any of their fields:
//!
//! ```toml
//! converter = { file = "../converters/table-i.toml", va = "conventional" }
//! grid = "../grids/table-i-scr18.toml"
//!
//! \[run\]
//! duration_s = 6.0
//! computation_delay_periods = 1   # tau_d = 1.5 T_s
//!
//! \[operating_point\]
//! p_r_pu = 0.5
//! q_r_pu = 0.3
//! ramp_s = 0.5
//!
//! \[analysis\]
//! settle_s = 1.0
//!
//! [\[events\]]
//! t_s = 4.0
//! f_ff_hz = 1500
//! ```
//!
//! [`Scenario::load`] resolves the layers, validates every value (the
//! controller parameters through `gfm_firmware::Params::design`, so its
//! [`gfm_firmware::ParamError`] message is reused; the network through the plant's
//! checks) and returns a [`Scenario`] in SI units, or a [`ScenarioError`]
//! naming the file, the field and the reason. Nothing here panics.

mod converter;
mod error;
mod events;
mod layers;
mod network;
pub mod overrides;
pub mod plausible;
mod spec;

pub use converter::load_converter;
pub use error::{ScenarioError, ScenarioErrorKind};
pub use events::{Action, Channel, Event};
pub use overrides::{Override, OverrideError};

use crate::plant::{FilterParams, GridParams, SensorModel, Topology};
use converter::resolve_converter;
use events::{resolve_event, EventContext};
use gfm_firmware::{check_power_references, Design, Feedforward, Params};
use layers::{resolve_layers, Namer};
use spec::{GridSpec, ImpedanceSpec, ScenarioSpec};
use std::path::{Path, PathBuf};

/// The power references and how they are reached from zero at start-up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerSetpoint {
    /// Active-power reference `P_r` \[pu\].
    pub p_r_pu: f64,
    /// Reactive-power reference `Q_r` \[pu\].
    pub q_r_pu: f64,
    /// Duration of the linear ramp of `P_r`, `Q_r` from 0 \[s\] (0: a step).
    pub ramp_s: f64,
}

/// A validated scenario, SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// The file's stem (`sim-conv-ff-step`).
    pub name: String,
    /// The scenario file.
    pub file: PathBuf,
    /// Its description, if any.
    pub description: String,
    /// Controller parameters (what `Controller::new` gets).
    pub converter: Params<f64>,
    /// Their validated SI design values (bases, `T_s`, `L_f`, ...).
    pub design: Design<f64>,
    /// Dc-link voltage \[V\] (ideal source).
    pub v_dc_v: f64,
    /// Grid at `t = 0`.
    pub grid: GridParams,
    /// What follows the converter-side filter inductor (L or LCL filter).
    pub topology: Topology,
    /// Run length \[s\].
    pub duration_s: f64,
    /// Control periods between sampling and the period the result is
    /// applied in: 1 = `tau_d = 1.5 T_s` (computation delay plus PWM hold,
    /// the paper's), 0 = `tau_d = 0.5 T_s` (PWM hold only).
    pub computation_delay_periods: u32,
    /// Operating point and start-up ramp.
    pub operating_point: PowerSetpoint,
    /// Start of the first analysed segment \[s\]; before it the start-up
    /// transient is not analysed.
    pub settle_s: f64,
    /// Oscillations that stay below this amplitude in a segment \[pu\] are
    /// reported as none (below the resolution of a real measurement; the
    /// controller's own `f32` rounding sits far below it).
    pub floor_pu: f64,
    /// Sensor errors (ideal by default).
    pub sensors: SensorModel,
    /// Events sorted by time (file order kept for equal times).
    pub events: Vec<Event>,
}

impl Scenario {
    /// Reads, resolves and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        Self::load_with(path, &[])
    }

    /// Reads a scenario file with `overrides` written into it (see
    /// [`overrides`]), then resolves and validates it as [`load`](Self::load)
    /// does.
    pub fn load_with(
        path: impl AsRef<Path>,
        overrides: &[Override],
    ) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::io(path, &e))?;
        Self::parse_with(&text, path, overrides)
    }

    /// Resolves and validates scenario text as if read from `path` (which
    /// names the scenario in errors and anchors relative file names).
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        Self::parse_with(text, path, &[])
    }

    /// [`parse`](Self::parse) with `overrides` written into the text first.
    pub fn parse_with(
        text: &str,
        path: &Path,
        overrides: &[Override],
    ) -> Result<Self, ScenarioError> {
        let spec: ScenarioSpec =
            toml::from_str(text).map_err(|e| ScenarioError::syntax(path, &e))?;
        if overrides.is_empty() {
            return resolve(spec, path, &overrides::Applied::default());
        }
        let mut doc: toml::Table =
            toml::from_str(text).map_err(|e| ScenarioError::syntax(path, &e))?;
        let applied = overrides::apply(&mut doc, overrides)
            .map_err(|e| ScenarioError::invalid(path, e.given, e.reason))?;
        let spec: ScenarioSpec = toml::Value::Table(doc).try_into().map_err(|e| {
            let mut e = ScenarioError::syntax(path, &e);
            e.reason = format!("with --set: {}", e.reason);
            e
        })?;
        resolve(spec, path, &applied)
    }

    /// The same scenario with another run length: events must still fall
    /// inside the run.
    pub fn with_duration(mut self, duration_s: f64) -> Result<Self, ScenarioError> {
        let why = "from --duration";
        check_duration(&self.file, "run.duration_s", duration_s, why)?;
        self.duration_s = duration_s;
        check_times(&self, why)?;
        Ok(self)
    }

    /// Control period `T_s` \[s\].
    pub fn ts_s(&self) -> f64 {
        self.design.ts_s
    }

    /// Control periods in the run.
    pub fn ticks(&self) -> u64 {
        ticks_until(self.duration_s, self.ts_s())
    }

    /// The converter's L filter, as the plant simulates it (the values the
    /// controller was designed with: no model mismatch).
    pub fn filter(&self) -> FilterParams {
        FilterParams {
            l_f_h: self.design.l_f_h,
            r_f_ohm: self.design.r_f_ohm,
        }
    }

    /// The feedforward in force at `t = 0`.
    pub fn feedforward(&self) -> Feedforward<f64> {
        self.converter.feedforward
    }
}

/// First control instant index `k` with `k T_s >= t_s` (tolerant of the
/// rounding of `t_s / T_s`).
pub fn ticks_until(t_s: f64, ts_s: f64) -> u64 {
    let k = (t_s / ts_s - 1e-9).ceil();
    if k > 0.0 {
        k as u64
    } else {
        0
    }
}

// ---------------------------------------------------------------------------
// Resolution and validation
// ---------------------------------------------------------------------------

fn resolve(
    spec: ScenarioSpec,
    path: &Path,
    applied: &overrides::Applied,
) -> Result<Scenario, ScenarioError> {
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();

    // Converter.
    let (converter, design, v_dc_v) =
        resolve_converter(spec.converter.0, path, "converter", "converter.file")?;

    // Grid.
    let (mut grid_spec, grid_origin) = resolve_layers(spec.grid.0, path, "grid.file", 0)?;
    for &(section, field) in &applied.cleared {
        if section == "grid" {
            grid_spec.clear(field);
        }
    }
    let gnamer = Namer {
        scenario: path,
        section: "grid",
        origin: &grid_origin,
    };
    let grid = grid_params(&grid_spec, &gnamer, &design)?;

    // Run.
    let run = spec.run;
    check_duration(path, "run.duration_s", run.duration_s, "")?;
    if run.computation_delay_periods > 1 {
        return Err(ScenarioError::invalid(
            path,
            "run.computation_delay_periods",
            format!(
                "{} is not supported: 1 (tau_d = 1.5 T_s, the paper's) or 0 (tau_d = 0.5 T_s)",
                run.computation_delay_periods
            ),
        ));
    }

    // Operating point, through the firmware's own check.
    let op = spec.operating_point;
    check_references(path, "operating_point", Some(op.p_r_pu), Some(op.q_r_pu))?;
    if !(op.ramp_s.is_finite() && op.ramp_s >= 0.0) {
        return Err(ScenarioError::invalid(
            path,
            "operating_point.ramp_s",
            format!("{} s: must be a finite time >= 0", op.ramp_s),
        ));
    }

    let sensors = sensor_model(path, spec.sensors.unwrap_or_default())?;
    let topology = network::resolve_network(&spec.network, path, &design)?;

    // Events.
    let mut events = Vec::with_capacity(spec.events.len());
    let mut z_g = (grid.l_g_h, grid.r_g_ohm, grid.c_g_f);
    let mut f_grid = grid.f_hz;
    for (i, ev) in spec.events.iter().enumerate() {
        events.push(resolve_event(
            ev,
            &EventContext {
                file: path,
                index: i,
                converter: &converter,
                design: &design,
                grid: &grid,
                filter: FilterParams {
                    l_f_h: design.l_f_h,
                    r_f_ohm: design.r_f_ohm,
                },
                topology,
            },
            &mut z_g,
            &mut f_grid,
        )?);
    }
    // Stable: equal times keep file order.
    let mut order: Vec<usize> = (0..events.len()).collect();
    order.sort_by(|&a, &b| events[a].t_s.total_cmp(&events[b].t_s));
    let events = order.into_iter().map(|i| events[i].clone()).collect();

    let scenario = Scenario {
        name,
        file: path.to_owned(),
        description: spec.description.unwrap_or_default(),
        converter,
        design,
        v_dc_v,
        grid,
        topology,
        duration_s: run.duration_s,
        computation_delay_periods: run.computation_delay_periods,
        operating_point: PowerSetpoint {
            p_r_pu: op.p_r_pu,
            q_r_pu: op.q_r_pu,
            ramp_s: op.ramp_s,
        },
        settle_s: spec.analysis.settle_s,
        floor_pu: spec.analysis.floor_pu,
        sensors,
        events,
    };
    check_times(&scenario, "")?;
    Ok(scenario)
}

fn check_duration(
    file: &Path,
    field: &str,
    duration_s: f64,
    why: &str,
) -> Result<(), ScenarioError> {
    if duration_s.is_finite() && duration_s > 0.0 {
        Ok(())
    } else {
        let why = if why.is_empty() {
            String::new()
        } else {
            format!(" ({why})")
        };
        Err(ScenarioError::invalid(
            file,
            field,
            format!("{duration_s} s{why}: must be a positive finite time"),
        ))
    }
}

/// Ramp, settling time and every event inside `(0, duration)`.
fn check_times(s: &Scenario, why: &str) -> Result<(), ScenarioError> {
    let d = s.duration_s;
    let why = if why.is_empty() {
        String::new()
    } else {
        format!(", {why}")
    };
    if s.operating_point.ramp_s >= d {
        return Err(ScenarioError::invalid(
            &s.file,
            "operating_point.ramp_s",
            format!(
                "{} s is not shorter than the run ({d} s{why})",
                s.operating_point.ramp_s
            ),
        ));
    }
    if !(s.settle_s.is_finite() && s.settle_s >= s.operating_point.ramp_s && s.settle_s < d) {
        return Err(ScenarioError::invalid(
            &s.file,
            "analysis.settle_s",
            format!(
                "{} s: must lie in [ramp_s, duration) = [{}, {d}) s{why}",
                s.settle_s, s.operating_point.ramp_s
            ),
        ));
    }
    if !(s.floor_pu.is_finite() && s.floor_pu >= 0.0) {
        return Err(ScenarioError::invalid(
            &s.file,
            "analysis.floor_pu",
            format!("{}: must be finite and not negative", s.floor_pu),
        ));
    }
    for (i, ev) in s.events.iter().enumerate() {
        if !(ev.t_s > 0.0 && ev.t_s < d) {
            return Err(ScenarioError::invalid(
                &s.file,
                format!("events[{i}].t_s"),
                format!(
                    "{} s is outside the run: events must lie in (0, {d}) s{why}",
                    ev.t_s
                ),
            ));
        }
    }
    Ok(())
}

/// The power references through the firmware's own check (the message
/// `Controller::set_power_references` gives).
fn check_references(
    file: &Path,
    section: &str,
    p: Option<f64>,
    q: Option<f64>,
) -> Result<(), ScenarioError> {
    check_power_references(p.unwrap_or(0.0), q.unwrap_or(0.0))
        .map(|_| ())
        .map_err(|e| {
            ScenarioError::invalid(file, format!("{section}.{}", e.param.name()), e.to_string())
        })
}

/// How a quantity that has two fields (`c_g_f` or `c_g_pu`) was given.
enum OneWay {
    /// In its SI field.
    Si(f64),
    /// In its other field (per unit, a ratio).
    Alternative(f64),
    /// Not at all.
    Neither,
}

/// The quantity of the fields `si` and `alternative` (name, value as
/// written); both given is refused, naming the alternative.
fn one_way(
    si: (&str, Option<f64>),
    alternative: (&str, Option<f64>),
    err: &dyn Fn(&str, String) -> ScenarioError,
) -> Result<OneWay, ScenarioError> {
    match (si.1, alternative.1) {
        (Some(_), Some(_)) => Err(err(
            alternative.0,
            format!("give `{}` or `{}`, not both", si.0, alternative.0),
        )),
        (Some(x), None) => Ok(OneWay::Si(x)),
        (None, Some(x)) => Ok(OneWay::Alternative(x)),
        (None, None) => Ok(OneWay::Neither),
    }
}

/// `(l_g_h, r_g_ohm, c_g_f)` from `spec`, with unspecified quantities taken
/// from `present` (events) or refused (grid file; `C_g` defaults to none).
fn resolve_impedance(
    spec: &ImpedanceSpec,
    present: Option<(f64, f64, f64)>,
    design: &Design<f64>,
    err: &dyn Fn(&str, String) -> ScenarioError,
) -> Result<(f64, f64, f64), ScenarioError> {
    let (z_base, omega) = (design.bases.z_ohm, design.bases.omega_rad_s);
    let positive = |field: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(err(field, format!("{v}: must be positive and finite")))
        }
    };
    let non_negative = |field: &str, v: f64| {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(err(field, format!("{v}: must be finite and not negative")))
        }
    };
    let l = match one_way(("l_g_h", spec.l_g_h), ("scr", spec.scr), err)? {
        OneWay::Si(l) => l,
        OneWay::Alternative(scr) => z_base / positive("scr", scr)? / omega,
        OneWay::Neither => match present {
            Some(p) => p.0,
            None => return Err(err("l_g_h", "missing: give `l_g_h` [H] or `scr`".into())),
        },
    };
    let r = match one_way(("r_g_ohm", spec.r_g_ohm), ("r_over_x", spec.r_over_x), err)? {
        OneWay::Si(r) => r,
        OneWay::Alternative(k) => non_negative("r_over_x", k)? * omega * l,
        OneWay::Neither => match present {
            Some(p) => p.1,
            None => {
                return Err(err(
                    "r_g_ohm",
                    "missing: give `r_g_ohm` [ohm] or `r_over_x`".into(),
                ))
            }
        },
    };
    let c = match one_way(("c_g_f", spec.c_g_f), ("c_g_pu", spec.c_g_pu), err)? {
        OneWay::Si(c) => c,
        OneWay::Alternative(b) => non_negative("c_g_pu", b)? / (omega * z_base),
        OneWay::Neither => present.map_or(0.0, |p| p.2),
    };
    Ok((l, r, c))
}

fn grid_params(
    g: &GridSpec,
    n: &Namer<'_>,
    design: &Design<f64>,
) -> Result<GridParams, ScenarioError> {
    let (l_g_h, r_g_ohm, c_g_f) =
        resolve_impedance(&g.impedance(), None, design, &|f, r| n.err(f, r))?;
    let grid = GridParams {
        l_g_h,
        r_g_ohm,
        c_g_f,
        v_ll_rms_v: g.v_ll_rms_v.ok_or_else(|| n.missing("v_ll_rms_v"))?,
        f_hz: g.f_hz.ok_or_else(|| n.missing("f_hz"))?,
        phase_rad: g.phase_deg.unwrap_or(0.0).to_radians(),
    };
    grid.validate().map_err(|e| plant_error(n, g, &e))?;
    plausible::grid_magnitudes(
        grid.l_g_h,
        grid.r_g_ohm,
        grid.c_g_f,
        grid.v_ll_rms_v,
        grid.f_hz,
        design,
    )
    .map_err(|e| {
        let field = match e.field() {
            "l_g_h" if g.l_g_h.is_none() => "scr",
            "r_g_ohm" if g.r_g_ohm.is_none() => "r_over_x",
            "c_g_f" if g.c_g_f.is_none() => "c_g_pu",
            other => other,
        };
        n.err(field, e.to_string())
    })?;
    if grid.v_ll_rms_v <= 0.0 {
        return Err(n.err(
            "v_ll_rms_v",
            format!("{} V: the grid must have a voltage", grid.v_ll_rms_v),
        ));
    }
    Ok(grid)
}

/// A plant parameter error, attributed to the field the user wrote (`scr`
/// rather than the `l_g_h` it was turned into, for instance).
fn plant_error(n: &Namer<'_>, g: &GridSpec, e: &crate::plant::PlantError) -> ScenarioError {
    let field = [
        ("l_g_h", g.l_g_h.is_some(), "scr"),
        ("r_g_ohm", g.r_g_ohm.is_some(), "r_over_x"),
        ("c_g_f", g.c_g_f.is_some(), "c_g_pu"),
        ("v_ll_rms_v", true, "v_ll_rms_v"),
        ("f_hz", true, "f_hz"),
        ("phase_rad", false, "phase_deg"),
    ]
    .into_iter()
    .find(|(si, _, _)| e.field() == Some(*si))
    .map_or("grid", |(si, given, alt)| if given { si } else { alt });
    n.err(field, e.to_string())
}

fn sensor_model(file: &Path, s: spec::SensorSpec) -> Result<SensorModel, ScenarioError> {
    let d = SensorModel::default();
    let m = SensorModel {
        noise_i_a: s.noise_i_a.unwrap_or(d.noise_i_a),
        noise_v_v: s.noise_v_v.unwrap_or(d.noise_v_v),
        gain_i: s.gain_i.unwrap_or(d.gain_i),
        gain_v: s.gain_v.unwrap_or(d.gain_v),
        offset_i_a: s.offset_i_a.unwrap_or(d.offset_i_a),
        offset_v_v: s.offset_v_v.unwrap_or(d.offset_v_v),
        seed: s.seed.unwrap_or(d.seed),
    };
    m.validate().map_err(|e| {
        let field = e.field().unwrap_or("sensors");
        ScenarioError::invalid(file, format!("sensors.{field}"), e.to_string())
    })?;
    Ok(m)
}

#[cfg(test)]
mod tests;
