//! The exported `extern "C"` functions: the crate's only `unsafe` code.
//!
//! Every function turns its raw pointers into references through the three
//! helpers below, which check for null (and, for the controller, alignment
//! and the check word written by `gfm_controller_init`), then calls the safe
//! code in the crate root. What the helpers cannot check is the caller's
//! contract, stated once here and in the header:
//!
//! - a non-null pointer points to a live object of its type (for
//!   `GfmController`, storage of `GFM_CONTROLLER_SIZE` bytes);
//! - no two calls on the same `GfmController` run at the same time (an
//!   interrupt that ticks must not preempt a call on the same controller
//!   from a lower priority without a critical section: see
//!   docs/embedding.md);
//! - output pointers do not alias inputs.
//!
//! No function panics on any argument; they never unwind into C.

use crate::{
    GfmController, GfmFault, GfmMeasurements, GfmOutput, GfmParamError, GfmParams, GfmResult,
    GfmSupervisorState, GfmTelemetry, Refusal, Slot, GFM_ABI_VERSION, GFM_CONTROLLER_ALIGN, MAGIC,
};
use gfm_firmware::Controller;

/// A shared reference from a C pointer, or `ErrNullPointer`.
///
/// # Safety
/// `p` is null or points to a live, aligned `T` that nothing writes while
/// the reference lives.
unsafe fn input<'a, T>(p: *const T) -> Result<&'a T, GfmResult> {
    // SAFETY: the caller's contract above; `as_ref` checks null.
    unsafe { p.as_ref() }.ok_or(GfmResult::ErrNullPointer)
}

/// Writes `value` through a C pointer; a null pointer is skipped (for the
/// optional error outputs) and reported as `false`.
///
/// # Safety
/// `p` is null or valid for an aligned write of a `T`.
unsafe fn output<T>(p: *mut T, value: T) -> bool {
    if p.is_null() {
        return false;
    }
    // SAFETY: non-null, and valid for writes by the caller's contract; `T`
    // here is only ever a plain `Copy` C struct, so nothing is dropped.
    unsafe { p.write(value) };
    true
}

/// Writes `value` through a required output pointer.
///
/// # Safety
/// As [`output`].
unsafe fn required<T>(p: *mut T, value: T) -> GfmResult {
    // SAFETY: forwarded contract.
    if unsafe { output(p, value) } {
        GfmResult::Ok
    } else {
        GfmResult::ErrNullPointer
    }
}

/// The controller in caller-owned storage, checked for null, alignment
/// and initialisation.
///
/// # Safety
/// `c` is null or points to `GFM_CONTROLLER_SIZE` bytes of live storage
/// that no other reference uses while the returned one lives.
unsafe fn slot<'a>(c: *mut GfmController) -> Result<&'a mut Slot, GfmResult> {
    if c.is_null() {
        return Err(GfmResult::ErrNullPointer);
    }
    if (c as usize) % GFM_CONTROLLER_ALIGN != 0 {
        return Err(GfmResult::ErrStorageAlignment);
    }
    let slot = c.cast::<Slot>();
    // SAFETY: the storage is at least `size_of::<Slot>()` bytes (checked at
    // compile time) and aligned for `Slot`; `magic` is its first field, a
    // `u32`, which any bit pattern initialises.
    let magic = unsafe { core::ptr::addr_of!((*slot).magic).read() };
    if magic != MAGIC {
        return Err(GfmResult::ErrNotInitialised);
    }
    // SAFETY: the check word is only written by `gfm_controller_init`
    // together with a whole valid `Slot`; exclusive use is the caller's
    // contract.
    Ok(unsafe { &mut *slot })
}

/// Fills the optional error output from a refusal and returns the code.
///
/// # Safety
/// As [`output`].
unsafe fn refused(error: *mut GfmParamError, e: Refusal) -> GfmResult {
    // SAFETY: forwarded contract.
    unsafe { output(error, GfmParamError::from(e)) };
    GfmResult::ErrInvalidParam
}

/// Clears the optional error output on success.
///
/// # Safety
/// As [`output`].
unsafe fn accepted(error: *mut GfmParamError) -> GfmResult {
    // SAFETY: forwarded contract.
    unsafe { output(error, GfmParamError::NONE) };
    GfmResult::Ok
}

