//! The ride-through envelope as data: operating points x grids x VA
//! designs x events, read from `params/envelope/envelope.toml` (the axes
//! and the event set) and one base scenario per grid, and each case's
//! outcome from one closed-loop run (`docs/ride-through.md`).
//!
//! An [`EnvelopeCase`] becomes a [`Scenario`] by laying its design, operating point,
//! run length and events over the grid's base scenario, through
//! [`Scenario::parse`], so every value is checked as in a scenario file.
//!
//! [`run_case`] runs one case and reduces it, period by period (nothing per
//! period is kept), to a [`CaseResult`]: the peak phase current, the
//! recovery time, pole slips, a trip, and the [`Outcome`] the map colours.

use crate::engine::{Engine, Sample, StatusCode};
use crate::scenario::{Action, Scenario, ScenarioError};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The criteria every case is judged by (the numbers).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Criteria {
    /// `|P - P_r| <= pq_band |P_r|` and `|Q - Q_r| <= pq_band |Q_r|`.
    pub pq_band: f64,
    /// Largest recovery time after the event ends \[s\].
    pub recovery_s: f64,
    /// Under an unbalanced fault the phase currents stay at most this
    /// times `i_ref_limit_pu`, from [`Criteria::unbalanced_after_s`] after
    /// the fault starts.
    pub unbalanced_current_factor: f64,
    /// See [`Criteria::unbalanced_current_factor`] \[s\].
    pub unbalanced_after_s: f64,
    /// The last this long of the run must be within the band \[s\].
    pub observe_s: f64,
}

/// Within 2 % within 2 s, seen to last 0.5 s; phase currents under
/// unbalance at most 1.1 times the limit from 20 ms after the fault starts.
pub const CRITERIA: Criteria = Criteria {
    pq_band: 0.02,
    recovery_s: 2.0,
    unbalanced_current_factor: 1.1,
    unbalanced_after_s: 0.02,
    observe_s: 0.5,
};

/// Whether `P`, `Q` lie outside the band around their references:
/// `|P - P_r| > band |P_r|` or `|Q - Q_r| > band |Q_r|`, with a zero
/// reference read as 1 pu (so `band` of rated power), and never inside
/// when not finite.
pub fn out_of_band(p_pu: f64, p_r_pu: f64, q_pu: f64, q_r_pu: f64, band: f64) -> bool {
    let tol = |r: f64| band * if r == 0.0 { 1.0 } else { r.abs() };
    !((p_pu - p_r_pu).abs() <= tol(p_r_pu) && (q_pu - q_r_pu).abs() <= tol(q_r_pu))
}

/// `envelope.toml` as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvelopeSpec {
    t_event_s: f64,
    after_s: f64,
    p_r_pu: Vec<f64>,
    q_r_pu: Vec<f64>,
    designs: Vec<String>,
    grids: Vec<GridAxis>,
    events: Vec<EventAxis>,
}

/// One grid of the envelope.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GridAxis {
    /// Short name (file names, CSV).
    pub name: String,
    /// Label for figures.
    pub label: String,
    /// The base scenario, relative to `envelope.toml`.
    pub scenario: String,
}

/// One event of the envelope.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EventAxis {
    /// Short name (`jump+20`).
    pub name: String,
    /// The map's column group (`phase jump`, `sag`, ...).
    pub group: String,
    /// The severity within the group, as printed (`+20 deg`).
    pub severity: String,
    /// When the event is over, from its start \[s\].
    pub duration_s: f64,
    /// Only on these grids (all when empty).
    #[serde(default)]
    pub grids: Vec<String>,
    /// `[[events]]` entries with `dt_s` from the event start.
    pub actions: Vec<toml::Table>,
}

/// The envelope: its axes, read and checked.
#[derive(Clone, Debug)]
pub struct Envelope {
    /// `envelope.toml`.
    pub file: PathBuf,
    /// Event start \[s\].
    pub t_event_s: f64,
    /// Run length after the event is over \[s\].
    pub after_s: f64,
    /// `(P_r, Q_r)` \[pu\], P major.
    pub operating_points: Vec<(f64, f64)>,
    /// `conventional`, `imc`.
    pub designs: Vec<String>,
    /// The grids.
    pub grids: Vec<GridAxis>,
    /// The events.
    pub events: Vec<EventAxis>,
}

