//! The three views of the converter's dq admittance agree where they
//! should, and the three stability verdicts agree with each other and with
//! the paper, for every scenario in `params/scenarios/`.
//!
//! - linearised (z-domain, f64 controller) vs measured (injection, f32
//!   controller, as on the MCU): 2 % in magnitude at every measured
//!   frequency;
//! - analytic `Y_inner` vs measured above the outer-loop bandwidth, and
//!   analytic `Y_outer` vs measured at low frequency, within the model
//!   errors derived in `docs/linearised-and-measured.md` (section "How
//!   close the analytic model is");
//! - eigenvalues (f64 and f32), Nyquist (eq. Lm) and the time-domain run.

use gfm_firmware::Feedforward;
use nalgebra::Matrix2;
use num_complex::Complex64;
use plant_sim::admittance::stability::{assess, feedforward_at, feedforward_cases, time_domain};
use plant_sim::admittance::{
    s_of_hz, InnerLoops, Linearised, LoopSetup, MeasureOptions, MeasuredPoint, Measurement,
    OperatingPoint, OuterLoops,
};
use plant_sim::analysis::nyquist::log_space;
use plant_sim::scenario::Scenario;
use std::f64::consts::TAU;
use std::path::PathBuf;

type M2 = Matrix2<Complex64>;

fn scenario(name: &str) -> Scenario {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../params/scenarios/{name}.toml"));
    Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// Largest error in the entries' magnitudes, relative to the largest entry
/// of the reference: `max_ij ||a_ij| - |b_ij|| / max_ij |b_ij|`. (An
/// off-diagonal entry of an almost isotropic `Y` is small, and its own
/// relative error means nothing.)
fn magnitude_error(a: &M2, b: &M2) -> f64 {
    let scale = b.iter().map(|x| x.norm()).fold(0.0, f64::max);
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| (x.norm() - y.norm()).abs() / scale)
        .fold(0.0, f64::max)
}

/// Relative error of the whole complex matrix (Frobenius).
fn complex_error(a: &M2, b: &M2) -> f64 {
    (a - b).norm() / b.norm()
}

struct Views {
    lin: Linearised,
    measured: Vec<MeasuredPoint>,
    inner: InnerLoops,
    outer: OuterLoops,
}

fn views(name: &str, setup: LoopSetup, f_hz: &[f64]) -> Views {
    let s = scenario(name);
    let lin = Linearised::new::<f64>(&s, &setup, &Default::default()).unwrap();
    let m = Measurement::<f32>::new(&s, &setup, &MeasureOptions::default()).unwrap();
    let measured: Vec<MeasuredPoint> = m
        .sweep(f_hz, &|| {})
        .into_iter()
        .map(|r| r.unwrap())
        .collect();
    let sa = setup.apply(&s).unwrap();
    let tau = setup.tau_d_s(&s);
    let op = OperatingPoint::solve_network(
        &sa.design,
        &sa.topology,
        &sa.grid,
        sa.operating_point.p_r_pu,
        sa.operating_point.q_r_pu,
    )
    .unwrap();
    Views {
        lin,
        measured,
        inner: InnerLoops::new(&sa.design, tau).unwrap(),
        outer: OuterLoops::new(&sa.design, &op, tau).unwrap(),
    }
}

fn check_linearised_vs_measured(name: &str, setup: LoopSetup, f_hz: &[f64]) -> (f64, f64) {
    let v = views(name, setup, f_hz);
    let (mut worst_mag, mut worst_cplx) = (0.0f64, 0.0f64);
    for p in &v.measured {
        let y_lin = v.lin.y(s_of_hz(p.f_hz));
        let e = magnitude_error(&p.y, &y_lin);
        let c = complex_error(&p.y, &y_lin);
        assert!(
            e < 0.02,
            "{name} {setup:?}: {:.2} Hz: magnitude error {e:.4}",
            p.f_hz
        );
        worst_mag = worst_mag.max(e);
        worst_cplx = worst_cplx.max(c);
    }
    println!("{name} ({} frequencies): linearised vs measured: magnitude {worst_mag:.2e}, complex {worst_cplx:.2e}", f_hz.len());
    (worst_mag, worst_cplx)
}