/// Runs `f` on the checked controller.
///
/// # Safety
/// As [`slot`].
unsafe fn with_slot(c: *mut GfmController, f: impl FnOnce(&mut Slot) -> GfmResult) -> GfmResult {
    // SAFETY: forwarded contract.
    match unsafe { slot(c) } {
        Ok(s) => f(s),
        Err(e) => e,
    }
}

/// The ABI version of the library (`GFM_ABI_VERSION` of its header).
#[no_mangle]
pub extern "C" fn gfm_abi_version() -> u32 {
    GFM_ABI_VERSION
}

/// The paper's Table I (100 MW, 400 kV, 4 kHz, IMC VA, `f_ff = 50` Hz).
#[no_mangle]
pub extern "C" fn gfm_params_table_i() -> GfmParams {
    GfmParams::table_i()
}

/// The paper's Table II at 5 kW (100 V, 50 kHz, IMC VA, `f_ff = 150` Hz).
#[no_mangle]
pub extern "C" fn gfm_params_table_ii_5kw() -> GfmParams {
    GfmParams::table_ii_5kw()
}

/// Validates a parameter set as `gfm_controller_init` does. On
/// `GFM_ERR_INVALID_PARAM`, `error` (may be null) names the first refused
/// field; on success it is cleared.
///
/// # Safety
/// `params` points to a `GfmParams`; `error` is null or points to a
/// `GfmParamError`.
#[no_mangle]
pub unsafe extern "C" fn gfm_params_validate(
    params: *const GfmParams,
    error: *mut GfmParamError,
) -> GfmResult {
    // SAFETY: the function's contract.
    let params = match unsafe { input(params) } {
        Ok(p) => p,
        Err(e) => return e,
    };
    match params.validate() {
        // SAFETY: the function's contract.
        Ok(_) => unsafe { accepted(error) },
        // SAFETY: the function's contract.
        Err(e) => unsafe { refused(error, e) },
    }
}

/// Builds a disabled controller in `storage` (which need not be
/// initialised). On any error `storage` is left unchanged.
///
/// # Safety
/// `storage` points to a `GfmController` (or `GFM_CONTROLLER_SIZE` bytes
/// aligned to `GFM_CONTROLLER_ALIGN`) not in use by another call;
/// `params` points to a `GfmParams`; `error` is null or points to a
/// `GfmParamError`.
#[no_mangle]
pub unsafe extern "C" fn gfm_controller_init(
    storage: *mut GfmController,
    params: *const GfmParams,
    error: *mut GfmParamError,
) -> GfmResult {
    if storage.is_null() {
        return GfmResult::ErrNullPointer;
    }
    if (storage as usize) % GFM_CONTROLLER_ALIGN != 0 {
        return GfmResult::ErrStorageAlignment;
    }
    // SAFETY: the function's contract.
    let params = match unsafe { input(params) } {
        Ok(p) => p,
        Err(e) => return e,
    };
    match Slot::new(params) {
        Ok(s) => {
            // SAFETY: non-null, aligned (checked above) and large enough
            // (checked at compile time) for a `Slot`; whatever it held is
            // overwritten without being read or dropped.
            unsafe { storage.cast::<Slot>().write(s) };
            // SAFETY: the function's contract.
            unsafe { accepted(error) }
        }
        // SAFETY: the function's contract.
        Err(e) => unsafe { refused(error, e) },
    }
}

/// One control period: measurements in, duties out (see `GfmOutput`).
/// Bounded time, no allocation; a bad measurement is a latched fault with
/// safe outputs, not an error code.
///
/// # Safety
/// `c` is an initialised controller not in use by another call; `m` points
/// to a `GfmMeasurements`, `out` to a `GfmOutput`.
#[no_mangle]
pub unsafe extern "C" fn gfm_tick(
    c: *mut GfmController,
    m: *const GfmMeasurements,
    out: *mut GfmOutput,
) -> GfmResult {
    // SAFETY: the function's contract.
    let m = match unsafe { input(m) } {
        Ok(m) => *m,
        Err(e) => return e,
    };
    if out.is_null() {
        return GfmResult::ErrNullPointer;
    }
    // SAFETY: the function's contract.
    unsafe {
        with_slot(c, |s| {
            let o = s.tick(&m);
            // SAFETY: `out` is non-null and valid by the contract.
            required(out, o)
        })
    }
}

