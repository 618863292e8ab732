//! The paper's claims as rows of data, and the runner that executes a row.
//!
//! A [`Claim`] names what the paper says (`paper`: the figure or section),
//! what is asserted, and a [`Test`] holding the inputs and the numbers the
//! assertion checks against. Inputs come from `params/`: a time-domain row
//! names a scenario file; a frequency-domain row names a scenario file too,
//! for its converter, grid, operating point and delay, and gives the
//! feedforward cut-off(s) it analyses. [`Runner::run`] executes one row and
//! returns a [`RowResult`] with the measured numbers; time-domain runs are
//! cached per scenario, so rows sharing a scenario simulate it once.
//!
//! Conventions of the analysis rows:
//!
//! - the delay is the scenario's, `tau_d = (computation_delay_periods +
//!   1/2) T_s` (375 us for Table I, 30 us for Table II);
//! - "with outer loops" is [`OuterLoops`] linearised at the scenario's
//!   `P_r`, `Q_r` on the scenario's network ([`OperatingPoint::solve_network`]);
//! - a feedforward cut-off given in a row replaces the scenario's after
//!   validation, so the paper's sweep may reach `f_s/2` (2 kHz for Table I),
//!   which the firmware itself refuses; the analytic model is continuous.

use crate::check::{num, Bound, RowResult};
use crate::sim::{self, Run};
use crate::workspace;
use crate::SuiteError;
use gfm_firmware::{Design, Feedforward, VaDesign};
use nalgebra::Matrix2;
use num_complex::Complex64;
use plant_sim::admittance::stability::{
    assess, feedforward_at, Assessment, NYQUIST_F_MAX_HZ, NYQUIST_F_MIN_HZ,
};
use plant_sim::admittance::{
    s_of_hz, to_pu, y_inner, InnerLoops, LinearisationOptions, Linearised, LoopSetup,
    MeasureOptions, Measurement, OperatingPoint, OuterLoops,
};
use plant_sim::analysis::mat2;
use plant_sim::analysis::nyquist::log_space;
use plant_sim::analysis::passivity::lambda_min;
use plant_sim::engine::summary::Summary;
use plant_sim::scenario::{ticks_until, Action, Scenario};
use std::collections::HashMap;
use std::f64::consts::PI;
use std::rc::Rc;
use std::time::Instant;

/// One claim of the paper (or beyond it).
#[derive(Clone, Debug, PartialEq)]
pub struct Claim {
    /// Short name, printed in the report and in a failure.
    pub name: &'static str,
    /// Where the paper makes the claim (`Fig. destab_ap1`), or `beyond the
    /// paper`.
    pub paper: &'static str,
    /// What is asserted, in words.
    pub asserts: &'static str,
    /// How it is tested, with its inputs and bounds.
    pub test: Test,
}

impl Claim {
    /// Whether the row runs the time-domain simulation (the costly kind).
    pub fn simulates(&self) -> bool {
        matches!(
            self.test,
            Test::TimeDomain(_) | Test::VerdictsAgree(_) | Test::Agreement(_)
        )
    }
}

/// How a claim is tested.
#[derive(Clone, Debug, PartialEq)]
pub enum Test {
    /// Run a scenario; check each analysed segment's verdict.
    TimeDomain(TimeDomain),
    /// Determinant Nyquist criterion, eq. (Lm), on the analytic model.
    Nyquist(NyquistClaim),
    /// The IMC admittance without delay against the target `Y_v`.
    ImcTarget(ImcTarget),
    /// Signs of `lambda_min`, eq. (lamda).
    Passivity(Passivity),
    /// Nyquist, eigenvalue and time-domain verdicts of a scenario agree,
    /// segment by segment.
    VerdictsAgree(VerdictsAgree),
    /// The injection-measured admittance of the simulation agrees with the
    /// models.
    Agreement(Agreement),
}

/// What a segment of a run must show.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict {
    /// Growth rate `< 0` (or nothing above the floor), no limit cycle, no
    /// trip.
    Stable,
    /// The engine's verdict is "not stable": a growing oscillation, a
    /// limit cycle held up by saturation, or a trip.
    Unstable,
    /// A growing oscillation (growth rate `> 0`) whose dominant frequency
    /// in the dq frame lies in the band \[Hz\].
    Grows {
        /// `(lowest, highest)` dominant frequency \[Hz\].
        dominant_hz: (f64, f64),
    },
}

