//! Processor-in-the-loop (PIL): the firmware's `Controller<f32>` on an
//! emulated Cortex-M4F, checked bit for bit against the same controller on
//! the host, and timed in instructions per tick.
//!
//! The pieces, in the order a run uses them:
//!
//! 1. [`Pil::get`] builds the image `hil-tests/pil-target` for
//!    `thumbv7em-none-eabihf` (into `target/pil`) and finds
//!    `qemu-system-arm`; without either it skips (or fails in CI, see there).
//! 2. A row of a table is a plant-sim [`Scenario`](plant_sim::scenario::Scenario)
//!    (`params/pil/`, `params/scenarios/`: converter, grid, events such as
//!    sags, dc-link dips, NaN samples and reset + enable), played by
//!    plant-sim's engine with the host's controller in the loop (the
//!    protocol's [`Machine`](protocol::Machine), the same code the image runs):
//!    [`closed_loop::run`] gives a [`Recording`], the requests and the
//!    host's replies.
//! 3. [`Pil::run`] replays the requests on the image under QEMU and returns
//!    its replies; [`first_mismatch`] compares them word for word.
//! 4. With timing on (a harness request, [`closed_loop::run_with`]), each
//!    tick reply also carries SysTick counts, which [`Timing`] turns into
//!    instructions per tick; [`CostReport`] sums them up per operating case.
//!
//! The image can also be in the loop itself, tick by tick over the
//! [`lockstep`] channel (two named pipes): [`closed_loop::run`] with a
//! [`lockstep::LockStep`] as the link.
//!
//! Failures are [`PilError`]s.

pub mod closed_loop;
pub mod lockstep;
/// The wire protocol (the `gfm-pil-protocol` crate, which the image uses too).
pub use gfm_pil_protocol as protocol;

pub use crate::error::PilError;
use gfm_firmware::{Output, Status};
use protocol::{Record, Request};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The Cortex-M4F target triple.
pub const THUMB_TARGET: &str = "thumbv7em-none-eabihf";

/// QEMU's arguments before `-kernel IMAGE`: the AN386 board (Cortex-M4 with
/// FPU), no display, semihosting on the host's file system, and the virtual
/// clock advanced by `2^0` ns per instruction.
pub const QEMU_ARGS: [&str; 11] = [
    "-machine",
    "mps2-an386",
    "-cpu",
    "cortex-m4",
    "-nographic",
    "-semihosting-config",
    "enable=on,target=native",
    "-icount",
    "shift=0",
    "-monitor",
    "none",
];

/// Longest a QEMU session may run before it is killed.
pub const SESSION_TIMEOUT: Duration = Duration::from_secs(300);

/// The workspace root (the parent of `hil-tests`).
pub fn workspace_root() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.parent().unwrap_or(here).to_path_buf()
}

/// The image's crate.
pub fn target_manifest() -> PathBuf {
    workspace_root().join("hil-tests/pil-target/Cargo.toml")
}

/// Where the image is built (kept apart from the host's `target/`).
pub fn target_dir() -> PathBuf {
    workspace_root().join("target/pil")
}

/// The built image.
pub fn image_path() -> PathBuf {
    target_dir()
        .join(THUMB_TARGET)
        .join("release/gfm-pil-target")
}

/// `qemu-system-arm` on `PATH`, or the file named by `PIL_QEMU` if set.
pub fn find_qemu() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("PIL_QEMU") {
        return Some(PathBuf::from(p)).filter(|p| p.is_file());
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join("qemu-system-arm"))
        .find(|p| p.is_file())
}

fn tool(var: &str, default: &str) -> PathBuf {
    std::env::var_os(var).map_or_else(|| PathBuf::from(default), PathBuf::from)
}

/// Whether the Rust standard library for [`THUMB_TARGET`] is installed.
pub fn thumb_target_installed() -> bool {
    let out = Command::new(tool("RUSTC", "rustc"))
        .args(["--print", "target-libdir", "--target", THUMB_TARGET])
        .output();
    let Ok(out) = out else { return false };
    let dir = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    out.status.success()
        && std::fs::read_dir(dir).is_ok_and(|mut d| {
            d.any(|e| e.is_ok_and(|e| e.file_name().to_string_lossy().starts_with("libcore-")))
        })
}

