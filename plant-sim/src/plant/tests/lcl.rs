//! The LCL filter: its model against Kirchhoff's laws and a fine RK4, its
//! steady state, closure and open-circuit voltage against the state-space
//! model, its reconfiguration and its refused parameters, each without and
//! with the grid's PCC capacitor `C_g`.

use super::*;

/// Table I's converter-side filter with an LCL of 0.05 pu capacitance and
/// 0.05 pu grid-side inductance (Z_base = 1600 ohm), damped.
fn table_i_lcl(r_d_ohm: f64) -> LclParams {
    LclParams {
        c_f_f: 0.05 / (TAU * 50.0 * 1600.0),
        r_d_ohm,
        l_fg_h: 0.05 * 1600.0 / (TAU * 50.0),
        r_fg_ohm: 0.005 * 1600.0,
    }
}

fn lcl_plant(r_d_ohm: f64, c_g_f: f64) -> Plant {
    Plant::with_topology(
        table_i_filter(),
        Topology::Lcl(table_i_lcl(r_d_ohm)),
        table_i_grid(c_g_f),
        TABLE_I_TS_S,
    )
    .unwrap()
}

/// Some state, every slot non-zero.
fn some_state() -> NetworkState {
    NetworkState::from_column_slice(&[
        310.0, -95.0, 3.1e5, 1.2e5, 280.0, -60.0, 3.0e5, 1.4e5, 290.0, -70.0,
    ])
}

#[test]
fn lcl_continuous_model_is_kirchhoffs_laws() {
    let (filter, grid, p) = (table_i_filter(), table_i_grid(0.0), table_i_lcl(40.0));
    let m = Network::new(filter, Topology::Lcl(p), &grid)
        .unwrap()
        .model();
    let x = some_state();
    let (e, v_s) = (Vector2::new(3.3e5, -2.0e4), Vector2::new(3.2e5, 1.0e4));
    let dx = m.a * x + m.b_e * e + m.b_s * v_s;
    let y = m.c * x + m.d_s * v_s;
    let (l_2, r_2) = (p.l_fg_h + grid.l_g_h, p.r_fg_ohm + grid.r_g_ohm);
    for ax in 0..2 {
        let (i_f, v_c, i_g) = (x[ax], x[2 + ax], x[4 + ax]);
        // The node voltage across the capacitor branch.
        let v_m = v_c + p.r_d_ohm * (i_f - i_g);
        let di_f = (e[ax] - filter.r_f_ohm * i_f - v_m) / filter.l_f_h;
        let dv_c = (i_f - i_g) / p.c_f_f;
        let di_g = (v_m - r_2 * i_g - v_s[ax]) / l_2;
        // The PCC: the measured node less the drop across R_fg, L_fg.
        let v_pcc = v_m - p.r_fg_ohm * i_g - p.l_fg_h * di_g;
        assert!((dx[ax] - di_f).abs() <= 1e-12 * di_f.abs());
        assert!((dx[2 + ax] - dv_c).abs() <= 1e-12 * dv_c.abs());
        assert!((dx[4 + ax] - di_g).abs() <= 1e-12 * di_g.abs());
        assert!((y[2 + ax] - v_m).abs() <= 1e-12 * v_m.abs());
        assert!((y[6 + ax] - v_pcc).abs() <= 1e-9 * v_pcc.abs());
        assert_eq!((y[ax], y[4 + ax], y[8 + ax]), (i_f, i_g, i_g));
        // The unused slots have no dynamics.
        assert_eq!((dx[6 + ax], dx[8 + ax]), (0.0, 0.0));
    }
    assert!(!m.lumped && m.d_e == InputMatrix::zeros());
    assert!(m.d_s.row(IDX_V).iter().all(|&d| d == 0.0));
}

