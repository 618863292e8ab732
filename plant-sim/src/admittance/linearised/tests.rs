use super::*;
use crate::plant::{Plant, RotatingComponent};
use std::f64::consts::PI;
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../params/scenarios/{name}.toml"));
    Scenario::load(p).unwrap()
}

/// The scenario as the linearisation runs it.
fn setup_scenario(name: &str) -> Scenario {
    let mut s = LoopSetup::default().apply(&scenario(name)).unwrap();
    s.operating_point.ramp_s = 0.0;
    s
}

#[test]
fn source_input_equals_the_plant_perturbation_response_over_one_period() {
    // B_u(j w) (complex expm of the augmented network, the two rotation
    // senses) against the plant's own real-arithmetic perturbation source
    // driven by cos and sin along d and q: Re and Im of B_u U.
    for (name, c_g) in [
        ("sim-conv-ff50", true),
        ("sim-conv-ff50", false),
        ("lab-imc-ff150", true),
    ] {
        let mut s = scenario(name);
        if !c_g {
            s.grid.c_g_f = 0.0;
        }
        let lin = Linearised::new::<f64>(&s, &LoopSetup::default(), &Default::default()).unwrap();
        let w1 = lin.omega_1_rad_s;
        for f in [37.0, 210.0, 1234.0] {
            let w = TAU * f;
            let bu = lin.source_input(Complex64::new(0.0, w));
            for (col, dir) in [Complex64::new(1.0, 0.0), Complex64::new(0.0, 1.0)]
                .into_iter()
                .enumerate()
            {
                for (part, phase) in [(0, 0.0), (1, -0.5 * PI)] {
                    // a cos(w t + phase) along dir, frame angle omega_1 t.
                    let mut grid = s.grid;
                    grid.v_ll_rms_v = 0.0;
                    grid.phase_rad = 0.0;
                    let mut plant = Plant::new(s.filter(), grid, lin.ts_s).unwrap();
                    let a = 1000.0;
                    let c = dir * (0.5 * a);
                    plant
                        .set_source_perturbation(&[
                            RotatingComponent {
                                omega_rad_s: w1 + w,
                                phasor_ab_v: c * Complex64::from_polar(1.0, phase),
                            },
                            RotatingComponent {
                                omega_rad_s: w1 - w,
                                phasor_ab_v: c * Complex64::from_polar(1.0, -phase),
                            },
                        ])
                        .unwrap();
                    plant.step([0.0; 3]);
                    let x = plant.network_state();
                    let rot = Complex64::from_polar(1.0, -w1 * lin.ts_s);
                    let scale = (0..N_STATES)
                        .map(|r| bu[(r, col)].norm())
                        .fold(0.0, f64::max)
                        * a;
                    for m in 0..N_PAIRS {
                        let got = Complex64::new(x[2 * m], x[2 * m + 1]) * rot;
                        let (d, q) = (bu[(2 * m, col)] * a, bu[(2 * m + 1, col)] * a);
                        let want = if part == 0 {
                            Complex64::new(d.re, q.re)
                        } else {
                            Complex64::new(d.im, q.im)
                        };
                        assert!((got - want).norm() < 1e-9 * scale, "{name} C_g {c_g} {f} Hz col {col} part {part} pair {m}: {got} vs {want}");
                    }
                }
            }
        }
    }
}

#[test]
fn inert_states_are_the_ones_the_design_and_the_timing_do_not_use() {
    let conv = Linearised::new::<f64>(
        &scenario("sim-conv-ff50"),
        &LoopSetup::default(),
        &Default::default(),
    )
    .unwrap();
    let names = conv.state_names();
    for dropped in ["va.ff.u_d", "va.s_a.y_q", "power.filter.u_p", "e_held_d"] {
        assert!(!names.contains(&dropped), "{dropped} kept: {names:?}");
    }
    for kept in [
        "i_f_d",
        "v_q",
        "i_g_d",
        "e_next_q",
        "power.theta_minus_frame",
        "power.omega_int",
        "va.s_c.y_d",
        "ff.y_q",
        "pi.err_prev_d",
    ] {
        assert!(names.contains(&kept), "{kept} dropped: {names:?}");
    }
    let imc = Linearised::new::<f64>(
        &scenario("sim-imc-ff50"),
        &LoopSetup::default(),
        &Default::default(),
    )
    .unwrap();
    let names = imc.state_names();
    assert!(
        names.contains(&"va.s_a.y_d") && names.contains(&"va.ff.y_d"),
        "{names:?}"
    );
    // Without the computation delay the converter voltage held over the
    // last period is what the PCC voltage (no C_g) depends on; the queue
    // is unused.
    let mut s = scenario("sim-conv-ff50");
    s.grid.c_g_f = 0.0;
    let setup = LoopSetup {
        computation_delay_periods: Some(0),
        ..LoopSetup::default()
    };
    let nd = Linearised::new::<f64>(&s, &setup, &Default::default()).unwrap();
    let names = nd.state_names();
    assert!(
        names.contains(&"e_held_d") && !names.contains(&"e_next_d") && !names.contains(&"v_d"),
        "{names:?}"
    );
}

