//! Grid events as rows of data, and the runner that checks a row: the
//! controller rides through, or (where physics leaves it no choice) trips
//! cleanly and restarts.
//!
//! A [`GridEvent`] names a scenario under `params/scenarios/events/` (the
//! converter, grid, operating point and the event itself are data there)
//! and what is expected of it. The bounds common to every row are in
//! [`Criteria`] (the numbers: [`CRITERIA`]); the converter's own
//! limits (the `|i_r|` limit, the overcurrent trip, the dc link) are read
//! from the scenario's converter file.
//!
//! Every number comes from the engine's trace with every control period
//! kept: the sampled phase currents (what the firmware's overcurrent trip
//! sees), the limited current reference `i_r` (the controller's telemetry),
//! the PCC voltage, `P`, `Q`, the controller frequency and back-EMF, and the
//! status.
//!
//! # Ride-through ([`Expect::RideThrough`])
//!
//! No non-finite value; `|i_r|` never above its limit; no trip and the
//! sampled phase currents below the trip level; no pole slip (the engine's
//! count of the source-to-frame angle passing through +-180 deg); under an
//! unbalanced source, the sampled phase currents at most
//! [`Criteria::unbalanced_current_factor`] times the `|i_r|` limit from
//! [`Criteria::unbalanced_after_s`] after the fault starts; `P` and `Q`
//! back within [`Criteria::pq_band`] of their references (of 1 pu for a
//! zero reference) within [`Criteria::recovery_s`] after the event ends
//! (the recovery time is the time from the end of the event to the last
//! period outside the band).
//!
//! # Trip and restart ([`Expect::TripAndRestart`])
//!
//! For an event the converter cannot ride through for a physical reason,
//! the row asserts that reason with numbers, a clean trip and the
//! firmware's own automatic restart within the same run (the engine keeps
//! ticking the controller through `Waiting` and `Synchronising` and models
//! the blocked converter while the gates are off):
//!
//! - the reason: between the event and the trip the modulator saturated
//!   (the controller asked for more than `V_dc / sqrt 3`) and the PCC
//!   voltage rose above `V_dc / sqrt 3`, so no converter voltage could hold
//!   the current back; `|i_r|` stayed within its limit;
//! - the trip: exactly one, on overcurrent, then the gates blocked (the
//!   sampled current below [`Criteria::blocked_current_pu`] from the second
//!   period after the trip until the supervisor enables again);
//! - the restart: the supervisor waited, re-synchronised and enabled
//!   (statuses seen in that order), and `P`, `Q` are back within the band
//!   with the gates on before the last 0.5 s of the run, and there to its
//!   end; no pole slip while the gates were on.
//!
//! # Ride-through or restart ([`Expect::RideThroughOrRestart`])
//!
//! The envelope's rule (`tests/envelope.rs`): the ride-through checks when
//! nothing trips; after a trip, the checks of [`Expect::TripAndRestart`].
//!
//! Also reported (not asserted): the first-period current change (before
//! any control action reaches the plant, the filter inductance alone sets
//! `di/dt`), the time spent current-limited, voltage-limited, at the
//! frequency clamp and at the back-EMF clamp.

use crate::check::{num, Bound, RowResult};
use crate::sim::{self, Run};
use crate::workspace;
use crate::SuiteError;
use plant_sim::engine::{Sample, StatusCode};
use plant_sim::envelope;
use plant_sim::scenario::{ticks_until, Scenario};
use std::time::Instant;

/// One grid event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridEvent {
    /// Short name, printed in the report and in a failure.
    pub name: &'static str,
    /// Scenario under `params/scenarios/`.
    pub scenario: &'static str,
    /// What must happen.
    pub expect: Expect,
}

/// What a grid event must lead to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Expect {
    /// Ride through (see the module docs).
    RideThrough,
    /// A clean trip for the physical reason the module docs name, then the
    /// firmware's automatic restart in the same run brings `P` and `Q` back.
    TripAndRestart,
    /// The envelope's rule ([`Expect::RideThrough`] unless it trips, and
    /// then [`Expect::TripAndRestart`]).
    RideThroughOrRestart,
}

