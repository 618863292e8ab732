//! The C program `c/gfm_closed_loop.c`, built against the static library
//! and run, gives bit for bit the outputs of the Rust `Controller::<f32>`
//! replaying its calls and measurements.
//!
//! - host: built with `cc` against the host staticlib, 20 000 ticks for
//!   Table II 5 kW, Table I and a user's parameter set;
//! - Cortex-M4F: built with `arm-none-eabi-gcc` (newlib, semihosting)
//!   against the `thumbv7em-none-eabihf` staticlib and run on QEMU's
//!   `mps2-an386`, as the PIL does.
//!
//! A missing tool skips a test with a line on stderr, unless `CI` is set.

use gfm_firmware::{Controller, Fault, Feedforward, Measurements, Status, Supervisor};
use gfm_firmware_c::{GfmController, GfmOutput, GfmParams};
use std::path::{Path, PathBuf};
use std::process::Command;

const TICKS: usize = 20_000;

fn crate_dir() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `<target>/<profile>` of the running test (`<target>/<profile>/deps/<test>`).
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    exe.parent()
        .and_then(Path::parent)
        .expect("test in <target>/<profile>/deps")
        .to_owned()
}

fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// `true` when the test may go on; `false` (skip) when a tool is missing
/// outside CI. Panics in CI.
fn require(tools: &[&str]) -> bool {
    let missing: Vec<_> = tools.iter().filter(|t| !have(t)).collect();
    if missing.is_empty() {
        return true;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "C program test: missing {missing:?} (CI is set, so this fails)"
    );
    eprintln!("C program test skipped: missing {missing:?}");
    false
}

fn run(cmd: &mut Command) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .take(40)
            .collect::<Vec<_>>()
            .join("\n")
    );
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

/// [`run`] with the program's stdout and stderr written to files
/// (`<out>.stdout`, `<out>.stderr`) instead of pipes: QEMU's semihosting
/// writes to its stdout without blocking, so whatever a full pipe cannot take
/// is lost when the reader falls behind (on a loaded machine, whole blocks of
/// ticks), while a file takes every write.
fn run_to_file(cmd: &mut Command, out: &Path) -> String {
    let stdout_path = out.with_extension("stdout");
    let stderr_path = out.with_extension("stderr");
    let create = |p: &Path| {
        std::fs::File::create(p).unwrap_or_else(|e| panic!("cannot create {}: {e}", p.display()))
    };
    let status = cmd
        .stdin(std::process::Stdio::null())
        .stdout(create(&stdout_path))
        .stderr(create(&stderr_path))
        .status()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    let read =
        |p: &Path| std::fs::read(p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()));
    let stdout = read(&stdout_path);
    assert!(
        status.success(),
        "{cmd:?} failed ({status}):\n{}\n{}",
        String::from_utf8_lossy(&read(&stderr_path)),
        String::from_utf8_lossy(&stdout)
            .lines()
            .take(40)
            .collect::<Vec<_>>()
            .join("\n")
    );
    String::from_utf8(stdout).expect("UTF-8 output")
}

fn cargo_build_staticlib(target: Option<&str>) -> PathBuf {
    let profile_dir = profile_dir();
    let target_dir = profile_dir.parent().expect("target directory").to_owned();
    let release = profile_dir.file_name().is_some_and(|n| n == "release");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(crate_dir())
        .args([
            "build",
            "--quiet",
            "-p",
            "gfm-firmware-c",
            "--lib",
            "--target-dir",
        ])
        .arg(&target_dir)
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS");
    let dir = match target {
        // The image a control application would ship: release.
        Some(t) => {
            cmd.args(["--release", "--target", t]);
            target_dir.join(t).join("release")
        }
        None if release => {
            cmd.arg("--release");
            profile_dir
        }
        None => {
            cmd.args(["--profile", "test"]);
            profile_dir
        }
    };
    run(&mut cmd);
    dir.join("libgfm_firmware_c.a")
}

/// A directory for the C builds.
fn out_dir() -> PathBuf {
    let d = profile_dir().join("c-abi");
    std::fs::create_dir_all(&d).expect("create c-abi dir");
    d
}

