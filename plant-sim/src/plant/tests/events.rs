use super::*;
#[test]
fn phase_jump_keeps_amplitude_and_currents() {
    let (filter, grid) = (lab_filter(), lab_grid());
    let mut plant = Plant::new(filter, grid, LAB_TS_S).unwrap();
    plant
        .set_steady_state(plant.source_phasor_ab() * Complex64::from_polar(1.05, 0.05))
        .unwrap();
    for _ in 0..100 {
        plant.step([0.0; 3]);
    }
    let before = plant.true_state();
    let theta_0 = plant.source_angle_rad();
    plant.jump_source_phase(0.5).unwrap();
    let after = plant.true_state();
    let (vb, va) = (clarke(before.v_g_abc_v), clarke(after.v_g_abc_v));
    assert!((va.norm() - vb.norm()).abs() < 1e-12 * vb.norm());
    assert!((wrap_angle(plant.source_angle_rad() - theta_0 - 0.5)).abs() < 1e-12);
    assert_eq!(before.i_abc_a, after.i_abc_a);
    assert_eq!(before.i_g_abc_a, after.i_g_abc_a);
    assert_eq!(before.v_abc_v, after.v_abc_v);
    // The oscillator keeps amplitude and frequency afterwards.
    let n = 100_000;
    for _ in 0..n {
        plant.step([0.0; 3]);
    }
    let v = clarke(plant.true_state().v_g_abc_v);
    assert!((v.norm() - vb.norm()).abs() < 1e-10 * vb.norm());
    let expected = theta_0 + 0.5 + TAU * grid.f_hz * n as f64 * LAB_TS_S;
    assert!(wrap_angle(plant.source_angle_rad() - expected).abs() < 1e-9);
    // grid().phase_rad still describes the source.
    let g = plant.grid();
    assert!(
        wrap_angle(TAU * g.f_hz * plant.time_s() + g.phase_rad - plant.source_angle_rad()).abs()
            < 1e-9
    );
}

#[test]
fn currents_decay_without_sources() {
    // Passivity: with e = 0 and the source off the stored energy
    // (1/2) L_f i_f^2 + (1/2) C_g v^2 + (1/2) L_g i_g^2 never grows and dies out.
    for (filter, grid, ts) in [
        (table_i_filter(), table_i_grid(TABLE_I_C_G_F), TABLE_I_TS_S),
        (table_i_filter(), table_i_grid(0.0), TABLE_I_TS_S),
        (lab_filter(), lab_grid(), LAB_TS_S),
    ] {
        let mut plant = Plant::new(filter, grid, ts).unwrap();
        plant
            .set_steady_state(plant.source_phasor_ab() * Complex64::from_polar(1.2, 0.3))
            .unwrap();
        plant.set_source_amplitude(0.0).unwrap();
        let w0 = energy_norm(&network(&plant), &filter, &grid);
        let mut w_prev = w0;
        for _ in 0..(3.0 / ts) as usize {
            plant.step([0.0; 3]);
            let w = energy_norm(&network(&plant), &filter, &grid);
            assert!(w <= w_prev * (1.0 + 1e-12), "energy grew: {w} > {w_prev}");
            w_prev = w;
        }
        assert!(w_prev < 1e-6 * w0, "energy did not decay: {w_prev} of {w0}");
    }
}

