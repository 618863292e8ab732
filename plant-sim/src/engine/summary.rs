//! The run summary: per segment, the dominant oscillation of the dq
//! currents and voltages and whether it grows — estimated from the signal
//! (`analysis::oscillation`, a multi-channel matrix pencil), never from what
//! the scenario expects.
//!
//! # Segments
//!
//! The run is cut at `analysis.settle_s` and at every event time after it:
//! segment 0 is `[settle_s, first event)`, then one per event, the last
//! ending with the run. The start-up before `settle_s` is not analysed.
//! If the controller trips, the segment holding the trip ends at it (the
//! blocked converter is no longer the closed loop) and later segments are
//! left out; the trip is reported in [`Summary::fault`].
//!
//! Each segment's four channels `i_d, i_q, v_d, v_q` \[pu\], every control
//! period, go to [`estimate_oscillation`] jointly (shared poles, each
//! channel normalised to unit RMS). `dominant_hz` is the frequency of the
//! most energetic mode in 1 Hz..1 kHz as seen in dq (the Table I grid's
//! 160 Hz anti-resonance appears at 110 Hz and 210 Hz), `growth_per_s` its
//! exponential rate.
//!
//! # The verdict
//!
//! `stable` is `growth_per_s < 0`, with three readings of the signal that
//! a fitted rate alone cannot give:
//!
//! 1. **Below the floor.** An oscillation whose largest amplitude in the
//!    fitted window, `amplitude * max(1, exp(growth * T_fit))`, stays below
//!    `analysis.floor_pu` is reported as none (`detected = false`,
//!    `dominant_hz = 0`, `growth_per_s = -1e9`, stable; the raw fit is kept
//!    in `raw`). In a quiet steady state the estimator otherwise fits the
//!    controller's own `f32` rounding (patterns near 1e-6 pu, synchronous
//!    with the 50 Hz rotation, whose fitted rate is near zero with either
//!    sign) and the verdict would be a coin toss.
//! 2. **Limit cycle.** A detected oscillation above the floor while the
//!    controller limits its current or voltage reference in the second half
//!    of the fitted window is held up by saturation: `saturated = true`,
//!    not stable, whatever the fitted rate (near zero for a limit cycle).
//! 3. **Trip.** A segment that ends in a controller trip is not stable.
//!
//! A segment longer than [`segment_window_ticks`] periods (10 s, at most
//! `2^18` periods) is analysed over its first ones (`fit_end_s` tells where
//! the fitted window ends); the segment still reports its whole span.
//!
//! An estimator failure (a segment too short) gives `stable = null` and
//! `error`.
//!
//! A stability verdict needs an excitation: a bumpless change (the
//! firmware's `set_feedforward` keeps the filter states) leaves an unstable
//! mode to grow from rounding noise, too slowly to see in a few seconds.
//! The scenarios therefore pair each change with a small probe (a grid
//! phase jump), as an explicit event.
//!
//! # Final values
//!
//! `final.p_pu`, `final.q_pu` are the means of `P`, `Q` over the last
//! 0.1 s of the run (five 50 Hz periods), next to the references.

use super::trace::{DqRecord, FaultRecord, Trace};
use super::{Sample, StatusCode};
use crate::analysis::oscillation::{
    estimate_oscillation, OscillationOptions, NO_OSCILLATION_GROWTH_PER_S,
};
use crate::scenario::{ticks_until, Scenario};
use serde::Serialize;
use std::collections::VecDeque;
use std::sync::Arc;

/// Averaging window of the final values \[s\].
pub const FINAL_WINDOW_S: f64 = 0.1;