fn hex(s: &str) -> u32 {
    u32::from_str_radix(s, 16).unwrap_or_else(|e| panic!("bad hex word {s:?}: {e}"))
}

fn f(s: &str) -> f32 {
    f32::from_bits(hex(s))
}

/// The parameter set from the `P` line's words, field by field in the
/// order of the C struct.
fn params_from_words(w: &[u32]) -> GfmParams {
    assert_eq!(w.len() * 4, std::mem::size_of::<GfmParams>());
    let g = |k: usize| f32::from_bits(w[k]);
    GfmParams {
        s_base_va: g(0),
        v_base_ll_rms_v: g(1),
        f_base_hz: g(2),
        l_f_pu: g(3),
        r_f_pu: g(4),
        f_s_hz: g(5),
        l_v_pu: g(6),
        r_v_pu: g(7),
        f_ireg_hz: g(8),
        f_ff_hz: g(9),
        f_pqreg_hz: g(10),
        f_pq_filter_hz: g(11),
        va_design: w[12],
        i_ref_limit_pu: g(13),
        i_trip_pu: g(14),
        e0_pu: g(15),
        e_min_pu: g(16),
        e_max_pu: g(17),
        f_dev_max_hz: g(18),
        v_meas_max_pu: g(19),
        v_dc_min_pu: g(20),
        v_dc_max_pu: g(21),
        delay_compensation: w[22],
        ramp_pu_per_s: g(23),
        f_pll_hz: g(24),
        t_restart_s: g(25),
        restart_max: w[26],
        restart_window_s: g(27),
        x_g_est_pu: g(28),
    }
}

/// What the replay saw, to show the run exercised every path.
#[derive(Debug, Default)]
struct Coverage {
    ticks: usize,
    running: usize,
    current_limited: usize,
    fault: usize,
    disabled: usize,
    /// Synchronising ticks before the first running tick (start()).
    synchronising_at_start: usize,
    /// Synchronising ticks after a trip (the automatic restart).
    synchronising_after_trip: usize,
    waiting: usize,
    /// Ticks with the references in force below those set while running
    /// (the ramp).
    ramping: usize,
    /// Most restarts taken in a window.
    restarts: u32,
    refused_calls: usize,
}

fn fault_code(f: Fault) -> u32 {
    match f {
        Fault::NonFiniteMeasurement => 1,
        Fault::Overcurrent => 2,
        Fault::VoltageOutOfRange => 3,
        Fault::DcLinkOutOfRange => 4,
        Fault::NonFiniteState => 5,
        #[allow(unreachable_patterns)]
        _ => 255,
    }
}

/// The C status and fault codes of a Rust output (the header's values).
fn codes(s: Status) -> (u32, u32, u32, u32) {
    let fault = fault_code;
    match s {
        Status::Disabled => (0, 0, 0, 0),
        Status::Running => (1, 0, 0, 0),
        Status::Limiting { current, voltage } => (2, 0, u32::from(current), u32::from(voltage)),
        Status::Fault(f) => (3, fault(f), 0, 0),
        Status::Synchronising => (4, 0, 0, 0),
        Status::Waiting(f) => (5, fault(f), 0, 0),
        #[allow(unreachable_patterns)]
        _ => (255, 0, 0, 0),
    }
}

/// The C supervisor state and fault codes (the header's values).
fn supervisor_codes(s: Supervisor) -> (u32, u32) {
    match s {
        Supervisor::Disabled => (0, 0),
        Supervisor::Synchronising => (1, 0),
        Supervisor::Running => (2, 0),
        Supervisor::Waiting { fault } => (3, fault_code(fault)),
        Supervisor::Latched { fault } => (4, fault_code(fault)),
    }
}

