//! Whole-process time of a long `plant-sim run` against the time of its
//! engine alone, for the two long runs of the streaming targets: the 1 h
//! Table I run (`sim-imc-ff50`, 14.4 M control periods at 4 kHz) and the
//! 60 s Table II run (`lab-imc-ff150`, 3 M periods at 50 kHz). Each is
//! written at full rate (target within 5x the engine) and decimated to
//! 1 kHz (target within 2x), as CSV and as Parquet, and decimated with
//! `--plot`.
//!
//! `cargo bench -p plant-sim --bench long_run`. `LONG_RUN_S` and
//! `LONG_RUN_TABLE_II_S` shorten the runs (defaults 3600 and 60),
//! `LONG_RUN_OUT` picks the scratch directory the files go to (default the
//! system's temporary directory; its filesystem is printed, as the full
//! rate CSVs are 1 to 6 GB). The engine alone is `Engine::run_for` with
//! nothing recorded, in this process; each `plant-sim run` is the release
//! binary in a child process. Printed for each: wall time, CPU time (user +
//! system, from `/proc/self/stat`), both against the engine's, the child's
//! peak RSS (`VmHWM` from `/proc/PID/status`, read every 10 ms while it
//! runs), the file's size and the 1-minute load average at its end. On a
//! shared machine the wall time carries the others' load, the CPU time
//! does not (but it adds up the threads `run` uses: the engine's, the
//! segment analysis's and the writer's).

use plant_sim::engine::Engine;
use plant_sim::scenario::Scenario;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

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

/// Peak resident set \[MB\] of process `pid` so far (`VmHWM`); NaN when
/// unreadable.
fn peak_rss_mb(pid: u32) -> f64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb * 1024.0 / 1e6)
}

/// The 1-minute load average (`/proc/loadavg`); NaN elsewhere.
fn load_1min() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse().ok()))
        .unwrap_or(f64::NAN)
}

/// The filesystem type `dir` is on (the longest mount point above it in
/// `/proc/mounts`), or `?`.
fn filesystem(dir: &Path) -> String {
    let dir = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    std::fs::read_to_string("/proc/mounts")
        .ok()
        .and_then(|m| {
            m.lines()
                .filter_map(|l| {
                    let f: Vec<&str> = l.split_whitespace().collect();
                    (f.len() > 2 && dir.starts_with(f[1])).then(|| (f[1].len(), f[2].to_owned()))
                })
                .max()
                .map(|(_, fs)| fs)
        })
        .unwrap_or_else(|| "?".into())
}

/// One long run: the scenario, its duration and the decimation to 1 kHz.
struct LongRun {
    what: &'static str,
    file: &'static str,
    duration_s: f64,
}

/// Times the engine alone for `run`, then `plant-sim run` on it at full
/// rate and at 1 kHz, as CSV and as Parquet, and at 1 kHz with `--plot`.
fn bench(root: &Path, out: &Path, run: &LongRun) {
    let file = root.join(run.file);
    let scenario = Scenario::load(&file)
        .and_then(|s| s.with_duration(run.duration_s))
        .unwrap_or_else(|e| panic!("{e}"));
    let ticks = scenario.ticks();
    let (c0, t0) = (cpu_s(false), Instant::now());
    let mut engine = Engine::<f32>::new(&scenario).expect("the scenario runs");
    engine.run_for(ticks, |_| {}).expect("the run completes");
    let (engine_wall, engine_cpu) = (t0.elapsed().as_secs_f64(), cpu_s(false) - c0);
    println!(
        "{}, {} s ({ticks} periods): engine alone {engine_wall:.2} s wall, {engine_cpu:.2} s CPU \
         (load {:.2})",
        run.what,
        run.duration_s,
        load_1min()
    );

    let bin = env!("CARGO_BIN_EXE_plant-sim");
    let duration = run.duration_s.to_string();
    let per_khz = ((1e-3 / scenario.ts_s()).round() as u64).max(1).to_string();
    let decimated = format!("--decimate {per_khz} (1 kHz)");
    let d = ["--decimate", per_khz.as_str()];
    let cases: [(String, Vec<&str>, &str, f64); 5] = [
        ("full rate CSV".into(), vec![], "csv", 5.0),
        (format!("{decimated} CSV"), d.to_vec(), "csv", 2.0),
        (
            "full rate parquet".into(),
            vec!["--format", "parquet"],
            "parquet",
            5.0,
        ),
        (
            format!("{decimated} parquet"),
            [&d[..], &["--format", "parquet"]].concat(),
            "parquet",
            2.0,
        ),
        (
            format!("{decimated} CSV --plot"),
            [&d[..], &["--plot"]].concat(),
            "csv",
            2.0,
        ),
    ];
    for (what, extra, ext, target) in cases {
        let _ = std::fs::remove_dir_all(out);
        let (c0, t0) = (cpu_s(true), Instant::now());
        let mut child = Command::new(bin)
            .arg("run")
            .arg(&file)
            .args(["--duration", &duration, "--out"])
            .arg(out)
            .args(&extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("plant-sim starts");
        let mut rss_mb = f64::NAN;
        let status = loop {
            if let Some(status) = child.try_wait().expect("plant-sim runs") {
                break status;
            }
            let now = peak_rss_mb(child.id());
            if now.is_finite() {
                rss_mb = now;
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let (wall, cpu) = (t0.elapsed().as_secs_f64(), cpu_s(true) - c0);
        if !status.success() {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            panic!("plant-sim run {what} failed: {err}");
        }
        let bytes = std::fs::metadata(out.join(format!("{}.{ext}", scenario.name)))
            .map_or(f64::NAN, |m| m.len() as f64);
        println!(
            "  {what}: {wall:.2} s wall ({:.2}x the engine, target {target}x), {cpu:.2} s CPU \
             ({:.2}x), peak RSS {rss_mb:.0} MB, {:.0} MB file (load {:.2})",
            wall / engine_wall,
            cpu / engine_cpu,
            bytes / 1e6,
            load_1min()
        );
    }
    let _ = std::fs::remove_dir_all(out);
}

fn main() {
    let env_s = |name: &str, default: f64| {
        std::env::var(name)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(default)
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scratch = std::env::var_os("LONG_RUN_OUT").map_or_else(std::env::temp_dir, Into::into);
    let out = scratch.join("plant-sim-bench-long-run");
    println!(
        "files under {} ({})",
        scratch.display(),
        filesystem(&scratch)
    );
    for run in [
        LongRun {
            what: "Table I (sim-imc-ff50)",
            file: "params/scenarios/sim-imc-ff50.toml",
            duration_s: env_s("LONG_RUN_S", 3600.0),
        },
        LongRun {
            what: "Table II (lab-imc-ff150)",
            file: "params/scenarios/lab-imc-ff150.toml",
            duration_s: env_s("LONG_RUN_TABLE_II_S", 60.0),
        },
    ] {
        bench(&root, &out, &run);
    }
}
