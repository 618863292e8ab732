//! A run's record: every `decimate`-th [`Sample`] for files and figures,
//! the dq currents and voltages of every period for the analysis, and when
//! the controller first limited or tripped.

use super::{Engine, Sample, StatusCode};
use gfm_firmware::{Fault, Real};

/// The dq signals of every control period, per unit, controller frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DqRecord {
    /// `i_d` \[pu\].
    pub i_d: Vec<f64>,
    /// `i_q` \[pu\].
    pub i_q: Vec<f64>,
    /// `v_d` \[pu\].
    pub v_d: Vec<f64>,
    /// `v_q` \[pu\].
    pub v_q: Vec<f64>,
    /// `P` \[pu\].
    pub p: Vec<f64>,
    /// `Q` \[pu\].
    pub q: Vec<f64>,
    /// Whether the controller limited its current or voltage reference.
    pub limiting: Vec<bool>,
}

impl DqRecord {
    /// Number of periods recorded.
    pub fn len(&self) -> usize {
        self.i_d.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.i_d.is_empty()
    }

    /// Appends the period `s`.
    pub(crate) fn push(&mut self, s: &Sample) {
        self.i_d.push(s.i_dq_pu[0]);
        self.i_q.push(s.i_dq_pu[1]);
        self.v_d.push(s.v_dq_pu[0]);
        self.v_q.push(s.v_dq_pu[1]);
        self.p.push(s.p_pu);
        self.q.push(s.q_pu);
        self.limiting.push(s.status.is_limiting());
    }
}

/// Periods a [`Trace`] reserves room for up front (about 200 MB).
pub const PREALLOCATE_TICKS: u64 = 1 << 22;

/// A latched controller fault and when it happened.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultRecord {
    /// Sample instant of the first faulted tick \[s\].
    pub t_s: f64,
    /// Which fault.
    pub fault: Fault,
}

/// The record of one run (the data layer: `output` writes it, `plot`
/// draws it).
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    /// Control period \[s\]; tick `k` is at `k ts_s`.
    pub ts_s: f64,
    /// Every how many periods a [`Sample`] is kept.
    pub decimate: u64,
    /// Samples at ticks `0, decimate, 2 decimate, ...`.
    pub samples: Vec<Sample>,
    /// Every period.
    pub dq: DqRecord,
    /// First fault, if any.
    pub fault: Option<FaultRecord>,
    /// First tick at which a reference was limited \[s\], if any.
    pub first_limiting_s: Option<f64>,
    /// The last period recorded (kept whatever the decimation).
    pub last: Option<Sample>,
    /// Pole slips counted by the engine up to the last period recorded.
    pub pole_slips: u64,
    ticks: u64,
}

impl Trace {
    /// An empty trace for periods of `ts_s`, keeping every `decimate`-th
    /// sample (0 is taken as 1), with room for `ticks` periods reserved up
    /// to [`PREALLOCATE_TICKS`] (beyond, it grows as it fills, so a run
    /// that stops early never asks for the memory of its whole length).
    pub fn new(ts_s: f64, decimate: u64, ticks: u64) -> Self {
        let decimate = decimate.max(1);
        let n = usize::try_from(ticks.min(PREALLOCATE_TICKS)).unwrap_or(0);
        let dq = DqRecord {
            i_d: Vec::with_capacity(n),
            i_q: Vec::with_capacity(n),
            v_d: Vec::with_capacity(n),
            v_q: Vec::with_capacity(n),
            p: Vec::with_capacity(n),
            q: Vec::with_capacity(n),
            limiting: Vec::with_capacity(n),
        };
        Self {
            ts_s,
            decimate,
            samples: Vec::with_capacity(n / decimate as usize + 1),
            dq,
            fault: None,
            first_limiting_s: None,
            last: None,
            pole_slips: 0,
            ticks: 0,
        }
    }

    /// Records the period `engine` has just run.
    pub fn record<T: Real>(&mut self, engine: &Engine<T>) {
        self.push(engine.sample());
    }

    /// Records the next period, `s`.
    pub fn push(&mut self, s: Sample) {
        self.dq.push(&s);
        match s.status {
            StatusCode::Fault(fault) if self.fault.is_none() => {
                self.fault = Some(FaultRecord { t_s: s.t_s, fault });
            }
            status if status.is_limiting() && self.first_limiting_s.is_none() => {
                self.first_limiting_s = Some(s.t_s);
            }
            _ => {}
        }
        if self.ticks % self.decimate == 0 {
            self.samples.push(s);
        }
        self.pole_slips = s.pole_slips;
        self.last = Some(s);
        self.ticks += 1;
    }

    /// Periods recorded.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Time of tick `k` \[s\].
    pub fn t_of(&self, k: usize) -> f64 {
        k as f64 * self.ts_s
    }
}
