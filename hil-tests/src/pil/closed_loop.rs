//! The closed loop with plant-sim's engine: a scenario of `params/`
//! (the averaged plant, its grid and events) with the firmware in the loop
//! on the image, tick by tick over the [`LockStep`] channel, or on the
//! host's own protocol [`Machine`] (which makes a [`Recording`] for a batch
//! replay: every table of `hil-tests/tests/pil.rs` is recorded so).
//!
//! Every period, [`Engine::step_with`] ticks the engine's own
//! `Controller<f32>` on the sampled measurements, and [`run`] sends the
//! [`Command`]s the engine gave that controller since its last tick (the
//! start-up synchronisation and `enable`, the reference ramp, the events'
//! `set_feedforward`, `set_power_references` and reset + enable) and the
//! `TICK` to the [`Link`]; the link's output drives the plant. The
//! harness may add requests of its own before a tick's commands
//! ([`run_with`]: `TIMING`, which changes how the image is measured, not
//! what it computes, so it is no scenario action). The engine's output is
//! kept for comparison only: a tick whose output words differ counts in
//! [`ClosedLoop::differing_ticks`]. The trace is summarised with the
//! engine's own [`summarise`], so the verdicts per segment can be set
//! against a host-only run ([`on_host`]).

use super::lockstep::LockStep;
use super::protocol::{self, Bench, Config, Machine, ParamSet, Record, Request};
use super::{PilError, Recording, TickReply};
use gfm_firmware::Params;
use plant_sim::engine::summary::{summarise, Summary};
use plant_sim::engine::trace::Trace;
use plant_sim::engine::{Command, Engine};
use plant_sim::scenario::{Override, Scenario};
use std::path::PathBuf;

/// Keep every this many periods as a full sample in the trace (the
/// analysis uses every period anyway).
const DECIMATE: u64 = 100;

/// Whoever runs the controller: the image in lock step, or the host.
pub trait Link {
    /// Carries out `requests` in order; one reply each.
    fn exchange(&mut self, requests: &[Request]) -> Result<Vec<Record>, PilError>;
}

impl Link for LockStep {
    fn exchange(&mut self, requests: &[Request]) -> Result<Vec<Record>, PilError> {
        LockStep::exchange(self, requests)
    }
}

impl<B: Bench> Link for Machine<B> {
    fn exchange(&mut self, requests: &[Request]) -> Result<Vec<Record>, PilError> {
        Ok(requests.iter().map(|r| self.handle(r)).collect())
    }
}

/// `params/NAME.toml` (`scenarios/sim-conv-ff-step`, `pil/cost-table-i`),
/// with `overrides` (`converter.va=conventional`, as `plant-sim run --set`
/// takes them), loaded and validated.
pub fn load(name: &str, overrides: &[&str]) -> Result<Scenario, PilError> {
    let path: PathBuf = super::workspace_root().join(format!("params/{name}.toml"));
    let sets = overrides
        .iter()
        .map(|o| Override::parse(o))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Scenario::load_with(&path, &sets)?)
}

/// `params/scenarios/NAME.toml`, loaded and validated.
pub fn scenario(name: &str) -> Result<Scenario, PilError> {
    load(&format!("scenarios/{name}"), &[])
}

/// The built-in parameter set, with the scenario's VA design, feedforward
/// and delay compensation, that gives the very same `f32` parameters as the
/// scenario's converter, if there is one.
pub fn config_of(s: &Scenario) -> Option<Config> {
    let want = Params::<f32>::from_f64(&s.converter);
    [ParamSet::TableI, ParamSet::TableII1kW, ParamSet::TableII5kW]
        .into_iter()
        .map(|set| Config {
            set,
            va: s.converter.va,
            feedforward: s.converter.feedforward.cast(),
            delay_compensation: s.converter.delay_compensation,
        })
        .find(|c| c.params() == want)
}