/// What is missing for a PIL run (empty: nothing).
pub fn missing_tools() -> Vec<String> {
    let mut missing = Vec::new();
    if find_qemu().is_none() {
        missing.push("qemu-system-arm (Debian: apt-get install qemu-system-arm)".to_string());
    }
    if !thumb_target_installed() {
        missing.push(format!(
            "the Rust target {THUMB_TARGET} (rustup target add {THUMB_TARGET})"
        ));
    }
    missing
}

/// Builds the image with cargo; its path.
pub fn build_image() -> Result<PathBuf, PilError> {
    let cargo = tool("CARGO", "cargo");
    let out = Command::new(&cargo)
        .current_dir(workspace_root())
        .args([
            "build",
            "--release",
            "--target",
            THUMB_TARGET,
            "--manifest-path",
        ])
        .arg(target_manifest())
        .arg("--target-dir")
        .arg(target_dir())
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .output()
        .map_err(|e| PilError::Spawn {
            program: cargo,
            reason: e.to_string(),
        })?;
    if !out.status.success() {
        return Err(PilError::Build {
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        });
    }
    Ok(image_path())
}

/// A built image and the QEMU to run it.
#[derive(Debug)]
pub struct Pil {
    qemu: PathBuf,
    image: PathBuf,
}

static PIL: OnceLock<Option<Pil>> = OnceLock::new();

impl Pil {
    /// Starts QEMU on the image in `dir`, its console going to `log_path`.
    fn spawn_qemu(&self, dir: &Path, log_path: &Path) -> Result<std::process::Child, PilError> {
        let log = std::fs::File::create(log_path).map_err(|e| PilError::io(log_path, &e))?;
        let log2 = log.try_clone().map_err(|e| PilError::io(log_path, &e))?;
        Command::new(&self.qemu)
            .current_dir(dir)
            .args(QEMU_ARGS)
            .arg("-kernel")
            .arg(&self.image)
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(log2)
            .spawn()
            .map_err(|e| PilError::Spawn {
                program: self.qemu.clone(),
                reason: e.to_string(),
            })
    }

