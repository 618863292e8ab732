//! Closed-loop sensor-fault injection: the firmware's `f32` controller
//! against the plant, with faults injected into the measurements the
//! controller sees (the plant itself is untouched).
//!
//! The engine ([`Engine::step_with`]) ticks its own controller on the true
//! measurements, which keeps only the engine's telemetry; a second
//! controller, built from the same parameters and given the same commands,
//! ticks on the faulted measurements and its output drives the plant. One
//! injection at a time: after a settled start-up, an [`Injection`] is drawn,
//! applied, and watched until the converter is running again and has stayed
//! so for [`SETTLED_S`]; then the next one follows after a short gap.
//!
//! * **Detected:** the controller leaves `Running`/`Limiting` for a fault
//!   status (`Status::Fault`, the tripping tick) from the injection's first
//!   tick to [`GRACE_S`] after its last. The latency is counted from the
//!   first faulted tick to that tick (0: the faulted sample itself trips).
//! * **Recovered:** the controller is `Running`/`Limiting` again. A
//!   restartable trip comes back through the supervisor (`Waiting`
//!   `t_restart_s`, then `Synchronising`); a latched fault (a non-finite
//!   measurement, which latches by design, or a trip with the restart
//!   budget spent) is reset by the campaign after [`LATCH_PAUSE_S`], as an
//!   operator would, and started again with the PLL (`reset`, references,
//!   `start`). Not back within [`RECOVERY_TIMEOUT_S`] counts as not
//!   recovered, and the campaign resets the controller likewise.
//! * **Safety, every tick:** with the gates enabled, every duty is finite
//!   and in `[0, 1]` and `e_ref` is finite; the number of ticks that break
//!   this is counted, as are panics (`catch_unwind` around each case).

use crate::engine::{Command, Engine, EngineError, StatusCode};
use crate::scenario::Scenario;
use gfm_firmware::{Controller, Measurements, Output, Params, Status};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::collections::BTreeMap;

/// After the injection's last tick, a trip within this still counts as
/// detected \[s\].
pub const GRACE_S: f64 = 0.02;
/// A latched controller is reset this long after the injection ends \[s\].
pub const LATCH_PAUSE_S: f64 = 0.1;
/// Running again this long in a row counts as settled \[s\].
pub const SETTLED_S: f64 = 0.05;
/// Not running again this long after the injection ends: not recovered \[s\].
pub const RECOVERY_TIMEOUT_S: f64 = 3.0;
/// No injection before this \[s\] (start-up ramp and settling).
pub const START_S: f64 = 1.0;

/// The channels, in the order of [`Measurements`]: `i_a, i_b, i_c, v_a,
/// v_b, v_c, v_dc`.
pub const CHANNELS: [&str; 7] = ["i_a", "i_b", "i_c", "v_a", "v_b", "v_c", "v_dc"];

/// What goes wrong with the measurements.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SensorFault {
    /// One tick of one channel at `pu` times its base (±10 pu).
    Spike {
        /// Value \[pu\].
        pu: f32,
    },
    /// One channel holds its last value.
    StuckLast,
    /// One channel reads 0.
    StuckZero,
    /// The whole frame: every channel reads 0 (`zero`) or holds its last
    /// value (no update).
    Dropout {
        /// Zeros instead of the held frame.
        zero: bool,
    },
    /// One channel scaled by `gain` (0.8 or 1.2).
    Gain {
        /// Factor.
        gain: f32,
    },
    /// One channel offset by `pu` times its base.
    Offset {
        /// Offset \[pu\].
        pu: f32,
    },
    /// One tick of one channel at `value`: NaN, +inf or -inf.
    NonFinite {
        /// The value.
        value: f32,
    },
    /// One tick: bit `bit` (0 = mantissa LSB, 31 = sign) of one channel's
    /// `f32` flipped.
    BitFlip {
        /// Bit index.
        bit: u32,
    },
}