#[test]
fn frequency_ramp_is_phase_continuous_and_matches_a_chirp_source() {
    let (filter, grid, ts) = (table_i_filter(), table_i_grid(TABLE_I_C_G_F), TABLE_I_TS_S);
    let mut plant = Plant::new(filter, grid, ts).unwrap();
    let e = arbitrary_e(PEAK_PER_LL_RMS * grid.v_ll_rms_v);
    let (rocof, n_ramp, n) = (-2.5, 600, 800);
    let mut got = vec![network(&plant)];
    for k in 0..n {
        if k == 100 {
            plant
                .start_frequency_ramp(rocof, n_ramp as f64 * ts)
                .unwrap();
        }
        plant.step(abc(e(k as f64 * ts)));
        got.push(network(&plant));
    }
    assert!(plant.ramp.is_none());
    let f_end = grid.f_hz + rocof * n_ramp as f64 * ts;
    assert!((plant.grid().f_hz - f_end).abs() < 1e-12);
    // theta(t) of the chirp: 50 Hz until t_1, then f_0 + rocof (t - t_1) until t_2.
    let (t1, t2) = (100.0 * ts, (100 + n_ramp) as f64 * ts);
    let theta = move |t: f64| {
        let (tr, ta) = (t.clamp(t1, t2) - t1, (t - t2).max(0.0));
        grid.phase_rad
            + TAU * (grid.f_hz * t.min(t1) + grid.f_hz * tr + 0.5 * rocof * tr * tr + f_end * ta)
    };
    let expected_angle = theta(n as f64 * ts);
    assert!(wrap_angle(plant.source_angle_rad() - expected_angle).abs() < 1e-9);
    let g = plant.grid();
    assert!(wrap_angle(TAU * g.f_hz * plant.time_s() + g.phase_rad - expected_angle).abs() < 1e-9);
    let v_peak = PEAK_PER_LL_RMS * grid.v_ll_rms_v;
    let model = continuous_model(&filter, &grid).unwrap();
    let want = rk4(
        &model,
        NetworkState::zeros(),
        ts,
        n,
        32,
        |k, _| e(k as f64 * ts),
        |t| Vector2::new(v_peak * theta(t).cos(), v_peak * theta(t).sin()),
    );
    let err = relative_errors(&got, &want);
    assert!(err.iter().all(|&e| e < 1e-6), "relative errors {err:?}");
}

#[test]
fn frequency_change_is_phase_continuous() {
    let mut plant = Plant::new(lab_filter(), lab_grid(), LAB_TS_S).unwrap();
    for _ in 0..333 {
        plant.step([10.0, -5.0, -5.0]);
    }
    let theta = plant.source_angle_rad();
    let before = plant.true_state();
    plant.set_source_frequency(49.5).unwrap();
    assert_eq!(plant.source_angle_rad(), theta);
    assert_eq!(plant.true_state(), before);
    plant.step([10.0, -5.0, -5.0]);
    let advance = wrap_angle(plant.source_angle_rad() - theta);
    assert!((advance - TAU * 49.5 * LAB_TS_S).abs() < 1e-12);
    // The new coefficients equal those of a plant built at 49.5 Hz.
    let fresh = Plant::new(
        lab_filter(),
        GridParams {
            f_hz: 49.5,
            ..lab_grid()
        },
        LAB_TS_S,
    )
    .unwrap();
    assert!((plant.coeffs.m - fresh.coeffs.m).abs().max() < 1e-15);
}

#[test]
fn impedance_change_keeps_inductor_currents_and_pcc_voltage() {
    let filter = table_i_filter();
    let mut plant = Plant::new(filter, table_i_grid(TABLE_I_C_G_F), TABLE_I_TS_S).unwrap();
    let e = arbitrary_e(PEAK_PER_LL_RMS * 400e3);
    let mut k = 0;
    let mut run = |p: &mut Plant, n: usize| {
        for _ in 0..n {
            p.step(abc(e(k as f64 * TABLE_I_TS_S)));
            k += 1;
        }
    };
    run(&mut plant, 77);

    // Capacitor stays: the whole state is kept.
    let x = network(&plant);
    plant.set_grid_impedance(0.2, 3.0, 5e-6).unwrap();
    assert_eq!(network(&plant), x);
    let fresh = Plant::new(
        filter,
        GridParams {
            l_g_h: 0.2,
            r_g_ohm: 3.0,
            c_g_f: 5e-6,
            ..table_i_grid(0.0)
        },
        TABLE_I_TS_S,
    )
    .unwrap();
    assert_eq!(plant.coeffs.m, fresh.coeffs.m);
    run(&mut plant, 50);

    // Capacitor removed: flux linkage L_f i_f + L_g i_g is conserved.
    let x = network(&plant);
    plant.set_grid_impedance(0.3, 4.0, 0.0).unwrap();
    let y = network(&plant);
    for ax in 0..2 {
        let flux = filter.l_f_h * x[IDX_I_F + ax] + 0.3 * x[IDX_I_G + ax];
        assert!((flux - (filter.l_f_h + 0.3) * y[IDX_I_F + ax]).abs() < 1e-12 * flux.abs());
        assert_eq!(y[IDX_I_G + ax], y[IDX_I_F + ax]);
        assert_eq!(y[IDX_V + ax], 0.0);
    }
    run(&mut plant, 50);
    let y = network(&plant);
    assert_eq!(y.fixed_rows::<2>(IDX_I_F), y.fixed_rows::<2>(IDX_I_G));

    // Capacitor added: precharged to the PCC voltage just before.
    let before = plant.true_state();
    plant.set_grid_impedance(0.282, 4.44, 3.5e-6).unwrap();
    let after = plant.true_state();
    for p in 0..3 {
        assert!((after.v_abc_v[p] - before.v_abc_v[p]).abs() < 1e-9 * 4e5);
    }
    assert_eq!(after.i_abc_a, before.i_abc_a);
    assert_eq!(after.i_g_abc_a, before.i_g_abc_a);
}