    /// The PIL set-up, built once per process.
    ///
    /// Returns `None`, with a message on stderr, when `qemu-system-arm` or the
    /// `thumbv7em-none-eabihf` target is missing and the environment
    /// variable `CI` is not set: a developer without QEMU still gets a green
    /// suite. In CI a missing tool panics, as does a failing build anywhere.
    pub fn get() -> Option<&'static Pil> {
        PIL.get_or_init(|| match Pil::new() {
            Ok(pil) => Some(pil),
            Err(e @ PilError::ToolsMissing(_)) if std::env::var_os("CI").is_none() => {
                // Straight to stderr, past the test harness's capture: a skip
                // must be seen.
                let _ = writeln!(
                    std::io::stderr(),
                    "PIL tests skipped: {e} (with CI set, this fails instead)"
                );
                None
            }
            Err(e @ PilError::ToolsMissing(_)) => panic!("{e}; CI must install it"),
            Err(e) => panic!("{e}"),
        })
        .as_ref()
    }

    /// Builds the image and finds QEMU: [`PilError::ToolsMissing`] when
    /// QEMU or the target is not installed, or why the build failed.
    pub fn new() -> Result<Pil, PilError> {
        let missing = missing_tools();
        if !missing.is_empty() {
            return Err(PilError::ToolsMissing(missing));
        }
        let image = build_image()?;
        let qemu = find_qemu().ok_or_else(|| PilError::ToolsMissing(missing_tools()))?;
        Ok(Pil { qemu, image })
    }

    /// The image.
    pub fn image(&self) -> &Path {
        &self.image
    }

    /// Runs one QEMU session on `requests` (which must end with
    /// [`Request::End`]); the image's replies, one per request.
    ///
    /// The session runs in a fresh directory under the system's temporary
    /// directory, removed afterwards unless the environment variable
    /// `PIL_KEEP` is set (then its path is printed, and `pil-in.bin` there
    /// can be replayed by hand: `docs/pil.md`).
    pub fn run(&self, requests: &[Request]) -> Result<Vec<Record>, PilError> {
        let dir = scratch_dir()?;
        let result = self.run_in(&dir, requests);
        if std::env::var_os("PIL_KEEP").is_some() {
            let configs = requests
                .iter()
                .filter(|r| matches!(r, Request::Configure(_) | Request::ConfigureLoaded));
            let what = configs
                .map(|r| format!("{r:?}"))
                .collect::<Vec<_>>()
                .join("; ");
            let _ = writeln!(
                std::io::stderr(),
                "PIL session kept in {}: {what}",
                dir.display()
            );
        } else {
            let _ = std::fs::remove_dir_all(&dir);
        }
        result
    }

    fn run_in(&self, dir: &Path, requests: &[Request]) -> Result<Vec<Record>, PilError> {
        let input: Vec<u8> = requests
            .iter()
            .flat_map(|r| protocol::record_to_bytes(&r.encode()))
            .collect();
        let (in_path, out_path) = (
            session_file(dir, protocol::INPUT_FILE),
            session_file(dir, protocol::OUTPUT_FILE),
        );
        std::fs::write(&in_path, input).map_err(|e| PilError::io(&in_path, &e))?;
        let log_path = dir.join("qemu.log");
        let mut child = self.spawn_qemu(dir, &log_path)?;
        let deadline = Instant::now() + SESSION_TIMEOUT;
        let log = || std::fs::read_to_string(&log_path).unwrap_or_default();
        let status = loop {
            match child.try_wait() {
                Ok(Some(status)) => break status,
                Ok(None) if Instant::now() <= deadline => {
                    std::thread::sleep(Duration::from_millis(5))
                }
                Ok(None) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(PilError::Timeout {
                        limit: SESSION_TIMEOUT,
                        log: log(),
                    });
                }
                Err(e) => {
                    return Err(PilError::Spawn {
                        program: self.qemu.clone(),
                        reason: format!("waiting for it: {e}"),
                    })
                }
            }
        };
        if !status.success() {
            return Err(PilError::QemuFailed {
                status: status.to_string(),
                log: log(),
            });
        }
        let bytes = std::fs::read(&out_path).map_err(|e| PilError::io(&out_path, &e))?;
        let replies: Vec<Record> = bytes
            .chunks_exact(protocol::RECORD_BYTES)
            .map(|c| {
                let mut b = [0; protocol::RECORD_BYTES];
                b.copy_from_slice(c);
                protocol::record_from_bytes(&b)
            })
            .collect();
        if replies.len() != requests.len() {
            return Err(PilError::ReplyCount {
                requests: requests.len(),
                replies: replies.len(),
                log: log(),
            });
        }
        Ok(replies)
    }
}

/// `name` (one of the protocol's file names) in the session directory `dir`.
fn session_file(dir: &Path, name: &std::ffi::CStr) -> PathBuf {
    dir.join(name.to_string_lossy().as_ref())
}

fn scratch_dir() -> Result<PathBuf, PilError> {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("gfm-pil-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| PilError::io(&dir, &e))?;
    Ok(dir)
}

// ---------------------------------------------------------------------------
// Recordings: a scenario played on the host, then on the image.

/// A scenario played on the host: the requests, and the host's replies.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    /// What the image is sent.
    pub requests: Vec<Request>,
    /// What the host's controller answered to each.
    pub expected: Vec<Record>,
}

impl Recording {
    /// Number of `TICK` requests.
    pub fn ticks(&self) -> usize {
        self.requests
            .iter()
            .filter(|r| matches!(r, Request::Tick(_)))
            .count()
    }

    /// How many of the host's ticks fell in each [`Case`].
    pub fn cases(&self) -> std::collections::BTreeMap<Case, usize> {
        let mut counts = std::collections::BTreeMap::new();
        let mut first = false;
        for (req, reply) in self.requests.iter().zip(&self.expected) {
            match req {
                Request::Enable => first = true,
                Request::Tick(_) => {
                    let case = Case::of(TickReply::from_record(reply).status().0, first);
                    *counts.entry(case).or_insert(0) += 1;
                    first = false;
                }
                _ => {}
            }
        }
        counts
    }
}