/// One case: indices into the envelope's axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct EnvelopeCase {
    /// Into [`Envelope::designs`].
    pub design: usize,
    /// Into [`Envelope::grids`].
    pub grid: usize,
    /// Into [`Envelope::operating_points`].
    pub op: usize,
    /// Into [`Envelope::events`].
    pub event: usize,
}

fn invalid(file: &Path, field: &str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::invalid(file, field, reason)
}

impl Envelope {
    /// Reads `params/envelope/envelope.toml` (or another file of that form).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::io(path, &e))?;
        let spec: EnvelopeSpec =
            toml::from_str(&text).map_err(|e| ScenarioError::syntax(path, &e))?;
        if !(spec.t_event_s.is_finite() && spec.t_event_s > 0.0) {
            return Err(invalid(
                path,
                "t_event_s",
                format!("{} s: must be positive", spec.t_event_s),
            ));
        }
        if !(spec.after_s.is_finite() && spec.after_s > 0.0) {
            return Err(invalid(
                path,
                "after_s",
                format!("{} s: must be positive", spec.after_s),
            ));
        }
        for d in &spec.designs {
            if d != "conventional" && d != "imc" {
                return Err(invalid(
                    path,
                    "designs",
                    format!("{d:?}: \"conventional\" or \"imc\""),
                ));
            }
        }
        for (i, e) in spec.events.iter().enumerate() {
            if !(e.duration_s.is_finite() && e.duration_s >= 0.0) {
                return Err(invalid(
                    path,
                    &format!("events[{i}].duration_s"),
                    format!("{} s: must be finite and not negative", e.duration_s),
                ));
            }
            for g in &e.grids {
                if !spec.grids.iter().any(|x| &x.name == g) {
                    return Err(invalid(
                        path,
                        &format!("events[{i}].grids"),
                        format!("no grid {g:?}"),
                    ));
                }
            }
        }
        let operating_points = spec
            .p_r_pu
            .iter()
            .flat_map(|&p| spec.q_r_pu.iter().map(move |&q| (p, q)))
            .collect();
        Ok(Self {
            file: path.to_owned(),
            t_event_s: spec.t_event_s,
            after_s: spec.after_s,
            operating_points,
            designs: spec.designs,
            grids: spec.grids,
            events: spec.events,
        })
    }

    /// Every case, design-major, then grid, operating point, event.
    pub fn cases(&self) -> Vec<EnvelopeCase> {
        let mut out = Vec::new();
        for design in 0..self.designs.len() {
            for grid in 0..self.grids.len() {
                for op in 0..self.operating_points.len() {
                    for event in 0..self.events.len() {
                        let c = EnvelopeCase {
                            design,
                            grid,
                            op,
                            event,
                        };
                        if self.applies(&c) {
                            out.push(c);
                        }
                    }
                }
            }
        }
        out
    }

    fn applies(&self, c: &EnvelopeCase) -> bool {
        let e = &self.events[c.event];
        e.grids.is_empty() || e.grids.contains(&self.grids[c.grid].name)
    }

    /// The case's name: `imc/scr18-cg/P0.9-Q0/jump+20`.
    pub fn case_name(&self, c: &EnvelopeCase) -> String {
        let (p, q) = self.operating_points[c.op];
        format!(
            "{}/{}/P{p}-Q{q}/{}",
            self.designs[c.design], self.grids[c.grid].name, self.events[c.event].name
        )
    }

    /// The case as a validated scenario.
    pub fn scenario(&self, c: &EnvelopeCase) -> Result<Scenario, ScenarioError> {
        let dir = self.file.parent().unwrap_or(Path::new(""));
        let base = dir.join(&self.grids[c.grid].scenario);
        let text = std::fs::read_to_string(&base).map_err(|e| ScenarioError::io(&base, &e))?;
        let mut doc: toml::Table =
            toml::from_str(&text).map_err(|e| ScenarioError::syntax(&base, &e))?;
        let ev = &self.events[c.event];
        let (p, q) = self.operating_points[c.op];
        let set = |doc: &mut toml::Table, table: &str, key: &str, v: toml::Value| match doc
            .get_mut(table)
        {
            Some(toml::Value::Table(t)) => {
                t.insert(key.to_owned(), v);
                Ok(())
            }
            Some(toml::Value::String(file)) if table == "converter" => {
                let mut t = toml::Table::new();
                t.insert("file".into(), toml::Value::String(file.clone()));
                t.insert(key.to_owned(), v);
                doc.insert(table.to_owned(), toml::Value::Table(t));
                Ok(())
            }
            _ => Err(invalid(
                &base,
                table,
                "missing: the base scenario needs this table",
            )),
        };
        set(
            &mut doc,
            "converter",
            "va",
            self.designs[c.design].clone().into(),
        )?;
        set(&mut doc, "operating_point", "p_r_pu", p.into())?;
        set(&mut doc, "operating_point", "q_r_pu", q.into())?;
        let duration = self.t_event_s + ev.duration_s + self.after_s;
        set(&mut doc, "run", "duration_s", duration.into())?;
        let mut events = Vec::new();
        for a in &ev.actions {
            let mut a = a.clone();
            let dt = a
                .remove("dt_s")
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
                .ok_or_else(|| {
                    invalid(
                        &self.file,
                        &format!("events.{}.actions.dt_s", ev.name),
                        "missing: the time from the event start [s]",
                    )
                })?;
            a.insert("t_s".into(), (self.t_event_s + dt).into());
            if !a.contains_key("label") {
                a.insert(
                    "label".into(),
                    format!("{} ({})", ev.severity, ev.group).into(),
                );
            }
            events.push(toml::Value::Table(a));
        }
        doc.insert("events".into(), toml::Value::Array(events));
        let text = toml::to_string(&doc)
            .map_err(|e| invalid(&base, "events", format!("cannot write the case: {e}")))?;
        let mut s = Scenario::parse(&text, &base)?;
        s.name = self.case_name(c).replace('/', "_");
        Ok(s)
    }

    /// For a case whose event changes the grid impedance (a grid step), the
    /// case on the grid after the step: its scenario with the last new
    /// impedance from the start, no events, run to the event start. Its
    /// steady state is judged as the one before an event is
    /// ([`limited_steady_state`]): an operating point the new grid cannot
    /// carry within the limit is not a case of the step either. `None` for
    /// an event that leaves the impedance alone.
    pub fn scenario_after_grid_step(
        &self,
        c: &EnvelopeCase,
    ) -> Result<Option<Scenario>, ScenarioError> {
        let mut s = self.scenario(c)?;
        let step = s
            .events
            .iter()
            .flat_map(|e| &e.actions)
            .filter_map(|a| match *a {
                Action::GridImpedance {
                    l_g_h,
                    r_g_ohm,
                    c_g_f,
                } => Some((l_g_h, r_g_ohm, c_g_f)),
                _ => None,
            })
            .next_back();
        let Some((l_g_h, r_g_ohm, c_g_f)) = step else {
            return Ok(None);
        };
        s.grid.l_g_h = l_g_h;
        s.grid.r_g_ohm = r_g_ohm;
        s.grid.c_g_f = c_g_f;
        s.events.clear();
        s.duration_s = self.t_event_s;
        s.name.push_str("_after_step");
        Ok(Some(s))
    }

    /// When the case's event is over \[s\].
    pub fn event_end_s(&self, c: &EnvelopeCase) -> f64 {
        self.t_event_s + self.events[c.event].duration_s
    }
}