#[test]
fn lcl_with_pcc_capacitor_continuous_model_is_kirchhoffs_laws() {
    let (filter, p) = (table_i_filter(), table_i_lcl(40.0));
    let grid = table_i_grid(TABLE_I_C_G_F);
    let m = Network::new(filter, Topology::Lcl(p), &grid)
        .unwrap()
        .model();
    let x = some_state();
    let (e, v_s) = (Vector2::new(3.3e5, -2.0e4), Vector2::new(3.2e5, 1.0e4));
    let dx = m.a * x + m.b_e * e + m.b_s * v_s;
    let y = m.c * x;
    for ax in 0..2 {
        let (i_f, v_c, i_g) = (x[ax], x[2 + ax], x[4 + ax]);
        let (v_pcc, i_fg) = (x[6 + ax], x[8 + ax]);
        let v_m = v_c + p.r_d_ohm * (i_f - i_fg);
        let want = [
            (e[ax] - filter.r_f_ohm * i_f - v_m) / filter.l_f_h,
            (i_f - i_fg) / p.c_f_f,
            (v_pcc - grid.r_g_ohm * i_g - v_s[ax]) / grid.l_g_h,
            (i_fg - i_g) / grid.c_g_f,
            (v_m - p.r_fg_ohm * i_fg - v_pcc) / p.l_fg_h,
        ];
        for (k, w) in want.into_iter().enumerate() {
            let got = dx[2 * k + ax];
            assert!((got - w).abs() <= 1e-12 * w.abs(), "pair {k}: {got} {w}");
        }
        assert!((y[2 + ax] - v_m).abs() <= 1e-12 * v_m.abs());
        assert_eq!(
            (y[ax], y[4 + ax], y[6 + ax], y[8 + ax]),
            (i_f, i_g, v_pcc, i_fg)
        );
    }
    assert!(!m.lumped && m.d_e == InputMatrix::zeros() && m.d_s == InputMatrix::zeros());
}

#[test]
fn lcl_exact_step_matches_fine_rk4_damped_and_undamped_with_and_without_c_g() {
    for c_g in [0.0, TABLE_I_C_G_F] {
        for r_d in [0.0, 40.0] {
            // The undamped 900 Hz resonance needs finer steps than the L
            // filter for the RK4 reference's own error to stay below 1e-6.
            let err = plant_vs_rk4(lcl_plant(r_d, c_g), 800, 128);
            assert!(
                err.iter().all(|&x| x < 1e-6),
                "R_d = {r_d}, C_g = {c_g}: {err:?}"
            );
        }
    }
}

#[test]
fn lcl_steady_state_closure_and_open_circuit_voltage_match_the_state_space_model() {
    for c_g in [0.0, TABLE_I_C_G_F] {
        let mut plant = lcl_plant(40.0, c_g);
        let grid = *plant.grid();
        let topology = plant.network().topology;
        let w = TAU * grid.f_hz;
        let v_s = plant.source_phasor_ab();
        // The state-space phasor solution for some EMF, against the closure
        // i_f = (1/Z + Y_sh) v_m - (k/Z) v_s, evaluated independently.
        let e = v_s * Complex64::from_polar(1.07, 0.2);
        plant.set_steady_state(e).unwrap();
        let m = plant.true_state();
        let back = Complex64::from_polar(1.0, -w * plant.time_s());
        let phasor = |abc: [f64; 3]| {
            let x = clarke(abc);
            Complex64::new(x[0], x[1]) * back
        };
        let (i_f, v_m) = (phasor(m.i_abc_a), phasor(m.v_abc_v));
        let (y_series, y_shunt, y_source) = topology.closure(&grid, w);
        let want = (y_series + y_shunt) * v_m - v_s * y_source;
        assert!(
            (i_f - want).norm() < 1e-9 * i_f.norm(),
            "C_g {c_g}: {i_f} {want}"
        );
        // The steady-state pairs from (v_m, i_f) are the state.
        let pairs = topology.steady_state_pairs(&grid, v_m, i_f, w);
        let x = network(&plant);
        for (k, z) in pairs.iter().enumerate() {
            let got = Complex64::new(x[2 * k], x[2 * k + 1]) * back;
            assert!(
                (got - z).norm() < 1e-9 * z.norm().max(1.0),
                "C_g {c_g}: pair {k}: {got} {z}"
            );
        }
        // At the open-circuit voltage the converter current vanishes.
        plant
            .set_steady_state(topology.open_circuit_voltage(&grid, v_s, w))
            .unwrap();
        let i0 = phasor(plant.true_state().i_abc_a);
        assert!(i0.norm() < 1e-9 * v_s.norm() / 1600.0, "C_g {c_g}: {i0}");
    }
}

#[test]
fn lcl_grid_admittance_is_the_capacitor_branch_in_parallel_with_both_inductors() {
    let (grid, p) = (table_i_grid(0.0), table_i_lcl(40.0));
    let s = Complex64::new(-3.0, 2.0 * PI * 430.0);
    let y = Topology::Lcl(p).grid_admittance(&grid, s);
    let z_c = Complex64::new(p.r_d_ohm, 0.0) + (s * p.c_f_f).inv();
    let z_l = s * (p.l_fg_h + grid.l_g_h) + p.r_fg_ohm + grid.r_g_ohm;
    let want = z_c.inv() + z_l.inv();
    assert!((y - want).norm() < 1e-12 * want.norm());
}