/// The bounds every row shares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Criteria {
    /// `|P - P_r| <= pq_band |P_r|` and `|Q - Q_r| <= pq_band |Q_r|` (a zero
    /// reference read as 1 pu).
    pub pq_band: f64,
    /// Largest recovery time after the event ends \[s\].
    pub recovery_s: f64,
    /// After a trip, from the second period on, the sampled phase currents
    /// stay below this \[pu\].
    pub blocked_current_pu: f64,
    /// Under an unbalanced source the sampled phase currents stay at most
    /// this times `i_ref_limit_pu`, from `unbalanced_after_s` after the
    /// fault starts.
    pub unbalanced_current_factor: f64,
    /// See `unbalanced_current_factor` \[s\].
    pub unbalanced_after_s: f64,
    /// Whether a pole slip fails the row (else it is reported).
    pub no_pole_slip: bool,
}

/// The numbers (shared with `plant-sim ride-through-map`): within
/// 2 % within 2 s; a blocked converter carries less than 5 % of rated
/// current; under an unbalanced fault the phase currents at most 1.1 times
/// the limit from 20 ms after it starts.
pub const CRITERIA: Criteria = Criteria {
    pq_band: envelope::CRITERIA.pq_band,
    recovery_s: envelope::CRITERIA.recovery_s,
    blocked_current_pu: 0.05,
    unbalanced_current_factor: envelope::CRITERIA.unbalanced_current_factor,
    unbalanced_after_s: envelope::CRITERIA.unbalanced_after_s,
    no_pole_slip: true,
};

/// The envelope's criteria: the same as [`CRITERIA`].
pub const ENVELOPE_CRITERIA: Criteria = Criteria {
    no_pole_slip: true,
    ..CRITERIA
};

/// The run must go on at least this long after the recovery bound, so
/// that "back within the band" is seen to last [s].
const OBSERVE_AFTER_S: f64 = 0.5;

/// Relative slack on the `|i_r|` limit: the controller limits in `f32`.
const F32_SLACK: f64 = 1e-5;

/// Runs `case` against `criteria`.
pub fn run(case: &GridEvent, criteria: &Criteria) -> RowResult {
    let started = Instant::now();
    let mut r = RowResult::new(case.name, case.scenario);
    let path = workspace::scenario(case.scenario);
    let result = Scenario::load(&path)
        .map_err(SuiteError::from)
        .and_then(|sc| run_scenario(sc, case.expect, criteria, &mut r));
    if let Err(e) = result {
        r.error = Some(e.to_string());
    }
    r.wall = started.elapsed();
    r
}

/// The converter's limits, per unit.
#[derive(Clone, Copy, Debug)]
struct Limits {
    i_ref_pu: f64,
    i_trip_pu: f64,
    /// Largest converter voltage the modulator makes, `V_dc / sqrt 3` [pu].
    e_mod_pu: f64,
    f_base_hz: f64,
    f_dev_max_hz: f64,
    e_min_pu: f64,
    e_max_pu: f64,
}

impl Limits {
    fn of(sc: &Scenario) -> Self {
        let c = &sc.converter;
        Self {
            i_ref_pu: c.i_ref_limit_pu,
            i_trip_pu: c.i_trip_pu,
            e_mod_pu: sc.v_dc_v / 3f64.sqrt() / sc.design.bases.v_peak_v,
            f_base_hz: c.f_base_hz,
            f_dev_max_hz: c.f_dev_max_hz,
            e_min_pu: c.e_min_pu,
            e_max_pu: c.e_max_pu,
        }
    }
}

fn i_abc_pu(s: &Sample, i_base_a: f64) -> f64 {
    s.i_abc_a.iter().fold(0.0_f64, |m, i| m.max(i.abs())) / i_base_a
}

fn finite(s: &Sample) -> bool {
    let scalars = [
        s.t_s,
        s.p_pu,
        s.q_pu,
        s.p_r_pu,
        s.q_r_pu,
        s.theta_rad,
        s.f_hz,
        s.e_pu,
    ];
    scalars
        .iter()
        .chain(&s.i_dq_pu)
        .chain(&s.v_dq_pu)
        .chain(&s.i_ref_dq_pu)
        .chain(&s.e_ref_dq_pu)
        .chain(&s.i_abc_a)
        .chain(&s.v_abc_v)
        .all(|x| x.is_finite())
}

fn out_of_band(s: &Sample, band: f64) -> bool {
    envelope::out_of_band(s.p_pu, s.p_r_pu, s.q_pu, s.q_r_pu, band)
}

/// Peak of `f` over `samples` and when.
fn peak(samples: &[Sample], f: impl Fn(&Sample) -> f64) -> (f64, f64) {
    samples
        .iter()
        .map(|s| (f(s), s.t_s))
        .fold((0.0, f64::NAN), |a, b| {
            if b.0 > a.0 || b.0.is_nan() {
                b
            } else {
                a
            }
        })
}