/// Sets `P_r`, `Q_r` \[pu\], each within `[-2, 2]`; a refused value
/// changes neither (see `error`, may be null).
///
/// # Safety
/// `c` is an initialised controller not in use by another call; `error` is
/// null or points to a `GfmParamError`.
#[no_mangle]
pub unsafe extern "C" fn gfm_set_power_references(
    c: *mut GfmController,
    p_r_pu: f32,
    q_r_pu: f32,
    error: *mut GfmParamError,
) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe {
        with_slot(c, |s| match s.set_power_references(p_r_pu, q_r_pu) {
            // SAFETY: `error` is null or valid by the contract.
            Ok(()) => accepted(error),
            // SAFETY: as above.
            Err(e) => refused(error, e),
        })
    }
}

/// Changes the voltage feedforward while running (`0` off, `INFINITY`
/// unfiltered, else the cut-off below `f_s/2` \[Hz\]); bumpless, bounded
/// time. A refused value changes nothing (see `error`, may be null).
///
/// # Safety
/// As `gfm_set_power_references`.
#[no_mangle]
pub unsafe extern "C" fn gfm_set_feedforward(
    c: *mut GfmController,
    f_ff_hz: f32,
    error: *mut GfmParamError,
) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe {
        with_slot(c, |s| match s.set_feedforward(f_ff_hz) {
            // SAFETY: `error` is null or valid by the contract.
            Ok(()) => accepted(error),
            // SAFETY: as above.
            Err(e) => refused(error, e),
        })
    }
}

/// Sets the angle `theta` \[rad\] before `gfm_enable`, from an
/// application's own PLL (`gfm_start` uses the built-in one instead);
/// non-finite values are ignored.
///
/// # Safety
/// `c` is an initialised controller not in use by another call.
#[no_mangle]
pub unsafe extern "C" fn gfm_set_angle(c: *mut GfmController, theta_rad: f32) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe {
        with_slot(c, |s| {
            s.controller.set_angle(theta_rad);
            GfmResult::Ok
        })
    }
}

/// Starts control on the next tick at the angle set, with the power
/// references set in force at once: no pre-synchronisation and no ramp
/// (see `gfm_start`). Only from the disabled state (no effect while
/// synchronising, waiting or latched).
///
/// # Safety
/// `c` is an initialised controller not in use by another call.
#[no_mangle]
pub unsafe extern "C" fn gfm_enable(c: *mut GfmController) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe {
        with_slot(c, |s| {
            s.controller.enable();
            GfmResult::Ok
        })
    }
}

/// Start-up with pre-synchronisation: the built-in SRF-PLL locks onto the
/// measured PCC voltage (`GFM_STATUS_SYNCHRONISING`, gates off), then
/// control enables at the PLL's angle and frequency and the power
/// references in force ramp from zero to those set, at `ramp_pu_per_s`.
/// Only from the disabled state (no effect otherwise).
///
/// # Safety
/// `c` is an initialised controller not in use by another call.
#[no_mangle]
pub unsafe extern "C" fn gfm_start(c: *mut GfmController) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe {
        with_slot(c, |s| {
            s.controller.start();
            GfmResult::Ok
        })
    }
}

/// Stops control: from the next tick duties 0.5 and gates off.
///
/// # Safety
/// `c` is an initialised controller not in use by another call.
#[no_mangle]
pub unsafe extern "C" fn gfm_disable(c: *mut GfmController) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe {
        with_slot(c, |s| {
            s.controller.disable();
            GfmResult::Ok
        })
    }
}

/// Back to what `gfm_controller_init` built: disabled, no fault, restart
/// history cleared, every state zero (angle 0), power references (set and
/// in force) zero. Set the references again, then `gfm_start`.
///
/// # Safety
/// `c` is an initialised controller not in use by another call.
#[no_mangle]
pub unsafe extern "C" fn gfm_reset(c: *mut GfmController) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe {
        with_slot(c, |s| {
            s.controller.reset();
            GfmResult::Ok
        })
    }
}

