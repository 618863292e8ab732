//! One segment's analysis: the joint oscillation fit of its dq channels
//! and the verdict read from it (the floor, limit-cycle and trip rules of
//! the [module docs](super)).

use super::super::trace::DqRecord;
use crate::analysis::oscillation::{
    estimate_oscillation, OscillationOptions, NO_OSCILLATION_GROWTH_PER_S,
};
use crate::scenario::ticks_until;
use serde::Serialize;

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
pub(super) struct Span {
    pub(super) t_start_s: f64,
    pub(super) t_end_s: f64,
    /// Index of its first control period.
    pub(super) k0: u64,
    /// The event that opened it.
    pub(super) event: Option<String>,
    /// Whether it ended in a trip.
    pub(super) tripped: bool,
}

pub(super) fn analyse(d: &DqRecord, span: Span, ts_s: f64, floor_pu: f64) -> Segment {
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
