//! The warnings of a summary: where the run is not what the scenario asked
//! for (a limited steady state before the first event, a reference not
//! reached at the end, a grid that does not match the converter's bases, a
//! trip before the analysis starts).

use super::super::{Sample, StatusCode};
use super::FINAL_WINDOW_S;
use crate::scenario::Scenario;
use gfm_firmware::Fault;
use serde::Serialize;
use std::collections::VecDeque;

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

/// The steady state before the first event (from `settle_s`): the last
/// [`FINAL_WINDOW_S`] of `P`, `Q` and whether each period limited.
#[derive(Clone, Debug)]
pub(super) struct PreEvent {
    /// First tick after the window (the first event after `settle_s`, or
    /// the end of the run).
    k_end: u64,
    k_start: u64,
    tail_len: usize,
    tail: VecDeque<(f64, f64, bool, bool)>,
    refs_pq: (f64, f64),
    t_end_s: f64,
    /// Judged (the warning, if any, is given).
    pub(super) done: bool,
}

impl PreEvent {
    /// The window of ticks `[k_start, k_end)`, keeping its last `tail_len`.
    pub(super) fn new(k_start: u64, k_end: u64, tail_len: usize) -> Self {
        Self {
            k_end,
            k_start,
            tail_len,
            tail: VecDeque::with_capacity(tail_len),
            refs_pq: (0.0, 0.0),
            t_end_s: 0.0,
            done: false,
        }
    }

    /// Takes period `k`; at the window's end, judges it (see
    /// [`judge`](Self::judge)).
    pub(super) fn watch(&mut self, k: u64, s: &Sample) -> Option<Warning> {
        if self.done {
            return None;
        }
        if k >= self.k_end {
            return self.judge();
        }
        if k >= self.k_start {
            if self.tail.len() == self.tail_len {
                self.tail.pop_front();
            }
            let (current, voltage) = match s.status {
                StatusCode::LimitingCurrent => (true, false),
                StatusCode::LimitingVoltage => (false, true),
                StatusCode::LimitingBoth => (true, true),
                _ => (false, false),
            };
            self.tail.push_back((s.p_pu, s.q_pu, current, voltage));
            self.refs_pq = (s.p_r_pu, s.q_r_pu);
            self.t_end_s = s.t_s;
        }
        None
    }

    /// `operating_point_limited` if the pre-event steady state limited.
    pub(super) fn judge(&mut self) -> Option<Warning> {
        self.done = true;
        let n = self.tail.len();
        if n == 0 {
            return None;
        }
        let share = |f: fn(&(f64, f64, bool, bool)) -> bool| {
            self.tail.iter().filter(|x| f(x)).count() as f64 / n as f64
        };
        let (current, voltage) = (share(|x| x.2), share(|x| x.3));
        let limited = share(|x| x.2 || x.3);
        if limited <= LIMITED_SHARE {
            return None;
        }
        let p = self.tail.iter().map(|x| x.0).sum::<f64>() / n as f64;
        let q = self.tail.iter().map(|x| x.1).sum::<f64>() / n as f64;
        let which = match (current > LIMITED_SHARE, voltage > LIMITED_SHARE) {
            (true, true) => "current- and voltage-limited",
            (false, true) => {
                "voltage-limited (the modulator saturates: V_dc too low for this operating point)"
            }
            _ => "current-limited",
        };
        Some(Warning {
            kind: "operating_point_limited",
            message: format!(
                "the steady state before the first event is {which} in {:.0} % of its last {} s: \
                 P = {p:.4} pu against P_r = {}, Q = {q:.4} pu against Q_r = {}; the segments \
                 analyse a saturated converter, not the small-signal loop",
                100.0 * limited,
                FINAL_WINDOW_S,
                self.refs_pq.0,
                self.refs_pq.1
            ),
            t_s: self.t_end_s,
        })
    }
}

/// `grid_converter_mismatch`: the grid at `t = 0` against the converter's
/// voltage base and `f_base`.
pub(super) fn mismatch_warnings(scenario: &Scenario) -> Vec<Warning> {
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

/// `tripped_before_analysis`: a trip (`fault`, at `t_s`) before
/// `analysis.settle_s`, so that no segment is analysed.
pub(super) fn tripped_before_analysis(fault: Fault, t_s: f64, settle_s: f64) -> Option<Warning> {
    (t_s < settle_s).then(|| Warning {
        kind: "tripped_before_analysis",
        message: format!(
            "the controller tripped ({}) at {} s, before analysis.settle_s = {} s: \
             no segment is analysed",
            StatusCode::Fault(fault).name().trim_start_matches("fault_"),
            t_s,
            settle_s
        ),
        t_s,
    })
}

/// `reference_not_reached`: the final means `(p, q)` further than
/// [`REFERENCE_TOLERANCE_PU`] from the references `(p_r, q_r)` at the end
/// of the run, `end_s` (after a trip when `tripped`).
pub(super) fn reference_not_reached(
    (p, q): (f64, f64),
    (p_r, q_r): (f64, f64),
    tripped: bool,
    end_s: f64,
) -> Option<Warning> {
    ((p - p_r).abs() > REFERENCE_TOLERANCE_PU || (q - q_r).abs() > REFERENCE_TOLERANCE_PU).then(
        || Warning {
            kind: "reference_not_reached",
            message: format!(
                "at the end of the run P = {p:.4} pu against P_r = {p_r}, Q = {q:.4} pu against \
                 Q_r = {q_r} (mean of the last {FINAL_WINDOW_S} s; tolerance \
                 {REFERENCE_TOLERANCE_PU} pu){}",
                if tripped { ", after a trip" } else { "" }
            ),
            t_s: end_s,
        },
    )
}
