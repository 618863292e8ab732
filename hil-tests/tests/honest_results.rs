//! The simulator says when a result is not what was asked for:
//! two tables.
//!
//! 1. `WARNING_CASES`: scenarios under `hil-tests/fixtures/honest/` whose
//!    `plant-sim run --json` must carry the listed warning kinds (and the
//!    text output the warnings block), and whose `plant-sim stability`
//!    answers as listed: with the limited operating point's diagnosis
//!    instead of a Newton residual, or (`--time-domain`) with no agreement
//!    over zero segments.
//! 2. `RESOURCE_CASES`: command lines whose output would not fit, refused
//!    up front (exit status 2, the estimate on stderr) instead of aborting
//!    on an allocation failure.
//!
//! Add a case: a row (and a fixture).

use hil_tests::check::{assert_all_passed, Bound, RowResult};
use hil_tests::workspace;
use std::process::Command;

/// What `plant-sim stability` must answer.
#[derive(Clone, Copy)]
enum Stability {
    /// Not checked.
    Skip,
    /// Exit 1 with the diagnosis (the warning kind) on stderr.
    Diagnosis(&'static str),
    /// With `--time-domain`: exit 0, `all_agree` null.
    NoAgreementOverNothing,
}

struct WarningCase {
    file: &'static str,
    warnings: &'static [&'static str],
    stability: Stability,
}

const WARNING_CASES: &[WarningCase] = &[
    WarningCase {
        file: "limited-2mw-690v-scr3.toml",
        warnings: &["operating_point_limited", "reference_not_reached"],
        stability: Stability::Diagnosis("operating_point_limited"),
    },
    WarningCase {
        file: "mismatch-400kv-grid-690v-converter.toml",
        warnings: &["grid_converter_mismatch", "tripped_before_analysis"],
        stability: Stability::Skip,
    },
    WarningCase {
        file: "mismatch-60hz-grid-50hz-converter.toml",
        warnings: &["grid_converter_mismatch"],
        stability: Stability::Skip,
    },
    WarningCase {
        file: "trips-before-settle.toml",
        warnings: &["tripped_before_analysis"],
        stability: Stability::NoAgreementOverNothing,
    },
];

struct ResourceCase {
    what: &'static str,
    /// The command line after the binary; `SCENARIO` stands for
    /// `sim-imc-ff50.toml`, `OUT` for a scratch directory.
    args: &'static [&'static str],
    stderr: &'static str,
}

const RESOURCE_CASES: &[ResourceCase] = &[
    ResourceCase {
        what: "duration 1e9 s (aborted allocating 64 TB)",
        args: &["run", "SCENARIO", "--out", "OUT", "--duration", "1e9"],
        stderr: "the CSV would be about",
    },
    ResourceCase {
        what: "admittance at 1e11 frequencies",
        args: &["admittance", "SCENARIO", "--points", "100000000000"],
        stderr: "is not in 1..=1000000",
    },
    ResourceCase {
        what: "a fault campaign of 1e12 cases per scenario",
        args: &["faults", "--splits", "1000000000000"],
        stderr: "is not in 1..=10000",
    },
];

fn flag(b: bool) -> f64 {
    f64::from(u8::from(b))
}

