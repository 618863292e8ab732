//! Tests of the analytic admittance model; `nonlinear` checks `Y_outer`
//! against a numerical linearisation of the nonlinear loops.

use super::*;
use crate::admittance::{s_of_hz, sweep, to_pu};
use crate::analysis::mat2::anti_isotropic_norm;
use crate::analysis::nyquist::log_space;
use crate::analysis::passivity::lambda_min;
use gfm_firmware::{Feedforward, Params, VaDesign, TABLE_I, TABLE_II_5KW};
use nalgebra::DMatrix;
use std::f64::consts::PI;

type M2 = Matrix2<Complex64>;

mod nonlinear;

/// Table I with the given VA design and feedforward. `f_ff` may reach
/// 2 kHz = f_s/2 (the paper's sweep), which the firmware refuses, so it
/// is set after validation: the analytic model is continuous.
fn table_i(va: VaDesign, ff: Feedforward<f64>) -> Design<f64> {
    let mut p = TABLE_I;
    p.va = va;
    let mut d = p.design().unwrap();
    d.feedforward = ff;
    d
}

fn low_pass(f_ff_hz: f64) -> Feedforward<f64> {
    Feedforward::LowPass { f_ff_hz }
}

/// The Fig. scenario grid: SCR 18, C_g = 1.75 pu, R_g = 0.05 X_g
/// (L_g = 282 mH, C_g = 3.5 uF, R_g = 4.44 Ohm at 400 kV, 100 MW).
fn scr18_grid(f_hz: f64) -> GridParams {
    GridParams {
        l_g_h: 0.282,
        r_g_ohm: 4.44,
        c_g_f: 3.5e-6,
        v_ll_rms_v: 400e3,
        f_hz,
        phase_rad: 0.0,
    }
}

/// The grids the outer-loop operating points are solved on: the Fig.
/// scenario's (its 1.75 pu capacitor lifts the PCC to 1.13 pu at
/// P = 0.5, Q = 0.3) and the same SCR-18 branch without capacitor (the
/// paper does not say which grid its admittance figures used).
fn grids() -> [GridParams; 2] {
    let g = scr18_grid(50.0);
    [g, GridParams { c_g_f: 0.0, ..g }]
}

fn rel_diff(a: &M2, b: &M2) -> f64 {
    (a - b).norm() / b.norm()
}

/// eq. (yv) written out as a matrix and inverted.
fn y_v_matrix(d: &Design<f64>, s: Complex64) -> M2 {
    let z = s * d.l_v_h + d.r_v_ohm;
    let x = Complex64::new(d.omega_g_rad_s * d.l_v_h, 0.0);
    mat2::inverse(&Matrix2::new(z, -x, x, z)).unwrap()
}

const FEEDFORWARDS: [Feedforward<f64>; 5] = [
    Feedforward::Off,
    Feedforward::LowPass { f_ff_hz: 5.0 },
    Feedforward::LowPass { f_ff_hz: 50.0 },
    Feedforward::LowPass { f_ff_hz: 1500.0 },
    Feedforward::Unfiltered,
];

#[test]
fn imc_inner_admittance_without_delay_is_the_target_and_the_conventional_is_far_from_it() {
    for ff in FEEDFORWARDS {
        let imc = InnerLoops::new(&table_i(VaDesign::Imc, ff), 0.0).unwrap();
        let conv = InnerLoops::new(&table_i(VaDesign::Conventional, ff), 0.0).unwrap();
        let mut worst_imc: f64 = 0.0;
        let mut worst_conv: f64 = 0.0;
        for f in log_space(1.0, 2000.0, 400) {
            let target = y_v_matrix(imc.design(), s_of_hz(f));
            worst_imc = worst_imc.max(rel_diff(&imc.y(s_of_hz(f)), &target));
            worst_conv = worst_conv.max(rel_diff(&conv.y(s_of_hz(f)), &target));
        }
        assert!(worst_imc < 1e-9, "IMC {ff:?}: {worst_imc}");
        assert!(worst_conv > 0.1, "conventional {ff:?}: {worst_conv}");
    }
}

#[test]
fn inner_admittance_is_the_sum_of_y_o_and_h_iref_g_va() {
    // eq. (y_yo_hiref), with the delay.
    for va in [VaDesign::Conventional, VaDesign::Imc] {
        let m = InnerLoops::new(&table_i(va, low_pass(1500.0)), 375e-6).unwrap();
        for f in log_space(1.0, 2000.0, 50) {
            let b = m.blocks(s_of_hz(f));
            let sum = b.y_o() + b.h_iref() * b.g_va;
            assert!(rel_diff(&sum, &m.y(s_of_hz(f))) < 1e-12);
        }
    }
}