#[test]
fn linearised_and_measured_admittance_agree_within_two_percent_table_i() {
    let f = log_space(5.0, 1500.0, 20);
    for name in ["sim-conv-ff50", "sim-imc-ff50", "sim-imc-ff1500"] {
        check_linearised_vs_measured(name, LoopSetup::default(), &f);
    }
    // Unstable on the SCR-18 grid: measured as Section V-A, without C_g.
    let setup = LoopSetup {
        without_capacitor: true,
        ..LoopSetup::default()
    };
    check_linearised_vs_measured("sim-conv-ff1500", setup, &f);
    // The LCL filter: v is the capacitor-node voltage.
    check_linearised_vs_measured("lcl-imc-ff50", LoopSetup::default(), &f);
    // The LCL filter with the grid's C_g behind it.
    check_linearised_vs_measured("lcl-cg-imc-ff1500", LoopSetup::default(), &f);
}

#[test]
fn linearised_and_measured_admittance_agree_within_two_percent_table_ii() {
    let f = log_space(5.0, 5000.0, 8);
    for name in ["lab-imc-ff150", "lab-imc-ff1500", "lab-conv-ff-step"] {
        check_linearised_vs_measured(name, LoopSetup::default(), &f);
    }
    let setup = LoopSetup {
        feedforward: Some(Feedforward::LowPass { f_ff_hz: 1500.0 }),
        without_capacitor: true,
        ..LoopSetup::default()
    };
    check_linearised_vs_measured("lab-conv-ff-step", setup, &f);
}

#[test]
fn halving_the_injection_changes_the_measured_admittance_by_far_less_than_the_tolerance() {
    let s = scenario("sim-conv-ff50");
    let f = [12.0, 110.0, 210.0, 700.0, 1500.0];
    let run = |a: f64| {
        let opts = MeasureOptions {
            amplitude_pu: a,
            ..MeasureOptions::default()
        };
        let m = Measurement::<f32>::new(&s, &LoopSetup::default(), &opts).unwrap();
        m.sweep(&f, &|| {})
            .into_iter()
            .map(|r| r.unwrap())
            .collect::<Vec<_>>()
    };
    let (full, half) = (run(0.01), run(0.005));
    let worst = full
        .iter()
        .zip(&half)
        .map(|(a, b)| complex_error(&a.y, &b.y))
        .fold(0.0, f64::max);
    println!("halving the amplitude: {worst:.2e}");
    assert!(worst < 2e-3, "{worst}");
}

#[test]
fn multitone_measurement_agrees_with_the_linearised_admittance() {
    let s = scenario("sim-imc-ff1500");
    let lin = Linearised::new::<f64>(&s, &LoopSetup::default(), &Default::default()).unwrap();
    let m = Measurement::<f32>::new(&s, &LoopSetup::default(), &MeasureOptions::default()).unwrap();
    let pts = m.multitone(&log_space(5.0, 1500.0, 20)).unwrap();
    assert!(pts.len() >= 18);
    let worst = pts
        .iter()
        .map(|p| magnitude_error(&p.y, &lin.y(s_of_hz(p.f_hz))))
        .fold(0.0, f64::max);
    println!("multitone ({} tones): {worst:.2e}", pts.len());
    assert!(worst < 0.02, "{worst}");
}

/// Model error of the analytic `Y_outer` against the measured loop (see the
/// docs): 1 % for the f32 controller against its f64 design (up to 0.2 %
/// measured) and the measurement, plus the forward-Euler outer loops'
/// half-sample lag (`0.7 omega T_s`) below 100 Hz, plus the Tustin and
/// zero-order-hold term `0.05 omega T_s` everywhere.
fn outer_model_error(f_hz: f64, ts_s: f64) -> f64 {
    let wt = TAU * f_hz * ts_s;
    0.01 + 0.05 * wt + if f_hz <= 100.0 { 0.7 * wt } else { 0.0 }
}