/// What happened in a case, as the map colours it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// No trip, no pole slip, the current within its bounds and `P`, `Q`
    /// back within the band within the recovery time.
    RiddenThrough,
    /// Tripped, then restarted automatically: `P`, `Q` back within the band
    /// at the end of the run.
    Restarted,
    /// No trip, but at least one pole slip.
    Slipped,
    /// Tripped and not back.
    Tripped,
    /// No trip, no slip, but `P`, `Q` not back in time, or a current bound
    /// exceeded.
    NotRecovered,
    /// The steady state before the event, or for a grid step the one on
    /// the grid after the step, is itself limited: not a case.
    LimitedSteadyState,
}

impl Outcome {
    /// Every outcome, in legend order.
    pub const ALL: [Outcome; 6] = [
        Outcome::RiddenThrough,
        Outcome::Restarted,
        Outcome::Slipped,
        Outcome::Tripped,
        Outcome::NotRecovered,
        Outcome::LimitedSteadyState,
    ];

    /// Lower-case name (CSV).
    pub fn name(self) -> &'static str {
        match self {
            Outcome::RiddenThrough => "ridden_through",
            Outcome::Restarted => "restarted",
            Outcome::Slipped => "slipped",
            Outcome::Tripped => "tripped",
            Outcome::NotRecovered => "not_recovered",
            Outcome::LimitedSteadyState => "limited_steady_state",
        }
    }
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One case, run and reduced.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CaseResult {
    /// [`Envelope::case_name`].
    pub name: String,
    /// VA design.
    pub design: String,
    /// Grid name.
    pub grid: String,
    /// `P_r` \[pu\].
    pub p_r_pu: f64,
    /// `Q_r` \[pu\].
    pub q_r_pu: f64,
    /// Event name.
    pub event: String,
    /// Event group.
    pub group: String,
    /// Event severity.
    pub severity: String,
    /// The outcome.
    pub outcome: Outcome,
    /// A grid step whose steady state on the grid after the step is itself
    /// limited ([`Envelope::scenario_after_grid_step`]): skipped as
    /// [`Outcome::LimitedSteadyState`].
    pub limited_after_grid_step: bool,
    /// Peak sampled phase current from the event on \[pu\].
    pub peak_i_abc_pu: f64,
    /// Peak sampled phase current from the unbalanced-current window on
    /// (unbalanced events only) \[pu\].
    pub peak_i_abc_unbalanced_pu: Option<f64>,
    /// Peak `|i_r|` from the event on \[pu\].
    pub peak_i_ref_pu: f64,
    /// From the event end to the last period outside the band \[s\]
    /// (`None`: still outside at the end).
    pub recovery_s: Option<f64>,
    /// Pole slips over the run.
    pub pole_slips: u64,
    /// First trip \[s\].
    pub trip_s: Option<f64>,
    /// Its kind.
    pub trip_kind: Option<String>,
    /// Wall time \[s\].
    pub wall_s: f64,
}