#[test]
fn imc_inner_admittance_does_not_depend_on_the_feedforward_even_with_delay() {
    // With G_ireg G_va = G_ff - I + (G_Lf + G_ireg + G_dec) Y_v, eq. (y)'s
    // N = I - G_del + G_del (G_Lf + G_ireg + G_dec) Y_v: G_ff cancels for
    // any G_del (the IMC "inverts" the feedforward, Section IV-B).
    let reference = InnerLoops::new(&table_i(VaDesign::Imc, Feedforward::Off), 375e-6).unwrap();
    for ff in FEEDFORWARDS {
        let m = InnerLoops::new(&table_i(VaDesign::Imc, ff), 375e-6).unwrap();
        for f in log_space(1.0, 2000.0, 100) {
            assert!(
                rel_diff(&m.y(s_of_hz(f)), &reference.y(s_of_hz(f))) < 1e-10,
                "{ff:?} at {f} Hz"
            );
        }
    }
}

fn lambda_min_pu(m: &impl Admittance, d: &Design<f64>, f_hz: f64) -> f64 {
    lambda_min(&to_pu(&m.y(s_of_hz(f_hz)), d.bases.z_ohm))
}

#[test]
fn table_i_conventional_is_active_at_the_grid_anti_resonance_only_with_the_fast_feedforward() {
    // Fig. lamda_ap12(a): f_gres -+ 50 Hz = 110 Hz and 210 Hz (dq), tau_d = 375 us.
    // Inner loops (eq. y), and with the outer loops at P_r = 0.5, Q_r = 0.3.
    for f in [110.0, 210.0] {
        for (f_ff, negative) in [(1500.0, true), (50.0, false)] {
            let d = table_i(VaDesign::Conventional, low_pass(f_ff));
            let l_in = lambda_min_pu(&InnerLoops::new(&d, 375e-6).unwrap(), &d, f);
            assert_eq!(l_in < 0.0, negative, "f_ff = {f_ff} Hz at {f} Hz: {l_in}");
            let l_out = grids().map(|g| lambda_min_pu(&outer(&d, &g, 0.5, 0.3, 375e-6), &d, f));
            eprintln!(
                "conventional f_ff = {f_ff} Hz, {f} Hz: lambda_min = {l_in:+.5} pu (inner), \
                 {:+.5} / {:+.5} pu (outer, with / without C_g)",
                l_out[0], l_out[1]
            );
            for l in l_out {
                assert_eq!(
                    l < 0.0,
                    negative,
                    "f_ff = {f_ff} Hz at {f} Hz, outer loops: {l}"
                );
            }
        }
    }
}

#[test]
fn table_i_imc_is_passive_from_100_hz_to_1_khz_for_every_feedforward_of_the_sweep() {
    // Figs. sweep_2(b), lamda_ap12(b): 25 f_ff log-spaced over 1-2000 Hz.
    let mut lowest = (f64::INFINITY, 0.0, 0.0);
    for f_ff in log_space(1.0, 2000.0, 25) {
        let d = table_i(VaDesign::Imc, low_pass(f_ff));
        let inner = InnerLoops::new(&d, 375e-6).unwrap();
        let [with_c, without_c] = grids().map(|g| outer(&d, &g, 0.5, 0.3, 375e-6));
        for m in [&inner as &dyn Admittance, &with_c, &without_c] {
            for r in sweep(m, d.bases.z_ohm, 100.0, 1000.0, 400) {
                let (l, f) = (r.lambda_min_pu, r.f_hz);
                assert!(l > 0.0, "f_ff = {f_ff} Hz: lambda_min = {l} pu at {f} Hz");
                if l < lowest.0 {
                    lowest = (l, f, f_ff);
                }
            }
        }
    }
    eprintln!(
        "IMC: lowest lambda_min over 100-1000 Hz = {:+.5} pu at {:.0} Hz (f_ff = {:.1} Hz)",
        lowest.0, lowest.1, lowest.2
    );
    for f in [110.0, 210.0] {
        for f_ff in [1500.0, 50.0] {
            let d = table_i(VaDesign::Imc, low_pass(f_ff));
            let l_in = lambda_min_pu(&InnerLoops::new(&d, 375e-6).unwrap(), &d, f);
            let l_out = grids().map(|g| lambda_min_pu(&outer(&d, &g, 0.5, 0.3, 375e-6), &d, f));
            eprintln!(
                "IMC f_ff = {f_ff} Hz, {f} Hz: lambda_min = {l_in:+.5} pu (inner), \
                 {:+.5} / {:+.5} pu (outer, with / without C_g)",
                l_out[0], l_out[1]
            );
        }
    }
}