/// Time [s] spent in samples for which `f` holds.
fn time_where(samples: &[Sample], ts: f64, f: impl Fn(&Sample) -> bool) -> f64 {
    samples.iter().filter(|s| f(s)).count() as f64 * ts
}

/// The ride-through checks on the whole run; the recovery is counted from
/// `t_end_s` (the end of the event, or the restart) and must be done within
/// `recovery_bound_s`.
fn ride_through_checks(
    run: &Run,
    lim: &Limits,
    criteria: &Criteria,
    t_end_s: f64,
    recovery_bound_s: f64,
    prefix: &str,
    r: &mut RowResult,
) {
    let samples = &run.trace.samples;
    let ts = run.trace.ts_s;
    let i_base = run.scenario.design.bases.i_peak_a;
    let non_finite = samples.iter().filter(|s| !finite(s)).count();
    r.check(
        format!("{prefix}non-finite samples"),
        non_finite as f64,
        Bound::Equal(0.0),
        "",
    );
    r.check(
        format!("{prefix}trips"),
        f64::from(u8::from(run.trace.fault.is_some())),
        Bound::Equal(0.0),
        "",
    );
    if let Some(f) = run.trace.fault {
        r.note(format!(
            "{prefix}tripped: {:?} at {} s",
            f.fault,
            num(f.t_s)
        ));
    }
    let (i_r, t_i_r) = peak(samples, |s| s.i_ref_dq_pu[0].hypot(s.i_ref_dq_pu[1]));
    r.check(
        format!(
            "{prefix}peak |i_r| (at {} s), limit {} pu",
            num(t_i_r),
            num(lim.i_ref_pu)
        ),
        i_r,
        Bound::AtMost(lim.i_ref_pu * (1.0 + F32_SLACK)),
        "pu",
    );
    let (i_pk, t_i_pk) = peak(samples, |s| i_abc_pu(s, i_base));
    r.check(
        format!(
            "{prefix}peak sampled |i_abc| (at {} s), trip {} pu",
            num(t_i_pk),
            num(lim.i_trip_pu)
        ),
        i_pk,
        Bound::Below(lim.i_trip_pu),
        "pu",
    );
    if criteria.no_pole_slip {
        r.check(
            format!("{prefix}pole slips"),
            run.trace.pole_slips as f64,
            Bound::Equal(0.0),
            "",
        );
    } else {
        r.note(format!("{prefix}pole slips: {}", run.trace.pole_slips));
    }
    if let Some(t_fault) = envelope::unbalanced_start_s(&run.scenario) {
        let t0 = t_fault + criteria.unbalanced_after_s;
        let k0 = (ticks_until(t0, ts) as usize).min(samples.len());
        let (i_pk, t_pk) = peak(&samples[k0..], |s| i_abc_pu(s, i_base));
        r.check(
            format!(
                "{prefix}unbalanced: peak sampled |i_abc| from {} s (at {} s), {} x limit",
                num(t0),
                num(t_pk),
                num(criteria.unbalanced_current_factor)
            ),
            i_pk,
            Bound::AtMost(criteria.unbalanced_current_factor * lim.i_ref_pu),
            "pu",
        );
    }
    let end_s = run.scenario.duration_s;
    let last_out = samples
        .iter()
        .filter(|s| s.t_s >= t_end_s - 0.5 * ts && out_of_band(s, criteria.pq_band))
        .map(|s| s.t_s)
        .reduce(f64::max);
    let recovery = last_out.map_or(0.0, |t| t + ts - t_end_s);
    let recovered_note = match samples.last() {
        Some(s) if out_of_band(s, criteria.pq_band) => format!(
            "not back by the end of the run: P = {} / Q = {} pu for P_r = {} / Q_r = {} pu",
            num(s.p_pu),
            num(s.q_pu),
            num(s.p_r_pu),
            num(s.q_r_pu)
        ),
        _ => "and stays there to the end of the run".to_owned(),
    };
    r.check(
        format!(
            "{prefix}recovery: P, Q within {} % from {} s",
            num(100.0 * criteria.pq_band),
            num(t_end_s)
        ),
        recovery,
        Bound::AtMost(recovery_bound_s),
        "s",
    );
    r.note(format!(
        "{prefix}recovery {} s, {recovered_note}",
        num(recovery)
    ));
    if end_s - t_end_s < recovery_bound_s + OBSERVE_AFTER_S {
        r.error = Some(format!(
            "the run ends {} s after the event: at least {} s are needed to see the recovery last",
            num(end_s - t_end_s),
            num(recovery_bound_s + OBSERVE_AFTER_S)
        ));
    }
}