/// A time-domain claim.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeDomain {
    /// Scenario under `params/scenarios/`.
    pub scenario: &'static str,
    /// One verdict per analysed segment, in order (the segments start at
    /// `analysis.settle_s` and at every event after it).
    pub segments: &'static [Verdict],
    /// `P`, `Q` at the end of the run within this fraction of `P_r`, `Q_r`.
    pub final_pq_within: Option<f64>,
    /// The online `f_ff` change must be bumpless.
    pub bumpless: Option<Bumpless>,
}

/// Bumpless transfer at the scenario's first `f_ff` event `t_step`: the
/// peak of `|i_dq(t) - i_dq(t_step-)|` over `[t_step, t_step + window_s]`,
/// with `i_dq(t_step-)` the current of the last period before the step,
/// every control period, controller frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bumpless {
    /// Window after the step \[s\].
    pub window_s: f64,
    /// Largest deviation allowed \[pu\].
    pub max_deviation_pu: f64,
}

/// A Nyquist claim, eq. (Lm): `L_m = det(I + Y_g^-1 Y_c) - 1` with `Y_c` the
/// analytic admittance with outer loops and `Y_g` the scenario's grid, as
/// `plant_sim::admittance::stability::assess` sweeps it (0.01 Hz-100 kHz,
/// refined). `P`, the open-loop RHP poles, comes from the linearised
/// converter on a stiff grid; the paper states there are none, and the row
/// checks that too.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NyquistClaim {
    /// Scenario under `params/scenarios/` (converter, grid, operating point).
    pub scenario: &'static str,
    /// Feedforward cut-off analysed \[Hz\].
    pub f_ff_hz: f64,
    /// Whether `L_m` must encircle `-1` (at least once clockwise) or not at
    /// all.
    pub encircles: bool,
}

/// `Y_inner` of the IMC design with `tau_d = 0` equals `Y_v` (eq. yv,
/// written out and inverted independently) to a relative tolerance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImcTarget {
    /// Scenario under `params/scenarios/` (an IMC converter).
    pub scenario: &'static str,
    /// Feedforward cut-offs \[Hz\] (`0` off, `inf` unfiltered).
    pub f_ff_hz: &'static [f64],
    /// Frequencies checked: `n` log-spaced from `f_min_hz` to `f_max_hz`.
    pub f_min_hz: f64,
    /// Highest frequency \[Hz\].
    pub f_max_hz: f64,
    /// Number of frequencies.
    pub n: usize,
    /// Largest `|Y_inner - Y_v| / |Y_v|` (Frobenius norms).
    pub max_rel_error: f64,
}

/// Feedforward cut-offs of a passivity row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FfSet {
    /// These \[Hz\].
    List(&'static [f64]),
    /// `n` log-spaced from `f_min_hz` to `f_max_hz` (the paper's 25 over
    /// 1-2000 Hz).
    LogSpaced {
        /// Lowest \[Hz\].
        f_min_hz: f64,
        /// Highest \[Hz\].
        f_max_hz: f64,
        /// How many.
        n: usize,
    },
}

/// Where `lambda_min` is evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum At {
    /// `f_gres -+ offset_hz`, `f_gres = 1/(2 pi sqrt(L_g C_g))` of the
    /// scenario's grid (the dq images of its anti-resonance).
    GridResonanceSidebands {
        /// Offset \[Hz\] (the grid frequency, 50 Hz).
        offset_hz: f64,
    },
    /// `n` log-spaced frequencies in a band \[Hz\].
    Band {
        /// Lowest \[Hz\].
        f_min_hz: f64,
        /// Highest \[Hz\].
        f_max_hz: f64,
        /// How many.
        n: usize,
    },
}

/// The sign `lambda_min` must have.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sign {
    /// `< 0` (active: the converter injects energy there).
    Negative,
    /// `> 0` (passive).
    Positive,
}