fn outer(d: &Design<f64>, grid: &GridParams, p: f64, q: f64, tau: f64) -> OuterLoops {
    OuterLoops::new(d, &OperatingPoint::solve(d, grid, p, q).unwrap(), tau).unwrap()
}

#[test]
fn outer_admittance_with_zero_outer_gains_is_the_inner_admittance() {
    for va in [VaDesign::Conventional, VaDesign::Imc] {
        for tau in [0.0, 375e-6] {
            let mut d = table_i(va, low_pass(1500.0));
            let op = OperatingPoint::solve(&d, &scr18_grid(50.0), 0.5, 0.3).unwrap();
            d.power.k_pp = 0.0;
            d.power.r_a_p = 0.0;
            d.power.k_ip = 0.0;
            d.power.k_iq = 0.0;
            let (o, i) = (
                OuterLoops::new(&d, &op, tau).unwrap(),
                InnerLoops::new(&d, tau).unwrap(),
            );
            for f in log_space(0.01, 2000.0, 100) {
                let err = rel_diff(&o.y(s_of_hz(f)), &i.y(s_of_hz(f)));
                assert!(err < 1e-13, "{va:?} tau {tau} at {f} Hz: {err}");
            }
        }
    }
}

#[test]
fn outer_admittance_joins_the_inner_above_100_hz_as_one_over_f() {
    // Fig. y_ap1 / y_ap2: P_r = 0.5, Q_r = 0.3, 5 Hz outer loops. The
    // outer loops' leading term at high f is the angle loop's
    // proportional-plus-damping path (k_pp + R_a^p)/s, so the relative
    // difference falls (at least) like 1/f: about 11 % at 100 Hz, 2.5 %
    // at 200 Hz, 0.1-0.3 % at 1 kHz for Table I.
    for va in [VaDesign::Conventional, VaDesign::Imc] {
        for f_ff in [50.0, 1500.0] {
            for (k, grid) in grids().iter().enumerate() {
                let d = table_i(va, low_pass(f_ff));
                let o = outer(&d, grid, 0.5, 0.3, 375e-6);
                let i = InnerLoops::new(&d, 375e-6).unwrap();
                let rel = |f: f64| rel_diff(&o.y(s_of_hz(f)), &i.y(s_of_hz(f)));
                let worst_f_times_rel = log_space(100.0, 2000.0, 200)
                    .into_iter()
                    .map(|f| rel(f) * f / 100.0)
                    .fold(0.0, f64::max);
                eprintln!(
                    "{va:?} f_ff {f_ff} grid {k}: |Y_outer - Y_inner|/|Y_inner| = {:.3} at 1 Hz, \
                     {:.4} at 100 Hz, {:.4} at 200 Hz, {:.4} at 1 kHz",
                    rel(1.0),
                    rel(100.0),
                    rel(200.0),
                    rel(1000.0)
                );
                assert!(
                    worst_f_times_rel < 0.12,
                    "{va:?} f_ff {f_ff} grid {k}: {worst_f_times_rel}"
                );
                assert!(
                    rel(1.0) > 0.3,
                    "{va:?} f_ff {f_ff} grid {k}: outer loops invisible at 1 Hz"
                );
            }
        }
    }
}

#[test]
fn outer_admittance_at_low_frequency_is_the_constant_power_admittance() {
    // Both power loops integrate, so at DC S = v conj(i) is held:
    // v_hat conj(i0) + v0 conj(i_hat) = 0  =>  i_hat = -(i0 / conj v0) conj(v_hat),
    // i.e. Y = [[k_r, k_i], [k_i, -k_r]] with k = i0 / conj(v0).
    for va in [VaDesign::Conventional, VaDesign::Imc] {
        for (p, q) in [(0.5, 0.3), (-0.4, 0.1), (0.8, -0.2)] {
            let d = table_i(va, low_pass(50.0));
            let o = outer(&d, &scr18_grid(50.0), p, q, 375e-6);
            let op = o.operating_point();
            let k = op.i_a / op.v_v.conj();
            let c = |x: f64| Complex64::new(x, 0.0);
            let y_cp = Matrix2::new(c(k.re), c(k.im), c(k.im), c(-k.re));
            let err = rel_diff(&o.y(s_of_hz(1e-4)), &y_cp);
            assert!(err < 1e-3, "{va:?} P {p} Q {q}: {err}");
        }
    }
}

