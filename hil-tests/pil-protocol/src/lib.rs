//! The PIL wire protocol, shared word for word by the image and the host
//! (this crate: the image `hil-tests/pil-target` and the host's
//! `hil_tests::pil` both depend on it).
//!
//! Both directions are streams of 32-byte records: eight little-endian
//! `u32` words, the first one the operation. The host writes its requests to
//! [`INPUT_FILE`] in QEMU's working directory; the image answers every
//! request with exactly one reply in [`OUTPUT_FILE`], in order, and stops at
//! [`Request::End`]. Floating-point values travel as raw IEEE bits
//! (`f32::to_bits`), NaN payloads included.
//!
//! | request | words 1.. | reply words 1.. |
//! |---|---|---|
//! | `END` | | ticks run |
//! | `INFO` | | `size_of::<Controller<f32>>()`, CPACR, FPCCR, FPDSCR, FPSCR, SYST_CALIB |
//! | `CALIBRATE` | `n` | `n`, SysTick counts of a `2 n`-instruction loop |
//! | `CONFIGURE` | set, VA design, ff kind, `f_ff`, delay comp. | result |
//! | `SET_POWER_REFERENCES` | `P_r`, `Q_r` | result |
//! | `SET_ANGLE` | `theta` | 0 |
//! | `ENABLE`, `DISABLE`, `RESET` | | 0 |
//! | `SET_FEEDFORWARD` | ff kind, `f_ff` | result |
//! | `TIMING` | repeats `R` | `R`, SysTick counts of `R` empty calls |
//! | `TICK` | `i_abc`, `v_abc`, `v_dc` | duty\[3\], `e_d`, `e_q`, status, SysTick counts of `R` ticks |
//! | `FP_PROBE` | op, `a`, `b`, `c`, FPSCR | result bits, FPSCR after (image only) |
//! | `LOAD_PARAMS` | offset `k`, 6 words of [`params_words`] from `k` | 0, or 1 for a bad offset |
//! | `CONFIGURE_LOADED` | | result (the loaded words as a [`Params`]) |
//! | `TIME_CALL` | a [`call`], `a`, `b` | the call, SysTick counts of `R` calls |
//!
//! A user's own parameter set travels as [`PARAM_RECORDS`] `LOAD_PARAMS`
//! and one `CONFIGURE_LOADED` ([`configure_params`]); the built-in sets as
//! one `CONFIGURE`.
//!
//! A result is 0 for success, `1 + Param as u32` for a refused parameter and
//! [`NOT_CONFIGURED`] before the first successful `CONFIGURE`. Without
//! timing (`R = 0`, the default) the counts word is [`NO_TIMING`].

#![no_std]

use gfm_firmware::{
    Complex, Controller, Fault, Feedforward, Measurements, Output, ParamError, Params, Status,
    VaDesign,
};
use gfm_firmware::{TABLE_I, TABLE_II_1KW, TABLE_II_5KW};

/// Words per record.
pub const WORDS: usize = 8;
/// Bytes per record.
pub const RECORD_BYTES: usize = 4 * WORDS;
/// One record.
pub type Record = [u32; WORDS];

/// Requests, read by the image from QEMU's working directory.
pub const INPUT_FILE: &core::ffi::CStr = c"pil-in.bin";
/// Replies, written by the image into QEMU's working directory.
pub const OUTPUT_FILE: &core::ffi::CStr = c"pil-out.bin";

/// Most repeats of one timed tick (the image keeps this many controller copies).
pub const MAX_REPEATS: u32 = 192;
/// Counts word of a tick run without timing.
pub const NO_TIMING: u32 = u32::MAX;
/// Result of a command that needs a controller before `CONFIGURE`.
pub const NOT_CONFIGURED: u32 = 0xFFFF;
/// Result of `CONFIGURE_LOADED` when the loaded words are no parameter set
/// (an unknown VA design or feedforward code).
pub const BAD_PARAM_WORDS: u32 = 0xFFFE;
/// Words of a parameter set on the wire ([`params_words`]), with room to
/// grow; a multiple of [`PARAM_WORDS_PER_RECORD`].
pub const PARAM_WORDS: usize = 30;
/// Words per `LOAD_PARAMS` record.
pub const PARAM_WORDS_PER_RECORD: usize = WORDS - 2;
/// `LOAD_PARAMS` records of one parameter set.
pub const PARAM_RECORDS: usize = PARAM_WORDS / PARAM_WORDS_PER_RECORD;
const _: () = assert!(PARAM_RECORDS * PARAM_WORDS_PER_RECORD == PARAM_WORDS);