#[test]
fn lcl_grid_admittance_with_c_g_is_the_ladder_of_its_branches() {
    let (grid, p) = (table_i_grid(TABLE_I_C_G_F), table_i_lcl(40.0));
    for f_hz in [30.0, 160.0, 430.0, 1200.0] {
        let s = Complex64::new(-3.0, 2.0 * PI * f_hz);
        let y = Topology::Lcl(p).grid_admittance(&grid, s);
        // From the source back: L_g, then C_g across it, then L_fg in
        // series, then the capacitor branch across all.
        let y_pcc = (s * grid.l_g_h + grid.r_g_ohm).inv() + s * grid.c_g_f;
        let z_m = s * p.l_fg_h + p.r_fg_ohm + y_pcc.inv();
        let z_c = Complex64::new(p.r_d_ohm, 0.0) + (s * p.c_f_f).inv();
        let want = z_c.inv() + z_m.inv();
        assert!((y - want).norm() < 1e-12 * want.norm(), "{f_hz} Hz");
    }
}

#[test]
fn lcl_impedance_change_keeps_the_whole_state() {
    for c_g in [0.0, TABLE_I_C_G_F] {
        let mut plant = lcl_plant(40.0, c_g);
        let e = arbitrary_e(PEAK_PER_LL_RMS * 400e3);
        for k in 0..77 {
            plant.step(abc(e(k as f64 * TABLE_I_TS_S)));
        }
        let x = network(&plant);
        plant.set_grid_impedance(2.5, 40.0, 0.5 * c_g).unwrap();
        assert_eq!(network(&plant), x);
        let fresh = Plant::with_topology(
            table_i_filter(),
            plant.network().topology,
            GridParams {
                l_g_h: 2.5,
                r_g_ohm: 40.0,
                ..table_i_grid(0.5 * c_g)
            },
            TABLE_I_TS_S,
        )
        .unwrap();
        assert_eq!(plant.coeffs.m, fresh.coeffs.m);
    }
}

#[test]
fn lcl_c_g_removed_conserves_flux_and_added_keeps_the_pcc_voltage() {
    let mut plant = lcl_plant(40.0, TABLE_I_C_G_F);
    let l_fg = table_i_lcl(40.0).l_fg_h;
    let e = arbitrary_e(PEAK_PER_LL_RMS * 400e3);
    let mut k = 0;
    let mut run = |plant: &mut Plant, n: usize| {
        for _ in 0..n {
            plant.step(abc(e(k as f64 * TABLE_I_TS_S)));
            k += 1;
        }
    };
    run(&mut plant, 77);

    // C_g removed: L_fg i_fg + L_g i_g is conserved in the one current.
    let x = network(&plant);
    plant.set_grid_impedance(0.3, 4.0, 0.0).unwrap();
    let y = network(&plant);
    for ax in 0..2 {
        let flux = l_fg * x[IDX_I_FG + ax] + 0.3 * x[IDX_I_G + ax];
        assert!((flux - (l_fg + 0.3) * y[IDX_I_G + ax]).abs() < 1e-12 * flux.abs());
        assert_eq!((y[IDX_V_PCC + ax], y[IDX_I_FG + ax]), (0.0, 0.0));
        assert_eq!(y[IDX_I_F + ax], x[IDX_I_F + ax]);
        assert_eq!(y[IDX_V + ax], x[IDX_V + ax]);
    }
    run(&mut plant, 50);

    // C_g added: precharged to the PCC voltage just before, currents kept.
    let before = plant.true_state();
    plant
        .set_grid_impedance(0.282, 4.44, TABLE_I_C_G_F)
        .unwrap();
    let after = plant.true_state();
    for p in 0..3 {
        assert!((after.v_pcc_abc_v[p] - before.v_pcc_abc_v[p]).abs() < 1e-9 * 4e5);
    }
    assert_eq!(after.i_abc_a, before.i_abc_a);
    assert_eq!(after.i_g_abc_a, before.i_g_abc_a);
    assert_eq!(after.v_abc_v, before.v_abc_v);
}

#[test]
fn lcl_refuses_a_missing_filter_capacitor_and_bad_values_by_name() {
    for (p, name) in [
        (
            LclParams {
                c_f_f: 0.0,
                ..table_i_lcl(1.0)
            },
            "c_f_f",
        ),
        (
            LclParams {
                r_d_ohm: -1.0,
                ..table_i_lcl(1.0)
            },
            "r_d_ohm",
        ),
        (
            LclParams {
                l_fg_h: 0.0,
                ..table_i_lcl(1.0)
            },
            "l_fg_h",
        ),
        (
            LclParams {
                r_fg_ohm: f64::NAN,
                ..table_i_lcl(1.0)
            },
            "r_fg_ohm",
        ),
    ] {
        let err = Topology::Lcl(p).validate().unwrap_err();
        assert_eq!(err.field(), Some(name), "{err}");
    }
}