impl SensorFault {
    /// The kind's name (`spike`, `stuck_last`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            SensorFault::Spike { .. } => "spike",
            SensorFault::StuckLast => "stuck_last",
            SensorFault::StuckZero => "stuck_zero",
            SensorFault::Dropout { .. } => "dropout",
            SensorFault::Gain { .. } => "gain",
            SensorFault::Offset { .. } => "offset",
            SensorFault::BitFlip { .. } => "bit_flip",
            SensorFault::NonFinite { .. } => "non_finite",
        }
    }
}

/// The kinds, in report order.
pub const KINDS: [&str; 8] = [
    "spike",
    "stuck_last",
    "stuck_zero",
    "dropout",
    "gain",
    "offset",
    "bit_flip",
    "non_finite",
];

/// One fault on `channel` over `ticks` ticks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Injection {
    /// What.
    pub fault: SensorFault,
    /// Index into [`CHANNELS`] (ignored by `Dropout`).
    pub channel: usize,
    /// Duration in ticks (at least 1).
    pub ticks: u64,
}

impl Injection {
    /// Draws one: a kind uniformly, a channel uniformly, and a duration of
    /// 1 tick (spikes, bit flips, non-finite values), 1-100 ms (stuck), 1-20 ticks (dropouts),
    /// or 50-500 ms (gain, offset).
    pub fn draw(rng: &mut StdRng, ts_s: f64) -> Self {
        let ms = |rng: &mut StdRng, lo: f64, hi: f64| {
            ((rng.random_range(lo..=hi) * 1e-3 / ts_s).round() as u64).max(1)
        };
        let sign = |rng: &mut StdRng| if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let channel = rng.random_range(0..CHANNELS.len());
        let (fault, ticks) = match rng.random_range(0..KINDS.len()) {
            0 => (
                SensorFault::Spike {
                    pu: 10.0 * sign(rng),
                },
                1,
            ),
            1 => (SensorFault::StuckLast, ms(rng, 1.0, 100.0)),
            2 => (SensorFault::StuckZero, ms(rng, 1.0, 100.0)),
            3 => (
                SensorFault::Dropout {
                    zero: rng.random_bool(0.5),
                },
                rng.random_range(1..=20),
            ),
            4 => (
                SensorFault::Gain {
                    gain: 1.0 + 0.2 * sign(rng),
                },
                ms(rng, 50.0, 500.0),
            ),
            5 => (
                SensorFault::Offset {
                    pu: sign(rng) * rng.random_range(0.05..=0.5),
                },
                ms(rng, 50.0, 500.0),
            ),
            6 => (
                SensorFault::BitFlip {
                    bit: rng.random_range(0..32),
                },
                1,
            ),
            _ => (
                SensorFault::NonFinite {
                    value: [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][rng.random_range(0..3)],
                },
                1,
            ),
        };
        Self {
            fault,
            channel,
            ticks,
        }
    }
}

/// Applies an [`Injection`] to successive measurements; remembers the last
/// frame the controller saw (for `StuckLast` and `Dropout { zero: false }`).
#[derive(Clone, Debug)]
pub struct Injector {
    /// Channel bases \[A, V, V\]: peak phase current, peak phase voltage, V_dc.
    bases: [f32; 7],
    seen: [f32; 7],
}

fn to_array(m: &Measurements<f32>) -> [f32; 7] {
    let (i, v) = (m.i_abc_a, m.v_abc_v);
    [i[0], i[1], i[2], v[0], v[1], v[2], m.v_dc_v]
}

fn from_array(x: [f32; 7]) -> Measurements<f32> {
    Measurements {
        i_abc_a: [x[0], x[1], x[2]],
        v_abc_v: [x[3], x[4], x[5]],
        v_dc_v: x[6],
    }
}

impl Injector {
    /// With the peak current and voltage bases and the nominal dc link.
    pub fn new(i_base_a: f64, v_base_v: f64, v_dc_v: f64) -> Self {
        let (i, v) = (i_base_a as f32, v_base_v as f32);
        Self {
            bases: [i, i, i, v, v, v, v_dc_v as f32],
            seen: [0.0; 7],
        }
    }