/// Replays the program's transcript on the Rust controller; panics at the
/// first difference.
fn replay(transcript: &str, expect_ticks: usize) -> Coverage {
    let mut lines = transcript.lines().peekable();
    let layout: Vec<usize> = lines
        .next()
        .and_then(|l| l.strip_prefix("L "))
        .expect("L line first")
        .split(' ')
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(
        layout[..3],
        [
            std::mem::size_of::<GfmController>(),
            std::mem::size_of::<GfmParams>(),
            std::mem::size_of::<GfmOutput>()
        ],
        "struct sizes: C vs Rust"
    );
    assert_eq!(layout[3], gfm_firmware_c::GFM_ABI_VERSION as usize);
    let words: Vec<u32> = lines
        .next()
        .and_then(|l| l.strip_prefix("P "))
        .expect("P line second")
        .split(' ')
        .map(hex)
        .collect();
    let gp = params_from_words(&words);
    let params = gp.to_params().expect("known VA design");
    let mut c = Controller::<f32>::new(&params).expect("the program's set validates");
    let mut cov = Coverage::default();
    let mut last_refusal: Option<String> = None;
    for line in lines {
        let w: Vec<&str> = line.split(' ').collect();
        match w[0] {
            "C" => {
                let (n, name, a, b, result) = (w[1], w[2], f(w[3]), f(w[4]), w[5]);
                let rust: Result<(), String> = match name {
                    "enable_uninitialised" => {
                        assert_eq!(result, "-3", "tick {n}: {line}");
                        continue;
                    }
                    "validate" | "init" => Ok(()),
                    "set_angle" => {
                        c.set_angle(a);
                        Ok(())
                    }
                    "enable" => {
                        c.enable();
                        Ok(())
                    }
                    "start" => {
                        c.start();
                        Ok(())
                    }
                    "reset" => {
                        c.reset();
                        Ok(())
                    }
                    "set_power_references" => {
                        c.set_power_references(a, b).map_err(|e| e.to_string())
                    }
                    "set_feedforward" => c
                        .set_feedforward(Feedforward::from_f_ff_hz(a))
                        .map_err(|e| e.to_string()),
                    other => panic!("unknown call {other}"),
                };
                let want = if rust.is_ok() { "0" } else { "-4" };
                assert_eq!(result, want, "tick {n}: {line} (Rust: {rust:?})");
                if let Err(msg) = rust {
                    cov.refused_calls += 1;
                    last_refusal = Some(msg);
                }
            }
            "E" => {
                let msg = w[4..].join(" ");
                assert_eq!(Some(msg), last_refusal.take(), "{line}");
            }
            "T" => {
                let n: usize = w[1].parse().unwrap();
                assert_eq!(n, cov.ticks, "ticks in order");
                let m = Measurements {
                    i_abc_a: [f(w[2]), f(w[3]), f(w[4])],
                    v_abc_v: [f(w[5]), f(w[6]), f(w[7])],
                    v_dc_v: f(w[8]),
                };
                let o = c.tick(&m);
                let (status, fault, cl, vl) = codes(o.status);
                let (sv, sv_fault) = supervisor_codes(c.supervisor());
                let budget = c.restart_budget();
                let (p_r, q_r) = c.power_references_in_force();
                let rust = format!(
                    "{:08x} {:08x} {:08x} {} {:08x} {:08x} {status} {fault} {cl} {vl} \
                     {sv} {sv_fault} {} {} {:08x} {:08x}",
                    o.duty[0].to_bits(),
                    o.duty[1].to_bits(),
                    o.duty[2].to_bits(),
                    u32::from(o.gates_enabled),
                    o.e_ref_dq_v.re.to_bits(),
                    o.e_ref_dq_v.im.to_bits(),
                    budget.used,
                    budget.window_left,
                    p_r.to_bits(),
                    q_r.to_bits(),
                );
                assert_eq!(w[9..].join(" "), rust, "tick {n}: C (left) vs Rust (right)");
                cov.ticks += 1;
                match o.status {
                    Status::Running => cov.running += 1,
                    Status::Limiting { current: true, .. } => cov.current_limited += 1,
                    Status::Fault(_) => cov.fault += 1,
                    Status::Disabled => cov.disabled += 1,
                    Status::Synchronising if cov.fault == 0 && cov.running == 0 => {
                        cov.synchronising_at_start += 1
                    }
                    Status::Synchronising if cov.fault > 0 => cov.synchronising_after_trip += 1,
                    Status::Waiting(_) => cov.waiting += 1,
                    _ => {}
                }
                let (target_p, _) = c.power_references();
                if o.gates_enabled && p_r.abs() < target_p.abs() {
                    cov.ramping += 1;
                }
                cov.restarts = cov.restarts.max(budget.used);
            }
            "X" => {
                assert_eq!(w[1].parse::<usize>().unwrap(), expect_ticks);
            }
            other => panic!("unknown line {other:?}: {line}"),
        }
    }
    assert_eq!(cov.ticks, expect_ticks, "every tick printed");
    cov
}