#[test]
fn inner_admittance_is_isotropic_the_outer_is_not_and_both_are_real_systems() {
    let d = table_i(VaDesign::Conventional, low_pass(1500.0));
    let i = InnerLoops::new(&d, 375e-6).unwrap();
    let o = outer(&d, &scr18_grid(50.0), 0.5, 0.3, 375e-6);
    for f in [0.5, 3.0, 50.0, 400.0] {
        let s = s_of_hz(f);
        assert!(anti_isotropic_norm(&i.y(s)) < 1e-12 * i.y(s).norm());
        // Y(conj s) = conj Y(s): real-coefficient dq matrices.
        for m in [&i as &dyn Admittance, &o] {
            assert!(rel_diff(&m.y(s.conj()), &m.y(s).map(|z| z.conj())) < 1e-12);
        }
    }
    let s = s_of_hz(3.0);
    assert!(anti_isotropic_norm(&o.y(s)) > 0.05 * o.y(s).norm());
}

#[test]
fn grid_admittance_is_the_capacitor_in_parallel_with_the_branch() {
    let g = scr18_grid(50.0);
    let w = 2.0 * PI * 50.0;
    let c = |x: f64| Complex64::new(x, 0.0);
    for f in [1.0, 110.0, 210.0, 1000.0] {
        let s = s_of_hz(f);
        let y_c = Matrix2::new(s * g.c_g_f, c(-w * g.c_g_f), c(w * g.c_g_f), s * g.c_g_f);
        let z = s * g.l_g_h + g.r_g_ohm;
        let y_l = mat2::inverse(&Matrix2::new(z, c(-w * g.l_g_h), c(w * g.l_g_h), z)).unwrap();
        assert!(rel_diff(&y_grid(&g, s), &(y_c + y_l)) < 1e-14);
    }
    // The anti-resonance (parallel L_g C_g at 160 Hz stationary) shows at
    // 160 -+ 50 Hz in dq as a minimum of |det Y_g|.
    let f_res = 1.0 / (2.0 * PI * (g.l_g_h * g.c_g_f).sqrt());
    assert!((f_res - 160.0).abs() < 1.0, "{f_res}");
}

#[test]
fn operating_point_satisfies_references_network_and_firmware_steady_state() {
    for va in [VaDesign::Conventional, VaDesign::Imc] {
        for f_grid in [50.0, 50.2] {
            let d = table_i(va, low_pass(50.0));
            let g = scr18_grid(f_grid);
            let op = OperatingPoint::solve(&d, &g, 0.5, 0.3).unwrap();
            let w1 = 2.0 * PI * f_grid;
            assert!((op.p_pu - 0.5).abs() < 1e-12 && (op.q_pu - 0.3).abs() < 1e-12);
            assert_eq!(op.omega_1_rad_s, w1);
            // The grid: v0 - v_s = Z_g (i0 - j omega_1 C_g v0).
            let v_s = op.v_source_v.unwrap();
            assert!((v_s.norm() - 400e3 * PEAK_PER_LL_RMS).abs() < 1e-6);
            let i_g = op.i_a - J * w1 * g.c_g_f * op.v_v;
            let kvl = op.v_v - v_s - Complex64::new(g.r_g_ohm, w1 * g.l_g_h) * i_g;
            assert!(kvl.norm() < 1e-9 * v_s.norm(), "{kvl}");
            // The VA with v_r = E + j0: i0 = Y_v(0) (E V_base - v0).
            let i_r = gfm_firmware::y_v(&d, Complex64::new(0.0, 0.0))
                * (op.e_pu * d.bases.v_peak_v - op.v_v);
            assert!((i_r - op.i_a).norm() < 1e-9 * op.i_a.norm());
            // Exporting P: v_r leads the source.
            assert!(v_s.arg() < 0.0);
            // Given in a rotated frame, the same point comes back.
            let rot = Complex64::from_polar(1.0, 0.7);
            let again = OperatingPoint::from_pcc(&d, op.v_v * rot, op.i_a * rot, w1).unwrap();
            assert!((again.v_v - op.v_v).norm() < 1e-9 * op.v_v.norm());
            assert!((again.e_pu - op.e_pu).abs() < 1e-12 && (again.q_pu - op.q_pu).abs() < 1e-12);
        }
    }
}