    /// What the controller sees: `m` with `active` applied (or `m` itself).
    pub fn apply(
        &mut self,
        m: &Measurements<f32>,
        active: Option<&Injection>,
    ) -> Measurements<f32> {
        let mut x = to_array(m);
        if let Some(inj) = active {
            let c = inj.channel.min(6);
            match inj.fault {
                SensorFault::Spike { pu } => x[c] = pu * self.bases[c],
                SensorFault::StuckLast => x[c] = self.seen[c],
                SensorFault::StuckZero => x[c] = 0.0,
                SensorFault::Dropout { zero: true } => x = [0.0; 7],
                SensorFault::Dropout { zero: false } => x = self.seen,
                SensorFault::Gain { gain } => x[c] *= gain,
                SensorFault::Offset { pu } => x[c] += pu * self.bases[c],
                SensorFault::BitFlip { bit } => {
                    x[c] = f32::from_bits(x[c].to_bits() ^ (1 << (bit % 32)))
                }
                SensorFault::NonFinite { value } => x[c] = value,
            }
        }
        self.seen = x;
        from_array(x)
    }
}

/// One scenario of the campaign.
#[derive(Clone, Debug)]
pub struct FaultCase {
    /// Name (`table-i-imc`, ...).
    pub name: String,
    /// The scenario (its duration is ignored: the case runs `ticks`).
    pub scenario: Scenario,
    /// Ticks to run.
    pub ticks: u64,
    /// RNG seed.
    pub seed: u64,
}

/// What happened to one injection.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Trial {
    /// The injection.
    pub injection: Injection,
    /// Ticks from its first tick to the trip, if detected.
    pub detected_after_ticks: Option<u64>,
    /// The status name of the trip (`fault_overcurrent`, ...).
    pub trip: Option<&'static str>,
    /// How it came back: `supervisor`, `campaign_reset`, `not_recovered`,
    /// or `not_tripped` (never left running; a trip outside the detection
    /// window also ends here with its recovery path).
    pub recovery: &'static str,
    /// Ticks from the injection's first tick to running again (if it left).
    pub recovered_after_ticks: Option<u64>,
}

/// The result of one case.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CaseReport {
    /// Name.
    pub name: String,
    /// Seed.
    pub seed: u64,
    /// Control period \[s\].
    pub ts_s: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Ticks per status name.
    pub status_ticks: BTreeMap<&'static str, u64>,
    /// Ticks with the gates enabled and a non-finite duty or `e_ref`, or a
    /// duty outside `[0, 1]`.
    pub unsafe_outputs: u64,
    /// Whether the case panicked (its other counts are then empty).
    pub panicked: bool,
    /// Controllers the campaign reset, by cause: `non_finite_measurement`
    /// (latched by design), `restart_budget` (a trip with no restart left),
    /// `timeout` (not running again within [`RECOVERY_TIMEOUT_S`]).
    pub campaign_resets: BTreeMap<&'static str, u64>,
    /// Every injection.
    pub trials: Vec<Trial>,
    /// Trips with no injection active (after the previous trial had
    /// settled), with the kind of that trial.
    pub trips_between: Vec<BetweenTrip>,
}

/// A trip between injections.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BetweenTrip {
    /// The kind of the trial before.
    pub after: &'static str,
    /// Tick.
    pub tick: u64,
    /// Status name.
    pub trip: &'static str,
}

fn is_active(s: Status) -> bool {
    matches!(s, Status::Running | Status::Limiting { .. })
}

fn output_is_safe(o: &Output<f32>) -> bool {
    !o.gates_enabled
        || (o.duty.iter().all(|d| (0.0..=1.0).contains(d))
            && o.e_ref_dq_v.re.is_finite()
            && o.e_ref_dq_v.im.is_finite())
}

/// What an operator does to a latched controller: reset, the references
/// again, start with the PLL.
fn operator_reset(ctrl: &mut Controller<f32>, refs: (f32, f32)) {
    ctrl.reset();
    // The references in force before were accepted, so they are again.
    let _ = ctrl.set_power_references(refs.0, refs.1);
    ctrl.start();
}

/// Where a trial is.
enum Phase {
    /// Waiting to inject at this tick.
    Gap(u64),
    /// Injecting (from tick `start`).
    Injecting { start: u64 },
    /// Watching the aftermath.
    After { start: u64, end: u64 },
}

