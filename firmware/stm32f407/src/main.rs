//! Example control application on an STM32F407 (168 MHz from an 8 MHz
//! crystal), from ADC sample to PWM compare (`docs/embedding.md`):
//!
//! - **TIM1** counts up and down (centre-aligned) at `f_s` = 50 kHz
//!   (Table II), PWM mode 2 on CH1-CH3 with complementary outputs and dead
//!   time, compare preload on, one update event per period at the counter
//!   valley (`RCR = 1`), which is its TRGO.
//! - **ADC1-3** in triple injected-simultaneous mode, triggered by TIM1's
//!   TRGO: `i_a, v_a, v_dc` (ADC1), `i_b, v_b` (ADC2), `i_c, v_c` (ADC3).
//! - **The ADC ISR** (`JEOC`, the highest priority) takes at most one
//!   command from the main loop, ticks the controller, writes the three
//!   compares (loaded at the next valley: the `1.5 T_s` delay) and sets or
//!   clears the main output enable, then publishes a snapshot.
//! - **The break input** (`TIM1_BKIN`, PE15, active low, from the gate
//!   drivers' fault outputs) clears the main output enable in hardware,
//!   within a few timer clocks, whatever the software does; its interrupt
//!   latches it for the control ISR, which then disables the controller.
//!   Only a `Reset` from the main loop re-arms it.
//! - **The firmware's supervisor** does the start-up (`Start`: the SRF-PLL
//!   locks onto the PCC voltage with the gates off, then it enables), the
//!   reference ramp (`ramp_pu_per_s`) and the automatic restart after an
//!   overcurrent, voltage or dc-link trip (`t_restart_s`, at most
//!   `restart_max` in `restart_window_s`), all inside `tick()`.
//! - **The main loop** posts the references and `Start` once, and acts
//!   only on what the supervisor leaves to it: a latched fault or a break.
//!
//! Pins: TIM1 CH1/CH1N..CH3/CH3N on PE9/PE8, PE11/PE10, PE13/PE12, BKIN on
//! PE15 (AF1); `i_abc` on PC0-PC2 (IN10-12), `v_abc` on PA0-PA2 (IN0-2),
//! `v_dc` on PA3 (IN3). The sensor scalings are the example's and must be
//! your board's (see the checklist in `docs/embedding.md`).
#![no_std]
#![no_main]
#![deny(unsafe_code)]

use core::cell::RefCell;
use core::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use cortex_m::peripheral::{DWT, NVIC};
use cortex_m_rt::entry;
use critical_section::Mutex;
use gfm_board::{apply, AdcChannel, AdcSample, AdcScaling, CentreAlignedPwm, Command, Mailbox};
use gfm_firmware::{Controller, Params, Supervisor, TABLE_II_5KW};
use panic_halt as _;
use stm32f4::stm32f407::{self as pac, interrupt, Interrupt};

/// Core and timer clock \[Hz\] (TIM1 runs at 2 x APB2 = the core clock).
const F_CORE_HZ: u32 = 168_000_000;
/// Dead time, `BDTR.DTG`: `(64 + 20) x 2 / 168 MHz` = 1.0 us (set it for
/// your switches).
const DEAD_TIME_DTG: u8 = 0b1000_0000 | 20;

/// Commands in, snapshots out (main loop <-> ADC ISR).
static MAILBOX: Mutex<RefCell<Mailbox>> = Mutex::new(RefCell::new(Mailbox::new()));
/// What the ADC ISR owns, handed over once by `main` before the interrupt
/// is unmasked.
static HANDOVER: Mutex<RefCell<Option<Control>>> = Mutex::new(RefCell::new(None));
/// Set by the break interrupt, cleared by a `Reset` command.
static BREAK_LATCHED: AtomicBool = AtomicBool::new(false);
/// Most core cycles one ADC ISR took (the control budget is `F_CORE / f_s`).
static MAX_ISR_CYCLES: AtomicU32 = AtomicU32::new(0);

