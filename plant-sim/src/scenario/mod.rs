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
//! [`ParamError`] message is reused; the network through the plant's
//! checks) and returns a [`Scenario`] in SI units, or a [`ScenarioError`]
//! naming the file, the field and the reason. Nothing here panics.

mod error;
pub mod overrides;
pub mod plausible;
mod spec;

pub use error::{ScenarioError, ScenarioErrorKind};
pub use overrides::{Override, OverrideError};

use crate::plant::{continuous_model, FilterParams, GridParams, SensorModel};
use gfm_firmware::{Controller, Design, Feedforward, ParamError, Params, VaDesign};
use spec::{ConverterSpec, EventSpec, FfHz, GridSpec, ImpedanceSpec, Layer, ScenarioSpec, VaName};
use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// How deep `file = ...` layers may nest (a guard against include cycles).
const MAX_LAYERS: usize = 8;

/// The power references and how they are reached from zero at start-up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatingPoint {
    /// Active-power reference `P_r` \[pu\].
    pub p_r_pu: f64,
    /// Reactive-power reference `Q_r` \[pu\].
    pub q_r_pu: f64,
    /// Duration of the linear ramp of `P_r`, `Q_r` from 0 \[s\] (0: a step).
    pub ramp_s: f64,
}

/// One thing that happens at an event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// New voltage feedforward (`set_feedforward`; the IMC VA is retuned
    /// online, bumpless).
    Feedforward(Feedforward<f64>),
    /// New power references \[pu\]; `None` keeps the present one.
    PowerReferences {
        /// `P_r` \[pu\].
        p_r_pu: Option<f64>,
        /// `Q_r` \[pu\].
        q_r_pu: Option<f64>,
    },
    /// Grid source amplitude, line-line rms \[V\].
    GridVoltage {
        /// New amplitude \[V rms line-line\].
        v_ll_rms_v: f64,
    },
    /// Grid source phase voltages one by one (an asymmetrical fault):
    /// `v_x = v_peak_v[x] cos(theta + angle_rad[x])`, `x = a, b, c`.
    GridPhases {
        /// Peak phase voltages \[V\].
        v_peak_v: [f64; 3],
        /// Phase angles \[rad\] (balanced: `0, -2 pi/3, 2 pi/3`).
        angle_rad: [f64; 3],
    },
    /// Grid source phase jump \[rad\] (positive: the source leaps ahead).
    PhaseJump {
        /// Jump \[rad\].
        delta_rad: f64,
    },
    /// Grid source frequency step \[Hz\] (phase continuous).
    GridFrequency {
        /// New frequency \[Hz\].
        f_hz: f64,
    },
    /// Linear frequency ramp (RoCoF) from the present frequency.
    FrequencyRamp {
        /// Rate of change \[Hz/s\].
        rocof_hz_s: f64,
        /// Duration \[s\].
        duration_s: f64,
    },
    /// New grid impedance, SI (resolved from SCR or per unit at load).
    GridImpedance {
        /// `L_g` \[H\].
        l_g_h: f64,
        /// `R_g` \[Ohm\].
        r_g_ohm: f64,
        /// `C_g` \[F\], 0 = none.
        c_g_f: f64,
    },
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Action::Feedforward(ff) => match ff {
                Feedforward::Off => write!(f, "f_ff = 0 (off)"),
                Feedforward::LowPass { f_ff_hz } => write!(f, "f_ff = {f_ff_hz} Hz"),
                Feedforward::Unfiltered => write!(f, "f_ff = inf"),
            },
            Action::PowerReferences { p_r_pu, q_r_pu } => {
                let mut parts = Vec::new();
                if let Some(p) = p_r_pu {
                    parts.push(format!("P_r = {p} pu"));
                }
                if let Some(q) = q_r_pu {
                    parts.push(format!("Q_r = {q} pu"));
                }
                write!(f, "{}", parts.join(", "))
            }
            Action::GridVoltage { v_ll_rms_v } => write!(f, "V_grid = {v_ll_rms_v} V"),
            Action::GridPhases {
                v_peak_v,
                angle_rad,
            } => {
                write!(
                    f,
                    "V_grid,abc = [{}, {}, {}] V peak at [{}, {}, {}] deg",
                    v_peak_v[0],
                    v_peak_v[1],
                    v_peak_v[2],
                    angle_rad[0].to_degrees(),
                    angle_rad[1].to_degrees(),
                    angle_rad[2].to_degrees()
                )
            }
            Action::PhaseJump { delta_rad } => {
                write!(f, "phase jump {:.3} deg", delta_rad.to_degrees())
            }
            Action::GridFrequency { f_hz } => write!(f, "f_grid = {f_hz} Hz"),
            Action::FrequencyRamp {
                rocof_hz_s,
                duration_s,
            } => {
                write!(f, "RoCoF {rocof_hz_s} Hz/s for {duration_s} s")
            }
            Action::GridImpedance {
                l_g_h,
                r_g_ohm,
                c_g_f,
            } => {
                write!(
                    f,
                    "Z_g: L_g = {l_g_h} H, R_g = {r_g_ohm} ohm, C_g = {c_g_f} F"
                )
            }
        }
    }
}