/// Running reductions over a case's periods.
#[derive(Clone, Debug)]
struct Accumulator {
    t_settle_s: f64,
    t_event_s: f64,
    t_end_s: f64,
    t_unbalanced_s: Option<f64>,
    i_base_a: f64,
    band: f64,
    ts_s: f64,
    limited_before: bool,
    peak_i: f64,
    peak_i_unbalanced: f64,
    peak_i_ref: f64,
    last_out_of_band_s: Option<f64>,
    out_at_end: bool,
    trip: Option<(f64, StatusCode)>,
}

impl Accumulator {
    fn take(&mut self, s: &Sample) {
        let half = 0.5 * self.ts_s;
        if s.t_s >= self.t_settle_s - half && s.t_s < self.t_event_s - half && is_limiting(s.status)
        {
            self.limited_before = true;
        }
        if matches!(s.status, StatusCode::Fault(_)) && self.trip.is_none() {
            self.trip = Some((s.t_s, s.status));
        }
        if s.t_s >= self.t_event_s - half {
            let i = s.i_abc_a.iter().fold(0.0_f64, |m, x| m.max(x.abs())) / self.i_base_a;
            self.peak_i = self.peak_i.max(i);
            if self.t_unbalanced_s.is_some_and(|t| s.t_s >= t - half) {
                self.peak_i_unbalanced = self.peak_i_unbalanced.max(i);
            }
            self.peak_i_ref = self
                .peak_i_ref
                .max(s.i_ref_dq_pu[0].hypot(s.i_ref_dq_pu[1]));
        }
        if s.t_s >= self.t_end_s - half {
            let out =
                !s.status.is_active() || out_of_band(s.p_pu, s.p_r_pu, s.q_pu, s.q_r_pu, self.band);
            if out {
                self.last_out_of_band_s = Some(s.t_s);
            }
            self.out_at_end = out;
        }
    }
}

