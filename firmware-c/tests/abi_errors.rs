//! The C entry points refuse bad pointers and bad storage with their codes
//! instead of crashing, and name a refused field.
#![allow(unsafe_code)]

use gfm_firmware_c::*;
use std::ptr::{null, null_mut};

#[test]
fn null_misaligned_and_uninitialised_storage_are_error_codes() {
    let p = gfm_params_table_ii_5kw();
    let m = GfmMeasurements::default();
    let mut out = std::mem::MaybeUninit::<GfmOutput>::uninit();
    // SAFETY: every pointer is null or valid; the storage is a real
    // `GfmController` (or, misaligned, inside one big enough).
    unsafe {
        assert_eq!(
            gfm_controller_init(null_mut(), &p, null_mut()),
            GfmResult::ErrNullPointer
        );
        let mut c: Box<GfmController> = Box::new(std::mem::zeroed());
        assert_eq!(gfm_enable(&mut *c), GfmResult::ErrNotInitialised);
        assert_eq!(gfm_start(&mut *c), GfmResult::ErrNotInitialised);
        assert_eq!(
            gfm_tick(&mut *c, &m, out.as_mut_ptr()),
            GfmResult::ErrNotInitialised
        );
        let misaligned = (&mut *c as *mut GfmController).cast::<u8>().add(4).cast();
        assert_eq!(
            gfm_controller_init(misaligned, &p, null_mut()),
            GfmResult::ErrStorageAlignment
        );
        assert_eq!(
            gfm_controller_init(&mut *c, null(), null_mut()),
            GfmResult::ErrNullPointer
        );
        assert_eq!(gfm_controller_init(&mut *c, &p, null_mut()), GfmResult::Ok);
        assert_eq!(
            gfm_tick(&mut *c, null(), out.as_mut_ptr()),
            GfmResult::ErrNullPointer
        );
        assert_eq!(gfm_tick(&mut *c, &m, null_mut()), GfmResult::ErrNullPointer);
        assert_eq!(gfm_tick(&mut *c, &m, out.as_mut_ptr()), GfmResult::Ok);
        // All-zero measurements: the dc link is out of its window.
        let o = out.assume_init();
        assert_eq!(
            (o.status, o.fault, o.gates_enabled),
            (GfmStatus::Fault, GfmFault::DcLinkOutOfRange, 0)
        );
        assert_eq!(o.duty, [0.5; 3]);
        // A trip while disabled latches; the supervisor getter says so.
        let mut sv = std::mem::MaybeUninit::<GfmSupervisorState>::uninit();
        assert_eq!(
            gfm_get_supervisor(&mut *c, null_mut()),
            GfmResult::ErrNullPointer
        );
        assert_eq!(gfm_get_supervisor(&mut *c, sv.as_mut_ptr()), GfmResult::Ok);
        let sv = sv.assume_init();
        assert_eq!(
            (sv.state, sv.fault, sv.restarts_used),
            (GfmSupervisor::Latched, GfmFault::DcLinkOutOfRange, 0)
        );
        let mut q = 0.0f32;
        assert_eq!(
            gfm_get_power_references_in_force(&mut *c, null_mut(), &mut q),
            GfmResult::ErrNullPointer
        );
    }
}

#[test]
fn a_refused_supervisor_setting_is_named() {
    let mut p = gfm_params_table_ii_5kw();
    p.restart_window_s = -1.0;
    let mut e = GfmParamError::NONE;
    // SAFETY: valid pointers.
    let r = unsafe { gfm_params_validate(&p, &mut e) };
    assert_eq!(r, GfmResult::ErrInvalidParam);
    assert_eq!(e.param_name().as_str(), "restart_window_s");
    assert_eq!(e.value, -1.0);
}

#[test]
fn refused_parameters_name_the_field_with_the_rust_message() {
    let mut p = gfm_params_table_i();
    p.f_ff_hz = 2500.0;
    let mut e = GfmParamError::NONE;
    // SAFETY: valid pointers.
    let r = unsafe { gfm_params_validate(&p, &mut e) };
    assert_eq!(r, GfmResult::ErrInvalidParam);
    assert_eq!(e.param_name().as_str(), "f_ff_hz");
    assert_eq!(e.reason, GfmReason::AtOrAboveNyquist);
    assert_eq!((e.value, e.max), (2500.0, 2000.0));
    assert_eq!(
        e.message_str().as_str(),
        "parameter `f_ff_hz` = 2500: must be below the Nyquist frequency f_s/2 = 2000 Hz"
    );
    p = gfm_params_table_i();
    p.va_design = 7;
    // SAFETY: valid pointers.
    let r = unsafe { gfm_params_validate(&p, &mut e) };
    assert_eq!(r, GfmResult::ErrInvalidParam);
    assert_eq!(e.param_name().as_str(), "va_design");
    assert_eq!(e.reason, GfmReason::UnknownValue);
    // Success clears the error.
    // SAFETY: valid pointers.
    let r = unsafe { gfm_params_validate(&gfm_params_table_i(), &mut e) };
    assert_eq!(
        (r, e.reason, e.param_name().as_str()),
        (GfmResult::Ok, GfmReason::None, "")
    );
}