/// The control ISR's state.
struct Control {
    controller: Controller<f32>,
    scaling: AdcScaling,
    pwm: CentreAlignedPwm,
    adc1: pac::ADC1,
    adc2: pac::ADC2,
    adc3: pac::ADC3,
    tim1: pac::TIM1,
}

/// The example board's sensors, 12-bit ADC at 3.3 V: currents +-20 A as
/// 1.65 V +- 1.25 V, phase voltages +-250 V as 1.65 V +- 1.5 V, dc link
/// 0-330 V as 0-3.0 V.
fn scaling() -> AdcScaling {
    let adc = |si_per_v, offset_v| AdcChannel::from_front_end(si_per_v, offset_v, 3.3, 12);
    AdcScaling {
        i_abc: [adc(20.0 / 1.25, 1.65); 3],
        v_abc: [adc(250.0 / 1.5, 1.65); 3],
        v_dc: adc(330.0 / 3.0, 0.0),
    }
}

#[entry]
fn main() -> ! {
    let dp = pac::Peripherals::take().expect("first call");
    let mut cp = cortex_m::Peripherals::take().expect("first call");
    cp.DCB.enable_trace();
    cp.DWT.enable_cycle_counter();

    clocks_168_mhz(&dp.RCC, &dp.FLASH);
    pins(&dp.RCC, &dp.GPIOA, &dp.GPIOC, &dp.GPIOE);

    let params = Params::<f32>::from_f64(&TABLE_II_5KW);
    // A refused parameter set never starts: halt with the error in a
    // debugger (`ParamError` names the field).
    let controller = match Controller::new(&params) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    };
    let f_s_hz = params.f_s_hz as u32;
    let pwm = match CentreAlignedPwm::from_clock(F_CORE_HZ, f_s_hz) {
        Ok(p) => p,
        Err(e) => panic!("{e}"),
    };
    tim1_pwm(&dp.RCC, &dp.TIM1, &pwm);
    adcs(&dp.RCC, &dp.ADC_COMMON, &dp.ADC1, &dp.ADC2, &dp.ADC3);

    critical_section::with(|cs| {
        HANDOVER.borrow_ref_mut(cs).replace(Control {
            controller,
            scaling: scaling(),
            pwm,
            adc1: dp.ADC1,
            adc2: dp.ADC2,
            adc3: dp.ADC3,
            tim1: dp.TIM1,
        });
    });
    unmask_interrupts(&mut cp.NVIC);

    // The main loop, in steps of about 1 ms. The references are targets:
    // the firmware ramps the references in force to them after `Start` and
    // after each automatic restart. A real application takes its commands
    // from a serial or CAN link.
    let ms = F_CORE_HZ / 1000;
    let mut last = DWT::cycle_count();
    let mut latched_at_ms: Option<u32> = None;
    let mut t_ms: u32 = 0;
    post(Command::SetPowerReferences(0.5, 0.0));
    post(Command::Start);
    loop {
        let now = DWT::cycle_count();
        if now.wrapping_sub(last) < ms {
            continue;
        }
        last = last.wrapping_add(ms);
        t_ms = t_ms.wrapping_add(1);
        let snapshot = critical_section::with(|cs| MAILBOX.borrow_ref(cs).snapshot());
        // Synchronising, Running and Waiting are the supervisor's. What it
        // leaves to the application: a latched fault (no restart left, or a
        // non-finite measurement) and a break (the gate drivers or the
        // hardware comparator). This example resets and starts again 10 s
        // later; a product reports them and waits for an operator.
        let latched = matches!(snapshot.supervisor, Supervisor::Latched { .. })
            || BREAK_LATCHED.load(Ordering::Relaxed);
        match (latched, latched_at_ms) {
            (true, None) => latched_at_ms = Some(t_ms),
            (true, Some(t0)) if t_ms.wrapping_sub(t0) >= 10_000 => {
                // Reset clears the references and the break latch too.
                post(Command::Reset);
                post(Command::SetPowerReferences(0.5, 0.0));
                post(Command::Start);
                latched_at_ms = None;
            }
            _ => {}
        }
    }
}