pub use crate::error::CaseError;

/// Whether `scenario` has an unbalanced source event; the time of the first.
pub fn unbalanced_start_s(scenario: &Scenario) -> Option<f64> {
    scenario
        .events
        .iter()
        .find(|e| {
            e.actions
                .iter()
                .any(|a| matches!(a, Action::GridPhases { .. }))
        })
        .map(|e| e.t_s)
}

/// Whether the controller limits a reference (current or voltage) in the
/// steady state of `scenario`: from `settle_s` to its first event, or to
/// its end when it has none (the firmware in `f32`, as on the MCU).
pub fn limited_steady_state(scenario: &Scenario) -> Result<bool, crate::engine::EngineError> {
    let half = 0.5 * scenario.ts_s();
    let t0 = scenario.settle_s - half;
    let t1 = scenario
        .events
        .first()
        .map_or(scenario.duration_s, |e| e.t_s)
        - half;
    let mut engine = Engine::<f32>::new(scenario)?;
    let mut limited = false;
    engine.run(|e| {
        let s = e.sample();
        limited |= s.t_s >= t0 && s.t_s < t1 && is_limiting(s.status);
    })?;
    Ok(limited)
}

fn is_limiting(status: StatusCode) -> bool {
    matches!(
        status,
        StatusCode::LimitingCurrent | StatusCode::LimitingVoltage | StatusCode::LimitingBoth
    )
}