/// A timed event: one or more actions at `t_s`, applied before the sample
/// at the first control instant `t_k >= t_s`.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Time \[s\], `0 < t_s < duration`.
    pub t_s: f64,
    /// A short description (from the file, or made from the actions).
    pub label: String,
    /// What happens, in file order.
    pub actions: Vec<Action>,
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
    /// Run length \[s\].
    pub duration_s: f64,
    /// Control periods between sampling and the period the result is
    /// applied in: 1 = `tau_d = 1.5 T_s` (computation delay plus PWM hold,
    /// the paper's), 0 = `tau_d = 0.5 T_s` (PWM hold only).
    pub computation_delay_periods: u32,
    /// Operating point and start-up ramp.
    pub operating_point: OperatingPoint,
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
            .map_err(|(field, reason)| ScenarioError::invalid(path, field, reason))?;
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

/// Reads a converter file alone (with the files it is laid over): the
/// controller parameters and the dc-link voltage \[V\], validated.
pub fn load_converter(path: impl AsRef<Path>) -> Result<(Params<f64>, f64), ScenarioError> {
    let path = path.as_ref();
    let spec: ConverterSpec = read_layer(path)?;
    let (conv, origin) = resolve_layers(spec, path, "file", 0)?;
    let namer = Namer {
        scenario: path,
        section: "",
        origin: &origin,
    };
    let params = converter_params(&conv, &namer)?;
    let design = params.design().map_err(|e| namer.param_error(&e))?;
    let v_dc_v = conv.v_dc_v.ok_or_else(|| namer.missing("v_dc_v"))?;
    check_v_dc(v_dc_v, &design, &namer)?;
    Ok((params, v_dc_v))
}

fn check_v_dc(v_dc_v: f64, design: &Design<f64>, namer: &Namer<'_>) -> Result<(), ScenarioError> {
    let (lo, hi) = (design.limits.v_dc_min_v, design.limits.v_dc_max_v);
    if v_dc_v.is_finite() && v_dc_v >= lo && v_dc_v <= hi {
        Ok(())
    } else {
        Err(namer.err(
            "v_dc_v",
            format!(
                "{v_dc_v} V is outside the controller's dc-link window [{lo}, {hi}] V \
                 (v_dc_min_pu, v_dc_max_pu times the peak phase base voltage): it would trip at once"
            ),
        ))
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
// Layers
// ---------------------------------------------------------------------------

/// Which file each field came from.
type Origin = HashMap<&'static str, PathBuf>;

fn read_layer<L: Layer>(path: &Path) -> Result<L, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::io(path, &e))?;
    toml::from_str(&text).map_err(|e| ScenarioError::syntax(path, &e))
}