/// One analysed interval between events.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Segment {
    /// Start \[s\].
    pub t_start_s: f64,
    /// End \[s\] (the next event, the end of the run, or a trip).
    pub t_end_s: f64,
    /// The event that starts it (`null` for the first).
    pub event: Option<String>,
    /// `growth_per_s < 0`; `null` if the segment could not be analysed.
    pub stable: Option<bool>,
    /// Frequency of the dominant oscillation in the dq frame \[Hz\].
    pub dominant_hz: Option<f64>,
    /// Its exponential growth rate \[1/s\] (negative: decays).
    pub growth_per_s: Option<f64>,
    /// Whether an oscillation stood above the noise floor.
    pub detected: bool,
    /// Its amplitude at the fit start in the largest channel \[pu\].
    pub amplitude_pu: Option<f64>,
    /// Its largest amplitude in the fitted window \[pu\] (compared with the
    /// floor).
    pub max_amplitude_pu: Option<f64>,
    /// The growth rate from the demodulated envelope (a cross-check) \[1/s\].
    pub envelope_growth_per_s: Option<f64>,
    /// The window the final fit used \[s\] (absolute; shorter than the
    /// segment when a growing oscillation saturated).
    pub fit_start_s: Option<f64>,
    /// End of that window \[s\].
    pub fit_end_s: Option<f64>,
    /// A limit cycle: oscillating above the floor while limiting.
    pub saturated: bool,
    /// The segment ends in a controller trip.
    pub tripped: bool,
    /// The fit that the floor rule discarded, if any.
    pub raw: Option<RawFit>,
    /// Why the segment could not be analysed.
    pub error: Option<String>,
}

/// A controller trip.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultSummary {
    /// When \[s\].
    pub t_s: f64,
    /// Which (`overcurrent`, ...).
    pub kind: String,
}

/// Final operating point.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Final {
    /// End of the averaging window \[s\].
    pub t_s: f64,
    /// Mean active power over the last [`FINAL_WINDOW_S`] \[pu\].
    pub p_pu: f64,
    /// Mean reactive power \[pu\].
    pub q_pu: f64,
    /// `P_r` at the end \[pu\].
    pub p_r_pu: f64,
    /// `Q_r` at the end \[pu\].
    pub q_r_pu: f64,
}

/// A result that is not what the scenario asked for.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Warning {
    /// `operating_point_limited`, `reference_not_reached`,
    /// `grid_converter_mismatch` or `tripped_before_analysis`.
    pub kind: &'static str,
    /// What happened, with the numbers.
    pub message: String,
    /// When \[s\] (0 for a mismatch of the set-up).
    pub t_s: f64,
}

/// `final` P or Q further than this from its reference gives
/// `reference_not_reached` \[pu\] (2 % of rated).
pub const REFERENCE_TOLERANCE_PU: f64 = 0.02;
/// A grid voltage this far (relative) from the converter's base gives
/// `grid_converter_mismatch`.
pub const VOLTAGE_MISMATCH: f64 = 0.10;
/// A grid frequency this far (relative) from `f_base` gives
/// `grid_converter_mismatch`.
pub const FREQUENCY_MISMATCH: f64 = 0.01;
/// The steady state before the first event counts as limited when the
/// controller limits in more than this share of its last
/// [`FINAL_WINDOW_S`].
pub const LIMITED_SHARE: f64 = 0.5;

/// What `run --json` prints.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name (file stem).
    pub scenario: String,
    /// Scenario file.
    pub file: String,
    /// Control periods simulated.
    pub ticks: u64,
    /// Control period \[s\].
    pub ts_s: f64,
    /// Run length \[s\].
    pub duration_s: f64,
    /// Total loop delay `tau_d` \[s\] (`(computation_delay_periods + 0.5) T_s`).
    pub tau_d_s: f64,
    /// The controller's scalar type (`f32` or `f64`).
    pub controller_float: String,
    /// The segments.
    pub segments: Vec<Segment>,
    /// The first trip, if any.
    pub fault: Option<FaultSummary>,
    /// First tick with a limited reference \[s\], if any.
    pub first_limiting_s: Option<f64>,
    /// How many times the angle from the grid source (the simulator's own
    /// source angle) to the controller's frame passed through +-180 deg.
    pub pole_slips: u64,
    /// Final operating point.
    #[serde(rename = "final")]
    pub final_: Final,
    /// Where the result is not what was asked for (empty when it is).
    pub warnings: Vec<Warning>,
}