/// Diagnostics over `samples` (reported, not asserted).
fn diagnostics(run: &Run, lim: &Limits, k_event: usize, prefix: &str, r: &mut RowResult) {
    let samples = &run.trace.samples;
    let ts = run.trace.ts_s;
    // From the event to the end, or to a trip (then the converter is blocked).
    let k_stop = run.trace.fault.map_or(samples.len(), |f| {
        (ticks_until(f.t_s, ts) as usize).min(samples.len())
    });
    let after = samples.get(k_event..k_stop).unwrap_or(&[]);
    let (v_pk, t_v_pk) = peak(after, |s| s.v_dq_pu[0].hypot(s.v_dq_pu[1]));
    let i_base = run.scenario.design.bases.i_peak_a;
    let (i_pk, t_i_pk) = peak(after, |s| i_abc_pu(s, i_base));
    r.note(format!(
        "{prefix}peak sampled |i_abc| after the event{}: {} pu at {} s",
        if k_stop < samples.len() {
            ", to the trip"
        } else {
            ""
        },
        num(i_pk),
        num(t_i_pk)
    ));
    let v_lim = time_where(after, ts, |s| {
        matches!(
            s.status,
            StatusCode::LimitingVoltage | StatusCode::LimitingBoth
        )
    });
    let i_lim = time_where(after, ts, |s| {
        matches!(
            s.status,
            StatusCode::LimitingCurrent | StatusCode::LimitingBoth
        )
    });
    let active = |s: &Sample| s.status.is_active();
    let f_clamp = time_where(after, ts, |s| {
        active(s) && (s.f_hz - lim.f_base_hz).abs() >= lim.f_dev_max_hz - 1e-3
    });
    let e_clamp = time_where(after, ts, |s| {
        active(s) && (s.e_pu >= lim.e_max_pu - 1e-4 || s.e_pu <= lim.e_min_pu + 1e-4)
    });
    r.note(format!(
        "{prefix}after the event{}: peak |v_pcc| {} pu (at {} s), modulator limit V_dc/sqrt3 = {} pu; \
         current-limited {} ms, voltage-limited {} ms, at the +-{} Hz frequency clamp {} ms, \
         at the E clamp [{}, {}] pu {} ms",
        if k_stop < samples.len() { ", to the trip" } else { "" },
        num(v_pk),
        num(t_v_pk),
        num(lim.e_mod_pu),
        num(1e3 * i_lim),
        num(1e3 * v_lim),
        num(lim.f_dev_max_hz),
        num(1e3 * f_clamp),
        num(lim.e_min_pu),
        num(lim.e_max_pu),
        num(1e3 * e_clamp)
    ));
    // Before any control action reaches the plant (the tick at the event
    // samples it, its output is applied one period later and held for
    // another: 1.5 T_s), only the filter inductance acts.
    if let (Some(s0), Some(s1)) = (samples.get(k_event), samples.get(k_event + 1)) {
        let di = (s1.i_dq_pu[0] - s0.i_dq_pu[0]).hypot(s1.i_dq_pu[1] - s0.i_dq_pu[1]);
        r.note(format!(
            "{prefix}first period after the event (L_f alone): |delta i| = {} pu, i.e. {} pu over 1.5 T_s at that di/dt",
            num(di),
            num(1.5 * di)
        ));
    }
}

/// Runs an envelope case as a row ([`Expect::RideThroughOrRestart`]), or
/// `None` when its steady state before the event is itself current- or
/// voltage-limited (the envelope skips those operating points and lists
/// them).
pub fn run_envelope_row(name: &str, scenario: Scenario, criteria: &Criteria) -> Option<RowResult> {
    let started = Instant::now();
    let mut r = RowResult::new(name, scenario.name.clone());
    let run = match sim::run(scenario, 1) {
        Ok(run) => run,
        Err(e) => {
            r.error = Some(e.to_string());
            return Some(r);
        }
    };
    if limited_steady_state(&run) {
        return None;
    }
    if let Err(e) = check_run(&run, Expect::RideThroughOrRestart, criteria, &mut r) {
        r.error = Some(e.to_string());
    }
    r.wall = started.elapsed();
    Some(r)
}