/// Operation codes (word 0).
pub mod op {
    #![allow(missing_docs)]
    pub const END: u32 = 0;
    pub const INFO: u32 = 1;
    pub const CALIBRATE: u32 = 2;
    pub const CONFIGURE: u32 = 3;
    pub const SET_POWER_REFERENCES: u32 = 4;
    pub const SET_ANGLE: u32 = 5;
    pub const ENABLE: u32 = 6;
    pub const DISABLE: u32 = 7;
    pub const RESET: u32 = 8;
    pub const SET_FEEDFORWARD: u32 = 9;
    pub const TIMING: u32 = 10;
    pub const TICK: u32 = 11;
    pub const FP_PROBE: u32 = 12;
    pub const LOAD_PARAMS: u32 = 13;
    pub const CONFIGURE_LOADED: u32 = 14;
    pub const TIME_CALL: u32 = 15;
    /// Reply to a request the image could not decode: `[ERROR, request op]`.
    pub const ERROR: u32 = 0xFFFF_FFFF;
}

/// The controller calls `TIME_CALL` times, each `R` times on its own copy
/// of the controller in its present state (which the call does not change),
/// prepared by [`prepare_call`], with the arguments `a`, `b`.
pub mod call {
    /// `set_power_references(a, b)`.
    pub const SET_POWER_REFERENCES: u32 = 0;
    /// `set_feedforward(Feedforward::from_f_ff_hz(a))`.
    pub const SET_FEEDFORWARD: u32 = 1;
    /// `set_angle(a)`.
    pub const SET_ANGLE: u32 = 2;
    /// `enable()`.
    pub const ENABLE: u32 = 3;
    /// `disable()`.
    pub const DISABLE: u32 = 4;
    /// `reset()`.
    pub const RESET: u32 = 5;
    /// `start()`.
    pub const START: u32 = 6;
    /// `tick()` while synchronising: the copy is disabled and started, the
    /// tick sees the nominal PCC voltage at angle `a` (the PLL's first tick).
    pub const TICK_SYNCHRONISING: u32 = 7;
    /// `tick()` while waiting for a restart: the copy is disabled, enabled
    /// and tripped by one overcurrent tick; the timed tick sees the nominal
    /// PCC voltage at angle `a`.
    pub const TICK_WAITING: u32 = 8;
    /// Every call, with its name.
    pub const ALL: [(u32, &str); 9] = [
        (SET_POWER_REFERENCES, "set_power_references"),
        (SET_FEEDFORWARD, "set_feedforward"),
        (SET_ANGLE, "set_angle"),
        (ENABLE, "enable"),
        (DISABLE, "disable"),
        (RESET, "reset"),
        (START, "start"),
        (TICK_SYNCHRONISING, "tick (synchronising)"),
        (TICK_WAITING, "tick (waiting)"),
    ];
}

/// Puts a copy of the controller where `call` is timed (see [`call`]) and
/// gives the measurements the timed function reads: for the ticks, the
/// nominal PCC voltage at angle `a`, no current, the nominal dc link
/// (`2 V_peak`); for the other calls `a`, `b` in `i_abc_a[0]`, `[1]`.
pub fn prepare_call(c: &mut Controller<f32>, which: u32, a: f32, b: f32) -> Measurements<f32> {
    let v_peak = c.design().bases.v_peak_v;
    let phase = |k: f32| v_peak * gfm_firmware::sin_cos(a - k * 2.094_395_1).1;
    let nominal = Measurements {
        i_abc_a: [0.0; 3],
        v_abc_v: [phase(0.0), phase(1.0), phase(2.0)],
        v_dc_v: 2.0 * v_peak,
    };
    match which {
        call::TICK_SYNCHRONISING => {
            c.disable();
            c.start();
            nominal
        }
        call::TICK_WAITING => {
            c.disable();
            c.enable();
            let trip = c.design().limits.i_trip_a;
            c.tick(&Measurements {
                i_abc_a: [2.0 * trip, -trip, -trip],
                ..nominal
            });
            nominal
        }
        _ => Measurements {
            i_abc_a: [a, b, 0.0],
            ..Default::default()
        },
    }
}

/// Which built-in parameter set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamSet {
    /// Table I (100 MW, 400 kV, 4 kHz).
    TableI,
    /// Table II at 1 kW (50 kHz).
    TableII1kW,
    /// Table II at 5 kW (50 kHz).
    TableII5kW,
}

impl ParamSet {
    /// The set in `f64`, as `gfm-firmware` defines it.
    pub fn params(self) -> Params<f64> {
        match self {
            ParamSet::TableI => TABLE_I,
            ParamSet::TableII1kW => TABLE_II_1KW,
            ParamSet::TableII5kW => TABLE_II_5KW,
        }
    }