impl Summary {
    /// Whether every analysed segment is stable and nothing tripped.
    pub fn all_stable(&self) -> bool {
        self.fault.is_none() && self.segments.iter().all(|s| s.stable == Some(true))
    }
}

/// Most periods of a segment that the analysis keeps: `2^18` (5.2 s at
/// 50 kHz).
pub const MAX_SEGMENT_TICKS: usize = 1 << 18;

/// Longest stretch of a segment that the analysis keeps \[s\].
pub const MAX_SEGMENT_S: f64 = 10.0;

/// The periods of a segment the analysis keeps at the control period
/// `ts_s`: its first [`MAX_SEGMENT_S`], at most [`MAX_SEGMENT_TICKS`]
/// (10 s at 4 kHz, 5.2 s at 50 kHz). A segment holds one regime, excited by
/// the event that starts it, so its beginning carries the verdict; bounding
/// it bounds the memory of a run of any length (33 B per kept period, plus
/// the estimator's working copies, which grow with the samples left after
/// its decimation to about 2.5 kHz).
pub fn segment_window_ticks(ts_s: f64) -> usize {
    ((MAX_SEGMENT_S / ts_s).round() as usize).clamp(1, MAX_SEGMENT_TICKS)
}

/// Where a segment starts: its time, first tick and event label.
#[derive(Clone, Debug, PartialEq)]
struct Start {
    t_s: f64,
    k: u64,
    label: Option<String>,
}

/// The segment being recorded.
#[derive(Clone, Debug)]
struct Open {
    index: usize,
    k0: u64,
    record: DqRecord,
}

/// The summary as a running accumulator: [`push`](Self::push) every period
/// of a run as it goes, [`finish`](Self::finish) at the end. It holds the
/// segment being recorded (at most [`segment_window_ticks`] periods) and the
/// last [`FINAL_WINDOW_S`] of `P`, `Q`, so its memory does not grow with the
/// run; each segment is analysed as soon as it ends (on a thread of its own
/// with [`analyse_in_background`](Self::analyse_in_background)).
#[derive(Debug)]
pub struct SummaryBuilder {
    scenario: String,
    file: String,
    duration_s: f64,
    tau_d_s: f64,
    controller_float: String,
    floor_pu: f64,
    ts_s: f64,
    starts: Vec<Start>,
    next: usize,
    open: Option<Open>,
    segments: Vec<Segment>,
    stopped: bool,
    fault: Option<FaultRecord>,
    first_limiting_s: Option<f64>,
    window: usize,
    tail_len: usize,
    tail_pq: VecDeque<(f64, f64)>,
    refs_pq: (f64, f64),
    pole_slips: u64,
    ticks: u64,
    settle_s: f64,
    warnings: Vec<Warning>,
    pre_event: PreEvent,
    keep_first_unstable: bool,
    first_unstable: Option<SegmentRecord>,
    background: bool,
    /// Segments being analysed in the background, in order (all of them
    /// after the ones in `segments`).
    running: VecDeque<std::thread::JoinHandle<(Segment, Arc<DqRecord>, u64)>>,
}

/// Segment analyses that run in the background at once at most: a segment
/// that ends while this many are still running waits for the oldest, so at
/// most this many segment windows are held besides the one being recorded.
pub const BACKGROUND_ANALYSES: usize = 2;

/// The periods of the first unstable segment that its analysis fitted (its
/// first [`segment_window_ticks`]), kept for a figure that zooms on the
/// instability (see [`SummaryBuilder::keep_first_unstable`]).
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentRecord {
    /// Which segment of [`Summary::segments`].
    pub segment: usize,
    /// Tick of the first period recorded; period `j` of `dq` is tick
    /// `k0 + j`, at `(k0 + j) ts_s`.
    pub k0: u64,
    /// The dq signals of those periods.
    pub dq: DqRecord,
}