/// The requests that build the scenario's controller on the image: one
/// `CONFIGURE` of a built-in set ([`config_of`]), or, for any other
/// converter (a user's own), its parameter words (`LOAD_PARAMS` records,
/// then `CONFIGURE_LOADED`: the image runs `Params::<f32>::from_f64` of it).
pub fn configure_requests(s: &Scenario) -> Vec<Request> {
    match config_of(s) {
        Some(c) => vec![Request::Configure(c)],
        None => protocol::configure_params(&Params::from_f64(&s.converter)).to_vec(),
    }
}

/// The request that makes the same call on the image's controller.
pub fn request_of(c: &Command<f32>) -> Request {
    match *c {
        Command::SetAngle(theta_rad) => Request::SetAngle { theta_rad },
        Command::PowerReferences { p_r_pu, q_r_pu } => {
            Request::SetPowerReferences { p_r_pu, q_r_pu }
        }
        Command::Feedforward(ff) => Request::SetFeedforward(ff),
        Command::Enable => Request::Enable,
        Command::Reset => Request::Reset,
    }
}

/// The first tick at which the link's output differed from the engine's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Difference {
    /// Tick index.
    pub tick: u64,
    /// The engine controller's output words (duties, `e_r`, status).
    pub host: [u32; 6],
    /// The link's.
    pub link: [u32; 6],
}

/// A closed-loop run with a [`Link`] in the loop.
#[derive(Clone, Debug)]
pub struct ClosedLoop {
    /// The run, as the engine records it.
    pub trace: Trace,
    /// Its analysis (the engine's [`summarise`]).
    pub summary: Summary,
    /// Everything sent to the link, and its replies.
    pub recording: Recording,
    /// Ticks whose output words from the link differ from the engine
    /// controller's (expected: none).
    pub differing_ticks: u64,
    /// The first of them.
    pub first_difference: Option<Difference>,
}

/// Sends `requests`, records them and the replies, and checks that every
/// command was carried out (result 0; for `TIMING`, the repeats asked for)
/// and every tick had a controller.
fn exchange(
    link: &mut impl Link,
    rec: &mut Recording,
    requests: &[Request],
) -> Result<Vec<Record>, PilError> {
    let replies = link.exchange(requests)?;
    if replies.len() != requests.len() {
        return Err(PilError::ReplyCount {
            requests: requests.len(),
            replies: replies.len(),
            log: String::new(),
        });
    }
    for (req, rep) in requests.iter().zip(&replies) {
        let code = req.encode()[0];
        let refused = match *req {
            Request::Tick(_) => rep[6] == protocol::NOT_CONFIGURED,
            Request::End => false,
            // The reply carries the repeats in force (clamped to the most).
            Request::Timing { repeats } => rep[1] != repeats,
            _ => rep[1] != 0,
        };
        if rep[0] != code || refused {
            return Err(PilError::Refused {
                tick: rec.ticks(),
                request: *req,
                reply: *rep,
            });
        }
    }
    rec.requests.extend_from_slice(requests);
    rec.expected.extend_from_slice(&replies);
    Ok(replies)
}

/// Runs `s` to its end with `link`'s controller driving the plant (see the
/// [module docs](self)); `controller` names it in the summary.
pub fn run(s: &Scenario, link: &mut impl Link, controller: &str) -> Result<ClosedLoop, PilError> {
    run_with(s, link, controller, &[])
}