/// Runs one case; `progress(n)` is called with ticks done since the last
/// call (every few thousand ticks). Panics are caught.
pub fn run_case(
    case: &FaultCase,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<CaseReport, EngineError> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_inner(case, progress))) {
        Ok(r) => r,
        Err(_) => Ok(CaseReport {
            name: case.name.clone(),
            seed: case.seed,
            ts_s: case.scenario.ts_s(),
            panicked: true,
            ..CaseReport::default()
        }),
    }
}

fn run_inner(case: &FaultCase, progress: &(dyn Fn(u64) + Sync)) -> Result<CaseReport, EngineError> {
    let sc = &case.scenario;
    let ts = sc.ts_s();
    let t = |s: f64| ((s / ts).round() as u64).max(1);
    let mut engine = Engine::<f32>::new(sc)?;
    let mut ctrl = Controller::<f32>::new(&Params::from_f64(&sc.converter))
        .map_err(|error| EngineError::Controller { t_s: 0.0, error })?;
    let mut inj = Injector::new(
        sc.design.bases.i_peak_a,
        sc.design.bases.v_peak_v,
        sc.v_dc_v,
    );
    let mut rng = StdRng::seed_from_u64(case.seed);
    let mut rep = CaseReport {
        name: case.name.clone(),
        seed: case.seed,
        ts_s: ts,
        ticks: case.ticks,
        ..CaseReport::default()
    };
    let mut refs = (0.0f32, 0.0f32);
    let mut phase = Phase::Gap(t(START_S));
    let mut injection = Injection::draw(&mut rng, ts);
    let mut trial: Option<Trial> = None;
    let mut active_run = 0u64;
    let mut since_progress = 0u64;
    let mut reset_at = 0u64;
    let mut last_kind = "none";
    for k in 0..case.ticks {
        since_progress += 1;
        if since_progress >= 4096 {
            progress(since_progress);
            since_progress = 0;
        }
        if let Phase::Gap(at) = phase {
            if k >= at && active_run >= t(SETTLED_S) {
                phase = Phase::Injecting { start: k };
                reset_at = k + injection.ticks - 1 + t(RECOVERY_TIMEOUT_S);
                trial = Some(Trial {
                    injection,
                    detected_after_ticks: None,
                    trip: None,
                    recovery: "not_tripped",
                    recovered_after_ticks: None,
                });
            }
        }
        let faulted = match phase {
            Phase::Injecting { start } => Some((start, &injection)),
            _ => None,
        };
        let mut out = None;
        engine.step_with(|cmds, m, _host| {
            for c in cmds {
                match *c {
                    Command::SetAngle(a) => ctrl.set_angle(a),
                    Command::PowerReferences { p_r_pu, q_r_pu } => {
                        refs = (p_r_pu, q_r_pu);
                        let _ = ctrl.set_power_references(p_r_pu, q_r_pu);
                    }
                    Command::Feedforward(ff) => {
                        let _ = ctrl.set_feedforward(ff);
                    }
                    Command::Enable => ctrl.enable(),
                    Command::Reset => ctrl.reset(),
                }
            }
            let seen = inj.apply(m, faulted.map(|f| f.1));
            let o = ctrl.tick(&seen);
            out = Some(o);
            o
        })?;
        let Some(o) = out else { continue };
        if !output_is_safe(&o) {
            rep.unsafe_outputs += 1;
        }
        *rep.status_ticks
            .entry(StatusCode::from_status(o.status).name())
            .or_default() += 1;
        let was_active = active_run > 0;
        active_run = if is_active(o.status) {
            active_run + 1
        } else {
            0
        };
        let latched = matches!(ctrl.supervisor(), gfm_firmware::Supervisor::Latched { .. });

        // The trial's bookkeeping.
        let (start, end) = match phase {
            Phase::Injecting { start } => (start, start + injection.ticks - 1),
            Phase::After { start, end } => (start, end),
            Phase::Gap(_) => {
                // No injection active: a trip here follows the previous one.
                if was_active && matches!(o.status, Status::Fault(_)) {
                    rep.trips_between.push(BetweenTrip {
                        after: last_kind,
                        tick: k,
                        trip: StatusCode::from_status(o.status).name(),
                    });
                }
                if latched {
                    *rep.campaign_resets.entry("between_injections").or_default() += 1;
                    operator_reset(&mut ctrl, refs);
                }
                continue;
            }
        };
        let tr = trial
            .as_mut()
            .expect("a trial is open while injecting or after");
        if let Status::Fault(_) = o.status {
            if tr.trip.is_none() && tr.recovery == "not_tripped" {
                tr.trip = Some(StatusCode::from_status(o.status).name());
                if k <= end + t(GRACE_S) {
                    tr.detected_after_ticks = Some(k - start);
                }
                tr.recovery = "supervisor";
            }
        }
        if matches!(phase, Phase::Injecting { .. }) && k >= end {
            phase = Phase::After { start, end };
        }
        if !matches!(phase, Phase::After { .. }) {
            continue;
        }
        let back = matches!(tr.recovery, "supervisor" | "campaign_reset");
        if back && tr.recovered_after_ticks.is_none() && is_active(o.status) {
            tr.recovered_after_ticks = Some(k - start);
        }
        let timed_out = k >= reset_at && !is_active(o.status);
        if (latched && k >= end + t(LATCH_PAUSE_S) && reset_at > k) || timed_out {
            if tr.recovery == "supervisor" || tr.recovery == "not_tripped" {
                tr.recovery = if timed_out && !latched {
                    "not_recovered"
                } else {
                    "campaign_reset"
                };
            }
            let cause = match ctrl.fault() {
                _ if !latched => "timeout",
                Some(gfm_firmware::Fault::NonFiniteMeasurement) => "non_finite_measurement",
                Some(gfm_firmware::Fault::NonFiniteState) => "non_finite_state",
                _ => "restart_budget",
            };
            *rep.campaign_resets.entry(cause).or_default() += 1;
            operator_reset(&mut ctrl, refs);
            active_run = 0;
            reset_at = k + t(RECOVERY_TIMEOUT_S);
        }
        if k > end && active_run >= t(SETTLED_S) {
            last_kind = injection.fault.name();
            rep.trials.push(trial.take().expect("open trial"));
            injection = Injection::draw(&mut rng, ts);
            phase = Phase::Gap(k + t(rng.random_range(0.01..=0.05)));
        }
    }
    progress(since_progress);
    Ok(rep)
}