#[test]
fn source_amplitude_change_keeps_angle_and_scales_voltage() {
    let mut plant = Plant::new(lab_filter(), lab_grid(), LAB_TS_S).unwrap();
    for _ in 0..10 {
        plant.step([0.0; 3]);
    }
    let theta = plant.source_angle_rad();
    plant.set_source_amplitude(0.0).unwrap();
    assert_eq!(plant.true_state().v_g_abc_v, [0.0; 3]);
    for _ in 0..10 {
        plant.step([0.0; 3]);
    }
    plant.set_source_amplitude(90.0).unwrap();
    let v = clarke(plant.true_state().v_g_abc_v);
    assert!((v.norm() - 90.0 * PEAK_PER_LL_RMS).abs() < 1e-12);
    let advance = wrap_angle(plant.source_angle_rad() - theta);
    assert!((advance - TAU * 50.0 * 10.0 * LAB_TS_S).abs() < 1e-12);
    let fresh = Plant::new(
        lab_filter(),
        GridParams {
            v_ll_rms_v: 90.0,
            ..lab_grid()
        },
        LAB_TS_S,
    )
    .unwrap();
    assert!((plant.coeffs.m - fresh.coeffs.m).abs().max() < 1e-15);
}

#[test]
fn sensor_errors_reach_measurements_only() {
    let s = SensorModel {
        gain_i: [1.01, 0.99, 1.0],
        gain_v: [1.0, 1.02, 0.97],
        offset_i_a: [0.1, 0.0, -0.2],
        offset_v_v: [0.5, -0.5, 0.0],
        ..SensorModel::default()
    };
    let mut ideal = Plant::new(lab_filter(), lab_grid(), LAB_TS_S).unwrap();
    let mut plant = ideal.clone();
    plant.set_sensor_model(s).unwrap();
    for _ in 0..500 {
        ideal.step([60.0, -10.0, -50.0]);
        plant.step([60.0, -10.0, -50.0]);
    }
    let truth = plant.true_state();
    assert_eq!(truth, ideal.measure());
    let m = plant.measure();
    for p in 0..3 {
        assert_eq!(
            m.i_abc_a[p],
            s.gain_i[p] * truth.i_abc_a[p] + s.offset_i_a[p]
        );
        assert_eq!(
            m.v_abc_v[p],
            s.gain_v[p] * truth.v_abc_v[p] + s.offset_v_v[p]
        );
    }
    assert_eq!(m.i_g_abc_a, truth.i_g_abc_a);
    assert_eq!(m.v_g_abc_v, truth.v_g_abc_v);
}

#[test]
fn seeded_noise_is_reproducible_and_has_the_set_deviation() {
    let s = SensorModel {
        noise_i_a: 0.05,
        noise_v_v: 0.3,
        seed: 42,
        ..SensorModel::default()
    };
    let mut a = Plant::new(lab_filter(), lab_grid(), LAB_TS_S).unwrap();
    let mut b = a.clone();
    let mut c = a.clone();
    a.set_sensor_model(s).unwrap();
    b.set_sensor_model(s).unwrap();
    c.set_sensor_model(SensorModel { seed: 43, ..s }).unwrap();
    let truth = a.true_state();
    let n = 20_000;
    let (mut sum_i2, mut sum_v2) = (0.0, 0.0);
    for _ in 0..n {
        let (ma, mb) = (a.measure(), b.measure());
        assert_eq!(ma, mb);
        assert_ne!(ma, c.measure());
        sum_i2 += (ma.i_abc_a[1] - truth.i_abc_a[1]).powi(2);
        sum_v2 += (ma.v_abc_v[2] - truth.v_abc_v[2]).powi(2);
    }
    assert_eq!(a.true_state(), truth);
    let (std_i, std_v) = ((sum_i2 / n as f64).sqrt(), (sum_v2 / n as f64).sqrt());
    // 3 % is about six standard errors of a 20 000-sample estimate.
    assert!((std_i / 0.05 - 1.0).abs() < 0.03, "{std_i}");
    assert!((std_v / 0.3 - 1.0).abs() < 0.03, "{std_v}");
}