fn check_coverage(set: &str, cov: &Coverage) {
    eprintln!("{set}: {cov:?}");
    assert!(cov.running > 1000, "{set}: {cov:?}");
    assert!(
        cov.current_limited > 0,
        "{set}: the sag limits the current: {cov:?}"
    );
    assert!(cov.fault > 0 && cov.disabled == 0, "{set}: {cov:?}");
    assert!(
        cov.synchronising_at_start > 0,
        "{set}: start() synchronises first: {cov:?}"
    );
    assert!(
        cov.waiting > 0 && cov.synchronising_after_trip > 0 && cov.restarts == 1,
        "{set}: the overcurrent trip restarts automatically: {cov:?}"
    );
    assert!(cov.ramping > 0, "{set}: the references ramp: {cov:?}");
    assert_eq!(cov.refused_calls, 2, "{set}: the two refused calls");
}

const SETS: [&str; 3] = ["table-ii-5kw", "table-i", "user"];

/// The warnings every build of the C program is clean of.
const C_FLAGS: [&str; 6] = [
    "-std=c99",
    "-O2",
    "-Wall",
    "-Wextra",
    "-Wpedantic",
    "-Werror",
];

/// Runs the program (`transcript_of(set)`) for every set and replays it.
fn check_every_set(transcript_of: impl Fn(&str) -> String) {
    for set in SETS {
        let cov = replay(&transcript_of(set), TICKS);
        check_coverage(set, &cov);
    }
}

#[test]
fn host_c_program_matches_rust_tick_bit_for_bit() {
    if !require(&["cc"]) {
        return;
    }
    let lib = cargo_build_staticlib(None);
    let exe = out_dir().join("gfm_closed_loop");
    run(Command::new("cc")
        .args(C_FLAGS)
        .arg("-I")
        .arg(crate_dir().join("include"))
        .arg(crate_dir().join("c/gfm_closed_loop.c"))
        .arg(&lib)
        .args(["-lm", "-lpthread", "-ldl", "-o"])
        .arg(&exe));
    check_every_set(|set| run(Command::new(&exe).args([set, &TICKS.to_string()])));
}

#[test]
fn cross_compiled_c_program_on_qemu_cortex_m4f_matches_rust_tick_bit_for_bit() {
    if !require(&["arm-none-eabi-gcc", "qemu-system-arm"]) {
        return;
    }
    let lib = cargo_build_staticlib(Some("thumbv7em-none-eabihf"));
    let elf = out_dir().join("gfm_closed_loop-mps2-an386.elf");
    let board = crate_dir().join("c/mps2-an386");
    run(Command::new("arm-none-eabi-gcc")
        .args(C_FLAGS)
        .args([
            "-mcpu=cortex-m4",
            "-mthumb",
            "-mfloat-abi=hard",
            "-mfpu=fpv4-sp-d16",
        ])
        .args([
            "--specs=rdimon.specs",
            "-Wl,--gc-sections",
            "-Wl,--no-warn-rwx-segments",
        ])
        .arg("-I")
        .arg(crate_dir().join("include"))
        .arg("-T")
        .arg(board.join("mps2-an386.ld"))
        .arg(board.join("startup.c"))
        .arg(crate_dir().join("c/gfm_closed_loop.c"))
        .arg(&lib)
        .args(["-lm", "-o"])
        .arg(&elf));
    check_every_set(|set| {
        run_to_file(
            Command::new("qemu-system-arm")
                .args(["-machine", "mps2-an386", "-cpu", "cortex-m4", "-nographic"])
                .args(["-monitor", "none", "-semihosting-config"])
                .arg(format!(
                    "enable=on,target=native,arg=gfm_closed_loop,arg={set},arg={TICKS}"
                ))
                .arg("-kernel")
                .arg(&elf),
            &out_dir().join(format!("qemu-{set}")),
        )
    });
}
