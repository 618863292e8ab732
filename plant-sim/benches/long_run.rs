//! Whole-process time of a long `plant-sim run` against the time of its
//! engine alone: the 1 h Table I run (`sim-imc-ff50`, 14.4 M control
//! periods) with the CSV decimated to 1 kHz (`--decimate 4`; target within
//! 2x the engine) and at full rate (4 kHz; target within 5x), and with
//! `--plot`.
//!
//! `cargo bench -p plant-sim --bench long_run` (`LONG_RUN_S=600` for a
//! shorter run). The engine alone is `Engine::run_for` with nothing
//! recorded, in this process; each `plant-sim run` is the release binary
//! in a child process, writing to a scratch directory. Both wall time and
//! CPU time (user + system, from `/proc/self/stat`) are printed: on a shared
//! machine the wall time carries the others' load, the CPU time does not
//! (but it counts the two cores `run` uses, the engine's and the
//! analysis's and writer's, added together).

use plant_sim::engine::Engine;
use plant_sim::scenario::Scenario;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

/// CPU time \[s\] (user + system) of this process (`children = false`) or
/// of its waited-for children, from `/proc/self/stat` (Linux; in units of
/// `USER_HZ`, 100 per second); NaN elsewhere.
fn cpu_s(children: bool) -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // The fields after the command name (which is in parentheses):
    // state is field 3, utime 14, stime 15, cutime 16, cstime 17.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<f64> = rest
        .split_whitespace()
        .map(|x| x.parse().unwrap_or(f64::NAN))
        .collect();
    let at = |field: usize| f.get(field - 3).copied().unwrap_or(f64::NAN);
    let ticks = if children {
        at(16) + at(17)
    } else {
        at(14) + at(15)
    };
    ticks / 100.0
}

/// Wall and CPU time \[s\] of `f`, measured by `cpu`.
fn timed(children: bool, f: impl FnOnce()) -> (f64, f64) {
    let (c0, t0) = (cpu_s(children), Instant::now());
    f();
    (t0.elapsed().as_secs_f64(), cpu_s(children) - c0)
}

fn main() {
    let duration_s: f64 = std::env::var("LONG_RUN_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3600.0);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let file = root.join("params/scenarios/sim-imc-ff50.toml");
    let scenario = Scenario::load(&file)
        .and_then(|s| s.with_duration(duration_s))
        .unwrap_or_else(|e| panic!("{e}"));
    let ticks = scenario.ticks();

    let (engine_wall, engine_cpu) = timed(false, || {
        let mut engine = Engine::<f32>::new(&scenario).expect("the scenario runs");
        engine.run_for(ticks, |_| {}).expect("the run completes");
    });
    println!(
        "engine alone, {} s of Table I ({ticks} periods): {engine_wall:.2} s wall, {engine_cpu:.2} s CPU",
        duration_s
    );

    let out = std::env::temp_dir().join("plant-sim-bench-long-run");
    let bin = env!("CARGO_BIN_EXE_plant-sim");
    let duration = duration_s.to_string();
    for (what, extra, target) in [
        ("--decimate 4 (1 kHz CSV)", &["--decimate", "4"][..], 2.0),
        ("full rate (4 kHz CSV)", &[][..], 5.0),
        (
            "--decimate 4 --plot",
            &["--decimate", "4", "--plot"][..],
            2.0,
        ),
        (
            "--decimate 4 --format parquet",
            &["--decimate", "4", "--format", "parquet"][..],
            2.0,
        ),
    ] {
        let (wall, cpu) = timed(true, || {
            let status = Command::new(bin)
                .arg("run")
                .arg(&file)
                .args(["--duration", &duration, "--out"])
                .arg(&out)
                .args(extra)
                .output()
                .expect("plant-sim runs");
            assert!(
                status.status.success(),
                "{}",
                String::from_utf8_lossy(&status.stderr)
            );
        });
        println!(
            "plant-sim run {what}: {wall:.2} s wall ({:.2}x the engine, target {target}x), \
             {cpu:.2} s CPU ({:.2}x)",
            wall / engine_wall,
            cpu / engine_cpu
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}
