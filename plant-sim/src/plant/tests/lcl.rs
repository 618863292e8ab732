//! The LCL filter: its model against Kirchhoff's laws and a fine RK4, its
//! steady state, closure and open-circuit voltage against the state-space
//! model, its reconfiguration and its refused parameters.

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

fn lcl_plant(r_d_ohm: f64) -> Plant {
    Plant::with_topology(
        table_i_filter(),
        Topology::Lcl(table_i_lcl(r_d_ohm)),
        table_i_grid(0.0),
        TABLE_I_TS_S,
    )
    .unwrap()
}

#[test]
fn lcl_continuous_model_is_kirchhoffs_laws() {
    let (filter, grid, p) = (table_i_filter(), table_i_grid(0.0), table_i_lcl(40.0));
    let m = Network::new(filter, Topology::Lcl(p), &grid)
        .unwrap()
        .model();
    let x = NetworkState::from_column_slice(&[310.0, -95.0, 3.1e5, 1.2e5, 280.0, -60.0]);
    let (e, v_s) = (Vector2::new(3.3e5, -2.0e4), Vector2::new(3.2e5, 1.0e4));
    let dx = m.a * x + m.b_e * e + m.b_s * v_s;
    let y = m.c * x;
    let (l_2, r_2) = (p.l_fg_h + grid.l_g_h, p.r_fg_ohm + grid.r_g_ohm);
    for ax in 0..2 {
        let (i_f, v_c, i_g) = (x[ax], x[2 + ax], x[4 + ax]);
        // The node voltage across the capacitor branch.
        let v_m = v_c + p.r_d_ohm * (i_f - i_g);
        let di_f = (e[ax] - filter.r_f_ohm * i_f - v_m) / filter.l_f_h;
        let dv_c = (i_f - i_g) / p.c_f_f;
        let di_g = (v_m - r_2 * i_g - v_s[ax]) / l_2;
        assert!((dx[ax] - di_f).abs() <= 1e-12 * di_f.abs());
        assert!((dx[2 + ax] - dv_c).abs() <= 1e-12 * dv_c.abs());
        assert!((dx[4 + ax] - di_g).abs() <= 1e-12 * di_g.abs());
        assert!((y[2 + ax] - v_m).abs() <= 1e-12 * v_m.abs());
        assert_eq!((y[ax], y[4 + ax]), (i_f, i_g));
    }
    assert!(!m.lumped && m.d_e == InputMatrix::zeros() && m.d_s == InputMatrix::zeros());
}

#[test]
fn lcl_exact_step_matches_fine_rk4_damped_and_undamped() {
    for r_d in [0.0, 40.0] {
        // The undamped 900 Hz resonance needs finer steps than the L
        // filter for the RK4 reference's own error to stay below 1e-6.
        let err = plant_vs_rk4(lcl_plant(r_d), 800, 128);
        assert!(err.iter().all(|&x| x < 1e-6), "R_d = {r_d}: {err:?}");
    }
}

#[test]
fn lcl_steady_state_closure_and_open_circuit_voltage_match_the_state_space_model() {
    let mut plant = lcl_plant(40.0);
    let grid = *plant.grid();
    let topology = plant.network().topology;
    let w = TAU * grid.f_hz;
    let v_s = plant.source_phasor_ab();
    // The state-space phasor solution for some EMF, against the closure
    // i_f = (1/Z + Y_sh) v_m - v_s/Z, evaluated independently.
    let e = v_s * Complex64::from_polar(1.07, 0.2);
    plant.set_steady_state(e).unwrap();
    let m = plant.true_state();
    let back = Complex64::from_polar(1.0, -w * plant.time_s());
    let phasor = |abc: [f64; 3]| {
        let x = clarke(abc);
        Complex64::new(x[0], x[1]) * back
    };
    let (i_f, v_m) = (phasor(m.i_abc_a), phasor(m.v_abc_v));
    let (y_series, y_shunt) = topology.closure(&grid, w);
    let want = (y_series + y_shunt) * v_m - v_s * y_series;
    assert!((i_f - want).norm() < 1e-9 * i_f.norm(), "{i_f} {want}");
    // The steady-state pairs from (v_m, i_f) are the state.
    let pairs = topology.steady_state_pairs(&grid, v_m, i_f, w);
    let x = network(&plant);
    for (k, z) in pairs.iter().enumerate() {
        let got = Complex64::new(x[2 * k], x[2 * k + 1]) * back;
        assert!(
            (got - z).norm() < 1e-9 * z.norm().max(1.0),
            "pair {k}: {got} {z}"
        );
    }
    // At the open-circuit voltage the converter current vanishes.
    plant
        .set_steady_state(topology.open_circuit_voltage(&grid, v_s, w))
        .unwrap();
    let i0 = phasor(plant.true_state().i_abc_a);
    assert!(i0.norm() < 1e-9 * v_s.norm() / 1600.0, "{i0}");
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
fn lcl_impedance_change_keeps_the_whole_state() {
    let mut plant = lcl_plant(40.0);
    let e = arbitrary_e(PEAK_PER_LL_RMS * 400e3);
    for k in 0..77 {
        plant.step(abc(e(k as f64 * TABLE_I_TS_S)));
    }
    let x = network(&plant);
    plant.set_grid_impedance(2.5, 40.0, 0.0).unwrap();
    assert_eq!(network(&plant), x);
    let fresh = Plant::with_topology(
        table_i_filter(),
        plant.network().topology,
        GridParams {
            l_g_h: 2.5,
            r_g_ohm: 40.0,
            ..table_i_grid(0.0)
        },
        TABLE_I_TS_S,
    )
    .unwrap();
    assert_eq!(plant.coeffs.m, fresh.coeffs.m);
}

#[test]
fn lcl_refuses_a_pcc_capacitor_and_a_missing_filter_capacitor_by_name() {
    let lcl = Topology::Lcl(table_i_lcl(1.0));
    let err = Plant::with_topology(
        table_i_filter(),
        lcl,
        table_i_grid(TABLE_I_C_G_F),
        TABLE_I_TS_S,
    )
    .unwrap_err();
    assert!(
        matches!(err, PlantError::NotInTopology { name: "c_g_f", .. }),
        "{err}"
    );
    let mut plant = lcl_plant(1.0);
    let err = plant.set_grid_impedance(0.3, 4.0, 1e-6).unwrap_err();
    assert_eq!(err.field(), Some("c_g_f"), "{err}");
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
        let err = Topology::Lcl(p).validate(0.0).unwrap_err();
        assert_eq!(err.field(), Some(name), "{err}");
    }
}
