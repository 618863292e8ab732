use super::trace::Trace;
use super::*;
use std::path::{Path, PathBuf};

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../params/scenarios/{name}.toml"))
}

fn scenario(name: &str) -> Scenario {
    Scenario::load(scenario_path(name)).unwrap()
}

/// `name` with `from` replaced by `to` in its text (same directory, so the
/// included files resolve).
fn edited(name: &str, from: &str, to: &str) -> Scenario {
    let path = scenario_path(name);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "{from:?} not in {name}");
    Scenario::parse(&text.replace(from, to), &path).unwrap()
}

#[test]
fn start_up_begins_with_zero_converter_current_at_the_pcc_voltage() {
    for name in ["sim-imc-ff50", "lab-imc-ff150"] {
        let s = scenario(name);
        let mut e = Engine::<f64>::new(&s).unwrap();
        e.step().unwrap();
        let x = e.sample();
        assert!(
            x.i_dq_pu[0].abs() < 1e-9 && x.i_dq_pu[1].abs() < 1e-9,
            "{name}: {:?}",
            x.i_dq_pu
        );
        // Synchronised: the PCC voltage lies on the d axis.
        assert!(x.v_dq_pu[1].abs() < 1e-9, "{name}: v_q = {}", x.v_dq_pu[1]);
        assert_eq!(x.status, StatusCode::Running);
    }
}

#[test]
fn the_operating_point_is_reached_before_the_first_event() {
    for name in [
        "sim-imc-ff50",
        "sim-conv-ff-step",
        "lab-imc-ff1500",
        "lab-conv-ff-step",
    ] {
        let s = scenario(name);
        let first = s.events[0].t_s;
        let mut e = Engine::<f32>::new(&s).unwrap();
        let mut last = Sample::default();
        e.run_for(ticks_until(first, s.ts_s()) - 1, |e| last = e.sample())
            .unwrap();
        assert!(
            (last.p_pu - 0.5).abs() < 2e-3 && (last.q_pu - 0.3).abs() < 2e-3,
            "{name}: {last:?}"
        );
        assert_eq!((last.p_r_pu, last.q_r_pu), (0.5, 0.3));
    }
}

#[test]
fn the_duties_of_tick_k_are_applied_over_the_next_period() {
    let s = scenario("sim-imc-ff50");
    let mut e = Engine::<f64>::new(&s).unwrap();
    for _ in 0..50 {
        let mut reference = e.plant.clone();
        let before = e.e_next_abc_v;
        e.step().unwrap();
        // The plant advanced with the voltage computed one tick earlier ...
        reference.hold_converter_voltage(before);
        let _ = reference.measure();
        reference.step(before);
        assert_eq!(reference.true_state(), e.plant.true_state());
        // ... and this tick's duties wait for the next period.
        let d = e.last_out.duty.map(|d| (d - 0.5) * s.v_dc_v);
        assert_eq!(e.e_next_abc_v, d);
    }
    // Without computation delay they act at once.
    let s0 = edited(
        "sim-imc-ff50",
        "computation_delay_periods = 1",
        "computation_delay_periods = 0",
    );
    let mut e = Engine::<f64>::new(&s0).unwrap();
    for _ in 0..50 {
        let mut reference = e.plant.clone();
        e.step().unwrap();
        let _ = reference.measure();
        reference.step(e.last_out.duty.map(|d| (d - 0.5) * s0.v_dc_v));
        assert_eq!(reference.true_state(), e.plant.true_state());
    }
}

#[test]
fn events_act_at_the_first_sample_at_or_after_their_time() {
    let s = scenario("sim-conv-ff-step");
    let k_event = ticks_until(4.0, s.ts_s());
    assert_eq!(k_event, 16_000);
    let mut e = Engine::<f32>::new(&s).unwrap();
    let mut f_ff = Vec::new();
    e.run_for(k_event + 2, |e| f_ff.push(e.sample().f_ff_hz))
        .unwrap();
    assert_eq!(f_ff[k_event as usize - 1], 50.0);
    assert_eq!(f_ff[k_event as usize], 1500.0);
    assert_eq!(
        e.controller().design().feedforward,
        gfm_firmware::Feedforward::LowPass { f_ff_hz: 1500.0 }
    );
}

