//! Processor-in-the-loop image: `gfm-firmware`'s `Controller<f32>` on an
//! emulated Cortex-M4F (QEMU `mps2-an386`), driven by the host through
//! semihosting file I/O (the [`protocol`]) and timed with SysTick.
//!
//! ```text
//! qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic \
//!     -semihosting-config enable=on,target=native -icount shift=0 \
//!     -kernel target/pil/thumbv7em-none-eabihf/release/gfm-pil-target
//! ```
//! run in a directory holding `pil-in.bin`; the replies land in
//! `pil-out.bin` there. Both are plain files for a batch replay, or named
//! pipes (`mkfifo`) for the closed loop in lock step, tick by tick, with
//! the host's plant: the image's loop is the same ([`Link`]).
//! `docs/pil.md` has the details.
//!
//! ## Timing
//!
//! Under `-icount shift=0` QEMU advances its virtual clock by 1 ns per
//! instruction, and SysTick, on the AN386's 25 MHz processor clock, counts
//! down once every 40 instructions. One count is too coarse for one tick,
//! so a timed tick is run `R` times, each on its own copy of the same state,
//! between two SysTick reads, through a function pointer ([`timed`]); the
//! same loop around a one-instruction function ([`hw::empty_tick`]) gives
//! the harness's own cost. The host turns the two counts into instructions
//! per tick (`hil_tests::pil::Timing`); with `R >= 161` the result is exact.
#![no_std]
#![no_main]
#![deny(unsafe_code)]

mod hw;

use core::hint::black_box;
use core::panic::PanicInfo;
use gfm_firmware::{Controller, Feedforward, Measurements, Output};
use gfm_pil_protocol as protocol;
use protocol::{call, Bench, Machine, Record, Request, RECORD_BYTES};

/// A tick as the harness calls it: controller, input, where to put the
/// output. (`extern "C"` so that the reference, [`hw::empty_tick`], can be
/// written as exactly one instruction.)
type TickFn = extern "C" fn(&mut Controller<f32>, &Measurements<f32>, &mut Output<f32>);

/// The timed function: one `Controller::tick` and the store of its output.
#[inline(never)]
extern "C" fn tick_into(c: &mut Controller<f32>, m: &Measurements<f32>, out: &mut Output<f32>) {
    *out = c.tick(m);
}

// The timed controller calls, in the tick's signature so that the same loop
// and the same empty reference time them; the arguments come from
// `m.i_abc_a[0]` and `[1]` (their loads are part of the count).

#[inline(never)]
extern "C" fn set_power_references_into(
    c: &mut Controller<f32>,
    m: &Measurements<f32>,
    _: &mut Output<f32>,
) {
    let _ = black_box(c.set_power_references(m.i_abc_a[0], m.i_abc_a[1]));
}

#[inline(never)]
extern "C" fn set_feedforward_into(
    c: &mut Controller<f32>,
    m: &Measurements<f32>,
    _: &mut Output<f32>,
) {
    black_box(
        c.set_feedforward(Feedforward::from_f_ff_hz(m.i_abc_a[0]))
            .is_ok(),
    );
}

#[inline(never)]
extern "C" fn set_angle_into(c: &mut Controller<f32>, m: &Measurements<f32>, _: &mut Output<f32>) {
    c.set_angle(m.i_abc_a[0]);
}

#[inline(never)]
extern "C" fn enable_into(c: &mut Controller<f32>, _: &Measurements<f32>, _: &mut Output<f32>) {
    c.enable();
}

#[inline(never)]
extern "C" fn disable_into(c: &mut Controller<f32>, _: &Measurements<f32>, _: &mut Output<f32>) {
    c.disable();
}

#[inline(never)]
extern "C" fn start_into(c: &mut Controller<f32>, _: &Measurements<f32>, _: &mut Output<f32>) {
    c.start();
}

#[inline(never)]
extern "C" fn reset_into(c: &mut Controller<f32>, _: &Measurements<f32>, _: &mut Output<f32>) {
    c.reset();
}

/// SysTick counts elapsed while `f` runs once on each of `copies`.
#[inline(never)]
fn timed(
    f: TickFn,
    copies: &mut [Controller<f32>],
    m: &Measurements<f32>,
    out: &mut Output<f32>,
) -> u32 {
    let f = black_box(f);
    let start = hw::systick_now();
    for c in copies.iter_mut() {
        f(c, m, out);
    }
    let end = hw::systick_now();
    start.wrapping_sub(end) & hw::SYSTICK_MASK
}

/// The image's bench: SysTick, the FPU registers, and the controller copies
/// a timed tick runs on (made at the first timed request).
struct Hardware {
    copies: Option<[Controller<f32>; protocol::MAX_REPEATS as usize]>,
}

impl Hardware {
    /// SysTick counts of `f` run `repeats` times, each on its own copy of
    /// `c` after `prepare` (which gives the measurements `f` reads).
    fn time_fn(
        &mut self,
        c: &Controller<f32>,
        f: TickFn,
        mut prepare: impl FnMut(&mut Controller<f32>) -> Measurements<f32>,
        repeats: u32,
    ) -> u32 {
        let copies = self
            .copies
            .get_or_insert_with(|| core::array::from_fn(|_| c.clone()));
        let n = (repeats as usize).min(copies.len());
        let copies = &mut copies[..n];
        let mut m = Measurements::default();
        for copy in copies.iter_mut() {
            copy.clone_from(c);
            m = prepare(copy);
        }
        let m = &m;
        let mut out = protocol::idle_output();
        let counts = timed(f, copies, m, &mut out);
        black_box(out);
        counts
    }
}