#[test]
fn operating_points_the_firmware_cannot_hold_linearly_are_refused() {
    let d = table_i(VaDesign::Imc, low_pass(50.0));
    let g = scr18_grid(50.0);
    // Beyond the current limit of 1.2 pu.
    assert!(matches!(
        OperatingPoint::solve(&d, &g, 1.5, 0.3),
        Err(AnalyticError::Saturated {
            signal: "|i_r|",
            ..
        })
    ));
    // Frequency offset beyond the 5 Hz clamp.
    let e = OperatingPoint::solve(&d, &scr18_grid(56.0), 0.5, 0.0).unwrap_err();
    assert!(
        matches!(
            e,
            AnalyticError::Saturated {
                signal: "omega - omega_0",
                ..
            }
        ),
        "{e}"
    );
    // More power than a very weak grid can carry.
    let weak = GridParams {
        l_g_h: 20.0,
        c_g_f: 0.0,
        ..g
    };
    let e = OperatingPoint::solve(&d, &weak, 1.0, 0.0).unwrap_err();
    assert!(
        matches!(
            e,
            AnalyticError::NoSteadyState { .. } | AnalyticError::Saturated { .. }
        ),
        "{e}"
    );
    assert!(matches!(
        OperatingPoint::solve(&d, &g, f64::NAN, 0.0),
        Err(AnalyticError::InvalidInput { name: "p_r_pu", .. })
    ));
    assert!(matches!(
        InnerLoops::new(&d, -1e-6),
        Err(AnalyticError::InvalidDelay { .. })
    ));
    assert!(y_inner(&d, f64::NAN, s_of_hz(10.0))[(0, 0)].re.is_nan());
}

#[test]
fn ten_thousand_point_sweep_takes_milliseconds() {
    let d = table_i(VaDesign::Imc, low_pass(1500.0));
    let o = outer(&d, &scr18_grid(50.0), 0.5, 0.3, 375e-6);
    let i = InnerLoops::new(&d, 375e-6).unwrap();
    for (what, m) in [("inner", &i as &dyn Admittance), ("outer", &o)] {
        let t0 = std::time::Instant::now();
        let rows = sweep(m, d.bases.z_ohm, 0.1, 2000.0, 10_000);
        let dt = t0.elapsed();
        eprintln!("10 000-point analytic {what} sweep: {dt:?}");
        assert_eq!(rows.len(), 10_000);
        assert!(rows.iter().all(|r| r.lambda_min_pu.is_finite()));
        assert!(dt.as_secs_f64() < 2.0, "{dt:?}");
    }
}

#[test]
fn delay_sweep_shows_the_delay_costing_the_imc_its_exact_emulation() {
    // Sec. III-A: "Digital delays also contribute to the loss of
    // admittance emulation accuracy". With the IMC VA the error
    // |Y_inner - Y_v| / |Y_v| is nil without delay and grows with it, over
    // the paper's range 0 ... 1.5 T_s (375 us). (Beyond omega tau = pi the
    // error of a pure delay, 2 sin(omega tau / 2), falls again: at 1 kHz
    // that is 2 T_s, so the sweep stops at 1.5 T_s.)
    let d = table_i(VaDesign::Imc, low_pass(1500.0));
    let ts = d.ts_s;
    let taus: Vec<f64> = (0..=3).map(|k| f64::from(k) * 0.5 * ts).collect();
    let f = [100.0, 300.0, 1000.0];
    let sweeps = delay_sweep(&d, None, &taus, &f).unwrap();
    for (k, &f_hz) in f.iter().enumerate() {
        let y_v = to_pu(
            &crate::analysis::mat2::complex_vector_to_dq(
                gfm_firmware::y_v(&d, s_of_hz(f_hz)),
                gfm_firmware::y_v(&d, s_of_hz(f_hz).conj()),
            ),
            d.bases.z_ohm,
        );
        let errs: Vec<f64> = sweeps
            .iter()
            .map(|(_, rows)| rel_diff(&rows[k].y_pu, &y_v))
            .collect();
        assert!(errs[0] < 1e-9, "{f_hz} Hz without delay: {}", errs[0]);
        for w in errs.windows(2) {
            assert!(
                w[1] > w[0],
                "{f_hz} Hz: error does not grow with the delay: {errs:?}"
            );
        }
    }
}