/// A passivity claim, checked on the inner-loop model (eq. y) and on the
/// model with outer loops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Passivity {
    /// Scenario under `params/scenarios/` (converter, grid, operating point).
    pub scenario: &'static str,
    /// Feedforward cut-offs.
    pub f_ff: FfSet,
    /// Frequencies.
    pub at: At,
    /// Required sign of `lambda_min` at every frequency and cut-off.
    pub sign: Sign,
}

/// For every analysed segment of the scenario's run, with the `f_ff` in
/// force at the segment's start, the verdicts agree: the time domain (the
/// engine's summary of the `f32` run), Nyquist (`Z = N + P` of the analytic
/// model with outer loops) and the eigenvalues of the z-domain
/// linearisation of the implemented loop, `f64` and `f32` controller (modes
/// with `|z| >= 1`), all from `plant_sim::admittance::stability::assess`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VerdictsAgree {
    /// Scenario under `params/scenarios/`.
    pub scenario: &'static str,
}

/// The simulation (the injection-measured admittance of the `f32`
/// closed loop, `plant_sim::admittance::measured`, the paper's Section V-A
/// procedure) agrees with the models, from `f_min_hz` to `f_max_hz`:
///
/// - with the exact sampled-data model (`admittance::linearised`) to
///   `max_rel_vs_linearised`: the measurement itself is good (1 % injection:
///   second-order error `~1e-4`; `f32` rounding `~1e-5`);
/// - with the analytic `Y_outer` (the paper's Figs. y_ap1, y_ap2) within the
///   analytic model's own sensitivity to half a sample period of timing,
///   `tol(f) = max(|Y(tau_d +- T_s/2) - Y(tau_d)|) / |Y(tau_d)|`: the model
///   is continuous, the code samples and holds once per period, so its
///   timing is known to half a period; where the admittance is sensitive
///   (near a resonance) the tolerance is wide, where it is not, narrow. The
///   measurement's own accuracy (`max_rel_vs_linearised`) is added.
///
/// The band starts above the outer loops' influence (the paper: above about
/// 100 Hz the admittance with and without them overlap; below, the
/// continuous stand-in for the outer loops' sampled power measurement and
/// forward-Euler integrators differs by 1-3 % near the 50 Hz sideband) and
/// ends at `f_s/10`.
///
/// The PCC capacitor is disconnected for the measurement (the paper's
/// Section V-A does so; with it the conventional loop at 1500 Hz is
/// unstable and has no steady state to measure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Agreement {
    /// Scenario under `params/scenarios/`.
    pub scenario: &'static str,
    /// Feedforward cut-off \[Hz\].
    pub f_ff_hz: f64,
    /// Lowest frequency \[Hz\] (dq).
    pub f_min_hz: f64,
    /// Highest frequency \[Hz\].
    pub f_max_hz: f64,
    /// How many, log-spaced.
    pub n: usize,
    /// Largest `|Y_meas - Y_lin| / |Y_lin|`.
    pub max_rel_vs_linearised: f64,
}

/// A run and its summary.
#[derive(Debug)]
struct Analysed {
    run: Run,
    summary: Summary,
    /// Wall time of run and summary.
    wall: std::time::Duration,
}

/// Executes rows; caches time-domain runs per scenario.
#[derive(Debug, Default)]
pub struct Runner {
    runs: HashMap<&'static str, Result<Rc<Analysed>, SuiteError>>,
}

impl Runner {
    /// A runner with an empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// Executes `claim`.
    pub fn run(&mut self, claim: &Claim) -> RowResult {
        let started = Instant::now();
        let mut r = RowResult::new(claim.name, claim.paper);
        r.note(format!("asserts: {}", claim.asserts));
        let outcome = match &claim.test {
            Test::TimeDomain(t) => self.time_domain(t, &mut r),
            Test::Nyquist(n) => nyquist_claim(n, &mut r),
            Test::ImcTarget(t) => imc_target(t, &mut r),
            Test::Passivity(p) => passivity(p, &mut r),
            Test::VerdictsAgree(v) => self.verdicts_agree(v, &mut r),
            Test::Agreement(a) => agreement(a, &mut r),
        };
        if let Err(e) = outcome {
            r.error = Some(e.to_string());
        }
        r.wall = started.elapsed();
        r
    }