/// The steady state before the first event (from `settle_s`): the last
/// [`FINAL_WINDOW_S`] of `P`, `Q` and whether each period limited.
#[derive(Clone, Debug)]
struct PreEvent {
    /// First tick after the window (the first event after `settle_s`, or
    /// the end of the run).
    k_end: u64,
    k_start: u64,
    tail: VecDeque<(f64, f64, bool, bool)>,
    refs_pq: (f64, f64),
    t_end_s: f64,
    done: bool,
}

impl SummaryBuilder {
    /// An accumulator for a run of `scenario` with the controller in
    /// `controller_float` (`f32`, `f64`).
    pub fn new(scenario: &Scenario, controller_float: &str) -> Self {
        let ts = scenario.ts_s();
        // Boundaries: settle_s, then event times after it.
        let mut starts: Vec<(f64, Option<String>)> = vec![(scenario.settle_s, None)];
        for ev in &scenario.events {
            if ev.t_s > scenario.settle_s - 0.5 * ts {
                match starts.last_mut() {
                    Some(last) if (last.0 - ev.t_s).abs() < 0.5 * ts => {
                        let l = last.1.get_or_insert_with(String::new);
                        if !l.is_empty() {
                            l.push_str("; ");
                        }
                        l.push_str(&ev.label);
                    }
                    _ => starts.push((ev.t_s, Some(ev.label.clone()))),
                }
            }
        }
        let tail_len = ((FINAL_WINDOW_S / ts).round() as usize).max(1);
        let k_settle = ticks_until(scenario.settle_s, ts);
        let k_first_event = starts
            .get(1)
            .map_or(scenario.ticks(), |s| ticks_until(s.0, ts));
        let warnings = mismatch_warnings(scenario);
        Self {
            settle_s: scenario.settle_s,
            warnings,
            pre_event: PreEvent {
                k_end: k_first_event,
                k_start: k_settle,
                tail: VecDeque::with_capacity(tail_len),
                refs_pq: (0.0, 0.0),
                t_end_s: 0.0,
                done: false,
            },
            scenario: scenario.name.clone(),
            file: scenario.file.display().to_string(),
            duration_s: scenario.duration_s,
            tau_d_s: (f64::from(scenario.computation_delay_periods) + 0.5) * ts,
            controller_float: controller_float.to_owned(),
            floor_pu: scenario.floor_pu,
            ts_s: ts,
            starts: starts
                .into_iter()
                .map(|(t_s, label)| Start {
                    t_s,
                    k: ticks_until(t_s, ts),
                    label,
                })
                .collect(),
            next: 0,
            open: None,
            segments: Vec::new(),
            stopped: false,
            fault: None,
            first_limiting_s: None,
            window: segment_window_ticks(ts),
            tail_len,
            tail_pq: VecDeque::with_capacity(tail_len),
            refs_pq: (0.0, 0.0),
            pole_slips: 0,
            ticks: 0,
            keep_first_unstable: false,
            first_unstable: None,
            background: false,
            running: VecDeque::new(),
        }
    }

    /// Analyses each segment on a thread of its own as soon as it ends,
    /// while the run goes on (on another core), at most
    /// [`BACKGROUND_ANALYSES`] at once; [`finish`](Self::finish) waits for
    /// them. The summary is the same.
    pub fn analyse_in_background(mut self) -> Self {
        self.background = true;
        self
    }

    /// Also keeps the record of the first segment found unstable, for
    /// [`finish_with_record`](Self::finish_with_record); the memory stays
    /// bounded (one more segment window).
    pub fn keep_first_unstable(mut self) -> Self {
        self.keep_first_unstable = true;
        self
    }