#[test]
fn results_that_are_not_what_was_asked_for_carry_warnings() {
    let bin = workspace::plant_sim_binary().expect("plant-sim builds");
    let out = std::env::temp_dir().join("hil-honest-results");
    let results: Vec<RowResult> = WARNING_CASES
        .iter()
        .map(|case| {
            let mut r = RowResult::new(case.file, case.warnings.join(", "));
            let path = workspace::fixture("honest").join(case.file);
            let run = |json: bool| {
                let mut c = Command::new(&bin);
                c.arg("run").arg(&path).arg("--out").arg(&out);
                if json {
                    c.arg("--json");
                }
                c.output()
            };
            match (run(true), run(false)) {
                (Ok(j), Ok(t)) => {
                    let v: serde_json::Value =
                        serde_json::from_slice(&j.stdout).unwrap_or_default();
                    let kinds: Vec<&str> = v["warnings"]
                        .as_array()
                        .map(|a| a.iter().filter_map(|w| w["kind"].as_str()).collect())
                        .unwrap_or_default();
                    r.note(format!("warnings: {kinds:?}"));
                    for k in case.warnings {
                        r.check(
                            format!("run --json: warning {k}"),
                            flag(kinds.contains(k)),
                            Bound::Equal(1.0),
                            "",
                        );
                    }
                    let text = String::from_utf8_lossy(&t.stdout);
                    r.check(
                        "run: the text output frames the warnings",
                        flag(text.contains("WARNING")),
                        Bound::Equal(1.0),
                        "",
                    );
                }
                (Err(e), _) | (_, Err(e)) => {
                    r.error = Some(format!("cannot run {}: {e}", bin.display()))
                }
            }
            match case.stability {
                Stability::Skip => {}
                Stability::Diagnosis(kind) => {
                    if let Ok(o) = Command::new(&bin).arg("stability").arg(&path).output() {
                        let stderr = String::from_utf8_lossy(&o.stderr);
                        r.note(format!("stability: {}", stderr.trim()));
                        r.check(
                            "stability: exit status 1",
                            f64::from(o.status.code().unwrap_or(-1)),
                            Bound::Equal(1.0),
                            "",
                        );
                        r.check(
                            format!("stability: the diagnosis is {kind}"),
                            flag(stderr.contains(kind)),
                            Bound::Equal(1.0),
                            "",
                        );
                    }
                }
                Stability::NoAgreementOverNothing => {
                    if let Ok(o) = Command::new(&bin)
                        .args(["stability", "--time-domain", "--json"])
                        .arg(&path)
                        .output()
                    {
                        let v: serde_json::Value =
                            serde_json::from_slice(&o.stdout).unwrap_or_default();
                        r.check(
                            "stability --time-domain: exit status 0",
                            f64::from(o.status.code().unwrap_or(-1)),
                            Bound::Equal(0.0),
                            "",
                        );
                        r.check(
                            "stability --time-domain: no segment",
                            flag(v["time_domain"].as_array().is_some_and(Vec::is_empty)),
                            Bound::Equal(1.0),
                            "",
                        );
                        r.check(
                            "stability --time-domain: all_agree is null",
                            flag(v["all_agree"].is_null() && v.get("all_agree").is_some()),
                            Bound::Equal(1.0),
                            "",
                        );
                    }
                }
            }
            r
        })
        .collect();
    assert_all_passed("honest results", &results);
}

#[test]
fn output_that_would_not_fit_is_refused_up_front() {
    let bin = workspace::plant_sim_binary().expect("plant-sim builds");
    let scenario = workspace::scenario("sim-imc-ff50.toml");
    let out = std::env::temp_dir().join("hil-honest-resources");
    let results: Vec<RowResult> = RESOURCE_CASES
        .iter()
        .map(|case| {
            let mut r = RowResult::new(case.what, case.args.join(" "));
            let args = case.args.iter().map(|a| match *a {
                "SCENARIO" => scenario.as_os_str(),
                "OUT" => out.as_os_str(),
                a => std::ffi::OsStr::new(a),
            });
            match Command::new(&bin).args(args).output() {
                Ok(o) => {
                    let stderr = String::from_utf8_lossy(&o.stderr);
                    r.note(format!("stderr: {}", stderr.trim()));
                    r.check(
                        "exit status (2 = bad input)",
                        f64::from(o.status.code().unwrap_or(-1)),
                        Bound::Equal(2.0),
                        "",
                    );
                    r.check(
                        format!("stderr contains {:?}", case.stderr),
                        flag(stderr.contains(case.stderr)),
                        Bound::Equal(1.0),
                        "",
                    );
                }
                Err(e) => r.error = Some(format!("cannot run {}: {e}", bin.display())),
            }
            r
        })
        .collect();
    assert_all_passed("bounded resources", &results);
}