    fn simulate(&mut self, scenario: &'static str) -> Result<Rc<Analysed>, SuiteError> {
        self.runs
            .entry(scenario)
            .or_insert_with(|| {
                // Only the dq record (every period) is needed: keep few samples.
                let path = workspace::scenario(scenario);
                let started = Instant::now();
                sim::run_file(&path, 4000).map(|run| {
                    let summary = run.summary();
                    Rc::new(Analysed {
                        run,
                        summary,
                        wall: started.elapsed(),
                    })
                })
            })
            .clone()
    }

    fn time_domain(&mut self, t: &TimeDomain, r: &mut RowResult) -> Result<(), SuiteError> {
        let run = self.simulate(t.scenario)?;
        r.note(format!(
            "scenario {} ({} periods, {:.2} s wall with the summary)",
            t.scenario,
            run.run.trace.ticks(),
            run.wall.as_secs_f64()
        ));
        let segs = &run.summary.segments;
        r.check(
            "analysed segments",
            segs.len() as f64,
            Bound::Equal(t.segments.len() as f64),
            "",
        );
        for (k, (seg, want)) in segs.iter().zip(t.segments).enumerate() {
            let label = format!(
                "seg {k} [{}, {}) s{}",
                num(seg.t_start_s),
                num(seg.t_end_s),
                seg.event
                    .as_deref()
                    .map(|e| format!(" `{e}`"))
                    .unwrap_or_default()
            );
            let growth = seg.growth_per_s.unwrap_or(f64::NAN);
            let hz = seg.dominant_hz.unwrap_or(f64::NAN);
            if let Some(e) = &seg.error {
                r.note(format!("{label}: estimator: {e}"));
            }
            r.note(format!(
                "{label}: dominant {} Hz, growth {} 1/s{}{}{}",
                num(hz),
                if seg.detected {
                    num(growth)
                } else {
                    "none above the floor".into()
                },
                if seg.saturated {
                    ", limit cycle (limiting)"
                } else {
                    ""
                },
                if seg.tripped { ", tripped" } else { "" },
                seg.envelope_growth_per_s
                    .map(|g| format!(", envelope growth {} 1/s", num(g)))
                    .unwrap_or_default()
            ));
            match *want {
                Verdict::Stable => {
                    let what = if seg.detected {
                        "growth rate"
                    } else {
                        "growth rate (none above floor)"
                    };
                    r.check(format!("{label}: {what}"), growth, Bound::Below(0.0), "1/s");
                    r.check(
                        format!("{label}: limit cycle or trip"),
                        f64::from(u8::from(seg.saturated || seg.tripped)),
                        Bound::Equal(0.0),
                        "",
                    );
                }
                Verdict::Unstable => {
                    let stable = match seg.stable {
                        Some(true) => 1.0,
                        Some(false) => 0.0,
                        None => f64::NAN,
                    };
                    r.check(
                        format!("{label}: verdict stable (1) / not (0)"),
                        stable,
                        Bound::Equal(0.0),
                        "",
                    );
                }
                Verdict::Grows {
                    dominant_hz: (lo, hi),
                } => {
                    r.check(
                        format!("{label}: growth rate"),
                        growth,
                        Bound::Above(0.0),
                        "1/s",
                    );
                    r.check(
                        format!("{label}: dominant frequency (dq)"),
                        hz,
                        Bound::Within(lo, hi),
                        "Hz",
                    );
                }
            }
        }
        if let Some(tol) = t.final_pq_within {
            let f = &run.summary.final_;
            let rel = |x: f64, x_r: f64| 100.0 * (x - x_r).abs() / x_r.abs();
            r.check(
                format!("final P = {} pu vs P_r = {} pu", num(f.p_pu), num(f.p_r_pu)),
                rel(f.p_pu, f.p_r_pu),
                Bound::AtMost(100.0 * tol),
                "%",
            );
            r.check(
                format!("final Q = {} pu vs Q_r = {} pu", num(f.q_pu), num(f.q_r_pu)),
                rel(f.q_pu, f.q_r_pu),
                Bound::AtMost(100.0 * tol),
                "%",
            );
        }
        if let Some(b) = t.bumpless {
            bumpless(&run.run, b, r)?;
        }
        Ok(())
    }