/// [`run`], with the harness's own `(tick, request)`s sent before the
/// commands of that tick (in tick order), such as `TIMING` from a tick on.
pub fn run_with(
    s: &Scenario,
    link: &mut impl Link,
    controller: &str,
    harness: &[(u64, Request)],
) -> Result<ClosedLoop, PilError> {
    let mut rec = Recording::default();
    exchange(link, &mut rec, &configure_requests(s))?;
    let mut engine = Engine::<f32>::new(s)?;
    let mut trace = Trace::new(s.ts_s(), DECIMATE, engine.ticks_total());
    let (mut differing_ticks, mut first_difference) = (0, None);
    let mut harness = harness.iter().peekable();
    while !engine.is_done() {
        let tick = engine.ticks_done();
        let mut requests: Vec<Request> = Vec::new();
        while let Some((_, r)) = harness.next_if(|(k, _)| *k <= tick) {
            requests.push(*r);
        }
        let mut failed = None;
        engine.step_with(|commands, m, host| {
            requests.extend(commands.iter().map(request_of));
            requests.push(Request::Tick(*m));
            let reply = match exchange(link, &mut rec, &requests) {
                Ok(replies) => TickReply::from_record(&replies[replies.len() - 1]),
                Err(e) => {
                    failed = Some(e);
                    return *host;
                }
            };
            let host_words = protocol::output_words(host);
            if reply.words != host_words {
                differing_ticks += 1;
                first_difference.get_or_insert(Difference {
                    tick,
                    host: host_words,
                    link: reply.words,
                });
            }
            reply.output()
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
        trace.record(&engine);
    }
    let end = exchange(link, &mut rec, &[Request::End])?;
    if u64::from(end[0][1]) != engine.ticks_done() {
        return Err(PilError::TickCount {
            link: u64::from(end[0][1]),
            engine: engine.ticks_done(),
        });
    }
    let summary = summarise(s, &trace, controller);
    Ok(ClosedLoop {
        trace,
        summary,
        recording: rec,
        differing_ticks,
        first_difference,
    })
}

/// `s` on the host alone (the engine's own `Controller<f32>` drives the
/// plant, as `plant-sim run` does): its trace and summary.
pub fn on_host(s: &Scenario) -> Result<(Trace, Summary), PilError> {
    let mut engine = Engine::<f32>::new(s)?;
    let mut trace = Trace::new(s.ts_s(), DECIMATE, engine.ticks_total());
    engine.run(|e| trace.record(e))?;
    let summary = summarise(s, &trace, "f32");
    Ok((trace, summary))
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::HostBench;

    #[test]
    fn paper_scenarios_map_to_a_built_in_parameter_set_and_others_travel_as_words() {
        for (name, set) in [
            ("sim-conv-ff-step", ParamSet::TableI),
            ("sim-imc-ff1500", ParamSet::TableI),
            ("lab-conv-ff-step", ParamSet::TableII5kW),
        ] {
            let s = scenario(name).unwrap();
            let c = config_of(&s).unwrap();
            assert_eq!(c.set, set, "{name}");
            assert_eq!(c.va, s.converter.va, "{name}");
            assert_eq!(configure_requests(&s), [Request::Configure(c)]);
        }
        let user = load("pil/cost-user", &[]).unwrap();
        assert_eq!(config_of(&user), None);
        let requests = configure_requests(&user);
        assert!(matches!(requests.last(), Some(Request::ConfigureLoaded)));
        let mut m = Machine::new(HostBench);
        for r in &requests {
            assert_eq!(m.handle(r)[1], 0, "{r:?}");
        }
        let built = gfm_firmware::Controller::new(&Params::<f32>::from_f64(&user.converter));
        assert_eq!(
            m.controller().map(|c| *c.design()),
            Some(*built.unwrap().design())
        );
    }

    #[test]
    fn the_host_machine_in_the_loop_gives_the_host_only_run() {
        // With the protocol's own interpreter as the link, every output is
        // the engine controller's, so the run is the host-only run.
        let s = scenario("sim-conv-ff-step")
            .unwrap()
            .with_duration(4.5)
            .unwrap();
        let cl = run(&s, &mut Machine::new(HostBench), "f32").unwrap();
        let (trace, summary) = on_host(&s).unwrap();
        assert_eq!(cl.differing_ticks, 0, "{:?}", cl.first_difference);
        assert_eq!(cl.trace, trace);
        assert_eq!(cl.summary, summary);
        assert_eq!(cl.recording.ticks() as u64, s.ticks());
    }
}