/// Where image and host first disagree.
#[derive(Clone, Debug, PartialEq)]
pub struct Mismatch {
    /// Index of the request.
    pub index: usize,
    /// Ticks before it.
    pub tick: usize,
    /// The request.
    pub request: Request,
    /// The host's reply.
    pub expected: Record,
    /// The image's reply.
    pub actual: Record,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "request {} (after {} ticks): {:?}",
            self.index, self.tick, self.request
        )?;
        writeln!(f, "  host:  {}", hex_words(&self.expected))?;
        write!(f, "  image: {}", hex_words(&self.actual))
    }
}

fn hex_words(r: &Record) -> String {
    r.iter().fold(String::new(), |mut s, w| {
        let _ = write!(s, "{w:08x} ");
        s
    })
}

/// The first reply in which the image's words differ from the host's
/// (bench-only words, such as counts, aside).
pub fn first_mismatch(rec: &Recording, actual: &[Record]) -> Option<Mismatch> {
    let mut tick = 0;
    for (index, ((req, exp), act)) in rec
        .requests
        .iter()
        .zip(&rec.expected)
        .zip(actual)
        .enumerate()
    {
        if protocol::comparable(exp) != protocol::comparable(act) {
            return Some(Mismatch {
                index,
                tick,
                request: *req,
                expected: *exp,
                actual: *act,
            });
        }
        tick += usize::from(matches!(req, Request::Tick(_)));
    }
    None
}

/// A decoded `TICK` reply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickReply {
    /// Duties, `e_d`, `e_q` (bits), status word.
    pub words: [u32; 6],
    /// SysTick counts ([`protocol::NO_TIMING`] if untimed).
    pub counts: u32,
}

impl TickReply {
    /// From a `TICK` reply record.
    pub fn from_record(r: &Record) -> Self {
        let mut words = [0; 6];
        words.copy_from_slice(&r[1..7]);
        Self {
            words,
            counts: r[7],
        }
    }

    /// The controller output it carries.
    pub fn output(&self) -> Output<f32> {
        let f = |k: usize| f32::from_bits(self.words[k]);
        let (status, gates_enabled) = self.status();
        Output {
            duty: [f(0), f(1), f(2)],
            gates_enabled,
            e_ref_dq_v: gfm_firmware::Complex::new(f(3), f(4)),
            status,
        }
    }

    /// Status and gate flag.
    pub fn status(&self) -> (Status, bool) {
        protocol::status_from_word(self.words[5]).unwrap_or((Status::Disabled, false))
    }
}

// ---------------------------------------------------------------------------
// Timing.

/// SysTick as an instruction counter, calibrated on the image.
///
/// `CALIBRATE n` times a loop of `2 n` instructions (`subs`, `bne`). Two of
/// them, `n_1 < n_2`, give the instructions per SysTick count,
/// `2 (n_2 - n_1) / (c_2 - c_1)`, free of the constant set-up; under
/// `-icount shift=0` on the AN386 (25 MHz SysTick clock, 1 ns per
/// instruction) it is 40.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// Instructions per SysTick count.
    pub instructions_per_count: f64,
    /// Repeats per timed tick.
    pub repeats: u32,
    /// SysTick counts of `repeats` empty calls.
    pub empty_counts: u32,
}

/// Loop counts of the two calibration runs.
pub const CALIBRATION_LOOPS: [u32; 2] = [1_000_000, 3_000_000];

/// Repeats per timed tick: with fewer than 161 the rounding to whole
/// instructions is no longer guaranteed (see [`Timing::instructions`]).
pub const REPEATS: u32 = 161;

impl Timing {
    /// Instructions per count from the replies to `CALIBRATE n_1`, `CALIBRATE n_2`.
    pub fn instructions_per_count(c1: &Record, c2: &Record) -> f64 {
        2.0 * f64::from(c2[1] - c1[1]) / f64::from(c2[2] - c1[2])
    }