#[test]
fn invalid_parameters_are_named_in_the_error() {
    let (f, g, ts) = (lab_filter(), lab_grid(), LAB_TS_S);
    let cases: [(Result<Plant, PlantError>, PlantError); 9] = [
        (
            Plant::new(FilterParams { l_f_h: 0.0, ..f }, g, ts),
            PlantError::NonPositiveInductance {
                name: "l_f_h",
                value_h: 0.0,
            },
        ),
        (
            Plant::new(FilterParams { r_f_ohm: -1.0, ..f }, g, ts),
            PlantError::NegativeResistance {
                name: "r_f_ohm",
                value_ohm: -1.0,
            },
        ),
        (
            Plant::new(f, GridParams { l_g_h: -1e-3, ..g }, ts),
            PlantError::NonPositiveInductance {
                name: "l_g_h",
                value_h: -1e-3,
            },
        ),
        (
            Plant::new(f, GridParams { r_g_ohm: -0.1, ..g }, ts),
            PlantError::NegativeResistance {
                name: "r_g_ohm",
                value_ohm: -0.1,
            },
        ),
        (
            Plant::new(f, GridParams { c_g_f: -1e-6, ..g }, ts),
            PlantError::NegativeCapacitance {
                name: "c_g_f",
                value_f: -1e-6,
            },
        ),
        (
            Plant::new(f, GridParams { f_hz: 0.0, ..g }, ts),
            PlantError::NonPositiveFrequency {
                name: "f_hz",
                f_hz: 0.0,
            },
        ),
        (
            Plant::new(
                f,
                GridParams {
                    v_ll_rms_v: -1.0,
                    ..g
                },
                ts,
            ),
            PlantError::NegativeAmplitude { v_ll_rms_v: -1.0 },
        ),
        (
            Plant::new(f, g, 0.0),
            PlantError::NonPositiveSamplePeriod { ts_s: 0.0 },
        ),
        (
            Plant::new(f, g, f64::INFINITY),
            PlantError::NonFinite {
                name: "ts_s",
                value: f64::INFINITY,
            },
        ),
    ];
    for (got, want) in cases {
        assert_eq!(got.unwrap_err(), want);
    }
    let nan = Plant::new(
        FilterParams {
            l_f_h: f64::NAN,
            ..f
        },
        g,
        ts,
    )
    .unwrap_err();
    assert!(matches!(nan, PlantError::NonFinite { name: "l_f_h", .. }));
    assert!(nan.to_string().contains("l_f_h"));

    let mut p = Plant::new(f, g, ts).unwrap();
    assert!(matches!(
        p.set_grid_impedance(0.0, 0.1, 0.0),
        Err(PlantError::NonPositiveInductance { name: "l_g_h", .. })
    ));
    assert!(matches!(
        p.start_frequency_ramp(-10.0, 6.0),
        Err(PlantError::NonPositiveFrequency { .. })
    ));
    assert!(matches!(
        p.start_frequency_ramp(1.0, -1.0),
        Err(PlantError::NegativeDuration { .. })
    ));
    assert!(matches!(
        p.set_sensor_model(SensorModel {
            noise_v_v: -1.0,
            ..SensorModel::default()
        }),
        Err(PlantError::NegativeNoise {
            name: "noise_v_v",
            ..
        })
    ));
    assert!(matches!(
        p.jump_source_phase(f64::NAN),
        Err(PlantError::NonFinite {
            name: "delta_rad",
            ..
        })
    ));
    // A rejected event leaves the plant untouched.
    assert_eq!(
        p.grid(),
        &GridParams {
            phase_rad: wrap_angle(g.phase_rad),
            ..g
        }
    );
}

