//! The `plant-sim run` command as a user meets it: exit codes, the single
//! JSON object on stdout, the files it writes, and its errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_plant-sim"))
}

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../params/scenarios/{name}.toml"))
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("plant-sim-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

#[test]
fn json_mode_prints_exactly_one_object_with_the_documented_fields() {
    let out_dir = scratch("json");
    let o = run(&[
        "run",
        scenario("sim-conv-ff-step").to_str().unwrap(),
        "--json",
        "--out",
        out_dir.to_str().unwrap(),
        "--decimate",
        "4",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let stdout = text(&o.stdout);
    let mut stream = serde_json::Deserializer::from_str(&stdout).into_iter::<serde_json::Value>();
    let v = stream.next().unwrap().unwrap();
    assert!(
        stream.next().is_none(),
        "more than one JSON value: {stdout}"
    );
    assert_eq!(v["scenario"], "sim-conv-ff-step");
    assert_eq!(v["ticks"], 24_000);
    let segs = v["segments"].as_array().unwrap();
    assert_eq!(segs.len(), 3);
    for s in segs {
        for key in [
            "t_start_s",
            "t_end_s",
            "stable",
            "dominant_hz",
            "growth_per_s",
        ] {
            assert!(s.get(key).is_some(), "segment without {key}: {s}");
        }
    }
    assert_eq!(segs[2]["stable"], false);
    assert!(v["final"]["p_pu"].is_f64() && v["final"]["q_pu"].is_f64());
    // The CSV: a header row, then every 4th period.
    let csv = std::fs::read_to_string(out_dir.join("sim-conv-ff-step.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("t_s,i_d_pu,i_q_pu,v_d_pu,v_q_pu,"),
        "{header}"
    );
    assert!(header.contains("i_a_a") && header.contains("v_c_v") && header.ends_with(",status"));
    assert_eq!(lines.count(), 6000);
    let _ = std::fs::remove_dir_all(out_dir);
}

#[test]
fn plot_writes_png_and_svg_figures() {
    let out_dir = scratch("plot");
    let o = run(&[
        "run",
        scenario("sim-conv-ff-step").to_str().unwrap(),
        "--plot",
        "--out",
        out_dir.to_str().unwrap(),
        "--decimate",
        "100",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    for f in ["sim-conv-ff-step-dq.png", "sim-conv-ff-step-dq-zoom.png"] {
        let bytes = std::fs::read(out_dir.join(f)).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 20_000,
            "{f}"
        );
    }
    let svg = std::fs::read_to_string(out_dir.join("sim-conv-ff-step-dq.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("PCC voltage [pu]"));
    assert!(text(&o.stdout).contains("UNSTABLE"), "{}", text(&o.stdout));
    let _ = std::fs::remove_dir_all(out_dir);
}

#[test]
fn a_bad_scenario_exits_2_naming_the_file_the_field_and_the_reason() {
    let dir = scratch("bad");
    let good = std::fs::read_to_string(scenario("sim-imc-ff50")).unwrap();
    let conv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/converters/table-i.toml");
    let grid = Path::new(env!("CARGO_MANIFEST_DIR")).join("../params/grids/table-i-scr18.toml");
    let good = good
        .replace("../converters/table-i.toml", conv.to_str().unwrap())
        .replace("../grids/table-i-scr18.toml", grid.to_str().unwrap());
    let cases = [
        (
            "nyquist",
            good.replace("f_ff_hz = 50 }", "f_ff_hz = 2500 }"),
            "converter.f_ff_hz",
            "Nyquist",
        ),
        (
            "late",
            good.replace("t_s = 4.0", "t_s = 9.0"),
            "events[1].t_s",
            "outside the run",
        ),
        (
            "unknown",
            good.replace("ramp_s = 0.5", "ramp_s = 0.5\nramp = 1"),
            "ramp",
            "unknown field",
        ),
        (
            "broken",
            good.replace("[run]", "[run"),
            "bad-broken.toml",
            "TOML parse error",
        ),
    ];
    for (tag, body, field, reason) in cases {
        let path = dir.join(format!("bad-{tag}.toml"));
        std::fs::write(&path, body).unwrap();
        let o = run(&[
            "run",
            path.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{tag}: {err}");
        assert!(
            err.contains(&format!("bad-{tag}.toml")) && err.contains(field) && err.contains(reason),
            "{tag}: {err}"
        );
        assert!(!err.contains("panicked"), "{tag}: {err}");
        assert!(o.stdout.is_empty(), "{tag}: wrote to stdout");
    }
    let o = run(&["run", "/nonexistent.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let o = run(&[
        "run",
        scenario("sim-imc-ff50").to_str().unwrap(),
        "--duration",
        "3",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("--duration"));
    let o = run(&[
        "run",
        scenario("sim-imc-ff50").to_str().unwrap(),
        "--decimate",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn help_explains_every_option() {
    let o = run(&["run", "--help"]);
    assert!(o.status.success());
    let help = text(&o.stdout);
    for opt in [
        "--out",
        "--duration",
        "--json",
        "--decimate",
        "--f64",
        "--plot",
        "SCENARIO.toml",
        "dq frame",
        "growth",
    ] {
        assert!(help.contains(opt), "--help lacks {opt}:\n{help}");
    }
    let o = run(&["--help"]);
    assert!(text(&o.stdout).contains("run"));
}

#[test]
fn set_overrides_a_field_and_a_bad_one_is_refused_naming_its_key() {
    let out_dir = scratch("set");
    let sc = scenario("sim-imc-ff50");
    let o = run(&[
        "run",
        sc.to_str().unwrap(),
        "--json",
        "--out",
        out_dir.to_str().unwrap(),
        "--set",
        "run.duration_s=2.5",
        "--set",
        "events[0].t_s=1.5",
        "--set",
        "events[1].t_s=2",
        "--set",
        "grid.c_g_pu=0",
        "--decimate",
        "100",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["ticks"], 10_000);
    assert_eq!(v["segments"][1]["t_start_s"], 1.5);
    let bad = run(&["stability", sc.to_str().unwrap(), "--set", "grid.scr=-3"]);
    assert_eq!(bad.status.code(), Some(2));
    let err = text(&bad.stderr);
    assert!(err.contains("`grid.scr`"), "{err}");
    let _ = std::fs::remove_dir_all(out_dir);
}