#[test]
fn newton_finds_the_engines_periodic_steady_state() {
    for name in ["sim-conv-ff1500", "sim-imc-ff50", "lab-conv-ff-step"] {
        let lin =
            Linearised::new::<f64>(&scenario(name), &LoopSetup::default(), &Default::default())
                .unwrap();
        assert!(lin.residual < 1e-12, "{name}: {}", lin.residual);
        assert!(
            lin.newton_iterations <= 5,
            "{name}: {}",
            lin.newton_iterations
        );
        // The frame is the controller's: no angle offset at the fixed point.
        assert!(lin.fixed_point[Layout::get().theta].abs() < 1e-12);
        // P and Q at the references.
        let op = &lin.operating_point;
        assert!(
            (op.p_pu - 0.5).abs() < 1e-9 && (op.q_pu - 0.3).abs() < 1e-9,
            "{name}: {} {}",
            op.p_pu,
            op.q_pu
        );
    }
}

#[test]
fn every_controller_number_is_a_named_state_that_writes_and_reads_back() {
    let names = full_state_names();
    assert_eq!(names.len(), N_FULL);
    for n in [
        "power.theta_minus_frame",
        "power.filter.y_q",
        "va.s_a.u_d",
        "ff.u_q",
        "pi.err_prev_q",
    ] {
        assert!(names.iter().any(|m| m == n), "{n} missing: {names:?}");
    }
    let s = setup_scenario("sim-imc-ff50");
    for frame in [0.0, 2.5] {
        let map = Map {
            base: Engine::<f64>::new(&s).unwrap(),
            delta_0: frame,
        };
        // Distinct values, the angle within (-pi, pi).
        let x: Full = core::array::from_fn(|k| 0.01 * (k as f64 + 1.0));
        let mut e = map.base.clone();
        map.write(&mut e, &x);
        let back = map.read(&e);
        for k in CTRL..N_FULL {
            assert!(
                (back[k] - x[k]).abs() < 1e-15,
                "{}: wrote {} read {}",
                names[k],
                x[k],
                back[k]
            );
        }
    }
}

#[test]
fn the_sampled_voltage_input_acts_as_a_sensor_offset_would() {
    // The measurement input of the linearisation against the same
    // offset applied by the plant's sensor model.
    let s = setup_scenario("sim-conv-ff50");
    let mut base = Engine::<f64>::new(&s).unwrap();
    for _ in 0..40 {
        base.step().unwrap();
    }
    let dv = [3.0, -1.0, -2.0];
    let mut a = base.clone();
    a.step_with_sampled_voltage_offset(dv).unwrap();
    let mut b = base.clone();
    let sensors = crate::plant::SensorModel {
        offset_v_v: dv,
        ..Default::default()
    };
    b.plant_mut().set_sensor_model(sensors).unwrap();
    b.step().unwrap();
    let (mut xa, mut xb) = ([0.0; N_FULL - CTRL], [0.0; N_FULL - CTRL]);
    read_state(a.controller().state(), 0.0, &mut xa);
    read_state(b.controller().state(), 0.0, &mut xb);
    let mut unperturbed = base.clone();
    unperturbed.step().unwrap();
    let mut x0 = [0.0; N_FULL - CTRL];
    read_state(unperturbed.controller().state(), 0.0, &mut x0);
    assert!(xa != x0, "the offset changed nothing");
    for k in 0..xa.len() {
        assert!(
            (xa[k] - xb[k]).abs() <= 1e-9 * (1.0 + xb[k].abs()),
            "{}: {} vs {}",
            full_state_names()[CTRL + k],
            xa[k],
            xb[k]
        );
    }
}

#[test]
fn modes_give_back_the_s_plane_pole() {
    let ts = 250e-6;
    let s = Complex64::new(-12.0, TAU * 110.0);
    let m = Mode::of((s * ts).exp(), ts);
    assert!((m.growth_per_s + 12.0).abs() < 1e-9 && (m.f_hz - 110.0).abs() < 1e-9);
    assert!((m.damping - 12.0 / s.norm()).abs() < 1e-12);
    assert_eq!(Mode::of((s.conj() * ts).exp(), ts), m);
}

#[test]
fn a_complex_pair_is_one_mode_and_two_eigenvalues() {
    let pair = Mode::of(Complex64::new(0.9, 0.5), 1e-4);
    let real = Mode::of(Complex64::new(1.2, 0.0), 1e-4);
    assert_eq!((pair.eigenvalues(), real.eigenvalues()), (2, 1));
}