/// Posts a command; a full queue is retried on the next loop (here: the
/// queue holds 8 and the ISR takes one every 20 us, so it never is).
fn post(c: Command) {
    while critical_section::with(|cs| MAILBOX.borrow_ref_mut(cs).post(c)).is_err() {}
}

/// The control ISR: one period, `f_s`.
#[interrupt]
fn ADC() {
    static mut CONTROL: Option<Control> = None;
    let start = DWT::cycle_count();
    if CONTROL.is_none() {
        *CONTROL = critical_section::with(|cs| HANDOVER.borrow_ref_mut(cs).take());
    }
    let Some(ctl) = CONTROL.as_mut() else {
        return;
    };
    // Acknowledge the end of the injected conversions.
    ctl.adc1.sr().modify(|_, w| w.jeoc().clear_bit());
    let jdr = |adc: &pac::adc1::RegisterBlock, k: usize| adc.jdr(k).read().jdata().bits();
    let sample = AdcSample {
        i_abc: [jdr(&ctl.adc1, 0), jdr(&ctl.adc2, 0), jdr(&ctl.adc3, 0)],
        v_abc: [jdr(&ctl.adc1, 1), jdr(&ctl.adc2, 1), jdr(&ctl.adc3, 1)],
        v_dc: jdr(&ctl.adc1, 2),
    };
    let m = ctl.scaling.measurements(&sample);

    let command = critical_section::with(|cs| MAILBOX.borrow_ref_mut(cs).take_next());
    let applied = command.map(|c| {
        if c == Command::Reset {
            BREAK_LATCHED.store(false, Ordering::Relaxed);
        }
        (c, apply(c, &mut ctl.controller))
    });
    if BREAK_LATCHED.load(Ordering::Relaxed) {
        ctl.controller.disable();
    }
    let out = ctl.controller.tick(&m);

    // Compares first (preloaded: they take effect at the next valley),
    // then the output enable. MOE cannot be set while the break input is
    // active, so hardware has the last word.
    let [a, b, c] = ctl.pwm.compares(&out);
    ctl.tim1.ccr(0).write(|w| w.ccr().set(a));
    ctl.tim1.ccr(1).write(|w| w.ccr().set(b));
    ctl.tim1.ccr(2).write(|w| w.ccr().set(c));
    let gates = out.gates_enabled && !BREAK_LATCHED.load(Ordering::Relaxed);
    ctl.tim1.bdtr().modify(|_, w| w.moe().bit(gates));

    critical_section::with(|cs| {
        MAILBOX
            .borrow_ref_mut(cs)
            .publish(applied, &out, &ctl.controller)
    });
    MAX_ISR_CYCLES.fetch_max(DWT::cycle_count().wrapping_sub(start), Ordering::Relaxed);
}

/// The break input fired: hardware has cleared MOE; tell the control ISR.
#[interrupt]
fn TIM1_BRK_TIM9() {
    clear_break_flag();
    BREAK_LATCHED.store(true, Ordering::Relaxed);
}

/// 8 MHz HSE -> PLL 168 MHz; APB2 84 MHz (timers x2: 168 MHz), APB1 42 MHz;
/// flash 5 wait states with prefetch and caches.
fn clocks_168_mhz(rcc: &pac::RCC, flash: &pac::FLASH) {
    rcc.cr().modify(|_, w| w.hseon().set_bit());
    while rcc.cr().read().hserdy().bit_is_clear() {}
    pll_168_mhz(rcc);
    rcc.cr().modify(|_, w| w.pllon().set_bit());
    while rcc.cr().read().pllrdy().bit_is_clear() {}
    flash.acr().write(|w| {
        w.latency().ws5();
        w.prften().set_bit();
        w.icen().set_bit();
        w.dcen().set_bit()
    });
    rcc.cfgr().modify(|_, w| {
        w.hpre().div1();
        w.ppre1().div4();
        w.ppre2().div2();
        w.sw().pll()
    });
    while !rcc.cfgr().read().sws().is_pll() {}
}