/// Lays `top` (from `top_file`) over the chain of files it names.
fn resolve_layers<L: Layer + Overlay>(
    top: L,
    top_file: &Path,
    field: &str,
    depth: usize,
) -> Result<(L, Origin), ScenarioError> {
    let Some(name) = top.file().map(str::to_owned) else {
        let mut origin = Origin::new();
        top.record_origin(top_file, &mut origin);
        return Ok((top, origin));
    };
    if depth >= MAX_LAYERS {
        return Err(ScenarioError::invalid(
            top_file,
            field,
            format!("more than {MAX_LAYERS} nested `file` layers (an include cycle?)"),
        ));
    }
    let base_path = top_file.parent().unwrap_or(Path::new("")).join(&name);
    let base: L = read_layer(&base_path).map_err(|e| {
        if e.kind == ScenarioErrorKind::Io {
            ScenarioError::invalid(
                top_file,
                field,
                format!("{}: {}", base_path.display(), e.reason),
            )
        } else {
            e
        }
    })?;
    let (base, mut origin) = resolve_layers(base, &base_path, "file", depth + 1)?;
    top.record_origin(top_file, &mut origin);
    Ok((top.over(base), origin))
}

/// Field-wise "this layer, else the one below".
trait Overlay: Sized {
    fn over(self, base: Self) -> Self;
    fn record_origin(&self, file: &Path, origin: &mut Origin);
}

macro_rules! overlay {
    ($ty:ty { $($f:ident),* $(,)? }) => {
        impl Overlay for $ty {
            fn over(self, base: Self) -> Self {
                Self { file: None, $($f: self.$f.or(base.$f)),* }
            }
            fn record_origin(&self, file: &Path, origin: &mut Origin) {
                $(if self.$f.is_some() { origin.insert(stringify!($f), file.to_owned()); })*
            }
        }
    };
}

