//! One closed-loop run of a scenario, as `plant-sim run` makes it: the
//! firmware's `Controller<f32>` (what the Cortex-M4F runs) against the
//! averaged plant, every control period recorded.

use crate::SuiteError;
use plant_sim::engine::summary::{summarise, Summary};
use plant_sim::engine::trace::Trace;
use plant_sim::engine::{Engine, EngineError};
use plant_sim::scenario::{Action, Scenario};
use std::path::Path;
use std::time::{Duration, Instant};

/// A finished run.
#[derive(Clone, Debug)]
pub struct Run {
    /// The scenario as loaded.
    pub scenario: Scenario,
    /// Every period (`dq`) and every `decimate`-th [`plant_sim::engine::Sample`].
    pub trace: Trace,
    /// Wall time of the simulation.
    pub wall: Duration,
}

impl Run {
    /// The engine's stability summary (segments, final values, trip), as
    /// `plant-sim run --json` prints it. Costs more than the run itself
    /// (a matrix-pencil fit per segment).
    pub fn summary(&self) -> Summary {
        summarise(&self.scenario, &self.trace, "f32")
    }
}

/// Loads `path` and runs it, keeping every `decimate`-th sample (1: all,
/// for per-tick checks of phase currents and references).
pub fn run_file(path: &Path, decimate: u64) -> Result<Run, SuiteError> {
    let scenario = Scenario::load(path)?;
    run(scenario, decimate)
}

/// Runs `scenario` (see [`run_file`]).
pub fn run(scenario: Scenario, decimate: u64) -> Result<Run, SuiteError> {
    let started = Instant::now();
    let at = |source: EngineError| SuiteError::Engine {
        file: scenario.file.clone(),
        source,
    };
    let mut engine = Engine::<f32>::new(&scenario).map_err(at)?;
    let mut trace = Trace::new(scenario.ts_s(), decimate, engine.ticks_total());
    engine.run(|e| trace.record(e)).map_err(at)?;
    Ok(Run {
        scenario,
        trace,
        wall: started.elapsed(),
    })
}

/// The time the scenario's events are over: the latest event time, plus
/// the duration of a frequency ramp it starts \[s\]. `None` without events.
pub fn events_end_s(scenario: &Scenario) -> Option<f64> {
    scenario
        .events
        .iter()
        .map(|ev| {
            let ramp = ev
                .actions
                .iter()
                .map(|a| match *a {
                    Action::FrequencyRamp { duration_s, .. } => duration_s,
                    _ => 0.0,
                })
                .fold(0.0, f64::max);
            ev.t_s + ramp
        })
        .reduce(f64::max)
}