#[test]
fn f32_and_f64_controllers_agree() {
    let s = scenario("sim-imc-ff1500");
    let run = |double: bool| {
        let mut out = Vec::new();
        if double {
            Engine::<f64>::new(&s)
                .unwrap()
                .run(|e| out.push(e.sample()))
                .unwrap();
        } else {
            Engine::<f32>::new(&s)
                .unwrap()
                .run(|e| out.push(e.sample()))
                .unwrap();
        }
        out
    };
    let (a, b) = (run(false), run(true));
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| {
            (x.i_dq_pu[0] - y.i_dq_pu[0])
                .abs()
                .max((x.v_dq_pu[1] - y.v_dq_pu[1]).abs())
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "f32 and f64 differ by {worst} pu");
}

#[test]
fn a_trip_blocks_the_converter_and_its_current_dies_out() {
    // A 120 degree grid phase jump drives the current past the 2 pu trip.
    let s = edited(
        "sim-imc-ff50",
        "phase_jump_deg = 1.0",
        "phase_jump_deg = 120.0",
    );
    let mut e = Engine::<f64>::new(&s).unwrap();
    let mut trace = Trace::new(s.ts_s(), 1, s.ticks());
    e.run(|e| trace.record(e)).unwrap();
    let fault = trace
        .fault
        .expect("the phase jump should trip the converter");
    assert_eq!(fault.fault, gfm_firmware::Fault::Overcurrent);
    assert!(fault.t_s >= 2.0 && fault.t_s < 2.1, "{fault:?}");
    let k = ticks_until(fault.t_s, s.ts_s()) as usize;
    // From the period after the trip until the firmware's automatic
    // restart enables the gates again, the branch current is zero.
    let blocked: Vec<_> = trace.samples[k + 1..]
        .iter()
        .take_while(|x| !x.status.is_active())
        .collect();
    assert!(
        blocked.len() as f64 * s.ts_s() >= s.converter.t_restart_s,
        "blocked for {} periods only",
        blocked.len()
    );
    for x in blocked {
        let i = (x.i_dq_pu[0].powi(2) + x.i_dq_pu[1].powi(2)).sqrt();
        assert!(i < 1e-9, "{} pu at {} s", i, x.t_s);
        assert!(matches!(
            x.status,
            StatusCode::Fault(_) | StatusCode::Waiting(_) | StatusCode::Synchronising
        ));
    }
}

#[test]
fn grid_events_reach_the_plant() {
    let s = edited(
        "sim-imc-ff50",
        "t_s = 4.0\nphase_jump_deg = 1.0",
        "t_s = 4.0\nv_grid_pu = 0.95\nf_grid_hz = 49.9\nscr = 10\nr_over_x = 0.05\nc_g_f = 0",
    );
    let mut e = Engine::<f32>::new(&s).unwrap();
    e.run(|_| {}).unwrap();
    let g = e.plant().grid();
    assert!((g.v_ll_rms_v - 380e3).abs() < 1e-6);
    assert_eq!(g.f_hz, 49.9);
    assert!((g.l_g_h - 160.0 / (100.0 * std::f64::consts::PI)).abs() < 1e-12);
    assert_eq!(g.c_g_f, 0.0);
    // The grid-forming controller follows the grid frequency.
    assert!((e.sample().f_hz - 49.9).abs() < 1e-3, "{}", e.sample().f_hz);
}