#[test]
fn lossless_resonance_at_the_source_frequency_has_no_steady_state() {
    // Undamped L_f-C_g-L_g network tuned to 50 Hz seen from both sources.
    let filter = FilterParams {
        l_f_h: 0.1,
        r_f_ohm: 0.0,
    };
    let l_g = 0.1;
    let l_par = filter.l_f_h * l_g / (filter.l_f_h + l_g);
    let c = 1.0 / ((TAU * 50.0).powi(2) * l_par);
    let grid = GridParams {
        l_g_h: l_g,
        r_g_ohm: 0.0,
        c_g_f: c,
        ..lab_grid()
    };
    let mut plant = Plant::new(filter, grid, LAB_TS_S).unwrap();
    match plant.set_steady_state(Complex64::new(50.0, 0.0)) {
        Err(PlantError::NoSteadyState { .. }) => {}
        // Rounding may leave a tiny pivot: then the response is enormous.
        Ok(()) => assert!(network(&plant).amax() > 1e9),
        Err(e) => panic!("unexpected {e}"),
    }
}

#[test]
fn source_perturbation_is_exact_for_the_continuous_sinusoids() {
    // A dq-frame 110 Hz perturbation of the source (the pair 50 +- 110 Hz
    // in alpha-beta) plus a third component, against fine RK4 of the
    // continuous network driven by the continuous sinusoids; with and
    // without the PCC capacitor, and across an impedance change.
    for c_g_f in [TABLE_I_C_G_F, 0.0] {
        let (filter, grid) = (table_i_filter(), table_i_grid(c_g_f));
        let ts = TABLE_I_TS_S;
        let mut plant = Plant::new(filter, grid, ts).unwrap();
        let e = arbitrary_e(PEAK_PER_LL_RMS * grid.v_ll_rms_v);
        for k in 0..40 {
            plant.step(abc(e(k as f64 * ts)));
        }
        let t0 = plant.time_s();
        let comps = [
            RotatingComponent {
                omega_rad_s: TAU * (50.0 + 110.0),
                phasor_ab_v: Complex64::from_polar(3e3, 0.3),
            },
            RotatingComponent {
                omega_rad_s: TAU * (50.0 - 110.0),
                phasor_ab_v: Complex64::from_polar(3e3, 0.3),
            },
            RotatingComponent {
                omega_rad_s: -TAU * 700.0,
                phasor_ab_v: Complex64::from_polar(1e3, -1.0),
            },
        ];
        plant.set_source_perturbation(&comps).unwrap();
        let x0 = network(&plant);
        let v_p = |t: f64| {
            let z: Complex64 = comps
                .iter()
                .map(|c| c.phasor_ab_v * Complex64::from_polar(1.0, c.omega_rad_s * (t - t0)))
                .sum();
            ab(z)
        };
        let m = plant.true_state();
        assert!((clarke(m.v_g_abc_v) - source_of(&grid)(t0) - v_p(t0)).norm() < 1e-6);
        let n = 400;
        let mut got = vec![x0];
        for k in 0..n {
            plant.step(abc(e(t0 + k as f64 * ts)));
            got.push(network(&plant));
        }
        let src = source_of(&grid);
        let want = rk4(
            plant.model(),
            x0,
            ts,
            n,
            32,
            |k, _| e(t0 + k as f64 * ts),
            |t| src(t0 + t) + v_p(t0 + t),
        );
        let err = relative_errors(&got, &want);
        assert!(err[0] < 1e-6 && err[2] < 1e-6, "C_g = {c_g_f}: {err:?}");
        if c_g_f > 0.0 {
            assert!(err[1] < 1e-6, "{err:?}");
        }
        // Kept across an impedance change (the same network here).
        plant
            .set_grid_impedance(grid.l_g_h, grid.r_g_ohm, c_g_f)
            .unwrap();
        assert!(plant.has_source_perturbation());
        let before = plant.source_perturbation_ab_v();
        plant.clear_source_perturbation();
        assert_eq!(plant.source_perturbation_ab_v(), Vector2::zeros());
        assert!(before.norm() > 0.0);
    }
}