    /// Takes the next period of the run (tick `k` is the `k`-th call).
    pub fn push(&mut self, s: &Sample) {
        let k = self.ticks;
        match s.status {
            StatusCode::Fault(fault) if self.fault.is_none() => {
                self.fault = Some(FaultRecord { t_s: s.t_s, fault });
                if s.t_s < self.settle_s {
                    self.warnings.push(Warning {
                        kind: "tripped_before_analysis",
                        message: format!(
                            "the controller tripped ({}) at {} s, before analysis.settle_s = {} s: \
                             no segment is analysed",
                            StatusCode::Fault(fault).name().trim_start_matches("fault_"),
                            s.t_s,
                            self.settle_s
                        ),
                        t_s: s.t_s,
                    });
                }
                if !self.stopped {
                    // Segments that end before the trip end as usual; the
                    // one holding it ends at it, and later ones are left out.
                    self.advance(k, Some(s.t_s));
                    if let Some(open) = self.open.take() {
                        self.close(open, s.t_s, true);
                    }
                    self.stopped = true;
                }
            }
            status if status.is_limiting() && self.first_limiting_s.is_none() => {
                self.first_limiting_s = Some(s.t_s);
            }
            _ => {}
        }
        if !self.stopped {
            self.advance(k, None);
            if let Some(open) = &mut self.open {
                if open.record.len() < self.window {
                    open.record.push(s);
                }
            }
        }
        self.watch_pre_event(k, s);
        if self.tail_pq.len() == self.tail_len {
            self.tail_pq.pop_front();
        }
        self.tail_pq.push_back((s.p_pu, s.q_pu));
        self.refs_pq = (s.p_r_pu, s.q_r_pu);
        self.pole_slips = s.pole_slips;
        self.ticks += 1;
    }

    /// Feeds the pre-event window; at its end, judges it.
    fn watch_pre_event(&mut self, k: u64, s: &Sample) {
        let w = &mut self.pre_event;
        if w.done {
            return;
        }
        if k >= w.k_end {
            self.judge_pre_event();
            return;
        }
        if k >= w.k_start {
            if w.tail.len() == self.tail_len {
                w.tail.pop_front();
            }
            let (current, voltage) = match s.status {
                StatusCode::LimitingCurrent => (true, false),
                StatusCode::LimitingVoltage => (false, true),
                StatusCode::LimitingBoth => (true, true),
                _ => (false, false),
            };
            w.tail.push_back((s.p_pu, s.q_pu, current, voltage));
            w.refs_pq = (s.p_r_pu, s.q_r_pu);
            w.t_end_s = s.t_s;
        }
    }

    /// `operating_point_limited` if the pre-event steady state limited.
    fn judge_pre_event(&mut self) {
        let w = &mut self.pre_event;
        w.done = true;
        let n = w.tail.len();
        if n == 0 {
            return;
        }
        let share = |f: fn(&(f64, f64, bool, bool)) -> bool| {
            w.tail.iter().filter(|x| f(x)).count() as f64 / n as f64
        };
        let (current, voltage) = (share(|x| x.2), share(|x| x.3));
        let limited = share(|x| x.2 || x.3);
        if limited <= LIMITED_SHARE {
            return;
        }
        let p = w.tail.iter().map(|x| x.0).sum::<f64>() / n as f64;
        let q = w.tail.iter().map(|x| x.1).sum::<f64>() / n as f64;
        let which = match (current > LIMITED_SHARE, voltage > LIMITED_SHARE) {
            (true, true) => "current- and voltage-limited",
            (false, true) => {
                "voltage-limited (the modulator saturates: V_dc too low for this operating point)"
            }
            _ => "current-limited",
        };
        self.warnings.push(Warning {
            kind: "operating_point_limited",
            message: format!(
                "the steady state before the first event is {which} in {:.0} % of its last {} s: \
                 P = {p:.4} pu against P_r = {}, Q = {q:.4} pu against Q_r = {}; the segments \
                 analyse a saturated converter, not the small-signal loop",
                100.0 * limited,
                FINAL_WINDOW_S,
                w.refs_pq.0,
                w.refs_pq.1
            ),
            t_s: w.t_end_s,
        });
    }

    /// Closes the open segment and opens the next while tick `k` has reached
    /// the next start (and, at a trip at `before_s`, that start is before it).
    fn advance(&mut self, k: u64, before_s: Option<f64>) {
        while let Some(next) = self.starts.get(self.next) {
            if k < next.k || before_s.is_some_and(|tf| next.t_s >= tf) {
                break;
            }
            let (t1, k0) = (next.t_s, next.k);
            if let Some(open) = self.open.take() {
                self.close(open, t1, false);
            }
            self.open = Some(Open {
                index: self.next,
                k0,
                record: DqRecord::default(),
            });
            self.next += 1;
        }
    }