/// Runs case `c` of `env` (the firmware in `f32`, as on the MCU) and judges
/// it by `criteria`.
pub fn run_case(
    env: &Envelope,
    c: &EnvelopeCase,
    criteria: &Criteria,
) -> Result<CaseResult, CaseError> {
    let started = Instant::now();
    let sc = env.scenario(c).map_err(CaseError::Scenario)?;
    let limited_after_grid_step = match env
        .scenario_after_grid_step(c)
        .map_err(CaseError::Scenario)?
    {
        Some(after) => limited_steady_state(&after).map_err(CaseError::Engine)?,
        None => false,
    };
    let mut engine = Engine::<f32>::new(&sc).map_err(CaseError::Engine)?;
    let t_end_s = env.event_end_s(c);
    let mut acc = Accumulator {
        t_settle_s: sc.settle_s,
        t_event_s: env.t_event_s,
        t_end_s,
        t_unbalanced_s: unbalanced_start_s(&sc).map(|t| t + criteria.unbalanced_after_s),
        i_base_a: sc.design.bases.i_peak_a,
        band: criteria.pq_band,
        ts_s: sc.ts_s(),
        limited_before: false,
        peak_i: 0.0,
        peak_i_unbalanced: 0.0,
        peak_i_ref: 0.0,
        last_out_of_band_s: None,
        out_at_end: false,
        trip: None,
    };
    engine
        .run(|e| acc.take(&e.sample()))
        .map_err(CaseError::Engine)?;
    let ts = sc.ts_s();
    let recovery_s = if acc.out_at_end {
        None
    } else {
        Some(acc.last_out_of_band_s.map_or(0.0, |t| t + ts - t_end_s))
    };
    let lim = &sc.converter;
    let currents_ok = acc.peak_i_ref <= lim.i_ref_limit_pu * (1.0 + 1e-5)
        && acc.peak_i < lim.i_trip_pu
        && acc.t_unbalanced_s.is_none_or(|_| {
            acc.peak_i_unbalanced <= criteria.unbalanced_current_factor * lim.i_ref_limit_pu
        });
    let seen_to_last = |r: f64| r <= sc.duration_s - t_end_s - criteria.observe_s;
    let outcome = if acc.limited_before || limited_after_grid_step {
        Outcome::LimitedSteadyState
    } else if acc.trip.is_some() {
        if recovery_s.is_some_and(seen_to_last) {
            Outcome::Restarted
        } else {
            Outcome::Tripped
        }
    } else if engine.pole_slips() > 0 {
        Outcome::Slipped
    } else if currents_ok && recovery_s.is_some_and(|r| r <= criteria.recovery_s) {
        Outcome::RiddenThrough
    } else {
        Outcome::NotRecovered
    };
    let ev = &env.events[c.event];
    let (p, q) = env.operating_points[c.op];
    Ok(CaseResult {
        name: env.case_name(c),
        design: env.designs[c.design].clone(),
        grid: env.grids[c.grid].name.clone(),
        p_r_pu: p,
        q_r_pu: q,
        event: ev.name.clone(),
        group: ev.group.clone(),
        severity: ev.severity.clone(),
        outcome,
        limited_after_grid_step,
        peak_i_abc_pu: acc.peak_i,
        peak_i_abc_unbalanced_pu: acc.t_unbalanced_s.map(|_| acc.peak_i_unbalanced),
        peak_i_ref_pu: acc.peak_i_ref,
        recovery_s,
        pole_slips: engine.pole_slips(),
        trip_s: acc.trip.map(|t| t.0),
        trip_kind: acc
            .trip
            .map(|t| t.1.name().trim_start_matches("fault_").to_owned()),
        wall_s: started.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn envelope() -> Envelope {
        Envelope::load(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/envelope/envelope.toml"),
        )
        .unwrap()
    }

    #[test]
    fn every_case_of_the_envelope_is_a_valid_scenario() {
        let env = envelope();
        let cases = env.cases();
        assert_eq!(env.operating_points.len(), 12);
        for c in &cases {
            let s = env
                .scenario(c)
                .unwrap_or_else(|e| panic!("{}: {e}", env.case_name(c)));
            assert_eq!(s.operating_point.p_r_pu, env.operating_points[c.op].0);
            assert!(s.duration_s > env.event_end_s(c));
            assert!(!s.events.is_empty());
        }
        // Only a grid step is judged also on the grid after it: that grid
        // from the start, no events, up to the event.
        for c in &cases {
            let after = env.scenario_after_grid_step(c).unwrap();
            let is_step = env.events[c.event].group == "grid step";
            assert_eq!(after.is_some(), is_step, "{}", env.case_name(c));
            if let Some(a) = after {
                let s = env.scenario(c).unwrap();
                let Action::GridImpedance { l_g_h, c_g_f, .. } = s.events[0].actions[0] else {
                    panic!("{}: not a grid step", env.case_name(c));
                };
                assert_eq!((a.grid.l_g_h, a.grid.c_g_f), (l_g_h, c_g_f));
                assert!(a.events.is_empty());
                assert_eq!(a.duration_s, env.t_event_s);
            }
        }
        // The grid steps only where they change the grid.
        let per_design_op = cases.len() / (env.designs.len() * env.operating_points.len());
        assert_eq!(per_design_op, env.grids.len() * (env.events.len() - 2) + 2);
    }

    #[test]
    fn a_step_to_a_grid_that_cannot_carry_the_point_is_a_limited_steady_state() {
        // Across X_g = 0.5 pu (SCR 2) from a 1 pu source, P 1 / Q 0 is the
        // nose of the PV curve: V = 0.71 pu, I = 1.41 pu > i_ref_limit;
        // P 0.5 / Q 0.3 is carried within it.
        let env = envelope();
        let step = |p: f64, q: f64| {
            let c = env
                .cases()
                .into_iter()
                .find(|c| {
                    env.grids[c.grid].name == "scr18-cg"
                        && env.events[c.event].name == "to-scr2"
                        && env.operating_points[c.op] == (p, q)
                })
                .unwrap();
            let after = env.scenario_after_grid_step(&c).unwrap().unwrap();
            limited_steady_state(&after).unwrap()
        };
        assert!(step(1.0, 0.0));
        assert!(!step(0.5, 0.3));
    }
}