#[test]
fn network_state_round_trips_and_leaves_the_step_unchanged() {
    let (filter, grid) = (table_i_filter(), table_i_grid(TABLE_I_C_G_F));
    let mut a = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
    let e = arbitrary_e(PEAK_PER_LL_RMS * grid.v_ll_rms_v);
    for k in 0..50 {
        a.step(abc(e(k as f64 * TABLE_I_TS_S)));
    }
    let mut b = Plant::new(filter, grid, TABLE_I_TS_S).unwrap();
    for _ in 0..50 {
        b.step([0.0; 3]);
    }
    b.set_network_state(&a.network_state());
    assert_eq!(
        a.held_converter_voltage_ab(),
        clarke(abc(e(49.0 * TABLE_I_TS_S)))
    );
    a.step(abc(e(0.0)));
    b.step(abc(e(0.0)));
    assert_eq!(a.network_state(), b.network_state());
}

#[test]
fn time_counts_control_periods() {
    let mut plant = Plant::new(lab_filter(), lab_grid(), LAB_TS_S).unwrap();
    for _ in 0..50_000 {
        plant.step([0.0; 3]);
    }
    assert_eq!(plant.time_s(), 50_000.0 * LAB_TS_S);
    assert_eq!(plant.ts_s(), LAB_TS_S);
}

#[test]
fn clarke_round_trips_and_drops_the_zero_sequence() {
    let abc_in = [3.0, -1.0, -2.0];
    let back = inverse_clarke(clarke(abc_in));
    assert!(back.iter().zip(abc_in).all(|(x, y)| (x - y).abs() < 1e-15));
    let with_zero = clarke([3.0 + 7.0, -1.0 + 7.0, -2.0 + 7.0]);
    assert!((with_zero - clarke(abc_in)).norm() < 1e-14);
    // Amplitude invariance: a balanced set of peak 1 maps to |alpha-beta| = 1.
    let th = 0.7f64;
    let bal = [th.cos(), (th - TAU / 3.0).cos(), (th + TAU / 3.0).cos()];
    let v = clarke(bal);
    assert!((v[0] - th.cos()).abs() < 1e-15 && (v[1] - th.sin()).abs() < 1e-15);
}

#[test]
fn expm_matches_closed_forms_and_nalgebra() {
    // Rotation generator, with and without scaling and squaring.
    for angle in [0.3, 40.0] {
        let j = SMatrix::<f64, 2, 2>::new(0.0, -angle, angle, 0.0);
        let got = expm(&j).unwrap();
        assert!((got - rotation(angle)).abs().max() < 1e-13 * angle.max(1.0));
    }
    // Nilpotent: e^N = I + N + N^2/2.
    let n = SMatrix::<f64, 3, 3>::new(0.0, 2.0, -1.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0);
    let want = SMatrix::<f64, 3, 3>::identity() + n + n * n * 0.5;
    assert!((expm(&n).unwrap() - want).abs().max() < 1e-14);
    // Stiff diagonal.
    let d = SMatrix::<f64, 2, 2>::new(-50.0, 0.0, 0.0, 3.0);
    let ed = expm(&d).unwrap();
    assert!((ed[(0, 0)] / (-50f64).exp() - 1.0).abs() < 1e-12);
    assert!((ed[(1, 1)] / 3f64.exp() - 1.0).abs() < 1e-13);
    // The augmented network matrix of Table I against nalgebra's expm.
    let model = continuous_model(&table_i_filter(), &table_i_grid(TABLE_I_C_G_F)).unwrap();
    let mut f = SMatrix::<f64, N_Z, N_Z>::zeros();
    f.fixed_view_mut::<N_STATES, N_STATES>(0, 0)
        .copy_from(&(model.a * TABLE_I_TS_S));
    f.fixed_view_mut::<N_STATES, 2>(0, N_STATES)
        .copy_from(&(model.b_e * TABLE_I_TS_S));
    // Normwise: entries far below the norm (Gamma ~ 3e-4 next to Phi ~ 70)
    // carry the absolute, not the relative, rounding error.
    let (mine, theirs) = (expm(&f).unwrap(), f.exp());
    let err = (mine - theirs).abs().max();
    assert!(err <= 1e-14 * theirs.abs().max(), "{err}");
    assert!(expm(&SMatrix::<f64, 2, 2>::new(f64::NAN, 0.0, 0.0, 0.0)).is_none());
}