    fn close(&mut self, open: Open, t1: f64, tripped: bool) {
        let start = &self.starts[open.index];
        let span = Span {
            t_start_s: start.t_s,
            t_end_s: t1,
            k0: open.k0,
            event: start.label.clone(),
            tripped,
        };
        let (ts_s, floor_pu, k0) = (self.ts_s, self.floor_pu, open.k0);
        let record = Arc::new(open.record);
        let work = move |record: Arc<DqRecord>| {
            let segment = analyse(&record, span, ts_s, floor_pu);
            (segment, record, k0)
        };
        if self.background {
            if self.running.len() >= BACKGROUND_ANALYSES {
                self.collect_oldest();
            }
            let (shared, work_there) = (Arc::clone(&record), work.clone());
            let spawned = std::thread::Builder::new()
                .name("plant-sim segment analysis".into())
                .spawn(move || work_there(shared));
            match spawned {
                Ok(handle) => return self.running.push_back(handle),
                // No thread to be had: analyse here, in order.
                Err(_) => self.collect_all(),
            }
        }
        let (segment, record, k0) = work(record);
        self.analysed(segment, record, k0);
    }

    /// Waits for the oldest background analysis.
    fn collect_oldest(&mut self) {
        if let Some(handle) = self.running.pop_front() {
            match handle.join() {
                Ok((segment, record, k0)) => self.analysed(segment, record, k0),
                // The analysis returns errors as values; a panic in it is a
                // bug, shown where it happened.
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    }

    /// Waits for every background analysis.
    fn collect_all(&mut self) {
        while !self.running.is_empty() {
            self.collect_oldest();
        }
    }

    /// Appends the analysed `segment`, keeping its `record` (from tick `k0`)
    /// if it is the first unstable one and that was asked for.
    fn analysed(&mut self, segment: Segment, record: Arc<DqRecord>, k0: u64) {
        if self.keep_first_unstable
            && self.first_unstable.is_none()
            && segment.stable == Some(false)
        {
            self.first_unstable = Some(SegmentRecord {
                segment: self.segments.len(),
                k0,
                // The analysis has let go of its reference by now.
                dq: Arc::try_unwrap(record).unwrap_or_else(|shared| (*shared).clone()),
            });
        }
        self.segments.push(segment);
    }

    /// The summary of the periods pushed.
    pub fn finish(self) -> Summary {
        self.finish_with_record().0
    }

    /// The summary, and the record of its first unstable segment if
    /// [`keep_first_unstable`](Self::keep_first_unstable) asked for it and
    /// there is one.
    pub fn finish_with_record(mut self) -> (Summary, Option<SegmentRecord>) {
        let end_s = self.ticks as f64 * self.ts_s;
        if !self.stopped {
            let t1 = self
                .starts
                .get(self.next)
                .map_or(end_s, |s| s.t_s)
                .min(end_s);
            if let Some(open) = self.open.take() {
                self.close(open, t1, false);
            }
            // Segments that start after the last period: nothing to analyse.
            for i in self.next..self.starts.len() {
                let t1 = self.starts.get(i + 1).map_or(end_s, |s| s.t_s).min(end_s);
                self.close(
                    Open {
                        index: i,
                        k0: self.ticks,
                        record: DqRecord::default(),
                    },
                    t1,
                    false,
                );
            }
        }
        self.collect_all();
        if !self.pre_event.done {
            self.judge_pre_event();
        }
        let n = self.tail_pq.len();
        let mean = |x: fn(&(f64, f64)) -> f64| {
            if n == 0 {
                0.0
            } else {
                self.tail_pq.iter().map(x).sum::<f64>() / n as f64
            }
        };
        let (p, q) = (mean(|pq| pq.0), mean(|pq| pq.1));
        let (p_r, q_r) = self.refs_pq;
        if n > 0
            && ((p - p_r).abs() > REFERENCE_TOLERANCE_PU
                || (q - q_r).abs() > REFERENCE_TOLERANCE_PU)
        {
            self.warnings.push(Warning {
                kind: "reference_not_reached",
                message: format!(
                    "at the end of the run P = {p:.4} pu against P_r = {p_r}, Q = {q:.4} pu against \
                     Q_r = {q_r} (mean of the last {FINAL_WINDOW_S} s; tolerance \
                     {REFERENCE_TOLERANCE_PU} pu){}",
                    if self.fault.is_some() { ", after a trip" } else { "" }
                ),
                t_s: end_s,
            });
        }
        let summary = Summary {
            scenario: self.scenario.clone(),
            file: self.file.clone(),
            ticks: self.ticks,
            ts_s: self.ts_s,
            duration_s: self.duration_s,
            tau_d_s: self.tau_d_s,
            controller_float: self.controller_float.clone(),
            fault: self.fault.map(|f| FaultSummary {
                t_s: f.t_s,
                kind: StatusCode::Fault(f.fault)
                    .name()
                    .trim_start_matches("fault_")
                    .to_owned(),
            }),
            first_limiting_s: self.first_limiting_s,
            pole_slips: self.pole_slips,
            warnings: std::mem::take(&mut self.warnings),
            final_: Final {
                t_s: end_s,
                p_pu: p,
                q_pu: q,
                p_r_pu: self.refs_pq.0,
                q_r_pu: self.refs_pq.1,
            },
            segments: std::mem::take(&mut self.segments),
        };
        (summary, self.first_unstable.take())
    }
}

/// `grid_converter_mismatch`: the grid at `t = 0` against the converter's
/// voltage base and `f_base`.
fn mismatch_warnings(scenario: &Scenario) -> Vec<Warning> {
    let c = &scenario.converter;
    let g = &scenario.grid;
    let mut out = Vec::new();
    let dv = g.v_ll_rms_v / c.v_base_ll_rms_v - 1.0;
    if dv.abs() > VOLTAGE_MISMATCH {
        out.push(Warning {
            kind: "grid_converter_mismatch",
            message: format!(
                "the grid's v_ll_rms_v = {} V is {:+.1} % off the converter's v_base_ll_rms_v = {} V \
                 (more than {} %): the converter sees a {:.3} pu grid",
                g.v_ll_rms_v,
                100.0 * dv,
                c.v_base_ll_rms_v,
                100.0 * VOLTAGE_MISMATCH,
                1.0 + dv
            ),
            t_s: 0.0,
        });
    }
    let df = g.f_hz / c.f_base_hz - 1.0;
    if df.abs() > FREQUENCY_MISMATCH {
        out.push(Warning {
            kind: "grid_converter_mismatch",
            message: format!(
                "the grid's f_hz = {} Hz is {:+.2} % off the converter's f_base_hz = {} Hz (more \
                 than {} %): the VA, the decoupling and the frequency clamp are designed for \
                 f_base",
                g.f_hz,
                100.0 * df,
                c.f_base_hz,
                100.0 * FREQUENCY_MISMATCH
            ),
            t_s: 0.0,
        });
    }
    out
}

/// Analyses `trace` of a run of `scenario` (the periods it recorded, replayed
/// through a [`SummaryBuilder`]).
pub fn summarise(scenario: &Scenario, trace: &Trace, controller_float: &str) -> Summary {
    let mut b = SummaryBuilder::new(scenario, controller_float);
    let d = &trace.dq;
    let fault_k = trace
        .fault
        .map(|f| ((f.t_s / trace.ts_s).round() as usize, f));
    for k in 0..d.len() {
        let status = match fault_k {
            Some((kf, f)) if k >= kf => StatusCode::Fault(f.fault),
            _ if d.limiting[k] => StatusCode::LimitingCurrent,
            _ => StatusCode::Running,
        };
        let t_s = match fault_k {
            Some((kf, f)) if k == kf => f.t_s,
            _ => trace.t_of(k),
        };
        let (p_r_pu, q_r_pu) = trace.last.map_or((0.0, 0.0), |s| (s.p_r_pu, s.q_r_pu));
        b.push(&Sample {
            t_s,
            i_dq_pu: [d.i_d[k], d.i_q[k]],
            v_dq_pu: [d.v_d[k], d.v_q[k]],
            p_pu: d.p[k],
            q_pu: d.q[k],
            p_r_pu,
            q_r_pu,
            status,
            ..Sample::default()
        });
    }
    let mut summary = b.finish();
    summary.first_limiting_s = trace.first_limiting_s;
    summary.pole_slips = trace.pole_slips;
    summary
}

/// The raw fit, before the floor rule.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RawFit {
    /// Dominant frequency \[Hz\].
    pub dominant_hz: f64,
    /// Growth rate \[1/s\].
    pub growth_per_s: f64,
    /// Amplitude at the fit start \[pu\].
    pub amplitude_pu: f64,
}

/// Where a segment lies in the run, and how it ended.
#[derive(Clone, Debug)]
struct Span {
    t_start_s: f64,
    t_end_s: f64,
    /// Index of its first control period.
    k0: u64,
    /// The event that opened it.
    event: Option<String>,
    /// Whether it ended in a trip.
    tripped: bool,
}

fn analyse(d: &DqRecord, span: Span, ts_s: f64, floor_pu: f64) -> Segment {
    let Span {
        t_start_s: t0,
        t_end_s: t1,
        k0,
        event,
        tripped,
    } = span;
    let channels: [&[f64]; 4] = [&d.i_d, &d.i_q, &d.v_d, &d.v_q];
    let base = Segment {
        t_start_s: t0,
        t_end_s: t1,
        event,
        stable: None,
        dominant_hz: None,
        growth_per_s: None,
        detected: false,
        amplitude_pu: None,
        max_amplitude_pu: None,
        envelope_growth_per_s: None,
        fit_start_s: None,
        fit_end_s: None,
        saturated: false,
        tripped,
        raw: None,
        error: None,
    };
    let t_first = k0 as f64 * ts_s;
    let o = match estimate_oscillation(ts_s, &channels, &OscillationOptions::default()) {
        Ok(o) => o,
        Err(e) => {
            return Segment {
                error: Some(e.to_string()),
                stable: tripped.then_some(false),
                ..base
            }
        }
    };
    let t_fit = (o.fit_end_s - o.fit_start_s).max(0.0);
    let max_amplitude = if o.is_detected() {
        o.amplitude * (o.growth_per_s * t_fit).exp().max(1.0)
    } else {
        0.0
    };
    let detected = o.is_detected() && max_amplitude >= floor_pu;
    // Limiting in the second half of the fitted window.
    let (f0, f1) = (t_first + o.fit_start_s, t_first + o.fit_end_s);
    let half = ticks_until(0.5 * (f0 + f1), ts_s).saturating_sub(k0) as usize;
    let end = (ticks_until(f1, ts_s).saturating_sub(k0) as usize + 1).min(d.len());
    let saturated = detected
        && d.limiting
            .get(half..end)
            .is_some_and(|w| w.iter().any(|&l| l));
    let raw = RawFit {
        dominant_hz: o.dominant_hz,
        growth_per_s: o.growth_per_s,
        amplitude_pu: o.amplitude,
    };
    let (dominant_hz, growth_per_s, amplitude) = if detected {
        (o.dominant_hz, o.growth_per_s, o.amplitude)
    } else {
        (0.0, NO_OSCILLATION_GROWTH_PER_S, 0.0)
    };
    Segment {
        stable: Some(growth_per_s < 0.0 && !saturated && !tripped),
        dominant_hz: Some(dominant_hz),
        growth_per_s: Some(growth_per_s),
        detected,
        amplitude_pu: Some(amplitude),
        max_amplitude_pu: Some(max_amplitude),
        envelope_growth_per_s: if detected {
            o.envelope_growth_per_s
        } else {
            None
        },
        fit_start_s: Some(f0),
        fit_end_s: Some(f1),
        saturated,
        raw: (!detected && o.is_detected()).then_some(raw),
        ..base
    }
}
