//! The unbalanced source: per-phase voltages, their sequences, faults.

use super::*;

/// The three source phase voltages written out per phase,
/// `v_x = a_x cos(omega t + phase + angle_x)`, less their mean (a
/// three-wire network has no zero sequence), then alpha-beta by the
/// textbook formula: independent of the plant's sequence split.
fn abc_source(
    grid: &GridParams,
    v_peak_abc: [f64; 3],
    angle_abc: [f64; 3],
) -> impl Fn(f64) -> Vector2<f64> {
    let (w, ph) = (TAU * grid.f_hz, grid.phase_rad);
    move |t| {
        let v: [f64; 3] =
            core::array::from_fn(|x| v_peak_abc[x] * (w * t + ph + angle_abc[x]).cos());
        let mean = (v[0] + v[1] + v[2]) / 3.0;
        let (a, b, c) = (v[0] - mean, v[1] - mean, v[2] - mean);
        Vector2::new(a, (b - c) / 3f64.sqrt())
    }
}

/// The two faults of the ride-through suite, per unit of the peak
/// phase voltage: phase a to ground, and b to c.
fn faults(v_peak: f64) -> [([f64; 3], [f64; 3]); 2] {
    let balanced = [0.0, -TAU / 3.0, TAU / 3.0];
    [
        ([0.0, v_peak, v_peak], balanced),
        ([v_peak, 0.5 * v_peak, 0.5 * v_peak], [0.0, PI, PI]),
    ]
}

#[test]
fn unbalanced_source_voltages_are_the_phase_cosines_without_zero_sequence() {
    let grid = table_i_grid(TABLE_I_C_G_F);
    let v_peak = PEAK_PER_LL_RMS * grid.v_ll_rms_v;
    for (amp, ang) in faults(v_peak) {
        let mut plant = Plant::new(table_i_filter(), grid, TABLE_I_TS_S).unwrap();
        plant.set_source_phases(amp, ang).unwrap();
        let want = abc_source(&grid, amp, ang);
        for k in 0..200 {
            let got = plant.true_state().v_g_abc_v;
            let w = abc(want(k as f64 * TABLE_I_TS_S));
            for x in 0..3 {
                assert!(
                    (got[x] - w[x]).abs() < 1e-9 * v_peak,
                    "k {k} phase {x}: {got:?} vs {w:?}"
                );
            }
            plant.step([0.0; 3]);
        }
        // A balanced amplitude ends the fault.
        plant.set_source_amplitude(grid.v_ll_rms_v).unwrap();
        assert!(plant.source_is_balanced());
    }
}

#[test]
fn unbalanced_source_phase_jump_and_frequency_step_move_all_three_phases() {
    let grid = table_i_grid(TABLE_I_C_G_F);
    let v_peak = PEAK_PER_LL_RMS * grid.v_ll_rms_v;
    let (amp, ang) = faults(v_peak)[1];
    let mut plant = Plant::new(table_i_filter(), grid, TABLE_I_TS_S).unwrap();
    plant.set_source_phases(amp, ang).unwrap();
    plant.jump_source_phase(0.7).unwrap();
    plant.set_source_frequency(51.0).unwrap();
    let (t0, th0) = (plant.time_s(), plant.source_angle_rad());
    for _ in 0..100 {
        plant.step([0.0; 3]);
    }
    let theta = th0 + TAU * 51.0 * (plant.time_s() - t0);
    let shifted = GridParams {
        f_hz: 51.0,
        phase_rad: theta - TAU * 51.0 * plant.time_s(),
        ..grid
    };
    let want = abc(abc_source(&shifted, amp, ang)(plant.time_s()));
    let got = plant.true_state().v_g_abc_v;
    for x in 0..3 {
        assert!(
            (got[x] - want[x]).abs() < 1e-9 * v_peak,
            "{got:?} vs {want:?}"
        );
    }
}

#[test]
fn unbalanced_exact_step_matches_fine_rk4() {
    for c_g_f in [TABLE_I_C_G_F, 0.0] {
        let (filter, grid) = (table_i_filter(), table_i_grid(c_g_f));
        let v_peak = PEAK_PER_LL_RMS * grid.v_ll_rms_v;
        for (amp, ang) in faults(v_peak) {
            let n = 800;
            let mut plant = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
            plant.set_source_phases(amp, ang).unwrap();
            let e = arbitrary_e(v_peak);
            let mut got = vec![network(&plant)];
            for k in 0..n {
                plant.step(abc(e(k as f64 * TABLE_I_TS_S)));
                got.push(network(&plant));
            }
            let model = continuous_model(&filter, &grid).unwrap();
            let want = rk4(
                &model,
                NetworkState::zeros(),
                TABLE_I_TS_S,
                n,
                32,
                |k, _| e(k as f64 * TABLE_I_TS_S),
                abc_source(&grid, amp, ang),
            );
            let err = relative_errors(&got, &want);
            assert!(
                err.iter().all(|&e| e < 1e-6),
                "C_g {c_g_f}: relative errors {err:?}"
            );
        }
    }
}

#[test]
fn unbalanced_steady_state_is_the_per_phase_phasor_solution() {
    // Per phase, with the zero sequence removed from the source, the
    // network is one single-phase circuit: the PCC voltage is the
    // nodal solution V = (E/Z_f + V_s/Z_g) / (1/Z_f + 1/Z_g + j w C_g).
    for (filter, grid) in [
        (table_i_filter(), table_i_grid(TABLE_I_C_G_F)),
        (lab_filter(), lab_grid()),
    ] {
        let w = TAU * grid.f_hz;
        let v_peak = PEAK_PER_LL_RMS * grid.v_ll_rms_v;
        let z_f = Complex64::new(filter.r_f_ohm, w * filter.l_f_h);
        let z_g = Complex64::new(grid.r_g_ohm, w * grid.l_g_h);
        let y_c = Complex64::new(0.0, w * grid.c_g_f);
        for (amp, ang) in faults(v_peak) {
            let mut plant = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
            for _ in 0..37 {
                plant.step([0.0; 3]);
            }
            plant.set_source_phases(amp, ang).unwrap();
            let e_ab = Complex64::from_polar(1.02 * v_peak, grid.phase_rad + 0.2);
            plant.set_steady_state(e_ab).unwrap();
            let t = plant.time_s();
            let v_s: [Complex64; 3] =
                core::array::from_fn(|x| Complex64::from_polar(amp[x], grid.phase_rad + ang[x]));
            let v0 = (v_s[0] + v_s[1] + v_s[2]) / 3.0;
            let got = plant.true_state().v_abc_v;
            for x in 0..3 {
                let e_x = e_ab * Complex64::from_polar(1.0, -TAU * x as f64 / 3.0);
                let v = (e_x / z_f + (v_s[x] - v0) / z_g) / (1.0 / z_f + 1.0 / z_g + y_c);
                let want = (v * Complex64::from_polar(1.0, w * t)).re;
                assert!(
                    (got[x] - want).abs() < 1e-9 * v_peak,
                    "phase {x}: {got:?}, want {want}"
                );
            }
        }
    }
}

#[test]
fn unbalanced_source_is_refused_with_a_negative_or_non_finite_value() {
    let mut plant = Plant::new(table_i_filter(), table_i_grid(0.0), TABLE_I_TS_S).unwrap();
    assert!(plant.set_source_phases([1.0, -1.0, 1.0], [0.0; 3]).is_err());
    assert!(plant
        .set_source_phases([1.0, 1.0, 1.0], [0.0, f64::NAN, 0.0])
        .is_err());
    assert!(plant.source_is_balanced());
}