    fn code(self) -> u32 {
        self as u32
    }

    fn from_code(c: u32) -> Option<Self> {
        [ParamSet::TableI, ParamSet::TableII1kW, ParamSet::TableII5kW]
            .into_iter()
            .find(|s| s.code() == c)
    }
}

/// What `CONFIGURE` builds: a built-in set with the VA design, the
/// feedforward and the delay compensation replaced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// Base parameter set.
    pub set: ParamSet,
    /// Virtual-admittance design.
    pub va: VaDesign,
    /// Voltage feedforward.
    pub feedforward: Feedforward<f32>,
    /// Output-angle delay compensation.
    pub delay_compensation: bool,
}

impl Config {
    /// The `f32` parameters both sides build their controller from.
    pub fn params(&self) -> Params<f32> {
        let mut p = Params::<f32>::from_f64(&self.set.params());
        p.va = self.va;
        p.feedforward = self.feedforward;
        p.delay_compensation = self.delay_compensation;
        p
    }
}

fn va_code(va: VaDesign) -> u32 {
    match va {
        VaDesign::Conventional => 0,
        VaDesign::Imc => 1,
    }
}

fn va_from_code(c: u32) -> Option<VaDesign> {
    match c {
        0 => Some(VaDesign::Conventional),
        1 => Some(VaDesign::Imc),
        _ => None,
    }
}

/// `(kind, f_ff bits)`: 0 off, 1 low-pass, 2 unfiltered.
fn ff_code(ff: Feedforward<f32>) -> [u32; 2] {
    match ff {
        Feedforward::Off => [0, 0],
        Feedforward::LowPass { f_ff_hz } => [1, f_ff_hz.to_bits()],
        Feedforward::Unfiltered => [2, 0],
    }
}

fn ff_from_code(kind: u32, bits: u32) -> Option<Feedforward<f32>> {
    match kind {
        0 => Some(Feedforward::Off),
        1 => Some(Feedforward::LowPass {
            f_ff_hz: f32::from_bits(bits),
        }),
        2 => Some(Feedforward::Unfiltered),
        _ => None,
    }
}

/// How a field of a `Params<f32>` travels: floats as raw bits, the
/// feedforward as kind and `f_ff` ([`ff_code`]), the VA design as its code.
trait Wire: Sized {
    /// Writes the field's words at `w[*k..]` and advances `k`.
    fn put(&self, w: &mut [u32], k: &mut usize);
    /// Reads the field from `w[*k..]` and advances `k`; `None` for an
    /// unknown code.
    fn take(w: &[u32], k: &mut usize) -> Option<Self>;
}

fn put_word(w: &mut [u32], k: &mut usize, word: u32) {
    if let Some(dst) = w.get_mut(*k) {
        *dst = word;
    }
    *k += 1;
}

fn take_word(w: &[u32], k: &mut usize) -> Option<u32> {
    let word = w.get(*k).copied();
    *k += 1;
    word
}

impl Wire for f32 {
    fn put(&self, w: &mut [u32], k: &mut usize) {
        put_word(w, k, self.to_bits());
    }
    fn take(w: &[u32], k: &mut usize) -> Option<Self> {
        take_word(w, k).map(f32::from_bits)
    }
}

impl Wire for u32 {
    fn put(&self, w: &mut [u32], k: &mut usize) {
        put_word(w, k, *self);
    }
    fn take(w: &[u32], k: &mut usize) -> Option<Self> {
        take_word(w, k)
    }
}

impl Wire for bool {
    fn put(&self, w: &mut [u32], k: &mut usize) {
        put_word(w, k, u32::from(*self));
    }
    fn take(w: &[u32], k: &mut usize) -> Option<Self> {
        take_word(w, k).map(|b| b != 0)
    }
}

impl Wire for Feedforward<f32> {
    fn put(&self, w: &mut [u32], k: &mut usize) {
        for word in ff_code(*self) {
            put_word(w, k, word);
        }
    }
    fn take(w: &[u32], k: &mut usize) -> Option<Self> {
        let kind = take_word(w, k)?;
        ff_from_code(kind, take_word(w, k)?)
    }
}

impl Wire for VaDesign {
    fn put(&self, w: &mut [u32], k: &mut usize) {
        put_word(w, k, va_code(*self));
    }
    fn take(w: &[u32], k: &mut usize) -> Option<Self> {
        va_from_code(take_word(w, k)?)
    }
}

/// Words a field of each kind of `gfm_firmware::params_schema!` takes.
macro_rules! kind_words {
    (feedforward) => {
        2
    };
    ($kind:ident) => {
        1
    };
}

