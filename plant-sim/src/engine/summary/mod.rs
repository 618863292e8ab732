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
//! period, go to [`estimate_oscillation`](crate::analysis::oscillation::estimate_oscillation) jointly (shared poles, each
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

mod builder;
mod segment;
mod warnings;

pub use builder::{SegmentRecord, SummaryBuilder, BACKGROUND_ANALYSES};
pub use segment::{segment_window_ticks, RawFit, Segment, MAX_SEGMENT_S, MAX_SEGMENT_TICKS};
pub use warnings::{
    Warning, FREQUENCY_MISMATCH, LIMITED_SHARE, REFERENCE_TOLERANCE_PU, VOLTAGE_MISMATCH,
};

use super::trace::Trace;
use super::{Sample, StatusCode};
use crate::scenario::Scenario;
use serde::Serialize;

/// Averaging window of the final values \[s\].
pub const FINAL_WINDOW_S: f64 = 0.1;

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
