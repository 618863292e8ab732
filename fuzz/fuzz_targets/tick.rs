//! Fuzz `Controller::tick()` with arbitrary measurement bytes.
//!
//! `cargo +nightly fuzz run tick` from `fuzz/` (see docs/testing.md).
//! Every 28 bytes are one tick's seven f32 channels, raw bits, so NaNs with
//! any payload, infinities and subnormals all occur. A leading byte picks
//! the parameter set, the VA design and how the raw bits are used: either
//! as the channels themselves, or as a bounded perturbation of a plausible
//! grid (the upper bits of each word scale it inside the plausibility
//! windows), so that most ticks reach the running and limiting states.
//! A fault resets and re-enables the controller, so the next tick runs
//! again instead of staying latched.
#![no_main]

use gfm_firmware::{Controller, Measurements, Params, Status, VaDesign, TABLE_I, TABLE_II_5KW};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else { return };
    let mut p = if mode & 1 == 0 { TABLE_I } else { TABLE_II_5KW };
    p.va = if mode & 2 == 0 { VaDesign::Conventional } else { VaDesign::Imc };
    let raw = mode & 4 != 0;
    let Ok(mut ctrl) = Controller::<f32>::new(&Params::from_f64(&p)) else { return };
    let _ = ctrl.set_power_references(0.5, 0.3);
    ctrl.enable();
    let d = *ctrl.design();
    let (v, i_trip) = (d.bases.v_peak_v as f32, d.limits.i_trip_a as f32);
    let v_max = d.limits.v_meas_max_v as f32;
    let (dc_lo, dc_hi) = (d.limits.v_dc_min_v as f32, d.limits.v_dc_max_v as f32);
    let d_theta = 2.0 * core::f32::consts::PI * p.f_base_hz as f32 / p.f_s_hz as f32;
    for (k, chunk) in rest.chunks_exact(28).enumerate() {
        let w = |j: usize| u32::from_le_bytes([chunk[4 * j], chunk[4 * j + 1], chunk[4 * j + 2], chunk[4 * j + 3]]);
        // In [-1, 1] from a word's upper 24 bits.
        let s = |j: usize| (w(j) >> 8) as f32 / 8_388_608.0 - 1.0;
        let m = if raw {
            let f = |j: usize| f32::from_bits(w(j));
            Measurements { i_abc_a: [f(0), f(1), f(2)], v_abc_v: [f(3), f(4), f(5)], v_dc_v: f(6) }
        } else {
            let th = k as f32 * d_theta;
            let t3 = 2.0 * core::f32::consts::FRAC_PI_3;
            let grid = [th.cos(), (th - t3).cos(), (th + t3).cos()];
            Measurements {
                i_abc_a: [0.99 * i_trip * s(0), 0.99 * i_trip * s(1), 0.99 * i_trip * s(2)],
                v_abc_v: [0, 1, 2].map(|j| (v * grid[j] + 0.5 * v * s(3 + j)).clamp(-0.99 * v_max, 0.99 * v_max)),
                v_dc_v: dc_lo + (dc_hi - dc_lo) * (0.5 + 0.49 * s(6)),
            }
        };
        let out = ctrl.tick(&m);
        assert!(out.duty.iter().all(|d| d.is_finite() && (0.0..=1.0).contains(d)));
        if out.gates_enabled {
            assert!(out.e_ref_dq_v.re.is_finite() && out.e_ref_dq_v.im.is_finite());
            assert!(matches!(out.status, Status::Running | Status::Limiting { .. }));
        }
        let non_finite = [m.i_abc_a[0], m.i_abc_a[1], m.i_abc_a[2], m.v_abc_v[0], m.v_abc_v[1], m.v_abc_v[2], m.v_dc_v]
            .iter()
            .any(|x| !x.is_finite());
        assert!(!non_finite || matches!(out.status, Status::Fault(_)));
        if let Status::Fault(_) = out.status {
            ctrl.reset();
            ctrl.enable();
        }
    }
});
