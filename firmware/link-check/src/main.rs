//! Link check: `gfm-firmware` in a bare Cortex-M4F image.
//!
//! The image builds a `Controller<f32>` from Table I and runs `tick()` for
//! ever on inputs read with volatile loads, so that nothing of the chain can
//! be folded away. That it links at all (`#![no_std]`, own panic handler, no
//! panic or allocator crate) proves that no `std` comes in through a
//! dependency; `check-softfloat.py` then walks the call graph of
//! [`tick_once`] in the disassembly and lists every soft-float (`__aeabi_d*`,
//! `__aeabi_f2d`, ...) and panic routine reachable from it.
//!
//! Its flash size is the controller's footprint in a product (`docs/pil.md`,
//! "Sizes"): the vector table is the STM32F407's (16 + 82 entries, from the
//! `stm32f4` crate the board example uses), not `cortex-m-rt`'s generic
//! 16 + 240, and the controller is used where [`Controller::new`] built it
//! (a borrow of the `Result`), not moved out of it.
//!
//! ```text
//! cd firmware/link-check
//! cargo build --release --target thumbv7em-none-eabihf
//! python3 check-softfloat.py target/thumbv7em-none-eabihf/release/gfm-link-check
//! ```
#![no_std]
#![no_main]
#![deny(unsafe_code)]

use core::panic::PanicInfo;
use gfm_firmware::{Controller, Feedforward, Measurements, Output, Params, TABLE_I};
// The STM32F407's interrupt vectors (`__INTERRUPTS`, every one the default
// handler).
use stm32f4 as _;

/// Table I at nominal: 1 pu voltage, half the rated current lagging, 800 kV
/// dc link (as `f32` bits would be written by a debugger).
static INPUTS: [f32; 7] = [
    163_299.3, -81_649.66, -81_649.66, 326_598.6, -163_299.3, -163_299.3, 800_000.0,
];

/// One tick's measurements, read volatile from [`INPUTS`].
#[allow(unsafe_code)]
fn read_inputs() -> Measurements<f32> {
    // SAFETY: `INPUTS` is a live, aligned, initialised static; a volatile
    // read of it is an ordinary load that the optimiser may not elide or
    // hoist out of the loop.
    let x = unsafe { core::ptr::read_volatile(&INPUTS) };
    Measurements {
        i_abc_a: [x[0], x[1], x[2]],
        v_abc_v: [x[3], x[4], x[5]],
        v_dc_v: x[6],
    }
}

/// The hot path, kept out of line so that the disassembly has one symbol to
/// walk the call graph from.
#[inline(never)]
fn tick_once(c: &mut Controller<f32>, m: &Measurements<f32>) -> Output<f32> {
    c.tick(m)
}

#[cortex_m_rt::entry]
fn main() -> ! {
    let params = Params::<f32>::from_f64(&TABLE_I);
    let mut built = Controller::new(&params);
    let c = match &mut built {
        Ok(c) => c,
        Err(_) => halt(),
    };
    if c.set_power_references(0.5, 0.3).is_err() {
        halt();
    }
    c.enable();
    let mut n: u32 = 0;
    loop {
        // An online retune now and then: the design path is linked too.
        n = n.wrapping_add(1);
        if n % 4000 == 0 {
            let f_ff_hz = if n % 8000 == 0 { 50.0 } else { 1500.0 };
            if c.set_feedforward(Feedforward::LowPass { f_ff_hz }).is_err() {
                halt();
            }
        }
        let out = tick_once(c, &read_inputs());
        core::hint::black_box(out);
    }
}

/// Where a refused setting or a panic stops (one copy: out of line).
#[inline(never)]
fn halt() -> ! {
    loop {
        core::hint::spin_loop();
    }
}

#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    halt()
}