#[test]
fn analytic_outer_admittance_matches_measured_at_low_frequency() {
    for name in [
        "sim-conv-ff50",
        "sim-imc-ff1500",
        "lab-imc-ff150",
        "lcl-imc-ff50",
        "lcl-cg-imc-ff1500",
    ] {
        let v = views(name, LoopSetup::default(), &log_space(2.0, 100.0, 8));
        let ts = v.lin.ts_s;
        let mut worst = 0.0f64;
        for p in &v.measured {
            let e = complex_error(&v.outer.y(s_of_hz(p.f_hz)), &p.y);
            let tol = outer_model_error(p.f_hz, ts);
            assert!(
                e < tol,
                "{name}: {:.2} Hz: Y_outer off by {e:.4} > {tol:.4}",
                p.f_hz
            );
            worst = worst.max(e / tol);
        }
        println!("{name}: Y_outer vs measured 2-100 Hz: worst error / tolerance {worst:.2}");
    }
}

#[test]
fn analytic_inner_admittance_matches_measured_above_the_outer_loop_bandwidth() {
    // Above ~20 f_pqreg (100 Hz for Table I, 20 Hz for Table II) the outer
    // loops' share of Y is the analytic |Y_outer - Y_inner| / |Y_inner|
    // (<= 0.12 (100 Hz / f) for Table I); the rest is the model error. Up to
    // 0.3 f_s: nearer Nyquist the Tustin warping of the firmware's sections
    // (1.9 kHz at f_s = 4 kHz behaves like 16 kHz continuous) dominates.
    for (name, f_lo) in [
        ("sim-conv-ff50", 150.0),
        ("sim-imc-ff50", 150.0),
        ("sim-imc-ff1500", 150.0),
        ("lab-imc-ff1500", 100.0),
        ("lcl-imc-ff50", 150.0),
        ("lcl-cg-imc-ff1500", 150.0),
    ] {
        let ts = scenario(name).ts_s();
        let f = log_space(f_lo, 0.3 / ts, 8);
        let v = views(name, LoopSetup::default(), &f);
        let mut worst = (0.0f64, 0.0);
        for p in &v.measured {
            let s = s_of_hz(p.f_hz);
            let (yi, yo) = (v.inner.y(s), v.outer.y(s));
            let outer_share = complex_error(&yo, &yi);
            let tol = outer_share + outer_model_error(p.f_hz, ts);
            let e = complex_error(&yi, &p.y);
            assert!(
                e < tol,
                "{name}: {:.1} Hz: Y_inner off by {e:.4} > {tol:.4}",
                p.f_hz
            );
            if e > worst.0 {
                worst = (e, p.f_hz);
            }
        }
        println!(
            "{name}: Y_inner vs measured {f_lo}-{:.0} Hz: worst {:.4} at {:.1} Hz",
            0.3 / ts,
            worst.0,
            worst.1
        );
    }
}

#[test]
fn the_sampled_admittance_without_a_pcc_capacitor_depends_on_the_inductive_divider() {
    // Without C_g the PCC voltage is algebraic: it steps with the held
    // converter voltage by L_g / (L_f + L_g) (0.27 on the SCR-18 grid), and
    // the controller samples that step. The converter's sampled admittance
    // is then no longer the analytic one (whose v is continuous): measured
    // (and linearised) on that grid they differ by up to ~20 % at 150-500 Hz
    // for the conventional VA with f_ff = 1500 Hz, while on a stiff grid
    // (ratio 0.004) or with the capacitor they agree within the model error.
    let s = scenario("sim-conv-ff1500");
    let no_cg = LoopSetup {
        without_capacitor: true,
        ..LoopSetup::default()
    };
    let weak = Linearised::new::<f64>(&s, &no_cg, &Default::default()).unwrap();
    let with_cg = Linearised::new::<f64>(&s, &LoopSetup::default(), &Default::default()).unwrap();
    let mut stiff = s.clone();
    stiff.grid.l_g_h *= 0.01;
    stiff.grid.r_g_ohm *= 0.01;
    let stiff = Linearised::new::<f64>(&stiff, &no_cg, &Default::default()).unwrap();
    let sj = s_of_hz(190.0);
    let (yw, yc, ys) = (weak.y(sj), with_cg.y(sj), stiff.y(sj));
    assert!(
        complex_error(&yw, &ys) > 0.15,
        "{}",
        complex_error(&yw, &ys)
    );
    assert!(
        complex_error(&yc, &ys) < 0.03,
        "{}",
        complex_error(&yc, &ys)
    );
}

