//! Processor-in-the-loop (PIL): the firmware's `Controller<f32>` on an
//! emulated Cortex-M4F, checked bit for bit against the same controller on
//! the host, and timed in instructions per tick.
//!
//! The pieces, in the order a run uses them:
//!
//! 1. [`Pil::get`] builds the image `hil-tests/pil-target` for
//!    `thumbv7em-none-eabihf` (into `target/pil`) and finds
//!    `qemu-system-arm`; without either it skips (or fails in CI, see there).
//! 2. A [`Script`] (a row of a table: parameter set, VA design, events)
//!    is played by [`record`] on the host in closed loop with a [`PlantModel`]:
//!    the host's controller (the protocol's [`Machine`], the same code the
//!    image runs) answers every tick, the plant turns the duties into the
//!    next measurements. The result is a [`Recording`]: the requests and the
//!    host's replies.
//! 3. [`Pil::run`] replays the requests on the image under QEMU and returns
//!    its replies; [`first_mismatch`] compares them word for word.
//! 4. With timing on, each tick reply also carries SysTick counts, which
//!    [`Timing`] turns into instructions per tick; [`CostReport`] sums them
//!    up per operating case.
//!
//! The recorder's plant is a trait, [`PlantModel`]; the synthetic model here,
//! [`SyntheticGrid`], drives the event and cost tables (sags, dc-link dips,
//! NaN samples that plant-sim's scenarios do not have).
//!
//! The closed loop with plant-sim's engine, on the scenarios of
//! `params/scenarios/`, is [`closed_loop`]: the image in the loop tick by
//! tick over the [`lockstep`] channel (two named pipes), or the host's
//! [`Machine`] in the loop, which records the requests for a batch replay.

pub mod closed_loop;
pub mod lockstep;
/// The wire protocol (the `gfm-pil-protocol` crate, which the image uses too).
pub use gfm_pil_protocol as protocol;

use gfm_firmware::{Feedforward, Measurements, Output, ParamError, Params, Status, VaDesign};
use protocol::{Config, HostBench, Machine, ParamSet, Record, Request};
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
pub fn build_image() -> Result<PathBuf, String> {
    let out = Command::new(tool("CARGO", "cargo"))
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
        .map_err(|e| format!("cannot start cargo: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "building the PIL image failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        ));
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
    fn spawn_qemu(&self, dir: &Path, log_path: &Path) -> Result<std::process::Child, String> {
        let log = std::fs::File::create(log_path).map_err(|e| e.to_string())?;
        let log2 = log.try_clone().map_err(|e| e.to_string())?;
        Command::new(&self.qemu)
            .current_dir(dir)
            .args(QEMU_ARGS)
            .arg("-kernel")
            .arg(&self.image)
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(log2)
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", self.qemu.display()))
    }

    /// The PIL set-up, built once per process.
    ///
    /// Returns `None`, with a message on stderr, when `qemu-system-arm` or the
    /// `thumbv7em-none-eabihf` target is missing and the environment
    /// variable `CI` is not set: a developer without QEMU still gets a green
    /// suite. In CI a missing tool panics, as does a failing build anywhere.
    pub fn get() -> Option<&'static Pil> {
        PIL.get_or_init(|| {
            let missing = missing_tools();
            if !missing.is_empty() {
                let what = missing.join(" and ");
                if std::env::var_os("CI").is_some() {
                    panic!("PIL: missing {what}; CI must install it");
                }
                // Straight to stderr, past the test harness's capture: a skip
                // must be seen.
                let _ = writeln!(
                    std::io::stderr(),
                    "PIL tests skipped: missing {what} (with CI set, this fails instead)"
                );
                return None;
            }
            let image = build_image().unwrap_or_else(|e| panic!("{e}"));
            let qemu = find_qemu().unwrap_or_else(|| panic!("qemu-system-arm vanished"));
            Some(Pil { qemu, image })
        })
        .as_ref()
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
    pub fn run(&self, requests: &[Request]) -> Result<Vec<Record>, String> {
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

    fn run_in(&self, dir: &Path, requests: &[Request]) -> Result<Vec<Record>, String> {
        let input: Vec<u8> = requests
            .iter()
            .flat_map(|r| protocol::record_to_bytes(&r.encode()))
            .collect();
        let in_name = protocol::INPUT_FILE.to_str().map_err(|e| e.to_string())?;
        let out_name = protocol::OUTPUT_FILE.to_str().map_err(|e| e.to_string())?;
        std::fs::write(dir.join(in_name), input).map_err(|e| format!("writing {in_name}: {e}"))?;
        let log_path = dir.join("qemu.log");
        let mut child = self.spawn_qemu(dir, &log_path)?;
        let deadline = Instant::now() + SESSION_TIMEOUT;
        let status = loop {
            match child.try_wait().map_err(|e| e.to_string())? {
                Some(status) => break status,
                None if Instant::now() > deadline => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(format!("QEMU did not finish within {SESSION_TIMEOUT:?}"));
                }
                None => std::thread::sleep(Duration::from_millis(5)),
            }
        };
        let log = std::fs::read_to_string(&log_path).unwrap_or_default();
        if !status.success() {
            return Err(format!("QEMU exited with {status}; its output:\n{log}"));
        }
        let bytes =
            std::fs::read(dir.join(out_name)).map_err(|e| format!("reading {out_name}: {e}"))?;
        let replies: Vec<Record> = bytes
            .chunks_exact(protocol::RECORD_BYTES)
            .map(|c| {
                let mut b = [0; protocol::RECORD_BYTES];
                b.copy_from_slice(c);
                protocol::record_from_bytes(&b)
            })
            .collect();
        if replies.len() != requests.len() {
            return Err(format!(
                "{} requests but {} replies; QEMU said:\n{log}",
                requests.len(),
                replies.len()
            ));
        }
        Ok(replies)
    }
}

