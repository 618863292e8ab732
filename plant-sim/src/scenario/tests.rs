use super::*;
use gfm_firmware::{VaDesign, TABLE_I, TABLE_II_1KW, TABLE_II_5KW};
use std::path::PathBuf;

fn params_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../params")
}

/// A scratch directory with the repository's converter and grid files
/// reachable as `../converters/...` and `../grids/...` from `scenarios/`.
struct Scratch {
    dir: PathBuf,
}

impl Scratch {
    fn new(tag: &str) -> Self {
        let dir =
            std::env::temp_dir().join(format!("plant-sim-scenario-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for sub in ["scenarios", "converters", "grids"] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        for sub in ["converters", "grids"] {
            for e in std::fs::read_dir(params_dir().join(sub)).unwrap() {
                let e = e.unwrap();
                std::fs::copy(e.path(), dir.join(sub).join(e.file_name())).unwrap();
            }
        }
        Self { dir }
    }

    fn write(&self, rel: &str, text: &str) -> PathBuf {
        let p = self.dir.join(rel);
        std::fs::write(&p, text).unwrap();
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

const GOOD: &str = r#"
converter = { file = "../converters/table-i.toml", va = "conventional" }
grid = "../grids/table-i-scr18.toml"

[run]
duration_s = 6.0
computation_delay_periods = 1

[operating_point]
p_r_pu = 0.5
q_r_pu = 0.3
ramp_s = 0.5

[analysis]
settle_s = 1.0
floor_pu = 1e-3

[[events]]
t_s = 4.0
f_ff_hz = 1500
"#;

/// Loads `text` as `scenarios/<name>.toml` in a scratch tree.
fn load(name: &str, text: &str) -> Result<Scenario, ScenarioError> {
    let s = Scratch::new(name);
    let path = s.write(&format!("scenarios/{name}.toml"), text);
    Scenario::load(path)
}

/// Asserts the error names the file (by its name), the field and the reason.
fn assert_names(e: &ScenarioError, file: &str, field: &str, reason: &str) {
    let msg = e.to_string();
    assert!(
        e.file
            .file_name()
            .is_some_and(|f| f.to_string_lossy() == file),
        "file {:?} is not {file}: {msg}",
        e.file
    );
    match e.kind {
        // The TOML parser's message names the place (the line, the key).
        ScenarioErrorKind::Syntax => {
            assert!(msg.contains(field), "field {field:?} missing from: {msg}")
        }
        _ => assert_eq!(e.field.as_deref(), Some(field), "{msg}"),
    }
    assert!(
        e.reason.contains(reason),
        "reason {reason:?} missing from: {msg}"
    );
}

#[test]
fn converter_files_agree_with_the_firmware_tables() {
    for (file, table) in [
        ("table-i.toml", TABLE_I),
        ("table-ii-1kw.toml", TABLE_II_1KW),
        ("table-ii-5kw.toml", TABLE_II_5KW),
    ] {
        let (p, v_dc) = load_converter(params_dir().join("converters").join(file)).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-15 * b.abs().max(1.0);
        let pairs = [
            ("s_base_va", p.s_base_va, table.s_base_va),
            ("v_base_ll_rms_v", p.v_base_ll_rms_v, table.v_base_ll_rms_v),
            ("f_base_hz", p.f_base_hz, table.f_base_hz),
            ("l_f_pu", p.l_f_pu, table.l_f_pu),
            ("r_f_pu", p.r_f_pu, table.r_f_pu),
            ("f_s_hz", p.f_s_hz, table.f_s_hz),
            ("l_v_pu", p.l_v_pu, table.l_v_pu),
            ("r_v_pu", p.r_v_pu, table.r_v_pu),
            ("f_ireg_hz", p.f_ireg_hz, table.f_ireg_hz),
            (
                "f_ff_hz",
                p.feedforward.f_ff_hz(),
                table.feedforward.f_ff_hz(),
            ),
            ("f_pqreg_hz", p.f_pqreg_hz, table.f_pqreg_hz),
            ("f_pq_filter_hz", p.f_pq_filter_hz, table.f_pq_filter_hz),
            ("i_ref_limit_pu", p.i_ref_limit_pu, table.i_ref_limit_pu),
            ("i_trip_pu", p.i_trip_pu, table.i_trip_pu),
            ("e0_pu", p.e0_pu, table.e0_pu),
            ("e_min_pu", p.e_min_pu, table.e_min_pu),
            ("e_max_pu", p.e_max_pu, table.e_max_pu),
            ("f_dev_max_hz", p.f_dev_max_hz, table.f_dev_max_hz),
            ("v_meas_max_pu", p.v_meas_max_pu, table.v_meas_max_pu),
            ("v_dc_min_pu", p.v_dc_min_pu, table.v_dc_min_pu),
            ("v_dc_max_pu", p.v_dc_max_pu, table.v_dc_max_pu),
        ];
        for (name, got, want) in pairs {
            assert!(
                close(got, want),
                "{file}: {name} = {got}, the firmware has {want}"
            );
        }
        assert_eq!(p.va, table.va, "{file}: va");
        assert_eq!(
            p.delay_compensation, table.delay_compensation,
            "{file}: delay_compensation"
        );
        assert_eq!(p, table, "{file}: some field differs");
        // The dc link is 2.45 times the peak phase base voltage in all three.
        let ratio = v_dc / table.design().unwrap().bases.v_peak_v;
        assert!(
            (ratio - 2.449).abs() < 1e-3,
            "{file}: V_dc / V_base = {ratio}"
        );
    }
}

#[test]
fn every_scenario_in_params_loads() {
    let names = [
        "sim-conv-ff-step",
        "sim-conv-ff50",
        "sim-conv-ff1500",
        "sim-imc-ff50",
        "sim-imc-ff1500",
        "sim-imc-ff-step",
        "lab-conv-ff-step",
        "lab-imc-ff150",
        "lab-imc-ff1500",
    ];
    for name in names {
        let path = params_dir().join("scenarios").join(format!("{name}.toml"));
        let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.name, name);
        let first = s.events.first().map_or(f64::INFINITY, |e| e.t_s);
        assert!(
            s.operating_point.ramp_s < first && s.settle_s < first,
            "{name}: start-up overlaps the first event"
        );
    }
    let count = std::fs::read_dir(params_dir().join("scenarios"))
        .unwrap()
        .count();
    assert!(count >= names.len());
}

#[test]
fn the_grid_files_give_the_papers_si_values_and_resonances() {
    let s = Scenario::load(params_dir().join("scenarios/sim-conv-ff-step.toml")).unwrap();
    let g = s.grid;
    assert_eq!((g.l_g_h, g.r_g_ohm, g.c_g_f), (0.282, 4.44, 3.5e-6));
    let f_res = 1.0 / (std::f64::consts::TAU * (g.l_g_h * g.c_g_f).sqrt());
    assert!((f_res - 160.0).abs() < 1.0, "{f_res}");
    let lab = Scenario::load(params_dir().join("scenarios/lab-imc-ff150.toml")).unwrap();
    assert_eq!(
        (lab.grid.l_g_h, lab.grid.r_g_ohm, lab.grid.c_g_f),
        (1.9e-3, 0.12, 170e-6)
    );
    assert_eq!(lab.v_dc_v, 200.0);
    // SCR 2 against Table I: X_g = 1600 / 2 ohm, R_g = 0.05 X_g, no capacitor.
    let weak = GOOD.replace("table-i-scr18.toml", "table-i-scr2.toml");
    let w = load("weak", &weak).unwrap();
    assert!((w.grid.l_g_h * std::f64::consts::TAU * 50.0 - 800.0).abs() < 1e-9);
    assert!((w.grid.r_g_ohm - 40.0).abs() < 1e-9);
    assert_eq!(w.grid.c_g_f, 0.0);
}

#[test]
fn overrides_in_the_scenario_win_over_the_included_file() {
    let s = load("override", GOOD).unwrap();
    assert_eq!(s.converter.va, VaDesign::Conventional);
    assert_eq!(
        s.converter.feedforward,
        Feedforward::LowPass { f_ff_hz: 50.0 }
    );
    let t = GOOD.replace(
        "va = \"conventional\" }",
        "va = \"imc\", f_ff_hz = \"inf\" }",
    );
    assert_eq!(
        load("override-inf", &t).unwrap().converter.feedforward,
        Feedforward::Unfiltered
    );
    let t = GOOD.replace("va = \"conventional\" }", "f_ff_hz = 0 }");
    assert_eq!(
        load("override-off", &t).unwrap().converter.feedforward,
        Feedforward::Off
    );
    let t = GOOD.replace("f_ff_hz = 1500", "f_ff_hz = inf");
    let ev = &load("event-inf", &t).unwrap().events[0];
    assert_eq!(
        ev.actions,
        vec![Action::Feedforward(Feedforward::Unfiltered)]
    );
}

#[test]
fn events_resolve_to_si_actions_sorted_by_time() {
    let t = format!(
        "{GOOD}
[[events]]
t_s = 3.0
p_r_pu = 0.8
v_grid_pu = 0.9
phase_jump_deg = 10
[[events]]
t_s = 2.0
scr = 6
r_over_x = 0.1
c_g_pu = 0
[[events]]
t_s = 5.0
f_grid_hz = 49.5
rocof_hz_s = -1.0
ramp_duration_s = 0.5
"
    );
    let s = load("events", &t).unwrap();
    let times: Vec<f64> = s.events.iter().map(|e| e.t_s).collect();
    assert_eq!(times, vec![2.0, 3.0, 4.0, 5.0]);
    let Action::GridImpedance {
        l_g_h,
        r_g_ohm,
        c_g_f,
    } = s.events[0].actions[0]
    else {
        panic!("{:?}", s.events[0])
    };
    let x = 1600.0 / 6.0;
    assert!((l_g_h * 100.0 * std::f64::consts::PI - x).abs() < 1e-9);
    assert!((r_g_ohm - 0.1 * x).abs() < 1e-9 && c_g_f == 0.0);
    assert_eq!(
        s.events[1].actions,
        vec![
            Action::PowerReferences {
                p_r_pu: Some(0.8),
                q_r_pu: None
            },
            Action::GridVoltage { v_ll_rms_v: 360e3 },
            Action::PhaseJump {
                delta_rad: 10f64.to_radians()
            },
        ]
    );
    assert_eq!(s.events[3].actions.len(), 2);
    assert!(
        s.events[1].label.contains("P_r = 0.8 pu"),
        "{}",
        s.events[1].label
    );
}

// ---------------------------------------------------------------------------
// Bad input: file, field, reason; never a panic.
// ---------------------------------------------------------------------------

#[test]
fn malformed_toml_names_the_file_and_the_line() {
    let e = load("malformed", "converter = { file = \"x.toml\"\n[run").unwrap_err();
    assert_eq!(e.kind, ScenarioErrorKind::Syntax);
    assert_names(&e, "malformed.toml", "line", "");
}

#[test]
fn a_missing_field_is_named() {
    let e = load("missing", &GOOD.replace("duration_s = 6.0\n", "")).unwrap_err();
    assert_names(&e, "missing.toml", "duration_s", "missing field");
    // A converter field missing from both layers.
    let s = Scratch::new("missing-conv");
    let conv = std::fs::read_to_string(s.dir.join("converters/table-i.toml")).unwrap();
    s.write("converters/bad.toml", &conv.replace("l_v_pu = 0.3", ""));
    let p = s.write(
        "scenarios/missing-conv.toml",
        &GOOD.replace("table-i.toml", "bad.toml"),
    );
    let e = Scenario::load(p).unwrap_err();
    assert_names(&e, "missing-conv.toml", "converter.l_v_pu", "missing");
}

#[test]
fn an_unknown_field_is_named() {
    let e = load(
        "unknown",
        &GOOD.replace("ramp_s = 0.5", "ramp_s = 0.5\nramp_time = 1"),
    )
    .unwrap_err();
    assert_names(&e, "unknown.toml", "ramp_time", "unknown field");
    let e = load("unknown-ev", &GOOD.replace("f_ff_hz = 1500", "f_ff = 1500")).unwrap_err();
    assert_names(&e, "unknown-ev.toml", "f_ff", "unknown field");
    // In an included file, that file is named.
    let s = Scratch::new("unknown-inc");
    let grid = std::fs::read_to_string(s.dir.join("grids/lab.toml")).unwrap();
    s.write("grids/typo.toml", &format!("{grid}\nc_g_uf = 3\n"));
    let p = s.write(
        "scenarios/unknown-inc.toml",
        &GOOD.replace("table-i-scr18.toml", "typo.toml"),
    );
    assert_names(
        &Scenario::load(p).unwrap_err(),
        "typo.toml",
        "c_g_uf",
        "unknown field",
    );
}

#[test]
fn a_wrong_type_is_named() {
    let e = load("type", &GOOD.replace("p_r_pu = 0.5", "p_r_pu = \"half\"")).unwrap_err();
    assert_names(&e, "type.toml", "p_r_pu", "invalid type");
}

#[test]
fn a_negative_inductance_is_refused_where_it_is_written() {
    // In the scenario's [converter] table: the firmware's message.
    let t = GOOD.replace(
        "va = \"conventional\" }",
        "va = \"conventional\", l_f_pu = -0.15 }",
    );
    let e = load("neg-lf", &t).unwrap_err();
    assert_names(
        &e,
        "neg-lf.toml",
        "converter.l_f_pu",
        "parameter `l_f_pu` = -0.15: must be positive",
    );
    // In a grid file: the plant's message, that file named.
    let s = Scratch::new("neg-lg");
    let grid = std::fs::read_to_string(s.dir.join("grids/table-i-scr18.toml")).unwrap();
    s.write(
        "grids/neg.toml",
        &grid.replace("l_g_h = 0.282", "l_g_h = -0.282"),
    );
    let p = s.write(
        "scenarios/neg-lg.toml",
        &GOOD.replace("table-i-scr18.toml", "neg.toml"),
    );
    assert_names(
        &Scenario::load(p).unwrap_err(),
        "neg.toml",
        "l_g_h",
        "must be positive",
    );
    // In an event.
    let t = GOOD.replace("f_ff_hz = 1500", "l_g_h = -1e-3");
    assert_names(
        &load("neg-ev", &t).unwrap_err(),
        "neg-ev.toml",
        "events[0].l_g_h",
        "must be positive",
    );
}

#[test]
fn f_ff_at_or_above_nyquist_is_refused() {
    let e = load("nyq-ev", &GOOD.replace("f_ff_hz = 1500", "f_ff_hz = 2500")).unwrap_err();
    assert_names(
        &e,
        "nyq-ev.toml",
        "events[0].f_ff_hz",
        "Nyquist frequency f_s/2 = 2000 Hz",
    );
    let t = GOOD.replace(
        "va = \"conventional\" }",
        "va = \"conventional\", f_ff_hz = 2000 }",
    );
    let e = load("nyq-conv", &t).unwrap_err();
    assert_names(&e, "nyq-conv.toml", "converter.f_ff_hz", "Nyquist");
    let e = load("neg-ff", &GOOD.replace("f_ff_hz = 1500", "f_ff_hz = -inf")).unwrap_err();
    assert_names(&e, "neg-ff.toml", "events[0].f_ff_hz", "");
}

#[test]
fn event_times_outside_the_run_are_refused() {
    for (tag, t) in [
        ("late", "6.0"),
        ("later", "7.5"),
        ("zero", "0.0"),
        ("neg", "-1.0"),
        ("nan", "nan"),
    ] {
        let e = load(
            &format!("time-{tag}"),
            &GOOD.replace("t_s = 4.0", &format!("t_s = {t}")),
        )
        .unwrap_err();
        assert_names(&e, &format!("time-{tag}.toml"), "events[0].t_s", "");
    }
    let e = load("time-late2", &GOOD.replace("t_s = 4.0", "t_s = 6.0")).unwrap_err();
    assert!(e.to_string().contains("outside the run"), "{e}");
    // --duration shorter than the events.
    let s = load("time-dur", GOOD).unwrap();
    let e = s.clone().with_duration(3.0).unwrap_err();
    assert_names(&e, "time-dur.toml", "events[0].t_s", "--duration");
    assert!(s.clone().with_duration(-1.0).is_err());
    assert_eq!(s.with_duration(5.0).unwrap().ticks(), 20_000);
}

#[test]
fn other_impossible_values_are_refused_with_their_field() {
    let cases = [
        ("ramp_s = 0.5", "ramp_s = 7", "operating_point.ramp_s"),
        ("settle_s = 1.0", "settle_s = 0.2", "analysis.settle_s"),
        ("p_r_pu = 0.5", "p_r_pu = 3", "operating_point.p_r_pu"),
        ("duration_s = 6.0", "duration_s = 0", "run.duration_s"),
        (
            "computation_delay_periods = 1",
            "computation_delay_periods = 2",
            "run.computation_delay_periods",
        ),
        ("f_ff_hz = 1500", "q_r_pu = nan", "events[0].q_r_pu"),
        ("f_ff_hz = 1500", "scr = 0", "events[0].scr"),
        ("f_ff_hz = 1500", "l_g_h = 0.1\nscr = 3", "events[0].scr"),
        (
            "f_ff_hz = 1500",
            "rocof_hz_s = 1.0",
            "events[0].ramp_duration_s",
        ),
        (
            "f_ff_hz = 1500",
            "rocof_hz_s = -200.0\nramp_duration_s = 1.0",
            "events[0].rocof_hz_s",
        ),
        ("f_ff_hz = 1500", "label = \"nothing\"", "events[0].t_s"),
        (
            "f_ff_hz = 1500",
            "v_grid_abc_pu = [1.0, -0.5, 1.0]",
            "events[0].v_grid_abc_pu[1]",
        ),
        (
            "f_ff_hz = 1500",
            "v_grid_abc_pu = [1.0, 0.5, 0.5]\nv_grid_abc_deg = [0.0, nan, 180.0]",
            "events[0].v_grid_abc_deg[1]",
        ),
        (
            "f_ff_hz = 1500",
            "v_grid_abc_deg = [0.0, 180.0, 180.0]",
            "events[0].v_grid_abc_deg",
        ),
        (
            "f_ff_hz = 1500",
            "v_grid_abc_pu = [0.0, 1.0, 1.0]\nv_grid_pu = 1.0",
            "events[0].v_grid_abc_pu",
        ),
        (
            "va = \"conventional\" }",
            "va = \"conventional\", v_dc_v = 100e3 }",
            "converter.v_dc_v",
        ),
        ("va = \"conventional\" }", "va = \"proposed\" }", "va"),
        ("f_ff_hz = 1500", "v_dc_pu = 0", "events[0].v_dc_pu"),
        ("f_ff_hz = 1500", "v_dc_v = inf", "events[0].v_dc_v"),
        (
            "f_ff_hz = 1500",
            "v_dc_pu = 2.0\nv_dc_v = 600e3",
            "events[0].v_dc_v",
        ),
        (
            "f_ff_hz = 1500",
            "sensor_nan = \"i_d\"",
            "events[0].sensor_nan",
        ),
        ("f_ff_hz = 1500", "reset_enable = false", "events[0].t_s"),
    ];
    for (i, (from, to, field)) in cases.iter().enumerate() {
        let text = GOOD.replace(from, to);
        assert_ne!(text, GOOD, "case {i}: {from:?} not found");
        match load(&format!("case{i}"), &text) {
            Err(e) => assert_names(&e, &format!("case{i}.toml"), field, ""),
            Ok(_) => panic!("case {i} ({to}) accepted"),
        }
    }
}

#[test]
fn a_missing_included_file_is_named_with_the_key_that_names_it() {
    let e = load("nofile", &GOOD.replace("table-i.toml", "table-x.toml")).unwrap_err();
    assert_names(&e, "nofile.toml", "converter.file", "table-x.toml");
    let e = Scenario::load("/nonexistent/scenario.toml").unwrap_err();
    assert_eq!(e.kind, ScenarioErrorKind::Io);
    assert_eq!(e.file, Path::new("/nonexistent/scenario.toml"));
    assert!(e.to_string().contains("/nonexistent/scenario.toml"), "{e}");
}

#[test]
fn include_cycles_end_with_an_error() {
    let s = Scratch::new("cycle");
    s.write("converters/a.toml", "file = \"b.toml\"\n");
    s.write("converters/b.toml", "file = \"a.toml\"\n");
    let p = s.write(
        "scenarios/cycle.toml",
        &GOOD.replace("table-i.toml", "a.toml"),
    );
    let e = Scenario::load(p).unwrap_err();
    assert!(e.to_string().contains("nested"), "{e}");
}

#[test]
fn an_asymmetrical_fault_resolves_to_peak_phase_voltages_and_angles() {
    let text = GOOD.replace(
        "f_ff_hz = 1500",
        "v_grid_abc_pu = [1.0, 0.5, 0.5]\nv_grid_abc_deg = [0.0, 180.0, 180.0]\n\n\
         [[events]]\nt_s = 4.5\nv_grid_abc_pu = [0.0, 1.0, 1.0]\n\n\
         [[events]]\nt_s = 5.0\nv_grid_pu = 1.0",
    );
    let s = load("abc", &text).unwrap();
    let v_peak = crate::plant::PEAK_PER_LL_RMS * s.grid.v_ll_rms_v;
    let Action::GridPhases {
        v_peak_v,
        angle_rad,
    } = s.events[0].actions[0]
    else {
        panic!("{:?}", s.events[0].actions)
    };
    assert_eq!(v_peak_v, [v_peak, 0.5 * v_peak, 0.5 * v_peak]);
    assert_eq!(angle_rad, [0.0, 180f64.to_radians(), 180f64.to_radians()]);
    // Balanced angles by default.
    let Action::GridPhases { angle_rad, .. } = s.events[1].actions[0] else {
        panic!("{:?}", s.events[1].actions)
    };
    assert_eq!(
        angle_rad,
        [0.0, (-120f64).to_radians(), 120f64.to_radians()]
    );
    assert_eq!(
        s.events[2].actions,
        vec![Action::GridVoltage {
            v_ll_rms_v: s.grid.v_ll_rms_v
        }]
    );
}

fn sets(list: &[&str]) -> Vec<Override> {
    list.iter().map(|s| Override::parse(s).unwrap()).collect()
}

#[test]
fn an_override_may_give_a_grid_quantity_in_the_other_unit() {
    let path = params_dir().join("scenarios/sim-imc-ff50.toml");
    let base = Scenario::load(&path).unwrap();
    // The grid file sets c_g_f and l_g_h; the overrides give C_g in pu and
    // L_g as an SCR, and must land on the SI values those imply.
    let z_base = base.design.bases.z_ohm;
    let omega = base.design.bases.omega_rad_s;
    let c_g_pu = base.grid.c_g_f * omega * z_base;
    let scr = z_base / (omega * base.grid.l_g_h);
    let s = Scenario::load_with(
        &path,
        &sets(&[&format!("grid.c_g_pu={c_g_pu}"), &format!("grid.scr={scr}")]),
    )
    .unwrap();
    assert!((s.grid.c_g_f / base.grid.c_g_f - 1.0).abs() < 1e-12);
    assert!((s.grid.l_g_h / base.grid.l_g_h - 1.0).abs() < 1e-12);
    let half = Scenario::load_with(&path, &sets(&["grid.c_g_pu=0"])).unwrap();
    assert_eq!(half.grid.c_g_f, 0.0);
}

#[test]
fn overrides_are_validated_as_the_file_is_with_the_same_errors() {
    let scratch = Scratch::new("overrides");
    let with = |name: &str, extra: &str| {
        scratch.write(
            &format!("scenarios/{name}.toml"),
            &GOOD.replace(
                "grid = \"../grids/table-i-scr18.toml\"",
                &format!("grid = {{ file = \"../grids/table-i-scr18.toml\" {extra} }}"),
            ),
        )
    };
    let plain = with("plain", "");
    for (set, edit) in [
        ("grid.r_g_ohm=-1", ", r_g_ohm = -1"),
        ("converter.f_ff_hz=5000", ""),
        ("operating_point.p_r_pu=7", ""),
    ] {
        let by_set = Scenario::load_with(&plain, &sets(&[set])).unwrap_err();
        assert_eq!(by_set.kind, ScenarioErrorKind::Invalid, "{set}: {by_set}");
        assert_eq!(
            by_set.field.as_deref(),
            Some(set.split('=').next().unwrap()),
            "{set}: {by_set}"
        );
        if !edit.is_empty() {
            let by_file = Scenario::load(with("edited", edit)).unwrap_err();
            assert_eq!(
                (&by_set.field, &by_set.reason, &by_set.kind),
                (&by_file.field, &by_file.reason, &by_file.kind)
            );
        }
    }
    let moved = Scenario::load_with(&plain, &sets(&["events[0].t_s=99"])).unwrap_err();
    assert_eq!(moved.field.as_deref(), Some("events[0].t_s"), "{moved}");
    let unknown = Scenario::load_with(&plain, &sets(&["grid.no_such=1"])).unwrap_err();
    assert_eq!(unknown.kind, ScenarioErrorKind::Syntax);
    assert!(unknown.reason.contains("no_such"), "{unknown}");
}

#[test]
fn every_field_of_the_schema_is_read_from_the_converter_file() {
    // Each field of `Params` removed in turn from a complete file is
    // reported missing under its own name: the generated layer and its
    // resolution cover every field.
    let s = Scratch::new("every-field");
    let conv = std::fs::read_to_string(s.dir.join("converters/table-i.toml")).unwrap();
    for name in Params::<f64>::FIELD_NAMES {
        let text: String = conv
            .lines()
            .filter(|l| l.split('=').next().map(str::trim) != Some(name))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(text.len(), conv.len(), "table-i.toml does not set {name}");
        let path = s.write("converters/without.toml", &text);
        let e = load_converter(&path).unwrap_err();
        assert_eq!(e.field.as_deref(), Some(*name), "{e}");
        assert!(e.reason.starts_with("missing"), "{e}");
    }
}

#[test]
fn dc_link_sensor_and_restart_events_resolve_to_their_actions() {
    let text = GOOD.replace(
        "f_ff_hz = 1500",
        "v_dc_pu = 1.6\nsensor_nan = \"i_b\"\nreset_enable = true",
    ) + "\n[[events]]\nt_s = 5.0\nv_dc_v = 700e3\n";
    let s = load("dc-link-events", &text).unwrap();
    let v_peak = s.design.bases.v_peak_v;
    assert_eq!(
        s.events[0].actions,
        vec![
            Action::DcLinkVoltage {
                v_dc_v: 1.6 * v_peak
            },
            Action::SensorNan {
                channel: Channel::CurrentB
            },
            Action::ResetEnable,
        ]
    );
    assert_eq!(
        s.events[1].actions,
        vec![Action::DcLinkVoltage { v_dc_v: 700e3 }]
    );
    for c in Channel::ALL {
        assert_eq!(Channel::from_name(c.name()), Some(c));
    }
}

/// `GOOD` with an LCL `[network]` table of `fields`.
fn with_network(fields: &str) -> String {
    GOOD.replace(
        "[run]",
        &format!("[network]\ntopology = \"lcl\"\n{fields}\n\n[run]"),
    )
}

const LCL_SI: &str = "c_f_f = 0.0995e-6\nr_d_ohm = 50.0\nl_fg_h = 0.2546\nr_fg_ohm = 8.0";

#[test]
fn lcl_fields_in_per_unit_give_the_si_values() {
    let si = load("lcl-si", &with_network(LCL_SI)).unwrap();
    let pu = load(
        "lcl-pu",
        &with_network("c_f_pu = 0.05\nr_d_pu = 0.03125\nl_fg_pu = 0.05\nr_fg_pu = 0.005"),
    )
    .unwrap();
    let (Topology::Lcl(a), Topology::Lcl(b)) = (si.topology, pu.topology) else {
        panic!("{:?} {:?}", si.topology, pu.topology)
    };
    let (z_base, omega) = (pu.design.bases.z_ohm, pu.design.bases.omega_rad_s);
    assert_eq!(b.c_f_f, 0.05 / (omega * z_base));
    assert_eq!(b.r_d_ohm, 0.03125 * z_base);
    assert_eq!(b.l_fg_h, 0.05 * z_base / omega);
    assert_eq!(b.r_fg_ohm, 0.005 * z_base);
    // The SI file's values are these, rounded to four digits.
    for (x, y) in [
        (a.c_f_f, b.c_f_f),
        (a.r_d_ohm, b.r_d_ohm),
        (a.l_fg_h, b.l_fg_h),
        (a.r_fg_ohm, b.r_fg_ohm),
    ] {
        assert!((x / y - 1.0).abs() < 1e-3, "{x} {y}");
    }
}

#[test]
fn lcl_fields_are_refused_both_ways_missing_or_without_the_lcl_by_name() {
    let e = load(
        "lcl-both",
        &with_network(&format!("{LCL_SI}\nc_f_pu = 0.05")),
    )
    .unwrap_err();
    assert_names(
        &e,
        "lcl-both.toml",
        "network.c_f_pu",
        "give `c_f_f` or `c_f_pu`, not both",
    );
    let e = load(
        "lcl-missing",
        &with_network("c_f_pu = 0.05\nr_d_ohm = 50.0\nl_fg_pu = 0.05"),
    )
    .unwrap_err();
    assert_names(
        &e,
        "lcl-missing.toml",
        "network.r_fg_ohm",
        "missing: give `r_fg_ohm` [ohm] or `r_fg_pu`",
    );
    let e = load(
        "lcl-bad",
        &with_network("c_f_pu = 0\nr_d_ohm = 50.0\nl_fg_pu = 0.05\nr_fg_ohm = 8.0"),
    )
    .unwrap_err();
    assert_names(&e, "lcl-bad.toml", "network.c_f_pu", "c_f_f");
    let e = load(
        "l-with-lcl-field",
        &GOOD.replace(
            "[run]",
            "[network]\ntopology = \"l\"\nl_fg_pu = 0.05\n\n[run]",
        ),
    )
    .unwrap_err();
    assert_names(
        &e,
        "l-with-lcl-field.toml",
        "network.l_fg_pu",
        "topology = \"lcl\"",
    );
}

#[test]
fn an_override_may_give_an_lcl_quantity_in_the_other_unit() {
    let scratch = Scratch::new("lcl-set");
    let path = scratch.write("scenarios/lcl-set.toml", &with_network(LCL_SI));
    let s =
        Scenario::load_with(&path, &sets(&["network.c_f_pu=0.1", "network.r_fg_pu=0"])).unwrap();
    let Topology::Lcl(p) = s.topology else {
        panic!("{:?}", s.topology)
    };
    let (z_base, omega) = (s.design.bases.z_ohm, s.design.bases.omega_rad_s);
    assert_eq!(p.c_f_f, 0.1 / (omega * z_base));
    assert_eq!((p.r_fg_ohm, p.r_d_ohm, p.l_fg_h), (0.0, 50.0, 0.2546));
    // Both units set by --set is refused as in a file.
    let e = Scenario::load_with(&path, &sets(&["network.c_f_pu=0.1", "network.c_f_f=1e-7"]))
        .unwrap_err();
    assert_eq!(e.field.as_deref(), Some("network.c_f_pu"), "{e}");
}