/// The last tick's output (a disabled output before the first tick).
///
/// # Safety
/// `c` is an initialised controller not in use by another call; `out`
/// points to a `GfmOutput`.
#[no_mangle]
pub unsafe extern "C" fn gfm_get_status(c: *mut GfmController, out: *mut GfmOutput) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe { with_slot(c, |s| required(out, s.last_output())) }
}

/// Where the supervisor is: its state, the fault it waits on or latched,
/// the restarts taken in the present window.
///
/// # Safety
/// `c` is an initialised controller not in use by another call; `out`
/// points to a `GfmSupervisorState`.
#[no_mangle]
pub unsafe extern "C" fn gfm_get_supervisor(
    c: *mut GfmController,
    out: *mut GfmSupervisorState,
) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe { with_slot(c, |s| required(out, s.supervisor())) }
}

/// The fault latched or waiting for its automatic restart
/// (`GFM_FAULT_NONE` if none).
///
/// # Safety
/// `c` is an initialised controller not in use by another call; `out`
/// points to a `GfmFault`.
#[no_mangle]
pub unsafe extern "C" fn gfm_get_fault(c: *mut GfmController, out: *mut GfmFault) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe { with_slot(c, |s| required(out, s.fault())) }
}

/// The last tick's internal signals.
///
/// # Safety
/// `c` is an initialised controller not in use by another call; `out`
/// points to a `GfmTelemetry`.
#[no_mangle]
pub unsafe extern "C" fn gfm_get_telemetry(
    c: *mut GfmController,
    out: *mut GfmTelemetry,
) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe { with_slot(c, |s| required(out, s.telemetry())) }
}

/// The power references set `P_r`, `Q_r` \[pu\] (the ramp's targets).
///
/// # Safety
/// `c` is an initialised controller not in use by another call; `p_r_pu`
/// and `q_r_pu` point to `float`s.
#[no_mangle]
pub unsafe extern "C" fn gfm_get_power_references(
    c: *mut GfmController,
    p_r_pu: *mut f32,
    q_r_pu: *mut f32,
) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe { pair(c, p_r_pu, q_r_pu, Controller::power_references) }
}

/// The power references in force `P_r`, `Q_r` \[pu\]: those set, after the
/// ramp at `ramp_pu_per_s`.
///
/// # Safety
/// `c` is an initialised controller not in use by another call; `p_r_pu`
/// and `q_r_pu` point to `float`s.
#[no_mangle]
pub unsafe extern "C" fn gfm_get_power_references_in_force(
    c: *mut GfmController,
    p_r_pu: *mut f32,
    q_r_pu: *mut f32,
) -> GfmResult {
    // SAFETY: the function's contract.
    unsafe { pair(c, p_r_pu, q_r_pu, Controller::power_references_in_force) }
}

/// Writes `get(controller)` to `a` and `b`.
///
/// # Safety
/// `c` is an initialised controller not in use by another call; `a` and
/// `b` are null or point to `float`s.
unsafe fn pair(
    c: *mut GfmController,
    a: *mut f32,
    b: *mut f32,
    get: impl FnOnce(&Controller<f32>) -> (f32, f32),
) -> GfmResult {
    if a.is_null() || b.is_null() {
        return GfmResult::ErrNullPointer;
    }
    // SAFETY: the function's contract.
    unsafe {
        with_slot(c, |s| {
            let (x, y) = get(&s.controller);
            // SAFETY: both non-null and valid by the contract.
            output(a, x);
            // SAFETY: as above.
            required(b, y)
        })
    }
}

/// The application's panic hook, called if the library panics on a bare
/// target (a bug: no call panics by design).
#[cfg(all(target_os = "none", not(test)))]
pub(crate) fn call_panic_hook() -> ! {
    extern "C" {
        /// Defined by the application: gates off, then reset or halt; must
        /// not return.
        fn gfm_panic() -> !;
    }
    // SAFETY: `gfm_panic` is the application's, declared in the header with
    // this signature.
    unsafe { gfm_panic() }
}