/// TIM1 outputs and break on port E (AF1), the ADC inputs analog.
fn pins(rcc: &pac::RCC, gpioa: &pac::GPIOA, gpioc: &pac::GPIOC, gpioe: &pac::GPIOE) {
    rcc.ahb1enr().modify(|_, w| {
        w.gpioaen().set_bit();
        w.gpiocen().set_bit();
        w.gpioeen().set_bit()
    });
    for pin in [8u8, 9, 10, 11, 12, 13, 15] {
        gpioe.moder().modify(|_, w| w.moder(pin).alternate());
        gpioe.ospeedr().modify(|_, w| w.ospeedr(pin).high_speed());
        gpioe.afrh().modify(|_, w| w.afr(pin - 8).af1());
    }
    // The break input idles high (the drivers' open-drain fault outputs).
    gpioe.pupdr().modify(|_, w| w.pupdr(15).pull_up());
    for pin in 0..4u8 {
        gpioa.moder().modify(|_, w| w.moder(pin).analog());
    }
    for pin in 0..3u8 {
        gpioc.moder().modify(|_, w| w.moder(pin).analog());
    }
}

/// TIM1: centre-aligned PWM mode 2 with preload, complementary outputs with
/// dead time, break input active low, one update (and TRGO) per period at
/// the valley. The outputs stay off (MOE = 0) until the control ISR sets it.
fn tim1_pwm(rcc: &pac::RCC, tim1: &pac::TIM1, pwm: &CentreAlignedPwm) {
    rcc.apb2enr().modify(|_, w| w.tim1en().set_bit());
    tim1.cr1().write(|w| {
        w.cms().center_aligned1();
        w.arpe().set_bit()
    });
    tim1.arr().write(|w| w.arr().set(pwm.arr()));
    tim1.psc().write(|w| w.psc().set(0));
    // Repetition counter 1: one update event per period, at the valley.
    tim1.rcr().write(|w| w.rep().set(1));
    tim1.ccmr1_output().write(|w| {
        w.oc1m().pwm_mode2();
        w.oc1pe().enabled();
        w.oc2m().pwm_mode2();
        w.oc2pe().enabled()
    });
    tim1.ccmr2_output().write(|w| {
        w.oc3m().pwm_mode2();
        w.oc3pe().enabled()
    });
    let half = pwm.compare(0.5);
    for k in 0..3 {
        tim1.ccr(k).write(|w| w.ccr().set(half));
    }
    tim1.ccer().write(|w| {
        w.cc1e().set_bit();
        w.cc1ne().set_bit();
        w.cc2e().set_bit();
        w.cc2ne().set_bit();
        w.cc3e().set_bit();
        w.cc3ne().set_bit()
    });
    // Idle (MOE = 0): every output low, switches off; OSSI keeps the pins
    // driven to that idle level.
    tim1.cr2().write(|w| w.mms().update());
    tim1.bdtr().write(|w| {
        w.dtg().set(DEAD_TIME_DTG);
        w.ossi().set_bit();
        w.ossr().set_bit();
        w.bke().set_bit();
        w.bkp().clear_bit();
        w.aoe().clear_bit();
        w.moe().clear_bit()
    });
    tim1.dier().write(|w| w.bie().set_bit());
    // Load ARR, the compares and the repetition counter, then start.
    tim1.egr().write(|w| w.ug().set_bit());
    tim1.sr().write(|w| w.bif().clear_bit().uif().clear_bit());
    tim1.cr1().modify(|_, w| w.cen().set_bit());
}