    fn verdicts_agree(&mut self, v: &VerdictsAgree, r: &mut RowResult) -> Result<(), SuiteError> {
        r.reference = format!("{}, {}", r.reference, v.scenario);
        let run = self.simulate(v.scenario)?;
        let sc = &run.run.scenario;
        let mut by_ff: Vec<(Feedforward<f64>, Assessment)> = Vec::new();
        for (k, seg) in run.summary.segments.iter().enumerate() {
            let ff = feedforward_at(sc, seg.t_start_s);
            let idx = match by_ff.iter().position(|(f, _)| *f == ff) {
                Some(i) => i,
                None => {
                    by_ff.push((ff, assessment(sc, ff)?));
                    by_ff.len() - 1
                }
            };
            let a = &by_ff[idx].1;
            let Some(stable) = seg.stable else {
                return Err(SuiteError::unsuitable(format!(
                    "segment {k}: no time-domain verdict"
                )));
            };
            let head = format!(
                "seg {k} from {} s, f_ff {} Hz, time domain {}",
                num(seg.t_start_s),
                num(ff.f_ff_hz()),
                if stable { "stable" } else { "unstable" }
            );
            let want = if stable {
                Bound::Equal(0.0)
            } else {
                Bound::AtLeast(1.0)
            };
            r.check(
                format!("{head}: Nyquist Z"),
                a.nyquist.closed_loop_rhp_poles as f64,
                want,
                "",
            );
            r.check(
                format!("{head}: f64 modes |z| >= 1"),
                a.eigen.unstable_modes as f64,
                want,
                "",
            );
            r.check(
                format!("{head}: f32 modes |z| >= 1"),
                a.eigen_f32.unstable_modes as f64,
                want,
                "",
            );
        }
        for (ff, a) in &by_ff {
            r.note(format!(
                "f_ff {} Hz: Nyquist N = {}, P = {}, closest to -1: {} at {} Hz ({} points); \
                 eigenvalues: max |z| = {} ({} Hz, {} 1/s)",
                num(ff.f_ff_hz()),
                a.nyquist.encirclements_cw,
                a.nyquist.open_loop_rhp_poles,
                num(a.nyquist.min_distance_to_critical),
                num(a.nyquist.f_closest_hz),
                a.nyquist.points,
                num(a.eigen.dominant.abs_z),
                num(a.eigen.dominant.f_hz),
                num(a.eigen.dominant.growth_per_s)
            ));
        }
        Ok(())
    }
}

/// Eigenvalues and Nyquist of the scenario's loop with feedforward `ff`.
fn assessment(sc: &Scenario, ff: Feedforward<f64>) -> Result<Assessment, SuiteError> {
    let setup = LoopSetup {
        feedforward: Some(ff),
        ..LoopSetup::default()
    };
    assess(sc, &setup, 3).map_err(|source| SuiteError::Assessment {
        f_ff_hz: ff.f_ff_hz(),
        source,
    })
}

fn bumpless(run: &Run, b: Bumpless, r: &mut RowResult) -> Result<(), SuiteError> {
    let sc = &run.scenario;
    let t_step = sc
        .events
        .iter()
        .find(|ev| {
            ev.actions
                .iter()
                .any(|a| matches!(a, Action::Feedforward(_)))
        })
        .map(|ev| ev.t_s)
        .ok_or_else(|| SuiteError::unsuitable("the scenario has no f_ff event"))?;
    let ts = sc.ts_s();
    let dq = &run.trace.dq;
    let k = ticks_until(t_step, ts) as usize;
    let n = (b.window_s / ts).round() as usize;
    if k == 0 || k + n > dq.len() {
        return Err(SuiteError::unsuitable(format!(
            "window [{t_step}, {t_step} + {}] s not inside the run",
            b.window_s
        )));
    }
    let pre = (dq.i_d[k - 1], dq.i_q[k - 1]);
    let (mut peak, mut at) = (0.0_f64, k);
    for j in k..k + n {
        let d = (dq.i_d[j] - pre.0).hypot(dq.i_q[j] - pre.1);
        if d > peak {
            peak = d;
            at = j;
        }
    }
    r.check(
        format!(
            "peak |i_dq(t) - i_dq(t_step-)|, t in [t_step, t_step + {} s]",
            num(b.window_s)
        ),
        peak,
        Bound::AtMost(b.max_deviation_pu),
        "pu",
    );
    r.note(format!(
        "f_ff step at {} s; i_dq(t_step-) = {} + j{} pu; peak deviation at {} s",
        num(t_step),
        num(pre.0),
        num(pre.1),
        num(at as f64 * ts)
    ));
    Ok(())
}