macro_rules! converter_overlay {
    (() $({ $(#[$doc:meta])* $field:ident $toml:ident $kind:ident $param:tt })*) => {
        overlay!(ConverterSpec { description, $($toml,)* v_dc_v });
    };
}

gfm_firmware::params_schema!(converter_overlay);

overlay!(GridSpec {
    description,
    v_ll_rms_v,
    f_hz,
    phase_deg,
    l_g_h,
    scr,
    r_g_ohm,
    r_over_x,
    c_g_f,
    c_g_pu,
});

/// Names a field for an error: `section.field` when it was set in the
/// scenario itself, `field` when set in an included file.
struct Namer<'a> {
    scenario: &'a Path,
    section: &'static str,
    origin: &'a Origin,
}

impl Namer<'_> {
    fn file(&self, field: &str) -> PathBuf {
        self.origin
            .get(field)
            .cloned()
            .unwrap_or_else(|| self.scenario.to_owned())
    }

    fn err(&self, field: &str, reason: impl Into<String>) -> ScenarioError {
        let file = self.file(field);
        let name = if file == self.scenario && !self.section.is_empty() {
            format!("{}.{field}", self.section)
        } else {
            field.to_owned()
        };
        ScenarioError::invalid(&file, name, reason)
    }

    fn missing(&self, field: &str) -> ScenarioError {
        let files: Vec<String> = {
            let mut v: Vec<&PathBuf> = self.origin.values().collect();
            v.sort();
            v.dedup();
            v.iter().map(|p| p.display().to_string()).collect()
        };
        let (name, place) = if self.section.is_empty() {
            (field.to_owned(), "this file".to_owned())
        } else {
            (
                format!("{}.{field}", self.section),
                format!("the [{}] table", self.section),
            )
        };
        ScenarioError::invalid(
            self.scenario,
            name,
            format!(
                "missing: set it in {place} or in a file it names (read: {})",
                if files.is_empty() {
                    "none".to_owned()
                } else {
                    files.join(", ")
                }
            ),
        )
    }

    fn param_error(&self, e: &ParamError) -> ScenarioError {
        self.err(e.param.name(), e.to_string())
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
    let (conv, conv_origin) = resolve_layers(spec.converter.0, path, "converter.file", 0)?;
    let namer = Namer {
        scenario: path,
        section: "converter",
        origin: &conv_origin,
    };
    let converter = converter_params(&conv, &namer)?;
    let design = converter.design().map_err(|e| namer.param_error(&e))?;
    let v_dc_v = conv.v_dc_v.ok_or_else(|| namer.missing("v_dc_v"))?;
    check_v_dc(v_dc_v, &design, &namer)?;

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
    check_references(
        path,
        "operating_point",
        Some(op.p_r_pu),
        Some(op.q_r_pu),
        &converter,
    )?;
    if !(op.ramp_s.is_finite() && op.ramp_s >= 0.0) {
        return Err(ScenarioError::invalid(
            path,
            "operating_point.ramp_s",
            format!("{} s: must be a finite time >= 0", op.ramp_s),
        ));
    }

    let sensors = sensor_model(path, spec.sensors.unwrap_or_default())?;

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
        duration_s: run.duration_s,
        computation_delay_periods: run.computation_delay_periods,
        operating_point: OperatingPoint {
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

fn check_references(
    file: &Path,
    section: &str,
    p: Option<f64>,
    q: Option<f64>,
    converter: &Params<f64>,
) -> Result<(), ScenarioError> {
    // The controller was validated already, so `new` succeeds; its own
    // reference check gives the message.
    let Ok(mut c) = Controller::<f64>::new(converter) else {
        return Ok(());
    };
    c.set_power_references(p.unwrap_or(0.0), q.unwrap_or(0.0))
        .map_err(|e| {
            ScenarioError::invalid(file, format!("{section}.{}", e.param.name()), e.to_string())
        })
}

macro_rules! converter_params {
    (() $({ $(#[$doc:meta])* $field:ident $toml:ident $kind:ident $param:tt })*) => {
        /// The controller parameters of a resolved converter layer: every
        /// field must be set somewhere in the layers.
        fn converter_params(
            c: &ConverterSpec,
            n: &Namer<'_>,
        ) -> Result<Params<f64>, ScenarioError> {
            Ok(Params {
                $($field: spec_value(c.$toml, n, stringify!($toml))?,)*
            })
        }
    };
}

gfm_firmware::params_schema!(converter_params);

/// A value as a converter file gives it, and what [`Params`] holds.
trait SpecValue: Copy {
    type Value;
    /// The value, or why it is refused.
    fn value(self) -> Result<Self::Value, String>;
}

impl SpecValue for f64 {
    type Value = f64;
    fn value(self) -> Result<f64, String> {
        Ok(self)
    }
}

impl SpecValue for u32 {
    type Value = u32;
    fn value(self) -> Result<u32, String> {
        Ok(self)
    }
}

impl SpecValue for bool {
    type Value = bool;
    fn value(self) -> Result<bool, String> {
        Ok(self)
    }
}

impl SpecValue for FfHz {
    type Value = Feedforward<f64>;
    fn value(self) -> Result<Feedforward<f64>, String> {
        feedforward(self)
    }
}

impl SpecValue for VaName {
    type Value = VaDesign;
    fn value(self) -> Result<VaDesign, String> {
        Ok(match self {
            VaName::Conventional => VaDesign::Conventional,
            VaName::Imc => VaDesign::Imc,
        })
    }
}

/// Field `name` of a converter layer, which must be set.
fn spec_value<S: SpecValue>(
    v: Option<S>,
    n: &Namer<'_>,
    name: &str,
) -> Result<S::Value, ScenarioError> {
    v.ok_or_else(|| n.missing(name))?
        .value()
        .map_err(|r| n.err(name, r))
}

/// The paper's single number: `0` off, `inf` unfiltered, else a low-pass
/// (whose range `Params::check_feedforward` checks).
fn feedforward(f: FfHz) -> Result<Feedforward<f64>, String> {
    if f.0 == f64::NEG_INFINITY {
        Err("-inf Hz: must be 0 (off), a positive cut-off below f_s/2, or inf (unfiltered)".into())
    } else {
        Ok(Feedforward::from_f_ff_hz(f.0))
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
    let both = |a: &str, b: &str| err(b, format!("give `{a}` or `{b}`, not both"));
    let l = match (spec.l_g_h, spec.scr) {
        (Some(_), Some(_)) => return Err(both("l_g_h", "scr")),
        (Some(l), None) => l,
        (None, Some(scr)) => z_base / positive("scr", scr)? / omega,
        (None, None) => match present {
            Some(p) => p.0,
            None => return Err(err("l_g_h", "missing: give `l_g_h` [H] or `scr`".into())),
        },
    };
    let r = match (spec.r_g_ohm, spec.r_over_x) {
        (Some(_), Some(_)) => return Err(both("r_g_ohm", "r_over_x")),
        (Some(r), None) => r,
        (None, Some(k)) => non_negative("r_over_x", k)? * omega * l,
        (None, None) => match present {
            Some(p) => p.1,
            None => {
                return Err(err(
                    "r_g_ohm",
                    "missing: give `r_g_ohm` [ohm] or `r_over_x`".into(),
                ))
            }
        },
    };
    let c = match (spec.c_g_f, spec.c_g_pu) {
        (Some(_), Some(_)) => return Err(both("c_g_f", "c_g_pu")),
        (Some(c), None) => c,
        (None, Some(b)) => non_negative("c_g_pu", b)? / (omega * z_base),
        (None, None) => present.map_or(0.0, |p| p.2),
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
    .map_err(|(si, reason)| {
        let field = match si {
            "l_g_h" if g.l_g_h.is_none() => "scr",
            "r_g_ohm" if g.r_g_ohm.is_none() => "r_over_x",
            "c_g_f" if g.c_g_f.is_none() => "c_g_pu",
            other => other,
        };
        n.err(field, reason)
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
    let msg = e.to_string();
    let field = [
        ("l_g_h", g.l_g_h.is_some(), "scr"),
        ("r_g_ohm", g.r_g_ohm.is_some(), "r_over_x"),
        ("c_g_f", g.c_g_f.is_some(), "c_g_pu"),
        ("v_ll_rms_v", true, "v_ll_rms_v"),
        ("f_hz", true, "f_hz"),
        ("phase_rad", false, "phase_deg"),
    ]
    .into_iter()
    .find(|(si, _, _)| msg.contains(&format!("`{si}`")))
    .map_or("grid", |(si, given, alt)| if given { si } else { alt });
    n.err(field, msg)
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
        let msg = e.to_string();
        let field = [
            "noise_i_a",
            "noise_v_v",
            "gain_i",
            "gain_v",
            "offset_i_a",
            "offset_v_v",
        ]
        .into_iter()
        .find(|f| msg.contains(&format!("`{f}`")))
        .unwrap_or("sensors");
        ScenarioError::invalid(file, format!("sensors.{field}"), msg)
    })?;
    Ok(m)
}

struct EventContext<'a> {
    file: &'a Path,
    index: usize,
    converter: &'a Params<f64>,
    design: &'a Design<f64>,
    grid: &'a GridParams,
    filter: FilterParams,
}

fn resolve_event(
    ev: &EventSpec,
    cx: &EventContext<'_>,
    z_g: &mut (f64, f64, f64),
    f_grid: &mut f64,
) -> Result<Event, ScenarioError> {
    let field = |f: &str| format!("events[{}].{f}", cx.index);
    let err = |f: &str, r: String| ScenarioError::invalid(cx.file, field(f), r);
    if !ev.t_s.is_finite() {
        return Err(err("t_s", format!("{}: must be a finite time", ev.t_s)));
    }
    let mut actions = Vec::new();

    if let Some(f) = ev.f_ff_hz {
        let ff = feedforward(f).map_err(|r| err("f_ff_hz", r))?;
        Params::check_feedforward(ff, cx.converter.f_s_hz)
            .map_err(|e| err("f_ff_hz", e.to_string()))?;
        actions.push(Action::Feedforward(ff));
    }
    if ev.p_r_pu.is_some() || ev.q_r_pu.is_some() {
        check_references(
            cx.file,
            &format!("events[{}]", cx.index),
            ev.p_r_pu,
            ev.q_r_pu,
            cx.converter,
        )?;
        actions.push(Action::PowerReferences {
            p_r_pu: ev.p_r_pu,
            q_r_pu: ev.q_r_pu,
        });
    }
    let v = match (ev.v_grid_pu, ev.v_grid_ll_rms_v) {
        (Some(_), Some(_)) => {
            return Err(err(
                "v_grid_ll_rms_v",
                "give `v_grid_pu` or `v_grid_ll_rms_v`, not both".into(),
            ))
        }
        (Some(pu), None) => Some(("v_grid_pu", pu * cx.grid.v_ll_rms_v)),
        (None, Some(v)) => Some(("v_grid_ll_rms_v", v)),
        (None, None) => None,
    };
    if let Some((name, v_ll_rms_v)) = v {
        if !(v_ll_rms_v.is_finite() && v_ll_rms_v >= 0.0) {
            return Err(err(
                name,
                format!("gives {v_ll_rms_v} V: must be finite and not negative"),
            ));
        }
        actions.push(Action::GridVoltage { v_ll_rms_v });
    }
    match (ev.v_grid_abc_pu, ev.v_grid_abc_deg) {
        (None, None) => {}
        (None, Some(_)) => {
            return Err(err(
                "v_grid_abc_deg",
                "needs `v_grid_abc_pu`: the angles come with the amplitudes".into(),
            ))
        }
        (Some(_), _) if v.is_some() => {
            return Err(err(
                "v_grid_abc_pu",
                "give `v_grid_abc_pu` or `v_grid_pu`/`v_grid_ll_rms_v`, not both".into(),
            ))
        }
        (Some(pu), deg) => {
            for (x, a) in pu.iter().enumerate() {
                if !(a.is_finite() && *a >= 0.0) {
                    return Err(err(
                        &format!("v_grid_abc_pu[{x}]"),
                        format!("{a} pu: must be finite and not negative"),
                    ));
                }
            }
            let deg = deg.unwrap_or([0.0, -120.0, 120.0]);
            for (x, a) in deg.iter().enumerate() {
                if !a.is_finite() {
                    return Err(err(
                        &format!("v_grid_abc_deg[{x}]"),
                        format!("{a} deg: must be finite"),
                    ));
                }
            }
            let v_peak_nominal = crate::plant::PEAK_PER_LL_RMS * cx.grid.v_ll_rms_v;
            actions.push(Action::GridPhases {
                v_peak_v: pu.map(|a| a * v_peak_nominal),
                angle_rad: deg.map(f64::to_radians),
            });
        }
    }
    if let Some(deg) = ev.phase_jump_deg {
        if !deg.is_finite() {
            return Err(err("phase_jump_deg", format!("{deg}: must be finite")));
        }
        actions.push(Action::PhaseJump {
            delta_rad: deg.to_radians(),
        });
    }
    if let Some(f_hz) = ev.f_grid_hz {
        if !(f_hz.is_finite() && f_hz > 0.0) {
            return Err(err(
                "f_grid_hz",
                format!("{f_hz} Hz: must be positive and finite"),
            ));
        }
        *f_grid = f_hz;
        actions.push(Action::GridFrequency { f_hz });
    }
    match (ev.rocof_hz_s, ev.ramp_duration_s) {
        (None, None) => {}
        (Some(rocof_hz_s), Some(duration_s)) => {
            if !rocof_hz_s.is_finite() {
                return Err(err("rocof_hz_s", format!("{rocof_hz_s}: must be finite")));
            }
            if !(duration_s.is_finite() && duration_s >= 0.0) {
                return Err(err(
                    "ramp_duration_s",
                    format!("{duration_s} s: must be finite and >= 0"),
                ));
            }
            let f_end = *f_grid + rocof_hz_s * duration_s;
            if f_end <= 0.0 {
                return Err(err(
                    "rocof_hz_s",
                    format!("the ramp would end at {f_end} Hz"),
                ));
            }
            *f_grid = f_end;
            actions.push(Action::FrequencyRamp {
                rocof_hz_s,
                duration_s,
            });
        }
        (Some(_), None) => {
            return Err(err(
                "ramp_duration_s",
                "missing: a ramp needs `rocof_hz_s` and `ramp_duration_s`".into(),
            ))
        }
        (None, Some(_)) => {
            return Err(err(
                "rocof_hz_s",
                "missing: a ramp needs `rocof_hz_s` and `ramp_duration_s`".into(),
            ))
        }
    }
    let zs = ev.impedance();
    if zs != ImpedanceSpec::default() {
        let (l, r, c) = resolve_impedance(&zs, Some(*z_g), cx.design, &err)?;
        let grid = GridParams {
            l_g_h: l,
            r_g_ohm: r,
            c_g_f: c,
            ..*cx.grid
        };
        if let Err(e) = continuous_model(&cx.filter, &grid) {
            let msg = e.to_string();
            let name = [
                ("l_g_h", "scr"),
                ("r_g_ohm", "r_over_x"),
                ("c_g_f", "c_g_pu"),
            ]
            .into_iter()
            .find(|(si, _)| msg.contains(&format!("`{si}`")))
            .map_or("l_g_h", |(si, alt)| {
                let given = match si {
                    "l_g_h" => zs.l_g_h.is_some() || zs.scr.is_none(),
                    "r_g_ohm" => zs.r_g_ohm.is_some() || zs.r_over_x.is_none(),
                    _ => zs.c_g_f.is_some() || zs.c_g_pu.is_none(),
                };
                if given {
                    si
                } else {
                    alt
                }
            });
            return Err(err(name, msg));
        }
        *z_g = (l, r, c);
        actions.push(Action::GridImpedance {
            l_g_h: l,
            r_g_ohm: r,
            c_g_f: c,
        });
    }
    let v_now = v.map_or(cx.grid.v_ll_rms_v, |(_, v)| v);
    plausible::grid_magnitudes(z_g.0, z_g.1, z_g.2, v_now, *f_grid, cx.design).map_err(
        |(si, reason)| {
            let field = match si {
                "l_g_h" if zs.l_g_h.is_none() && zs.scr.is_some() => "scr",
                "r_g_ohm" if zs.r_g_ohm.is_none() && zs.r_over_x.is_some() => "r_over_x",
                "c_g_f" if zs.c_g_f.is_none() && zs.c_g_pu.is_some() => "c_g_pu",
                "v_ll_rms_v" => v.map_or("v_grid_pu", |(name, _)| name),
                "f_hz" if ev.f_grid_hz.is_none() => "rocof_hz_s",
                "f_hz" => "f_grid_hz",
                other => other,
            };
            err(field, reason)
        },
    )?;
    if actions.is_empty() {
        return Err(err(
            "t_s",
            "the event does nothing: give at least one of f_ff_hz, p_r_pu, q_r_pu, v_grid_pu, \
             v_grid_ll_rms_v, v_grid_abc_pu, phase_jump_deg, f_grid_hz, rocof_hz_s + ramp_duration_s, \
             l_g_h/scr, r_g_ohm/r_over_x, c_g_f/c_g_pu"
                .into(),
        ));
    }
    let label = ev.label.clone().unwrap_or_else(|| {
        actions
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join("; ")
    });
    Ok(Event {
        t_s: ev.t_s,
        label,
        actions,
    })
}

#[cfg(test)]
mod tests;