macro_rules! params_wire {
    (() $({ $(#[$doc:meta])* $field:ident $toml:ident $kind:ident $param:tt })*) => {
        /// Words a parameter set takes on the wire.
        const USED_PARAM_WORDS: usize = 0 $(+ kind_words!($kind))*;
        const _: () = assert!(USED_PARAM_WORDS <= PARAM_WORDS);

        /// A parameter set as words, every field of `gfm_firmware::params_schema!`
        /// in declaration order (`Wire`), zero-padded to [`PARAM_WORDS`].
        pub fn params_words(p: &Params<f32>) -> [u32; PARAM_WORDS] {
            let mut w = [0; PARAM_WORDS];
            let mut k = 0;
            $(p.$field.put(&mut w, &mut k);)*
            w
        }

        /// Inverse of [`params_words`]; `None` for an unknown VA design or
        /// feedforward code.
        pub fn params_from_words(w: &[u32; PARAM_WORDS]) -> Option<Params<f32>> {
            let mut k = 0;
            Some(Params {
                $($field: Wire::take(w, &mut k)?,)*
            })
        }
    };
}

gfm_firmware::params_schema!(params_wire);

/// The requests that build a controller from any parameter set: the
/// `LOAD_PARAMS` records, then `CONFIGURE_LOADED`.
pub fn configure_params(p: &Params<f32>) -> [Request; PARAM_RECORDS + 1] {
    let w = params_words(p);
    let mut out = [Request::ConfigureLoaded; PARAM_RECORDS + 1];
    for (k, (r, chunk)) in out
        .iter_mut()
        .zip(w.chunks(PARAM_WORDS_PER_RECORD))
        .enumerate()
    {
        let mut words = [0; PARAM_WORDS_PER_RECORD];
        words[..chunk.len()].copy_from_slice(chunk);
        *r = Request::LoadParams {
            offset: (k * PARAM_WORDS_PER_RECORD) as u32,
            words,
        };
    }
    out
}

/// The result word of a fallible command.
pub fn result_code(r: Result<(), ParamError>) -> u32 {
    match r {
        Ok(()) => 0,
        Err(e) => 1 + e.param as u32,
    }
}

const FAULTS: [Fault; 5] = [
    Fault::NonFiniteMeasurement,
    Fault::Overcurrent,
    Fault::VoltageOutOfRange,
    Fault::DcLinkOutOfRange,
    Fault::NonFiniteState,
];

/// Status word: bits 0-7 the kind (0 disabled, 1 running, 2 limiting,
/// 3 fault, 4 synchronising, 5 waiting for a restart), bits 8-15 the detail
/// (limiting: bit 8 current, bit 9 voltage; fault and waiting: the fault's
/// index in [`Fault`]'s declaration order), bit 16 the gates.
pub fn status_word(status: Status, gates_enabled: bool) -> u32 {
    let (kind, detail) = match status {
        Status::Disabled => (0, 0),
        Status::Running => (1, 0),
        Status::Limiting { current, voltage } => (2, u32::from(current) | u32::from(voltage) << 1),
        Status::Fault(f) => (3, fault_index(f)),
        Status::Synchronising => (4, 0),
        Status::Waiting(f) => (5, fault_index(f)),
    };
    kind | detail << 8 | u32::from(gates_enabled) << 16
}

fn fault_index(f: Fault) -> u32 {
    FAULTS.iter().position(|&g| g == f).unwrap_or(0) as u32
}

/// Inverse of [`status_word`].
pub fn status_from_word(w: u32) -> Option<(Status, bool)> {
    let detail = (w >> 8) & 0xFF;
    let status = match w & 0xFF {
        0 => Status::Disabled,
        1 => Status::Running,
        2 => Status::Limiting {
            current: detail & 1 != 0,
            voltage: detail & 2 != 0,
        },
        3 => Status::Fault(*FAULTS.get(detail as usize)?),
        4 => Status::Synchronising,
        5 => Status::Waiting(*FAULTS.get(detail as usize)?),
        _ => return None,
    };
    Some((status, w & 1 << 16 != 0))
}

/// The measurement words of a `TICK`.
pub fn measurement_words(m: &Measurements<f32>) -> [u32; 7] {
    let [ia, ib, ic] = m.i_abc_a;
    let [va, vb, vc] = m.v_abc_v;
    [ia, ib, ic, va, vb, vc, m.v_dc_v].map(f32::to_bits)
}

/// Inverse of [`measurement_words`].
pub fn measurements_from_words(w: &[u32; 7]) -> Measurements<f32> {
    let f = |k: usize| f32::from_bits(w[k]);
    Measurements {
        i_abc_a: [f(0), f(1), f(2)],
        v_abc_v: [f(3), f(4), f(5)],
        v_dc_v: f(6),
    }
}

/// The output words of a `TICK` reply (duties, `e_r`, status).
pub fn output_words(o: &Output<f32>) -> [u32; 6] {
    let [a, b, c] = o.duty.map(f32::to_bits);
    [
        a,
        b,
        c,
        o.e_ref_dq_v.re.to_bits(),
        o.e_ref_dq_v.im.to_bits(),
        status_word(o.status, o.gates_enabled),
    ]
}

/// A request (host to image).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Request {
    /// Stop: the image replies, closes its files and exits QEMU.
    End,
    /// Report sizes and control registers.
    Info,
    /// Time a loop of `2 n` instructions with SysTick.
    Calibrate {
        /// Loop count.
        n: u32,
    },
    /// Build the controller (disabled).
    Configure(Config),
    /// `Controller::set_power_references`.
    SetPowerReferences {
        /// `P_r` \[pu\].
        p_r_pu: f32,
        /// `Q_r` \[pu\].
        q_r_pu: f32,
    },
    /// `Controller::set_angle`.
    SetAngle {
        /// `theta` \[rad\].
        theta_rad: f32,
    },
    /// `Controller::enable`.
    Enable,
    /// `Controller::disable`.
    Disable,
    /// `Controller::reset`.
    Reset,
    /// `Controller::set_feedforward` (an online retune).
    SetFeedforward(Feedforward<f32>),
    /// Time every following tick as `repeats` runs from the same state
    /// (`0`: no timing); at most [`MAX_REPEATS`].
    Timing {
        /// Runs per timed tick.
        repeats: u32,
    },
    /// `Controller::tick` on these measurements.
    Tick(Measurements<f32>),
    /// One floating-point operation (see [`fp`]) on `a`, `b`, `c`; the FPU
    /// instructions (`op < 16`) run under `fpscr` on the image.
    FpProbe {
        /// Operation.
        op: u32,
        /// First operand.
        a: f32,
        /// Second operand.
        b: f32,
        /// Addend (`vmla`, `vfma`).
        c: f32,
        /// FPSCR for an FPU instruction (bit 24 FZ, bit 25 DN).
        fpscr: u32,
    },
    /// Words `offset ..` of a parameter set ([`params_words`]).
    LoadParams {
        /// First word.
        offset: u32,
        /// The words.
        words: [u32; PARAM_WORDS_PER_RECORD],
    },
    /// Build the controller (disabled) from the loaded parameter words.
    ConfigureLoaded,
    /// Time a controller call (see [`call`]) under the `TIMING` repeats.
    TimeCall {
        /// Which call.
        call: u32,
        /// First argument.
        a: f32,
        /// Second argument.
        b: f32,
    },
}

impl Request {
    /// The record on the wire.
    pub fn encode(&self) -> Record {
        let mut r = [0; WORDS];
        let (code, args): (u32, &mut [u32]) = match self {
            Request::End => (op::END, &mut []),
            Request::Info => (op::INFO, &mut []),
            Request::Calibrate { n } => (op::CALIBRATE, &mut [*n]),
            Request::Configure(c) => {
                let [kind, hz] = ff_code(c.feedforward);
                (
                    op::CONFIGURE,
                    &mut [
                        c.set.code(),
                        va_code(c.va),
                        kind,
                        hz,
                        u32::from(c.delay_compensation),
                    ],
                )
            }
            Request::SetPowerReferences { p_r_pu, q_r_pu } => (
                op::SET_POWER_REFERENCES,
                &mut [p_r_pu.to_bits(), q_r_pu.to_bits()],
            ),
            Request::SetAngle { theta_rad } => (op::SET_ANGLE, &mut [theta_rad.to_bits()]),
            Request::Enable => (op::ENABLE, &mut []),
            Request::Disable => (op::DISABLE, &mut []),
            Request::Reset => (op::RESET, &mut []),
            Request::SetFeedforward(ff) => (op::SET_FEEDFORWARD, &mut ff_code(*ff)),
            Request::Timing { repeats } => (op::TIMING, &mut [*repeats]),
            Request::Tick(m) => (op::TICK, &mut measurement_words(m)),
            Request::FpProbe { op, a, b, c, fpscr } => (
                op::FP_PROBE,
                &mut [*op, a.to_bits(), b.to_bits(), c.to_bits(), *fpscr],
            ),
            Request::LoadParams { offset, words } => {
                let mut args = [0; WORDS - 1];
                args[0] = *offset;
                args[1..].copy_from_slice(words);
                r[1..].copy_from_slice(&args);
                (op::LOAD_PARAMS, &mut [])
            }
            Request::ConfigureLoaded => (op::CONFIGURE_LOADED, &mut []),
            Request::TimeCall { call, a, b } => {
                (op::TIME_CALL, &mut [*call, a.to_bits(), b.to_bits()])
            }
        };
        r[0] = code;
        r[1..=args.len()].copy_from_slice(args);
        r
    }

    /// Parses a record; `None` for an unknown operation or field.
    pub fn decode(r: &Record) -> Option<Self> {
        let w = |k: usize| r[k];
        let f = |k: usize| f32::from_bits(r[k]);
        Some(match r[0] {
            op::END => Request::End,
            op::INFO => Request::Info,
            op::CALIBRATE => Request::Calibrate { n: w(1) },
            op::CONFIGURE => Request::Configure(Config {
                set: ParamSet::from_code(w(1))?,
                va: va_from_code(w(2))?,
                feedforward: ff_from_code(w(3), w(4))?,
                delay_compensation: w(5) != 0,
            }),
            op::SET_POWER_REFERENCES => Request::SetPowerReferences {
                p_r_pu: f(1),
                q_r_pu: f(2),
            },
            op::SET_ANGLE => Request::SetAngle { theta_rad: f(1) },
            op::ENABLE => Request::Enable,
            op::DISABLE => Request::Disable,
            op::RESET => Request::Reset,
            op::SET_FEEDFORWARD => Request::SetFeedforward(ff_from_code(w(1), w(2))?),
            op::TIMING => Request::Timing { repeats: w(1) },
            op::TICK => {
                let mut m = [0; 7];
                m.copy_from_slice(&r[1..8]);
                Request::Tick(measurements_from_words(&m))
            }
            op::FP_PROBE => Request::FpProbe {
                op: w(1),
                a: f(2),
                b: f(3),
                c: f(4),
                fpscr: w(5),
            },
            op::LOAD_PARAMS => {
                let mut words = [0; PARAM_WORDS_PER_RECORD];
                words.copy_from_slice(&r[2..]);
                Request::LoadParams {
                    offset: w(1),
                    words,
                }
            }
            op::CONFIGURE_LOADED => Request::ConfigureLoaded,
            op::TIME_CALL => Request::TimeCall {
                call: w(1),
                a: f(2),
                b: f(3),
            },
            _ => return None,
        })
    }
}

/// Records to and from bytes (little-endian).
pub fn record_from_bytes(b: &[u8; RECORD_BYTES]) -> Record {
    let mut r = [0; WORDS];
    for (w, chunk) in r.iter_mut().zip(b.chunks_exact(4)) {
        *w = u32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
    }
    r
}

/// Inverse of [`record_from_bytes`].
pub fn record_to_bytes(r: &Record) -> [u8; RECORD_BYTES] {
    let mut b = [0; RECORD_BYTES];
    for (chunk, w) in b.chunks_exact_mut(4).zip(r) {
        chunk.copy_from_slice(&w.to_le_bytes());
    }
    b
}

/// Operations of [`Request::FpProbe`].
pub mod fp {
    #![allow(missing_docs)]
    // One FPU instruction each, under the requested FPSCR (image) or in
    // plain Rust arithmetic (host).
    pub const ADD: u32 = 0;
    pub const SUB: u32 = 1;
    pub const MUL: u32 = 2;
    pub const DIV: u32 = 3;
    pub const SQRT: u32 = 4;
    /// `c + a b`, the product rounded first (`vmla`).
    pub const MLA: u32 = 5;
    /// `c + a b` fused (`vfma`; `mul_add` on the host).
    pub const FMA: u32 = 6;
    // The scalar functions the controller calls, as compiled for each side
    // (`num-traits` over `libm` on the image, over `std` on the host).
    pub const REAL_SQRT: u32 = 16;
    pub const REAL_FLOOR: u32 = 17;
    pub const REAL_MAX: u32 = 18;
    pub const REAL_MIN: u32 = 19;
    pub const SIN: u32 = 20;
    pub const COS: u32 = 21;
    pub const WRAP_ANGLE: u32 = 22;
}

/// What the machine needs from where it runs: the image measures with
/// SysTick, the host has no clock to offer ([`HostBench`]).
pub trait Bench {
    /// SysTick counts of [`Request::Calibrate`]'s loop of `2 n` instructions.
    fn calibrate(&mut self, n: u32) -> u32;
    /// `[CPACR, FPCCR, FPDSCR, FPSCR, SYST_CALIB]`.
    fn registers(&mut self) -> [u32; 5];
    /// SysTick counts of `repeats` calls, each on its own copy of `c`, of
    /// `Controller::tick` (`tick`) or of an empty function (`!tick`).
    fn time(&mut self, c: &Controller<f32>, m: &Measurements<f32>, tick: bool, repeats: u32)
        -> u32;
    /// SysTick counts of `repeats` calls of `call` (see [`call`]) with
    /// `a`, `b`, each on its own copy of `c`.
    fn time_call(&mut self, c: &Controller<f32>, call: u32, a: f32, b: f32, repeats: u32) -> u32;
    /// One FPU instruction (`op < 16` of [`fp`]) under `fpscr`: result, FPSCR after.
    fn vfp(&mut self, op: u32, a: f32, b: f32, c: f32, fpscr: u32) -> (f32, u32);
}

/// The host's [`Bench`]: no clock (every count is [`NO_TIMING`], every
/// register 0), FPU instructions as plain Rust arithmetic in the default
/// IEEE mode (the FPSCR is ignored).
pub struct HostBench;

impl Bench for HostBench {
    fn calibrate(&mut self, _: u32) -> u32 {
        NO_TIMING
    }
    fn registers(&mut self) -> [u32; 5] {
        [0; 5]
    }
    fn time(&mut self, _: &Controller<f32>, _: &Measurements<f32>, _: bool, _: u32) -> u32 {
        NO_TIMING
    }
    fn time_call(&mut self, _: &Controller<f32>, _: u32, _: f32, _: f32, _: u32) -> u32 {
        NO_TIMING
    }
    fn vfp(&mut self, op: u32, a: f32, b: f32, c: f32, _: u32) -> (f32, u32) {
        (host_vfp(op, a, b, c), 0)
    }
}

/// The FPU instructions of [`fp`] in Rust arithmetic.
fn host_vfp<T: gfm_firmware::Real>(op: u32, a: T, b: T, c: T) -> T {
    match op {
        fp::ADD => a + b,
        fp::SUB => a - b,
        fp::MUL => a * b,
        fp::DIV => a / b,
        fp::SQRT => a.sqrt(),
        fp::MLA => c + a * b,
        fp::FMA => a.mul_add(b, c),
        _ => a,
    }
}

/// The controller's scalar functions (`op >= 16` of [`fp`]).
fn real_op<T: gfm_firmware::Real>(op: u32, a: T, b: T) -> T {
    match op {
        fp::REAL_SQRT => a.sqrt(),
        fp::REAL_FLOOR => a.floor(),
        fp::REAL_MAX => a.max(b),
        fp::REAL_MIN => a.min(b),
        fp::SIN => gfm_firmware::sin_cos(a).0,
        fp::COS => gfm_firmware::sin_cos(a).1,
        fp::WRAP_ANGLE => gfm_firmware::wrap_angle(a),
        _ => a,
    }
}

/// The protocol's interpreter: one controller and what the requests did to
/// it. The image and the host run this same code, so their replies differ
/// only where the controller's arithmetic or the bench differs.
pub struct Machine<B> {
    bench: B,
    controller: Option<Controller<f32>>,
    loaded: [u32; PARAM_WORDS],
    repeats: u32,
    ticks: u32,
}

/// What an output buffer holds before a tick writes it.
pub fn idle_output() -> Output<f32> {
    Output {
        duty: [0.5; 3],
        gates_enabled: false,
        e_ref_dq_v: Complex::new(0.0, 0.0),
        status: Status::Disabled,
    }
}

fn reply(code: u32, words: &[u32]) -> Record {
    let mut r = [0; WORDS];
    r[0] = code;
    let n = words.len().min(WORDS - 1);
    r[1..=n].copy_from_slice(&words[..n]);
    r
}

/// The reply to a record that is not a request.
pub fn error_reply(r: &Record) -> Record {
    reply(op::ERROR, &[r[0]])
}

impl<B: Bench> Machine<B> {
    /// No controller until the first `CONFIGURE`; no timing.
    pub fn new(bench: B) -> Self {
        Self {
            bench,
            controller: None,
            loaded: [0; PARAM_WORDS],
            repeats: 0,
            ticks: 0,
        }
    }

    /// The controller, once configured.
    pub fn controller(&self) -> Option<&Controller<f32>> {
        self.controller.as_ref()
    }

    /// Carries out one request; its reply.
    pub fn handle(&mut self, req: &Request) -> Record {
        match *req {
            Request::End => reply(op::END, &[self.ticks]),
            Request::Info => {
                let [cpacr, fpccr, fpdscr, fpscr, calib] = self.bench.registers();
                let size = core::mem::size_of::<Controller<f32>>() as u32;
                reply(op::INFO, &[size, cpacr, fpccr, fpdscr, fpscr, calib])
            }
            Request::Calibrate { n } => {
                let n = n.max(1);
                reply(op::CALIBRATE, &[n, self.bench.calibrate(n)])
            }
            Request::Configure(config) => reply(op::CONFIGURE, &[self.configure(&config.params())]),
            Request::LoadParams { offset, words } => {
                let k = offset as usize;
                let ok = match self.loaded.get_mut(k..k + PARAM_WORDS_PER_RECORD) {
                    Some(dst) => {
                        dst.copy_from_slice(&words);
                        true
                    }
                    None => false,
                };
                reply(op::LOAD_PARAMS, &[u32::from(!ok)])
            }
            Request::ConfigureLoaded => {
                let r = match params_from_words(&self.loaded) {
                    Some(p) => self.configure(&p),
                    None => {
                        self.controller = None;
                        BAD_PARAM_WORDS
                    }
                };
                reply(op::CONFIGURE_LOADED, &[r])
            }
            Request::SetPowerReferences { p_r_pu, q_r_pu } => self
                .fallible(op::SET_POWER_REFERENCES, |c| {
                    c.set_power_references(p_r_pu, q_r_pu)
                }),
            Request::SetFeedforward(ff) => {
                self.fallible(op::SET_FEEDFORWARD, |c| c.set_feedforward(ff))
            }
            Request::SetAngle { theta_rad } => {
                self.command(op::SET_ANGLE, |c| c.set_angle(theta_rad))
            }
            Request::Enable => self.command(op::ENABLE, Controller::enable),
            Request::Disable => self.command(op::DISABLE, Controller::disable),
            Request::Reset => self.command(op::RESET, Controller::reset),
            Request::Timing { repeats } => {
                self.repeats = repeats.min(MAX_REPEATS);
                let counts = self.time(&Measurements::default(), false);
                reply(op::TIMING, &[self.repeats, counts])
            }
            Request::Tick(m) => {
                let counts = self.time(&m, true);
                let Some(c) = self.controller.as_mut() else {
                    return reply(op::TICK, &[0, 0, 0, 0, 0, NOT_CONFIGURED, NO_TIMING]);
                };
                let out = c.tick(&m);
                self.ticks = self.ticks.wrapping_add(1);
                let w = output_words(&out);
                reply(op::TICK, &[w[0], w[1], w[2], w[3], w[4], w[5], counts])
            }
            Request::TimeCall { call, a, b } => {
                let counts = match &self.controller {
                    Some(c) if self.repeats > 0 => {
                        self.bench.time_call(c, call, a, b, self.repeats)
                    }
                    _ => NO_TIMING,
                };
                reply(op::TIME_CALL, &[call, counts])
            }
            Request::FpProbe { op, a, b, c, fpscr } => {
                let (r, after) = if op < 16 {
                    self.bench.vfp(op, a, b, c, fpscr)
                } else {
                    (real_op(op, a, b), 0)
                };
                reply(op::FP_PROBE, &[r.to_bits(), after])
            }
        }
    }

    /// Builds the controller from `p`; the result word.
    fn configure(&mut self, p: &Params<f32>) -> u32 {
        let r = Controller::new(p).map(|c| self.controller = Some(c));
        if r.is_err() {
            self.controller = None;
        }
        result_code(r)
    }

    fn fallible(
        &mut self,
        code: u32,
        f: impl FnOnce(&mut Controller<f32>) -> Result<(), ParamError>,
    ) -> Record {
        let r = self
            .controller
            .as_mut()
            .map_or(NOT_CONFIGURED, |c| result_code(f(c)));
        reply(code, &[r])
    }

    fn command(&mut self, code: u32, f: impl FnOnce(&mut Controller<f32>)) -> Record {
        self.fallible(code, |c| {
            f(c);
            Ok(())
        })
    }

    fn time(&mut self, m: &Measurements<f32>, tick: bool) -> u32 {
        match &self.controller {
            Some(c) if self.repeats > 0 => self.bench.time(c, m, tick, self.repeats),
            _ => NO_TIMING,
        }
    }
}

/// `r` with the words that only a bench fills (counts, registers) zeroed:
/// what must agree bit for bit between image and host.
pub fn comparable(r: &Record) -> Record {
    let mut r = *r;
    match r[0] {
        op::INFO => r[2..].fill(0),
        op::CALIBRATE | op::TIMING | op::FP_PROBE | op::TIME_CALL => r[2] = 0,
        op::TICK => r[7] = 0,
        _ => {}
    }
    r
}