    /// Instructions of one call of the timed function (`tick_into`, from its
    /// first instruction to its return): `((c - c_0) k) / R + 1`, with `c`
    /// and `c_0` the counts of the tick and of the empty function (whose
    /// body is one `bx lr`), `k` instructions per count and `R` repeats.
    /// Each count is within one count of the truth, so the estimate is
    /// within `2 k / R` instructions: below one half for `R >= 161`, and it
    /// is rounded. `None` for an untimed tick.
    pub fn instructions(&self, counts: u32) -> Option<u32> {
        if counts == protocol::NO_TIMING || self.repeats == 0 {
            return None;
        }
        let diff = f64::from(counts) - f64::from(self.empty_counts);
        Some(
            (diff * self.instructions_per_count / f64::from(self.repeats) + 1.0)
                .round()
                .max(0.0) as u32,
        )
    }

    /// The bound on the error of [`Timing::instructions`] before rounding.
    pub fn error_bound(&self) -> f64 {
        2.0 * self.instructions_per_count / f64::from(self.repeats.max(1))
    }
}

/// Operating cases of the cost report.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Case {
    /// The first tick after `enable` (it primes the filters).
    FirstTick,
    /// `Status::Running`.
    Normal,
    /// `Status::Limiting` with only the current reference limited.
    CurrentLimiting,
    /// `Status::Limiting` with only the voltage reference limited.
    VoltageLimiting,
    /// `Status::Limiting` with both limited.
    BothLimiting,
    /// `Status::Fault` (the tripping tick and the latched ones) and
    /// `Status::Waiting` (tripped, restart pending).
    Fault,
    /// `Status::Disabled` and `Status::Synchronising` (no control computed).
    Disabled,
}

impl Case {
    fn of(status: Status, first_after_enable: bool) -> Self {
        match status {
            _ if first_after_enable => Case::FirstTick,
            Status::Running => Case::Normal,
            Status::Limiting {
                current: true,
                voltage: false,
            } => Case::CurrentLimiting,
            Status::Limiting {
                current: false,
                voltage: true,
            } => Case::VoltageLimiting,
            Status::Limiting { .. } => Case::BothLimiting,
            Status::Fault(_) | Status::Waiting(_) => Case::Fault,
            Status::Disabled | Status::Synchronising => Case::Disabled,
        }
    }

    /// Name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Case::FirstTick => "first tick after enable",
            Case::Normal => "normal",
            Case::CurrentLimiting => "current limiting",
            Case::VoltageLimiting => "voltage limiting",
            Case::BothLimiting => "current and voltage limiting",
            Case::Fault => "fault",
            Case::Disabled => "disabled",
        }
    }
}

/// Instructions per tick of one case: count, mean, max.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cost {
    /// Timed ticks.
    pub ticks: usize,
    /// Mean instructions per tick.
    pub mean: f64,
    /// Most instructions in one tick.
    pub max: u32,
    /// Fewest instructions in one tick.
    pub min: u32,
}

/// Instructions per tick per case, of one script run on the image.
#[derive(Clone, Debug, PartialEq)]
pub struct CostReport {
    /// Script name.
    pub name: &'static str,
    /// Timing used.
    pub timing: Timing,
    /// Per case, in [`Case`] order.
    pub cases: Vec<(Case, Cost)>,
}

impl CostReport {
    /// Sums up the timed ticks of `rec` replayed as `actual`;
    /// `instructions_per_count` from the calibration.
    pub fn new(
        name: &'static str,
        rec: &Recording,
        actual: &[Record],
        instructions_per_count: f64,
    ) -> Self {
        let mut timing = Timing {
            instructions_per_count,
            repeats: 0,
            empty_counts: 0,
        };
        let mut per_case: std::collections::BTreeMap<Case, Vec<u32>> = Default::default();
        let mut first = false;
        for (req, reply) in rec.requests.iter().zip(actual) {
            match req {
                Request::Timing { .. } => {
                    timing.repeats = reply[1];
                    timing.empty_counts = reply[2];
                }
                Request::Enable => first = true,
                Request::Tick(_) => {
                    let t = TickReply::from_record(reply);
                    if let Some(n) = timing.instructions(t.counts) {
                        per_case
                            .entry(Case::of(t.status().0, first))
                            .or_default()
                            .push(n);
                    }
                    first = false;
                }
                _ => {}
            }
        }
        let cases = per_case
            .into_iter()
            .map(|(case, v)| {
                let mean = v.iter().map(|&n| f64::from(n)).sum::<f64>() / v.len() as f64;
                let max = v.iter().copied().max().unwrap_or(0);
                let min = v.iter().copied().min().unwrap_or(0);
                (
                    case,
                    Cost {
                        ticks: v.len(),
                        mean,
                        max,
                        min,
                    },
                )
            })
            .collect();
        Self {
            name,
            timing,
            cases,
        }
    }