/// The campaign's scenarios: Table I (`sim-imc-ff50.toml`) and Table II
/// (`lab-imc-ff150.toml`), each with the IMC and the conventional VA, found
/// under `scenarios` (the repository's `params/scenarios`).
pub const SCENARIOS: [(&str, &str, &str); 4] = [
    ("table-i-imc", "sim-imc-ff50.toml", "imc"),
    ("table-i-conventional", "sim-imc-ff50.toml", "conventional"),
    ("table-ii-imc", "lab-imc-ff150.toml", "imc"),
    (
        "table-ii-conventional",
        "lab-imc-ff150.toml",
        "conventional",
    ),
];

/// `ticks` in all, split evenly over the [`SCENARIOS`] and `splits` seeds
/// each (`seed`, `seed + 1`, ...).
pub fn cases(
    scenarios: &std::path::Path,
    ticks: u64,
    seed: u64,
    splits: u64,
) -> Result<Vec<FaultCase>, crate::scenario::ScenarioError> {
    let splits = splits.max(1);
    let each = ticks.div_ceil(SCENARIOS.len() as u64 * splits);
    let mut out = Vec::new();
    for (n, (name, file, va)) in SCENARIOS.iter().enumerate() {
        let set = crate::scenario::Override::parse(&format!("converter.va={va}"))
            .expect("a well-formed override");
        let scenario = Scenario::load_with(scenarios.join(file), &[set])?;
        for s in 0..splits {
            out.push(FaultCase {
                name: (*name).to_owned(),
                scenario: scenario.clone(),
                ticks: each,
                seed: seed.wrapping_add(n as u64 * splits + s),
            });
        }
    }
    Ok(out)
}