/// ADC1-3: 12 bits, triple injected simultaneous, three injected
/// conversions each, triggered by TIM1's TRGO; `JEOC` of ADC1 interrupts.
fn adcs(
    rcc: &pac::RCC,
    common: &pac::ADC_COMMON,
    adc1: &pac::ADC1,
    adc2: &pac::ADC2,
    adc3: &pac::ADC3,
) {
    rcc.apb2enr().modify(|_, w| {
        w.adc1en().set_bit();
        w.adc2en().set_bit();
        w.adc3en().set_bit()
    });
    // ADC clock 84 MHz / 4 = 21 MHz; triple injected simultaneous mode.
    common.ccr().write(|w| {
        w.adcpre().div4();
        w.multi().triple_j()
    });
    // Sequences of three (JL = 2: JSQ2, JSQ3, JSQ4, results in JDR1-3):
    // ADC1 i_a (IN10), v_a (IN0), v_dc (IN3); ADC2 i_b (IN11), v_b (IN1),
    // v_b again; ADC3 i_c (IN12), v_c (IN2), v_c again.
    let seq = |adc: &pac::adc1::RegisterBlock, a: u8, b: u8, c: u8| {
        injected_sequence(adc, a, b, c);
        // 15 cycles sampling on every channel used (0.7 us at 21 MHz).
        adc.smpr1().write(|w| {
            // SMPR1 holds channels 10-18: IN10-IN12 are its fields 0-2.
            for n in 0..3 {
                w.smp(n).cycles15();
            }
            w
        });
        adc.smpr2().write(|w| {
            for n in 0..4 {
                w.smp(n).cycles15();
            }
            w
        });
        adc.cr1().write(|w| w.scan().set_bit());
        adc.cr2().write(|w| w.adon().set_bit());
    };
    seq(adc1, 10, 0, 3);
    seq(adc2, 11, 1, 1);
    seq(adc3, 12, 2, 2);
    // The master's trigger: TIM1 TRGO, rising edge; its JEOC interrupts.
    adc1.cr2().modify(|_, w| {
        w.jextsel().tim1trgo();
        w.jexten().rising_edge()
    });
    adc1.cr1().modify(|_, w| w.jeocie().set_bit());
}

/// The ADC interrupt above the break notification; both above the main loop.
#[allow(unsafe_code)]
fn unmask_interrupts(nvic: &mut NVIC) {
    // SAFETY: the handlers only touch what `main` handed over before this
    // point (the control state, moved into HANDOVER) and the statics above;
    // `main` no longer uses TIM1 or the ADCs.
    unsafe {
        nvic.set_priority(Interrupt::ADC, 0x00);
        nvic.set_priority(Interrupt::TIM1_BRK_TIM9, 0x40);
        NVIC::unmask(Interrupt::ADC);
        NVIC::unmask(Interrupt::TIM1_BRK_TIM9);
    }
}

/// Clears TIM1's break flag (from the break interrupt, which owns no TIM1).
#[allow(unsafe_code)]
fn clear_break_flag() {
    // SAFETY: a shared reference to the memory-mapped TIM1 block, used for
    // one write of SR: its flags are write-0-to-clear, so writing ones
    // everywhere but BIF (bit 7) clears only the break flag, without a
    // read-modify-write that could lose a flag set meanwhile. The control
    // ISR never touches SR.
    let tim1 = unsafe { &*pac::TIM1::ptr() };
    // SAFETY: every SR bit accepts 1 (no effect) and 0 (clear).
    tim1.sr().write(|w| unsafe { w.bits(!(1 << 7)) });
}

/// PLLM 8, PLLN 336, PLLP 2, PLLQ 7 from the 8 MHz HSE: 168 MHz core,
/// 48 MHz for USB.
#[allow(unsafe_code)]
fn pll_168_mhz(rcc: &pac::RCC) {
    rcc.pllcfgr().write(|w| {
        // SAFETY: PLLM 8 (2..=63), PLLN 336 (50..=432) and PLLQ 7 (2..=15)
        // are in their documented ranges (RM0090, RCC_PLLCFGR).
        unsafe {
            w.pllm().bits(8);
            w.plln().bits(336);
            w.pllq().bits(7);
        }
        w.pllp().div2();
        w.pllsrc().hse()
    });
}

/// Three injected conversions (JL = 2: JSQ2, JSQ3, JSQ4, results in
/// JDR1-JDR3) of channels `a`, `b`, `c`.
#[allow(unsafe_code)]
fn injected_sequence(adc: &pac::adc1::RegisterBlock, a: u8, b: u8, c: u8) {
    adc.jsqr().write(|w| {
        w.jl().set(2);
        // SAFETY: channel numbers 0..=18 are valid; the callers pass 0..=12.
        unsafe {
            w.jsq2().bits(a);
            w.jsq3().bits(b);
            w.jsq4().bits(c)
        }
    });
}