impl Bench for Hardware {
    fn calibrate(&mut self, n: u32) -> u32 {
        let start = hw::systick_now();
        hw::spin(n);
        let end = hw::systick_now();
        start.wrapping_sub(end) & hw::SYSTICK_MASK
    }

    fn registers(&mut self) -> [u32; 5] {
        let (cpacr, fpccr, fpdscr, fpscr, calib) = hw::control_registers();
        [cpacr, fpccr, fpdscr, fpscr, calib]
    }

    fn time(
        &mut self,
        c: &Controller<f32>,
        m: &Measurements<f32>,
        tick: bool,
        repeats: u32,
    ) -> u32 {
        let f: TickFn = if tick { tick_into } else { hw::empty_tick };
        self.time_fn(c, f, |_| *m, repeats)
    }

    fn time_call(&mut self, c: &Controller<f32>, which: u32, a: f32, b: f32, repeats: u32) -> u32 {
        let f: TickFn = match which {
            call::SET_POWER_REFERENCES => set_power_references_into,
            call::SET_FEEDFORWARD => set_feedforward_into,
            call::SET_ANGLE => set_angle_into,
            call::ENABLE => enable_into,
            call::DISABLE => disable_into,
            call::RESET => reset_into,
            call::START => start_into,
            call::TICK_SYNCHRONISING | call::TICK_WAITING => tick_into,
            _ => return protocol::NO_TIMING,
        };
        self.time_fn(
            c,
            f,
            |copy| protocol::prepare_call(copy, which, a, b),
            repeats,
        )
    }

    fn vfp(&mut self, op: u32, a: f32, b: f32, c: f32, fpscr: u32) -> (f32, u32) {
        hw::vfp(op, a, b, c, fpscr)
    }
}

/// The link to the host: request records in, reply records out, both
/// buffered.
///
/// Replies wait in the outbox until the image is about to read more
/// requests and has none buffered: then it writes them before the read,
/// which may block. So the same loop serves both channels of `docs/pil.md`:
/// a batch file (large reads, a write every 128 replies) and a pair of named
/// pipes in lock step (the host writes one tick's requests and waits for
/// their replies, which are written before the image waits for the next).
struct Link {
    input: u32,
    output: u32,
    in_buf: [u8; 4096],
    in_len: usize,
    in_pos: usize,
    out_buf: [u8; 4096],
    out_len: usize,
}

impl Link {
    /// The next request record; `None` at the end of the input (or a torn
    /// record).
    fn next(&mut self) -> Option<Record> {
        let mut rec = [0u8; RECORD_BYTES];
        let mut filled = 0;
        while filled < RECORD_BYTES {
            if self.in_pos == self.in_len {
                // Nothing buffered: the host may be waiting for our replies.
                self.flush();
                self.in_len = hw::read(self.input, &mut self.in_buf);
                self.in_pos = 0;
                if self.in_len == 0 {
                    return None;
                }
            }
            let n = (RECORD_BYTES - filled).min(self.in_len - self.in_pos);
            rec[filled..filled + n].copy_from_slice(&self.in_buf[self.in_pos..self.in_pos + n]);
            filled += n;
            self.in_pos += n;
        }
        Some(protocol::record_from_bytes(&rec))
    }

    /// Queues a reply.
    fn push(&mut self, r: &Record) {
        if self.out_len + RECORD_BYTES > self.out_buf.len() {
            self.flush();
        }
        self.out_buf[self.out_len..self.out_len + RECORD_BYTES]
            .copy_from_slice(&protocol::record_to_bytes(r));
        self.out_len += RECORD_BYTES;
    }

    /// Writes the queued replies.
    fn flush(&mut self) {
        if self.out_len > 0 && !hw::write(self.output, &self.out_buf[..self.out_len]) {
            fail(c"pil-target: short write to pil-out.bin\n");
        }
        self.out_len = 0;
    }
}

fn fail(msg: &core::ffi::CStr) -> ! {
    hw::log(msg);
    hw::exit(false)
}

#[cortex_m_rt::entry]
fn main() -> ! {
    hw::systick_start();
    let Some(input) = hw::open(protocol::INPUT_FILE, hw::mode::READ_BINARY) else {
        fail(c"pil-target: cannot open pil-in.bin in QEMU's working directory\n");
    };
    let Some(output) = hw::open(protocol::OUTPUT_FILE, hw::mode::WRITE_BINARY) else {
        fail(c"pil-target: cannot create pil-out.bin in QEMU's working directory\n");
    };
    let mut link = Link {
        input,
        output,
        in_buf: [0; 4096],
        in_len: 0,
        in_pos: 0,
        out_buf: [0; 4096],
        out_len: 0,
    };
    let mut machine = Machine::new(Hardware { copies: None });
    loop {
        let Some(record) = link.next() else {
            fail(c"pil-target: pil-in.bin ended without END\n");
        };
        let Some(req) = Request::decode(&record) else {
            link.push(&protocol::error_reply(&record));
            continue;
        };
        link.push(&machine.handle(&req));
        if req == Request::End {
            link.flush();
            hw::close(link.output);
            hw::close(link.input);
            hw::exit(true);
        }
    }
}

#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    fail(c"pil-target: panic\n")
}