/// The scenario's loop delay `tau_d` \[s\].
pub fn tau_d_s(sc: &Scenario) -> f64 {
    (f64::from(sc.computation_delay_periods) + 0.5) * sc.ts_s()
}

fn with_feedforward(d: &Design<f64>, ff: Feedforward<f64>) -> Design<f64> {
    let mut d = *d;
    d.feedforward = ff;
    d
}

fn load(scenario: &str) -> Result<Scenario, SuiteError> {
    Ok(Scenario::load(workspace::scenario(scenario))?)
}

fn outer_loops(sc: &Scenario, d: &Design<f64>) -> Result<OuterLoops, SuiteError> {
    let op = sc.operating_point;
    let point = OperatingPoint::solve_network(d, &sc.topology, &sc.grid, op.p_r_pu, op.q_r_pu)?;
    Ok(OuterLoops::new(d, &point, tau_d_s(sc))?)
}

fn nyquist_claim(n: &NyquistClaim, r: &mut RowResult) -> Result<(), SuiteError> {
    let sc = load(n.scenario)?;
    let a = assessment(&sc, Feedforward::from_f_ff_hz(n.f_ff_hz))?;
    let ny = &a.nyquist;
    r.check(
        format!(
            "clockwise encirclements of -1, N (f_ff {} Hz)",
            num(n.f_ff_hz)
        ),
        ny.encirclements_cw as f64,
        if n.encircles {
            Bound::AtLeast(1.0)
        } else {
            Bound::Equal(0.0)
        },
        "",
    );
    r.check(
        "open-loop RHP poles of Y_c, P (the paper: none)",
        ny.open_loop_rhp_poles as f64,
        Bound::Equal(0.0),
        "",
    );
    r.check(
        "sweep warnings (closure, phase steps)",
        ny.warnings.len() as f64,
        Bound::Equal(0.0),
        "",
    );
    r.note(format!(
        "{}: {:?} VA, tau_d {} s, P_r {} / Q_r {} pu; Z = N + P = {}; closest to -1: {} at {} Hz; \
         {} points over {}-{} Hz; verdict {:?}; eigenvalues agree: {}",
        n.scenario,
        sc.design.va,
        num(tau_d_s(&sc)),
        num(sc.operating_point.p_r_pu),
        num(sc.operating_point.q_r_pu),
        ny.closed_loop_rhp_poles,
        num(ny.min_distance_to_critical),
        num(ny.f_closest_hz),
        ny.points,
        num(NYQUIST_F_MIN_HZ),
        num(NYQUIST_F_MAX_HZ),
        ny.verdict,
        a.agree
    ));
    Ok(())
}