#[test]
fn a_controller_given_the_commands_ticks_as_the_engines_own() {
    // A second controller, built from the scenario's parameters and told
    // every command before its tick, answers with the engine controller's
    // output bit for bit: through the start-up ramp and an f_ff step.
    let s = scenario("sim-imc-ff-step").with_duration(4.5).unwrap();
    let mut e = Engine::<f32>::new(&s).unwrap();
    let mut twin = Controller::<f32>::new(&Params::from_f64(&s.converter)).unwrap();
    let (mut differ, mut retunes, mut refs) = (0, 0, 0);
    while !e.is_done() {
        e.step_with(|commands, m, host| {
            for c in commands {
                match *c {
                    Command::SetAngle(theta_rad) => twin.set_angle(theta_rad),
                    Command::PowerReferences { p_r_pu, q_r_pu } => {
                        refs += 1;
                        twin.set_power_references(p_r_pu, q_r_pu).unwrap()
                    }
                    Command::Feedforward(ff) => {
                        retunes += 1;
                        twin.set_feedforward(ff).unwrap()
                    }
                    Command::Enable => twin.enable(),
                    Command::Reset => twin.reset(),
                }
            }
            let out = twin.tick(m);
            differ += usize::from(out != *host);
            out
        })
        .unwrap();
    }
    assert_eq!(differ, 0);
    assert_eq!(retunes, 1);
    // The initial references and one per tick of the ramp (k = 0..=ramp).
    let ramp = ticks_until(s.operating_point.ramp_s, s.ts_s()) as usize;
    assert_eq!(refs, ramp + 2);
}

#[test]
fn the_plant_follows_the_output_step_with_returns() {
    let s = scenario("sim-conv-ff-step");
    let (mut a, mut b) = (
        Engine::<f32>::new(&s).unwrap(),
        Engine::<f32>::new(&s).unwrap(),
    );
    // The host's own output: the same run as `step`.
    for _ in 0..2000 {
        a.step().unwrap();
        b.step_with(|_, _, host| *host).unwrap();
        assert_eq!(a.sample(), b.sample());
    }
    // Gates blocked by the external controller: the converter current dies
    // out while the engine's controller keeps running.
    let blocked = |_: &[Command<f32>], _: &Measurements<f32>, host: &Output<f32>| Output {
        gates_enabled: false,
        status: Status::Disabled,
        ..*host
    };
    for _ in 0..40 {
        b.step_with(blocked).unwrap();
    }
    let x = b.sample();
    assert!(
        x.i_dq_pu[0].abs() < 1e-6 && x.i_dq_pu[1].abs() < 1e-6,
        "{x:?}"
    );
    assert_eq!(x.status, StatusCode::Disabled);
    assert!(b.controller().fault().is_none());
}

#[test]
fn pole_slips_count_the_passes_through_180_deg() {
    // The frame drifting against the source at 3 Hz for 1 s at 4 kHz:
    // three turns, each one pass through +-180 deg, whatever the start.
    for start in [0.0, 3.0, -3.0] {
        let mut slips = PoleSlips::new(start);
        let ts = 250e-6;
        for k in 1..=4000 {
            slips.update(start + std::f64::consts::TAU * 3.0 * k as f64 * ts);
        }
        assert_eq!(slips.count(), 3, "start {start}");
        assert!((slips.unwrapped_rad() - start - 3.0 * std::f64::consts::TAU).abs() < 1e-9);
    }
    // Swinging back and forth by 170 deg crosses nothing; a swing through
    // 180 deg and back is two passes.
    let mut slips = PoleSlips::new(0.0);
    for k in 0..1000 {
        slips.update(170f64.to_radians() * (k as f64 * 0.01).sin());
    }
    assert_eq!(slips.count(), 0);
    let mut slips = PoleSlips::new(0.0);
    for k in 0..=100 {
        slips.update(190f64.to_radians() * (k as f64 * std::f64::consts::PI / 100.0).sin());
    }
    assert_eq!(slips.count(), 2);
}

/// Runs `s`, pushing every sample into a [`SummaryBuilder`] as it comes and
/// recording the in-memory trace too.
fn streamed_and_recorded(s: &Scenario) -> (summary::Summary, Trace) {
    let mut e = Engine::<f32>::new(s).unwrap();
    let mut b = summary::SummaryBuilder::new(s, "f32");
    let mut trace = Trace::new(s.ts_s(), 1, s.ticks());
    e.run(|e| {
        let x = e.sample();
        b.push(&x);
        trace.push(x);
    })
    .unwrap();
    (b.finish(), trace)
}