/// The paper's expectation per scenario and `f_ff`: `true` = stable.
fn paper_expects(name: &str, f_ff_hz: Option<f64>) -> bool {
    let conv = name.contains("conv");
    match f_ff_hz {
        Some(f) if f >= 1000.0 => !conv,
        _ => true,
    }
}

#[test]
fn eigenvalue_nyquist_and_time_domain_verdicts_agree_for_every_scenario_and_match_the_paper() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../params/scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 9, "{files:?}");
    for file in files {
        let s = Scenario::load(&file).unwrap();
        for (t0, ff) in feedforward_cases(&s) {
            let setup = LoopSetup {
                feedforward: Some(ff),
                ..LoopSetup::default()
            };
            let a = assess(&s, &setup, 3).unwrap();
            let e = &a.eigen;
            println!(
                "{} f_ff {:?} (from {t0} s): eig {} max|z| {:.6} at {:.2} Hz, growth {:+.3}/s (f32: {} {:.6}); Nyquist N {} P {} Z {} {:?}",
                s.name,
                a.f_ff_hz,
                if e.stable { "stable" } else { "UNSTABLE" },
                e.dominant.abs_z,
                e.dominant.f_hz,
                e.dominant.growth_per_s,
                a.eigen_f32.stable,
                a.eigen_f32.dominant.abs_z,
                a.nyquist.encirclements_cw,
                a.nyquist.open_loop_rhp_poles,
                a.nyquist.closed_loop_rhp_poles,
                a.nyquist.verdict
            );
            assert!(
                a.agree,
                "{}: {:?}: eigenvalues, f32 eigenvalues and Nyquist disagree",
                s.name, a.f_ff_hz
            );
            assert!(
                a.nyquist.warnings.is_empty(),
                "{}: {:?}",
                s.name,
                a.nyquist.warnings
            );
            assert_eq!(
                e.stable,
                paper_expects(&s.name, a.f_ff_hz),
                "{}: {:?} against the paper",
                s.name,
                a.f_ff_hz
            );
            if !e.stable && s.name.starts_with("sim") {
                // Fig. destab_ap1(b): the oscillation is near 110 Hz in dq.
                assert!(
                    (100.0..125.0).contains(&e.dominant.f_hz),
                    "{}",
                    e.dominant.f_hz
                );
            }
        }
        let td = time_domain(&s, false).unwrap();
        for seg in &td.segments {
            let ff = feedforward_at(&s, seg.t_start_s);
            let setup = LoopSetup {
                feedforward: Some(ff),
                ..LoopSetup::default()
            };
            let eig = Linearised::new::<f64>(&s, &setup, &Default::default())
                .unwrap()
                .verdict();
            println!(
                "  time domain {:.2}..{:.2} s: {:?}, {:?} Hz, growth {:?}/s",
                seg.t_start_s, seg.t_end_s, seg.stable, seg.dominant_hz, seg.growth_per_s
            );
            assert_eq!(
                seg.stable,
                Some(eig.stable),
                "{}: segment at {} s",
                s.name,
                seg.t_start_s
            );
        }
    }
}

#[test]
fn linearised_and_measured_agree_with_and_without_computation_delay_and_capacitor() {
    // The four timings of the PCC voltage sample: with C_g it is a state;
    // without, it carries the held converter voltage (the queued one with
    // the computation delay, the last applied one without) and the source
    // feedthrough. Both controllers in f64: agreement to 1e-3.
    let s = scenario("sim-imc-ff50");
    for delay in [0, 1] {
        for without_capacitor in [false, true] {
            let setup = LoopSetup {
                computation_delay_periods: Some(delay),
                without_capacitor,
                ..LoopSetup::default()
            };
            let lin = Linearised::new::<f64>(&s, &setup, &Default::default()).unwrap();
            let m = Measurement::<f64>::new(&s, &setup, &MeasureOptions::default()).unwrap();
            for p in m.sweep(&[23.0, 160.0, 1100.0], &|| {}) {
                let p = p.unwrap();
                let e = complex_error(&p.y, &lin.y(s_of_hz(p.f_hz)));
                assert!(
                    e < 1e-3,
                    "delay {delay}, without C_g {without_capacitor}: {:.1} Hz: {e:.2e}",
                    p.f_hz
                );
            }
        }
    }
}