    /// The cost of one case, if it occurred.
    pub fn case(&self, case: Case) -> Option<Cost> {
        self.cases
            .iter()
            .find(|(c, _)| *c == case)
            .map(|(_, cost)| *cost)
    }

    /// Most instructions in any tick of the run.
    pub fn worst(&self) -> u32 {
        self.cases.iter().map(|(_, c)| c.max).max().unwrap_or(0)
    }

    /// A Markdown table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{}\n\n| case | ticks | mean | min | max |\n|---|---:|---:|---:|---:|\n",
            self.name
        );
        for (case, c) in &self.cases {
            let _ = writeln!(
                s,
                "| {} | {} | {:.1} | {} | {} |",
                case.name(),
                c.ticks,
                c.mean,
                c.min,
                c.max
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::protocol::*;
    use super::*;
    use gfm_firmware::{Fault, Feedforward, Measurements, Params, VaDesign};

    #[test]
    fn every_request_survives_the_wire() {
        let m = Measurements {
            i_abc_a: [1.0, -2.5, f32::NAN],
            v_abc_v: [3.0, f32::INFINITY, -0.0],
            v_dc_v: 800.0,
        };
        let requests = [
            Request::End,
            Request::Info,
            Request::Calibrate { n: 77 },
            Request::Configure(Config {
                set: ParamSet::TableII5kW,
                va: VaDesign::Imc,
                feedforward: Feedforward::LowPass { f_ff_hz: 150.0 },
                delay_compensation: false,
            }),
            Request::Configure(Config {
                set: ParamSet::TableI,
                va: VaDesign::Conventional,
                feedforward: Feedforward::Unfiltered,
                delay_compensation: true,
            }),
            Request::SetPowerReferences {
                p_r_pu: 0.5,
                q_r_pu: -0.25,
            },
            Request::SetAngle { theta_rad: 1.25 },
            Request::Enable,
            Request::Disable,
            Request::Reset,
            Request::SetFeedforward(Feedforward::LowPass { f_ff_hz: 1500.0 }),
            Request::SetFeedforward(Feedforward::Off),
            Request::Timing { repeats: 161 },
        ];
        for r in requests {
            let bytes = record_to_bytes(&r.encode());
            assert_eq!(Request::decode(&record_from_bytes(&bytes)), Some(r));
        }
        // NaN != NaN, so the tick is checked on its bits.
        let Some(Request::Tick(back)) = Request::decode(&Request::Tick(m).encode()) else {
            panic!("tick lost")
        };
        assert_eq!(measurement_words(&back), measurement_words(&m));
    }

    #[test]
    fn status_words_round_trip_for_every_status() {
        let mut all = vec![Status::Disabled, Status::Running];
        for (current, voltage) in [(true, false), (false, true), (true, true)] {
            all.push(Status::Limiting { current, voltage });
        }
        for f in [
            Fault::NonFiniteMeasurement,
            Fault::Overcurrent,
            Fault::VoltageOutOfRange,
            Fault::DcLinkOutOfRange,
            Fault::NonFiniteState,
        ] {
            all.push(Status::Fault(f));
            all.push(Status::Waiting(f));
        }
        all.push(Status::Synchronising);
        for s in all {
            for gates in [false, true] {
                assert_eq!(status_from_word(status_word(s, gates)), Some((s, gates)));
            }
        }
    }

    #[test]
    fn unknown_records_are_refused() {
        assert_eq!(Request::decode(&[99, 0, 0, 0, 0, 0, 0, 0]), None);
        assert_eq!(Request::decode(&[op::CONFIGURE, 7, 0, 0, 0, 0, 0, 0]), None);
        assert_eq!(
            error_reply(&[99, 1, 2, 3, 4, 5, 6, 7])[..2],
            [op::ERROR, 99]
        );
    }

    #[test]
    fn timing_rounds_to_the_exact_count_within_its_error_bound() {
        // A tick of n instructions in a harness of h + R o instructions:
        // whatever the phase of SysTick, the estimate rounds back to n.
        let (k, r) = (40u64, u64::from(REPEATS));
        let (h, o) = (23u64, 9u64);
        for n in [29u64, 700, 1234, 1499] {
            for phase in 0..k {
                let count = |insns: u64| ((phase + insns) / k - phase / k) as u32;
                let t = Timing {
                    instructions_per_count: k as f64,
                    repeats: r as u32,
                    empty_counts: count(h + r * (o + 1)),
                };
                // The empty function is one instruction; `tick_into` is n.
                let c = count(h + r * (o + n));
                assert_eq!(t.instructions(c), Some(n as u32), "n = {n}, phase {phase}");
            }
        }
        let t = Timing {
            instructions_per_count: 40.0,
            repeats: REPEATS,
            empty_counts: 0,
        };
        assert!(t.error_bound() < 0.5);
        assert_eq!(t.instructions(NO_TIMING), None);
    }

    #[test]
    fn any_parameter_set_travels_word_for_word_and_builds_the_same_controller() {
        use gfm_firmware::{Controller, TABLE_I, TABLE_II_5KW};
        let mut user = TABLE_II_5KW;
        user.s_base_va = 12e3;
        user.f_pq_filter_hz = 20.0;
        user.va = VaDesign::Conventional;
        user.delay_compensation = true;
        for (k, ff) in [
            Feedforward::Off,
            Feedforward::Unfiltered,
            Feedforward::LowPass { f_ff_hz: 333.0 },
        ]
        .into_iter()
        .enumerate()
        {
            for base in [TABLE_I, TABLE_II_5KW, user] {
                let p = Params::<f32>::from_f64(&Params {
                    feedforward: ff.cast(),
                    ..base
                });
                let w = protocol::params_words(&p);
                assert_eq!(protocol::params_from_words(&w), Some(p), "case {k}");
                let mut m = Machine::new(HostBench);
                let requests = protocol::configure_params(&p);
                for r in &requests {
                    // Through the wire format, as the image sees them.
                    let r = Request::decode(&r.encode()).expect("decodes");
                    assert_eq!(m.handle(&r)[1], 0, "{r:?}");
                }
                let c = Controller::new(&p).unwrap();
                assert_eq!(m.controller().map(|c| *c.design()), Some(*c.design()));
            }
        }
        // Out of range, and words that are no parameter set.
        let mut m = Machine::new(HostBench);
        let bad = Request::LoadParams {
            offset: protocol::PARAM_WORDS as u32,
            words: [0; protocol::PARAM_WORDS_PER_RECORD],
        };
        assert_eq!(m.handle(&bad)[1], 1);
        // The word of the VA design (the one a change of design changes): 9
        // is none.
        let imc = Params::<f32>::from_f64(&TABLE_I);
        let conventional = Params {
            va: VaDesign::Conventional,
            ..imc
        };
        let (a, b) = (
            protocol::params_words(&imc),
            protocol::params_words(&conventional),
        );
        let va_word = (0..protocol::PARAM_WORDS).find(|&k| a[k] != b[k]).unwrap();
        let offset = va_word / protocol::PARAM_WORDS_PER_RECORD * protocol::PARAM_WORDS_PER_RECORD;
        let mut words = [0; protocol::PARAM_WORDS_PER_RECORD];
        words[va_word - offset] = 9;
        let unknown_va = Request::LoadParams {
            offset: offset as u32,
            words,
        };
        assert_eq!(m.handle(&unknown_va)[1], 0);
        assert_eq!(
            m.handle(&Request::ConfigureLoaded)[1],
            protocol::BAD_PARAM_WORDS
        );
        // A refused field is reported as for `CONFIGURE`.
        let mut p = Params::<f32>::from_f64(&TABLE_I);
        p.l_f_pu = -1.0;
        let replies: Vec<_> = protocol::configure_params(&p)
            .iter()
            .map(|r| m.handle(r)[1])
            .collect();
        assert_eq!(replies.last(), Some(&(1 + gfm_firmware::Param::LF as u32)));
    }
}