fn agreement(a: &Agreement, r: &mut RowResult) -> Result<(), SuiteError> {
    let sc = load(a.scenario)?;
    let setup = LoopSetup {
        feedforward: Some(Feedforward::from_f_ff_hz(a.f_ff_hz)),
        without_capacitor: true,
        ..LoopSetup::default()
    };
    let s = setup.apply(&sc)?;
    let measurement = Measurement::<f32>::new(&sc, &setup, &MeasureOptions::default())?;
    let lin = Linearised::new::<f64>(&sc, &setup, &LinearisationOptions::default())?;
    let outer = outer_loops(&s, &s.design)?;
    let freqs = log_space(a.f_min_hz, a.f_max_hz, a.n);
    let ts = s.ts_s();
    let tau = setup.tau_d_s(&sc);
    let timing =
        |sign: f64| OuterLoops::new(&s.design, outer.operating_point(), tau + sign * 0.5 * ts);
    let (early, late) = (timing(-1.0)?, timing(1.0)?);
    // (worst relative difference to the linearised model, at f), (worst
    // ratio of the difference to the analytic model over its bound, at f,
    // the difference, the bound).
    let mut vs_lin = (0.0_f64, 0.0);
    let mut vs_an = (0.0_f64, 0.0, 0.0, 0.0);
    let mut worst_unc = 0.0_f64;
    for p in measurement.sweep(&freqs, &|| {}) {
        let p = p?;
        let sj = s_of_hz(p.f_hz);
        let y_lin = lin.y(sj);
        let y_an = outer.y(sj);
        let d_lin = (p.y - y_lin).norm() / y_lin.norm();
        let d_an = (p.y - y_an).norm() / y_an.norm();
        // The timing sensitivity, plus the measurement's own accuracy.
        let bound = (early.y(sj) - y_an).norm().max((late.y(sj) - y_an).norm()) / y_an.norm()
            + a.max_rel_vs_linearised;
        if d_lin > vs_lin.0 || d_lin.is_nan() {
            vs_lin = (d_lin, p.f_hz);
        }
        if d_an / bound > vs_an.0 || d_an.is_nan() {
            vs_an = (d_an / bound, p.f_hz, d_an, bound);
        }
        worst_unc = worst_unc.max(p.uncertainty);
    }
    let band = format!("{}-{} Hz", num(a.f_min_hz), num(a.f_max_hz));
    r.check(
        format!(
            "max |Y_meas - Y_lin|/|Y_lin| over {band} (at {} Hz)",
            num(vs_lin.1)
        ),
        vs_lin.0,
        Bound::AtMost(a.max_rel_vs_linearised),
        "",
    );
    r.check(
        format!(
            "max |Y_meas - Y_outer|/|Y_outer| / tol over {band} (at {} Hz: {} vs tol {})",
            num(vs_an.1),
            num(vs_an.2),
            num(vs_an.3)
        ),
        vs_an.0,
        Bound::AtMost(1.0),
        "",
    );
    r.note(format!(
        "{}: {:?} VA, f_ff {} Hz, without C_g; {} frequencies; settled after {} s; \
         largest measurement uncertainty {}",
        a.scenario,
        s.design.va,
        num(a.f_ff_hz),
        a.n,
        num(measurement.settle_s),
        num(worst_unc)
    ));
    Ok(())
}

/// eq. (yv) as a dq matrix, inverted: `[[s L_v + R_v, -w L_v], [w L_v, s L_v + R_v]]^-1`.
fn y_v_matrix(d: &Design<f64>, s: Complex64) -> Option<Matrix2<Complex64>> {
    let z = s * d.l_v_h + d.r_v_ohm;
    let x = Complex64::new(d.omega_g_rad_s * d.l_v_h, 0.0);
    mat2::inverse(&Matrix2::new(z, -x, x, z))
}

fn worst_target_error(d: &Design<f64>, freqs: &[f64]) -> Result<(f64, f64), SuiteError> {
    let mut worst = (0.0_f64, 0.0);
    for &f in freqs {
        let s = s_of_hz(f);
        let target = y_v_matrix(d, s)
            .ok_or_else(|| SuiteError::unsuitable(format!("Y_v singular at {f} Hz")))?;
        let e = (y_inner(d, 0.0, s) - target).norm() / target.norm();
        if e > worst.0 || e.is_nan() {
            worst = (e, f);
        }
    }
    Ok(worst)
}

fn imc_target(t: &ImcTarget, r: &mut RowResult) -> Result<(), SuiteError> {
    let sc = load(t.scenario)?;
    if sc.design.va != VaDesign::Imc {
        return Err(SuiteError::unsuitable(format!(
            "{} does not use the IMC virtual admittance",
            t.scenario
        )));
    }
    let freqs = log_space(t.f_min_hz, t.f_max_hz, t.n);
    for &f_ff in t.f_ff_hz {
        let ff = Feedforward::from_f_ff_hz(f_ff);
        let d = with_feedforward(&sc.design, ff);
        let (worst, at) = worst_target_error(&d, &freqs)?;
        r.check(
            format!(
                "max |Y_inner - Y_v|/|Y_v|, tau_d = 0, f_ff {} Hz",
                num(f_ff)
            ),
            worst,
            Bound::AtMost(t.max_rel_error),
            "",
        );
        let mut conv = d;
        conv.va = VaDesign::Conventional;
        let (c_worst, c_at) = worst_target_error(&conv, &freqs)?;
        r.note(format!(
            "f_ff {} Hz: IMC worst at {} Hz; conventional VA for contrast: {} at {} Hz",
            num(f_ff),
            num(at),
            num(c_worst),
            num(c_at)
        ));
    }
    r.note(format!(
        "{} frequencies log-spaced over {}-{} Hz (dq)",
        t.n,
        num(t.f_min_hz),
        num(t.f_max_hz)
    ));
    Ok(())
}