/// Whether the controller limited a reference in `[settle_s, first event)`.
fn limited_steady_state(run: &Run) -> bool {
    let sc = &run.scenario;
    let ts = sc.ts_s();
    let k0 = ticks_until(sc.settle_s, ts) as usize;
    let k1 = sc
        .events
        .first()
        .map_or(0, |e| ticks_until(e.t_s, ts) as usize);
    run.trace
        .dq
        .limiting
        .get(k0..k1.min(run.trace.dq.limiting.len()))
        .is_some_and(|w| w.iter().any(|&l| l))
}

fn run_scenario(
    scenario: Scenario,
    expect: Expect,
    criteria: &Criteria,
    r: &mut RowResult,
) -> Result<(), SuiteError> {
    let run = sim::run(scenario, 1)?;
    check_run(&run, expect, criteria, r)
}

fn check_run(
    run: &Run,
    expect: Expect,
    criteria: &Criteria,
    r: &mut RowResult,
) -> Result<(), SuiteError> {
    let sc = &run.scenario;
    r.note(format!(
        "{} periods simulated in {:.2} s",
        run.trace.ticks(),
        run.wall.as_secs_f64()
    ));
    let lim = Limits::of(sc);
    let t_event = sc
        .events
        .first()
        .map(|e| e.t_s)
        .ok_or_else(|| SuiteError::unsuitable("the scenario has no event"))?;
    let t_end = sim::events_end_s(sc).unwrap_or(t_event);
    let ts = sc.ts_s();
    let k_event = ticks_until(t_event, ts) as usize;
    r.note(format!(
        "events: {} from {} s to {} s",
        sc.events
            .iter()
            .map(|e| e.label.as_str())
            .collect::<Vec<_>>()
            .join("; "),
        num(t_event),
        num(t_end)
    ));
    match expect {
        Expect::RideThrough => {
            ride_through_checks(run, &lim, criteria, t_end, criteria.recovery_s, "", r);
            diagnostics(run, &lim, k_event, "", r);
        }
        Expect::RideThroughOrRestart if run.trace.fault.is_none() => {
            ride_through_checks(run, &lim, criteria, t_end, criteria.recovery_s, "", r);
            diagnostics(run, &lim, k_event, "", r);
        }
        Expect::RideThroughOrRestart | Expect::TripAndRestart => {
            trip_and_restart(run, &lim, criteria, t_event, t_end, r);
        }
    }
    Ok(())
}

/// After a trip, the firmware's own restart: the run ends with the gates
/// enabled and `P`, `Q` within the band for the last [`OBSERVE_AFTER_S`].
fn restart_in_run_checks(run: &Run, criteria: &Criteria, t_end_s: f64, r: &mut RowResult) {
    let samples = &run.trace.samples;
    let ts = run.trace.ts_s;
    let end_s = run.scenario.duration_s;
    let last_out = samples
        .iter()
        .filter(|s| {
            s.t_s >= t_end_s - 0.5 * ts
                && (!s.status.is_active() || out_of_band(s, criteria.pq_band))
        })
        .map(|s| s.t_s)
        .reduce(f64::max);
    let back_s = last_out.map_or(t_end_s, |t| t + ts);
    r.check(
        format!(
            "restart: P, Q back within {} % with the gates on, by (to stay so to the end)",
            num(100.0 * criteria.pq_band)
        ),
        back_s,
        Bound::AtMost(end_s - OBSERVE_AFTER_S),
        "s",
    );
}