/// Per fault kind, over all cases.
#[derive(Clone, Debug, Default, Serialize)]
pub struct KindSummary {
    /// Injections completed.
    pub injections: u64,
    /// Detected (a trip within the window).
    pub detected: u64,
    /// Not detected.
    pub not_detected: u64,
    /// Detection latency \[ticks\]: min, median, max (of the detected).
    pub latency_ticks: Option<[u64; 3]>,
    /// Trips by status name.
    pub trips: BTreeMap<&'static str, u64>,
    /// Came back through the supervisor's automatic restart.
    pub recovered_supervisor: u64,
    /// Came back after a campaign reset (latched).
    pub recovered_after_reset: u64,
    /// Not back within the timeout.
    pub not_recovered: u64,
    /// Fault to running again \[s\], median and max, automatic restarts.
    pub recovery_s_supervisor: Option<[f64; 2]>,
    /// Fault to running again \[s\], median and max, after a campaign reset.
    pub recovery_s_reset: Option<[f64; 2]>,
}

/// The campaign's totals.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CampaignSummary {
    /// Ticks run.
    pub ticks: u64,
    /// Cases that panicked.
    pub panics: u64,
    /// Ticks with gates enabled and an unsafe output.
    pub unsafe_outputs: u64,
    /// Controllers reset by the campaign, by cause.
    pub campaign_resets: BTreeMap<&'static str, u64>,
    /// Ticks per status name.
    pub status_ticks: BTreeMap<&'static str, u64>,
    /// Per fault kind (the [`KINDS`]).
    pub kinds: BTreeMap<&'static str, KindSummary>,
    /// Trips with no injection active, as `"KIND -> TRIP"` (the kind of
    /// the trial before) and count.
    pub trips_between: BTreeMap<String, u64>,
}

fn median_max<T: Copy + PartialOrd>(mut v: Vec<T>) -> Option<(T, T, T)> {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    Some((*v.first()?, v[v.len() / 2], *v.last()?))
}

/// Sums case reports.
pub fn summarise(reports: &[CaseReport]) -> CampaignSummary {
    let mut s = CampaignSummary::default();
    let mut lat: BTreeMap<&str, Vec<u64>> = BTreeMap::new();
    let mut rec: BTreeMap<(&str, bool), Vec<f64>> = BTreeMap::new();
    for r in reports {
        s.ticks += r.ticks;
        s.panics += u64::from(r.panicked);
        s.unsafe_outputs += r.unsafe_outputs;
        for (k, n) in &r.campaign_resets {
            *s.campaign_resets.entry(k).or_default() += n;
        }
        for (k, n) in &r.status_ticks {
            *s.status_ticks.entry(k).or_default() += n;
        }
        for b in &r.trips_between {
            *s.trips_between
                .entry(format!("{} -> {}", b.after, b.trip))
                .or_default() += 1;
        }
        for t in &r.trials {
            let name = t.injection.fault.name();
            let k = s.kinds.entry(name).or_default();
            k.injections += 1;
            match t.detected_after_ticks {
                Some(n) => {
                    k.detected += 1;
                    lat.entry(name).or_default().push(n);
                }
                None => k.not_detected += 1,
            }
            if let Some(trip) = t.trip {
                *k.trips.entry(trip).or_default() += 1;
            }
            let back = t.recovered_after_ticks.map(|n| n as f64 * r.ts_s);
            match (t.recovery, back) {
                ("supervisor", Some(b)) => {
                    k.recovered_supervisor += 1;
                    rec.entry((name, true)).or_default().push(b);
                }
                ("campaign_reset", Some(b)) => {
                    k.recovered_after_reset += 1;
                    rec.entry((name, false)).or_default().push(b);
                }
                ("not_tripped", _) => {}
                _ => k.not_recovered += 1,
            }
        }
    }
    for (name, k) in s.kinds.iter_mut() {
        k.latency_ticks = lat
            .remove(name)
            .and_then(median_max)
            .map(|(a, b, c)| [a, b, c]);
        for (sup, slot) in [
            (true, &mut k.recovery_s_supervisor),
            (false, &mut k.recovery_s_reset),
        ] {
            *slot = rec
                .remove(&(*name, sup))
                .and_then(median_max)
                .map(|(_, m, x)| [m, x]);
        }
    }
    s
}

#[cfg(test)]
mod tests;