fn scratch_dir() -> Result<PathBuf, String> {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("gfm-pil-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    Ok(dir)
}

// ---------------------------------------------------------------------------
// Recording: a scenario played on the host, in closed loop with a plant.

/// Where a recording's measurements come from: anything that turns the
/// controller's outputs into the next tick's measurements.
pub trait PlantModel {
    /// The measurements sampled at the start of the coming tick.
    fn measure(&mut self) -> Measurements<f32>;
    /// The converter applies this tick's output for one period; the plant
    /// advances to the next sampling instant.
    fn actuate(&mut self, out: &Output<f32>);
    /// A grid or sensor disturbance from now on.
    fn apply(&mut self, event: &Disturbance);
    /// The grid-voltage angle at the coming sampling instant \[rad\]: what a
    /// PLL would hand the controller before it is enabled.
    fn sync_angle_rad(&self) -> f32;
}

/// What happens to the grid or the sensors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Disturbance {
    /// The grid voltage's phase jumps by `rad`.
    PhaseJump {
        /// Jump \[rad\].
        rad: f64,
    },
    /// The grid voltage's amplitude becomes `pu` of nominal.
    Voltage {
        /// Amplitude \[pu\].
        pu: f64,
    },
    /// The dc-link voltage becomes `pu` of the peak phase voltage.
    DcLink {
        /// `V_dc / V_peak`.
        pu: f64,
    },
    /// The next current sample of phase a reads NaN (a sensor glitch).
    NanSample,
}

/// What happens at one tick of a scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// Something the plant does.
    Grid(Disturbance),
    /// An online feedforward retune (`set_feedforward`).
    Retune(Feedforward<f32>),
    /// New power references.
    PowerReferences {
        /// `P_r` \[pu\].
        p_r_pu: f32,
        /// `Q_r` \[pu\].
        q_r_pu: f32,
    },
    /// `reset`, then `set_angle` to the grid, then `enable`.
    ResetEnable,
    /// Timing from now on with this many repeats (0: off).
    Timing(u32),
}

/// What the image's controller is built from.
// A handful per test run, passed by value: the size difference is harmless.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Configuration {
    /// A built-in set with its VA design, feedforward and delay compensation
    /// (one `CONFIGURE`).
    Builtin(Config),
    /// Any parameter set, a user's own converter (`LOAD_PARAMS` records and
    /// `CONFIGURE_LOADED`); the image runs `Params::<f32>::from_f64` of it.
    User(Params<f64>),
}

impl From<Config> for Configuration {
    fn from(c: Config) -> Self {
        Configuration::Builtin(c)
    }
}

impl Configuration {
    /// The `f32` parameters both sides build their controller from.
    pub fn params(&self) -> Params<f32> {
        match self {
            Configuration::Builtin(c) => c.params(),
            Configuration::User(p) => Params::from_f64(p),
        }
    }

    /// The set in `f64` (for the plant).
    pub fn params_f64(&self) -> Params<f64> {
        match self {
            Configuration::Builtin(c) => {
                let mut p = c.set.params();
                p.va = c.va;
                p.feedforward = c.feedforward.cast();
                p.delay_compensation = c.delay_compensation;
                p
            }
            Configuration::User(p) => *p,
        }
    }

    /// The requests that build the controller.
    pub fn requests(&self) -> Vec<Request> {
        match self {
            Configuration::Builtin(c) => vec![Request::Configure(*c)],
            Configuration::User(p) => protocol::configure_params(&Params::from_f64(p)).to_vec(),
        }
    }
}