/// A clean trip for its physical reason, then the firmware's restart in
/// the same run (module docs).
fn trip_and_restart(
    run: &Run,
    lim: &Limits,
    criteria: &Criteria,
    t_event: f64,
    t_end: f64,
    r: &mut RowResult,
) {
    let sc = &run.scenario;
    let samples = &run.trace.samples;
    let ts = run.trace.ts_s;
    let i_base = sc.design.bases.i_peak_a;
    let k_event = ticks_until(t_event, ts) as usize;
    diagnostics(run, lim, k_event, "", r);
    let non_finite = samples.iter().filter(|s| !finite(s)).count();
    r.check(
        "non-finite samples",
        non_finite as f64,
        Bound::Equal(0.0),
        "",
    );
    let trip = run.trace.fault;
    r.check(
        "overcurrent trips (the first fault)",
        f64::from(u8::from(
            matches!(trip, Some(f) if f.fault == gfm_firmware::Fault::Overcurrent),
        )),
        Bound::Equal(1.0),
        "",
    );
    let k_trip = trip_reason_checks(run, lim, t_event, r);
    let after = samples.get(k_trip..).unwrap_or(&[]);
    let trips = after
        .iter()
        .zip(after.iter().skip(1))
        .filter(|(a, b)| a.status.is_active() && matches!(b.status, StatusCode::Fault(_)))
        .count()
        + usize::from(trip.is_some());
    r.check("trips in the run", trips as f64, Bound::Equal(1.0), "");
    let (i_trip, _) = peak(after.get(..1).unwrap_or(&[]), |s| i_abc_pu(s, i_base));
    r.note(format!(
        "sampled |i_abc| at the trip {} pu (trip level {} pu)",
        num(i_trip),
        num(lim.i_trip_pu)
    ));
    // The supervisor: waiting, synchronising, then enabled again.
    let k_sync = after
        .iter()
        .position(|s| s.status == StatusCode::Synchronising);
    let k_on = k_sync.and_then(|k| {
        after[k..]
            .iter()
            .position(|s| s.status.is_active())
            .map(|j| k + j)
    });
    let waited = after
        .iter()
        .take(k_sync.unwrap_or(0))
        .filter(|s| matches!(s.status, StatusCode::Waiting(_)))
        .count();
    r.check(
        "restart: periods waiting before re-synchronising",
        waited as f64,
        Bound::Above(0.0),
        "",
    );
    let t_on = k_on.map_or(f64::INFINITY, |k| after[k].t_s);
    r.check(
        "restart: gates enabled again after synchronising, at",
        t_on,
        Bound::Below(sc.duration_s),
        "s",
    );
    let blocked = after
        .get(2..k_on.unwrap_or(after.len()).max(2))
        .unwrap_or(&[]);
    let (i_blocked, t_blocked) = peak(blocked, |s| i_abc_pu(s, i_base));
    r.check(
        format!(
            "blocked: peak |i_abc| from 2 periods after the trip to the restart (at {} s)",
            num(t_blocked)
        ),
        i_blocked,
        Bound::Below(criteria.blocked_current_pu),
        "pu",
    );
    restart_in_run_checks(run, criteria, t_end, r);
    r.check(
        "pole slips (gates on)",
        run.trace.pole_slips as f64,
        Bound::Equal(0.0),
        "",
    );
    r.note(format!(
        "restart: the supervisor waited {} ms, re-synchronised and enabled at {} s",
        num(1e3 * waited as f64 * ts),
        num(t_on)
    ));
}

/// The physical reason a trip is accepted for: between the event and the
/// trip the modulator saturated and the PCC voltage rose above
/// `V_dc / sqrt 3`, with `|i_r|` within its limit. Returns the trip's
/// period index (the number of samples without a trip).
fn trip_reason_checks(run: &Run, lim: &Limits, t_event: f64, r: &mut RowResult) -> usize {
    let samples = &run.trace.samples;
    let ts = run.trace.ts_s;
    let Some(trip) = run.trace.fault else {
        return samples.len();
    };
    let k_event = ticks_until(t_event, ts) as usize;
    let k_trip = ticks_until(trip.t_s, ts) as usize;
    let before = samples.get(k_event..k_trip).unwrap_or(&[]);
    r.note(format!(
        "tripped ({:?}) {} ms after the event ({} periods)",
        trip.fault,
        num(1e3 * (trip.t_s - t_event)),
        k_trip.saturating_sub(k_event)
    ));
    // The reason: the modulator had no voltage left.
    let (v_pk, t_v_pk) = peak(before, |s| s.v_dq_pu[0].hypot(s.v_dq_pu[1]));
    r.check(
        format!(
            "reason: peak |v_pcc| event..trip (at {} s) vs V_dc/sqrt3",
            num(t_v_pk)
        ),
        v_pk,
        Bound::Above(lim.e_mod_pu),
        "pu",
    );
    let v_limited = time_where(before, ts, |s| {
        matches!(
            s.status,
            StatusCode::LimitingVoltage | StatusCode::LimitingBoth
        )
    });
    r.check(
        "reason: modulator saturated before the trip",
        1e3 * v_limited,
        Bound::Above(0.0),
        "ms",
    );
    let (i_r, _) = peak(&samples[..k_trip.min(samples.len())], |s| {
        s.i_ref_dq_pu[0].hypot(s.i_ref_dq_pu[1])
    });
    r.check(
        format!("peak |i_r| before the trip, limit {} pu", num(lim.i_ref_pu)),
        i_r,
        Bound::AtMost(lim.i_ref_pu * (1.0 + F32_SLACK)),
        "pu",
    );
    k_trip
}