#[test]
fn streamed_summary_equals_the_summary_of_the_recorded_trace() {
    // An unstable segment ending in a limit cycle, and a trip.
    let unstable = scenario("sim-conv-ff-step");
    let trip = edited(
        "sim-imc-ff50",
        "phase_jump_deg = 1.0",
        "phase_jump_deg = 120.0",
    );
    for s in [unstable, trip] {
        let (streamed, trace) = streamed_and_recorded(&s);
        let recorded = summary::summarise(&s, &trace, "f32");
        assert_eq!(streamed, recorded, "{}", s.name);
        assert!(!streamed.segments.is_empty());
    }
}

#[test]
fn a_segment_longer_than_the_window_is_analysed_over_its_first_periods() {
    let s = scenario("sim-imc-ff50");
    let window_s = summary::segment_window_ticks(s.ts_s()) as f64 * s.ts_s();
    let s = s.with_duration(window_s + 10.0).unwrap();
    let (summary, _) = streamed_and_recorded(&s);
    let last = summary.segments.last().unwrap();
    assert!(last.t_end_s - last.t_start_s > window_s, "{last:?}");
    let fit_end = last.fit_end_s.unwrap();
    assert!(
        fit_end <= last.t_start_s + window_s + s.ts_s(),
        "fit to {fit_end} s, window {window_s} s: {last:?}"
    );
    assert_eq!(last.stable, Some(true), "{last:?}");
}

#[test]
fn dc_link_steps_nan_samples_and_reset_enable_reach_the_controller() {
    let path = scenario_path("sim-imc-ff50");
    let text = std::fs::read_to_string(&path).unwrap()
        + "\n[[events]]\nt_s = 1.0\nv_dc_pu = 1.6\n\
           \n[[events]]\nt_s = 1.2\nsensor_nan = \"i_b\"\n\
           \n[[events]]\nt_s = 1.4\nreset_enable = true\n";
    let s = Scenario::parse(&text, &path).unwrap();
    let ts = s.ts_s();
    let (k_dc, k_nan, k_reset) = (
        ticks_until(1.0, ts),
        ticks_until(1.2, ts),
        ticks_until(1.4, ts),
    );
    let v_dc_step = 1.6 * s.design.bases.v_peak_v;
    let mut e = Engine::<f32>::new(&s).unwrap();
    while e.ticks_done() < k_reset + 10 {
        let k = e.ticks_done();
        let mut seen = None;
        e.step_with(|commands, m, host| {
            seen = Some((commands.to_vec(), *m));
            *host
        })
        .unwrap();
        let (commands, m) = seen.unwrap();
        let want_v_dc = if k < k_dc { s.v_dc_v } else { v_dc_step };
        assert_eq!(m.v_dc_v, want_v_dc as f32, "tick {k}");
        assert_eq!(m.i_abc_a[1].is_nan(), k == k_nan, "tick {k}");
        assert!(e.sample().i_abc_a.iter().all(|i| i.is_finite()), "tick {k}");
        let status = e.status();
        if k == k_nan {
            assert_eq!(
                status,
                StatusCode::Fault(gfm_firmware::Fault::NonFiniteMeasurement)
            );
        }
        if (k_nan..k_reset).contains(&k) {
            assert!(!status.is_active(), "tick {k}: {status:?}");
        }
        if k == k_reset {
            assert!(
                matches!(
                    commands[..],
                    [
                        Command::Reset,
                        Command::PowerReferences { .. },
                        Command::SetAngle(_),
                        Command::Enable
                    ]
                ),
                "{commands:?}"
            );
        }
        if k >= k_reset {
            assert!(status.is_active(), "tick {k}: {status:?}");
        }
    }
}