/// One row of a scenario table.
#[derive(Clone, Debug)]
pub struct Script {
    /// Name in reports.
    pub name: &'static str,
    /// Controller configuration.
    pub config: Configuration,
    /// Initial `P_r` \[pu\].
    pub p_r_pu: f32,
    /// Initial `Q_r` \[pu\].
    pub q_r_pu: f32,
    /// Ticks to run.
    pub ticks: usize,
    /// Events, at a fraction of the run in `[0, 1)`.
    pub events: Vec<(f64, Event)>,
}

impl Script {
    /// The events that fall on tick `n`.
    fn events_at(&self, n: usize) -> impl Iterator<Item = &Event> {
        let ticks = self.ticks as f64;
        self.events
            .iter()
            .filter(move |(at, _)| (at * ticks).round() as usize == n)
            .map(|(_, e)| e)
    }
}

/// A scenario played on the host: the requests, and the host's replies.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    /// What the image is sent.
    pub requests: Vec<Request>,
    /// What the host's controller answered to each.
    pub expected: Vec<Record>,
}

impl Recording {
    fn push<B: protocol::Bench>(&mut self, m: &mut Machine<B>, r: Request) -> Record {
        let reply = m.handle(&r);
        self.requests.push(r);
        self.expected.push(reply);
        reply
    }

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

/// Plays `s` on the host in closed loop with `plant`.
///
/// Each tick: the scenario's events for that tick, then the plant's
/// measurements go to the host controller, whose output the plant applies.
pub fn record(s: &Script, plant: &mut impl PlantModel) -> Recording {
    let mut m = Machine::new(HostBench);
    let mut rec = Recording::default();
    let setup = std::iter::once(Request::Info)
        .chain(s.config.requests())
        .chain([
            Request::SetPowerReferences {
                p_r_pu: s.p_r_pu,
                q_r_pu: s.q_r_pu,
            },
            Request::SetAngle {
                theta_rad: plant.sync_angle_rad(),
            },
            Request::Enable,
        ]);
    for r in setup {
        rec.push(&mut m, r);
    }
    for n in 0..s.ticks {
        for e in s.events_at(n) {
            match *e {
                Event::Grid(g) => plant.apply(&g),
                Event::Retune(ff) => {
                    rec.push(&mut m, Request::SetFeedforward(ff));
                }
                Event::PowerReferences { p_r_pu, q_r_pu } => {
                    rec.push(&mut m, Request::SetPowerReferences { p_r_pu, q_r_pu });
                }
                Event::ResetEnable => {
                    rec.push(&mut m, Request::Reset);
                    rec.push(
                        &mut m,
                        Request::SetAngle {
                            theta_rad: plant.sync_angle_rad(),
                        },
                    );
                    rec.push(&mut m, Request::Enable);
                }
                Event::Timing(repeats) => {
                    rec.push(&mut m, Request::Timing { repeats });
                }
            }
        }
        let reply = rec.push(&mut m, Request::Tick(plant.measure()));
        plant.actuate(&TickReply::from_record(&reply).output());
    }
    rec.push(&mut m, Request::End);
    rec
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
// A synthetic plant with the events plant-sim's scenarios do not have.

/// A stiff three-phase grid behind the converter's filter `L_f`, `R_f`:
/// the averaged converter voltage `e = (d - mean d) V_dc` (zero sequence
/// dropped) drives `L_f di/dt = e - v - R_f i`, integrated exactly over one
/// period with `e` and `v` held; `v` is a balanced sine at `f_base` whose
/// amplitude and phase the events change. Measurements carry a small
/// deterministic noise (0.1 % of the bases), so that many low-order bits
/// of the inputs vary. Computed in `f64`, sampled as `f32`.
#[derive(Clone, Debug)]
pub struct SyntheticGrid {
    v_peak_v: f64,
    i_peak_a: f64,
    v_dc_v: f64,
    omega_rad_s: f64,
    ts_s: f64,
    decay: f64,
    r_f_ohm: f64,
    theta_rad: f64,
    amplitude_pu: f64,
    i_abc_a: [f64; 3],
    nan_next: bool,
    noise: u64,
}

impl SyntheticGrid {
    /// Dc-link voltage in units of the peak phase voltage.
    pub const V_DC_PU: f64 = 2.45;

    /// The grid for a built-in parameter set, at angle `theta0_rad`.
    pub fn new(set: ParamSet, theta0_rad: f64) -> Self {
        Self::for_params(&set.params(), theta0_rad).expect("built-in sets validate")
    }

    /// The grid for any parameter set (its filter, bases and sampling),
    /// at angle `theta0_rad`; the set's validation error if it is refused.
    pub fn for_params(params: &Params<f64>, theta0_rad: f64) -> Result<Self, ParamError> {
        let d = params.design()?;
        Ok(Self {
            v_peak_v: d.bases.v_peak_v,
            i_peak_a: d.bases.i_peak_a,
            v_dc_v: Self::V_DC_PU * d.bases.v_peak_v,
            omega_rad_s: d.bases.omega_rad_s,
            ts_s: d.ts_s,
            decay: (-d.r_f_ohm / d.l_f_h * d.ts_s).exp(),
            r_f_ohm: d.r_f_ohm,
            theta_rad: theta0_rad,
            amplitude_pu: 1.0,
            i_abc_a: [0.0; 3],
            nan_next: false,
            noise: 0x2545_f491_4f6c_dd1d,
        })
    }

    fn grid_voltage(&self) -> [f64; 3] {
        let t = 2.0 * std::f64::consts::FRAC_PI_3;
        let a = self.amplitude_pu * self.v_peak_v;
        [
            a * self.theta_rad.cos(),
            a * (self.theta_rad - t).cos(),
            a * (self.theta_rad + t).cos(),
        ]
    }

    /// Uniform in `[-1, 1)` (xorshift64).
    fn noise(&mut self) -> f64 {
        self.noise ^= self.noise << 13;
        self.noise ^= self.noise >> 7;
        self.noise ^= self.noise << 17;
        (self.noise >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

impl PlantModel for SyntheticGrid {
    fn measure(&mut self) -> Measurements<f32> {
        let v = self.grid_voltage();
        let mut m = Measurements {
            i_abc_a: [0.0; 3],
            v_abc_v: [0.0; 3],
            v_dc_v: (self.v_dc_v * (1.0 + 1e-3 * self.noise())) as f32,
        };
        let i = self.i_abc_a;
        let measured = m.i_abc_a.iter_mut().zip(&mut m.v_abc_v);
        for ((mi, mv), (ik, vk)) in measured.zip(i.iter().zip(&v)) {
            *mi = (ik + 1e-3 * self.i_peak_a * self.noise()) as f32;
            *mv = (vk + 1e-3 * self.v_peak_v * self.noise()) as f32;
        }
        if std::mem::take(&mut self.nan_next) {
            m.i_abc_a[0] = f32::NAN;
        }
        m
    }

    fn actuate(&mut self, out: &Output<f32>) {
        let v = self.grid_voltage();
        let mean = out.duty.iter().map(|&d| f64::from(d)).sum::<f64>() / 3.0;
        for (k, i) in self.i_abc_a.iter_mut().enumerate() {
            // Gates blocked: no drive (the crude part), the current decays.
            let e = if out.gates_enabled {
                (f64::from(out.duty[k]) - mean) * self.v_dc_v
            } else {
                v[k]
            };
            *i = self.decay * *i + (1.0 - self.decay) * (e - v[k]) / self.r_f_ohm;
        }
        self.theta_rad =
            (self.theta_rad + self.omega_rad_s * self.ts_s) % (2.0 * std::f64::consts::PI);
    }

    fn apply(&mut self, event: &Disturbance) {
        match *event {
            Disturbance::PhaseJump { rad } => self.theta_rad += rad,
            Disturbance::Voltage { pu } => self.amplitude_pu = pu,
            Disturbance::DcLink { pu } => self.v_dc_v = pu * self.v_peak_v,
            Disturbance::NanSample => self.nan_next = true,
        }
    }

    fn sync_angle_rad(&self) -> f32 {
        gfm_firmware::wrap_angle(self.theta_rad) as f32
    }
}

/// The configuration of a built-in set with the given VA design and its own
/// feedforward.
pub fn config(set: ParamSet, va: VaDesign) -> Config {
    Config {
        set,
        va,
        feedforward: set.params().feedforward.cast(),
        delay_compensation: false,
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
    use gfm_firmware::Fault;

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
            Request::Configure(config(ParamSet::TableII5kW, VaDesign::Imc)),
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

    #[test]
    fn synthetic_grid_regulates_to_the_power_reference_on_the_host() {
        for set in [ParamSet::TableI, ParamSet::TableII5kW] {
            let s = Script {
                name: "settle",
                config: config(set, VaDesign::Imc).into(),
                p_r_pu: 0.5,
                q_r_pu: 0.0,
                ticks: 20_000,
                events: vec![],
            };
            let mut plant = SyntheticGrid::new(set, 0.3);
            let rec = record(&s, &mut plant);
            let statuses: Vec<_> = rec
                .requests
                .iter()
                .zip(&rec.expected)
                .filter(|(r, _)| matches!(r, Request::Tick(_)))
                .map(|(_, e)| TickReply::from_record(e).status())
                .collect();
            assert!(
                statuses
                    .iter()
                    .all(|(s, gates)| *gates && !matches!(s, Status::Fault(_))),
                "{set:?}"
            );
            let last = TickReply::from_record(&rec.expected[rec.expected.len() - 2]).output();
            assert!(
                last.duty.iter().all(|d| (0.05..0.95).contains(d)),
                "{set:?}: {last:?}"
            );
        }
    }
}