fn passivity(p: &Passivity, r: &mut RowResult) -> Result<(), SuiteError> {
    let sc = load(p.scenario)?;
    let ffs: Vec<f64> = match p.f_ff {
        FfSet::List(l) => l.to_vec(),
        FfSet::LogSpaced {
            f_min_hz,
            f_max_hz,
            n,
        } => log_space(f_min_hz, f_max_hz, n),
    };
    let freqs: Vec<f64> = match p.at {
        At::GridResonanceSidebands { offset_hz } => {
            let g = &sc.grid;
            if g.c_g_f <= 0.0 {
                return Err(SuiteError::unsuitable(format!(
                    "{}: the grid has no C_g, so no anti-resonance",
                    p.scenario
                )));
            }
            let f_res = 1.0 / (2.0 * PI * (g.l_g_h * g.c_g_f).sqrt());
            r.note(format!(
                "grid anti-resonance f_gres = 1/(2 pi sqrt(L_g C_g)) = {} Hz; checked at f_gres -+ {} Hz",
                num(f_res),
                num(offset_hz)
            ));
            vec![f_res - offset_hz, f_res + offset_hz]
        }
        At::Band {
            f_min_hz,
            f_max_hz,
            n,
        } => log_space(f_min_hz, f_max_hz, n),
    };
    let z_base = sc.design.bases.z_ohm;
    let per_frequency = matches!(p.at, At::GridResonanceSidebands { .. });
    for model in ["inner loops", "with outer loops"] {
        // Extreme lambda_min (the one nearest to violating the sign) per
        // frequency (sidebands) or over the band, with where it occurs.
        let mut extremes: Vec<(f64, f64, f64)> = Vec::new(); // (lambda, f, f_ff)
        for &f_ff in &ffs {
            let d = with_feedforward(&sc.design, Feedforward::from_f_ff_hz(f_ff));
            let inner = InnerLoops::new(&d, tau_d_s(&sc))?;
            let outer = if model == "inner loops" {
                None
            } else {
                Some(outer_loops(&sc, &d)?)
            };
            for (k, &f) in freqs.iter().enumerate() {
                let s = s_of_hz(f);
                let y = outer.as_ref().map_or_else(|| inner.y(s), |o| o.y(s));
                let l = lambda_min(&to_pu(&y, z_base));
                let slot = if per_frequency { k } else { 0 };
                if extremes.len() <= slot {
                    extremes.push((l, f, f_ff));
                }
                let worse = match p.sign {
                    Sign::Negative => l > extremes[slot].0,
                    Sign::Positive => l < extremes[slot].0,
                } || l.is_nan();
                if worse {
                    extremes[slot] = (l, f, f_ff);
                }
            }
        }
        for (l, f, f_ff) in extremes {
            let (what, bound) = match p.sign {
                Sign::Negative => ("max", Bound::Below(0.0)),
                Sign::Positive => ("min", Bound::Above(0.0)),
            };
            let place = if per_frequency {
                format!("at {} Hz", num(f))
            } else {
                format!(
                    "over {}-{} Hz (at {} Hz, f_ff {} Hz)",
                    num(freqs[0]),
                    num(freqs[freqs.len() - 1]),
                    num(f),
                    num(f_ff)
                )
            };
            let ff_text = if ffs.len() == 1 {
                format!("f_ff {} Hz", num(ffs[0]))
            } else {
                format!("{} f_ff", ffs.len())
            };
            r.check(
                format!("{what} lambda_min {place}, {ff_text}, {model}"),
                l,
                bound,
                "pu",
            );
        }
    }
    r.note(format!(
        "{}: {:?} VA, tau_d {} s; outer loops at P_r {} / Q_r {} pu on its grid",
        p.scenario,
        sc.design.va,
        num(tau_d_s(&sc)),
        num(sc.operating_point.p_r_pu),
        num(sc.operating_point.q_r_pu)
    ));
    Ok(())
}
