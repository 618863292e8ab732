//! The running accumulator of a summary: it cuts the run into segments as
//! the periods arrive, hands each finished segment to its analysis (on a
//! thread of its own when asked) and keeps the bounded tails the final
//! values and the warnings need.

use super::super::trace::{DqRecord, FaultRecord};
use super::super::{Sample, StatusCode};
use super::segment::{analyse, segment_window_ticks, Segment, Span};
use super::warnings::{
    mismatch_warnings, reference_not_reached, tripped_before_analysis, PreEvent, Warning,
};
use super::{FaultSummary, Final, Summary, FINAL_WINDOW_S};
use crate::scenario::{ticks_until, Scenario};
use std::collections::VecDeque;
use std::sync::Arc;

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
            pre_event: PreEvent::new(k_settle, k_first_event, tail_len),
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
                self.warnings
                    .extend(tripped_before_analysis(fault, s.t_s, self.settle_s));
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
        if let Some(w) = self.pre_event.watch(k, s) {
            self.warnings.push(w);
        }
        if self.tail_pq.len() == self.tail_len {
            self.tail_pq.pop_front();
        }
        self.tail_pq.push_back((s.p_pu, s.q_pu));
        self.refs_pq = (s.p_r_pu, s.q_r_pu);
        self.pole_slips = s.pole_slips;
        self.ticks += 1;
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
            self.warnings.extend(self.pre_event.judge());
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
        if n > 0 {
            self.warnings.extend(reference_not_reached(
                (p, q),
                self.refs_pq,
                self.fault.is_some(),
                end_s,
            ));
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
