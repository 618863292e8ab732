//! Bad input, part 1: whatever `tick()` is fed, it never panics, its outputs
//! stay finite and inside `[0, 1]`, a non-finite input latches a fault in
//! the same tick, and a reset brings back a clean start.
//!
//! At least one million ticks per run: 100 proptest cases x 10 000 ticks.

use gfm_firmware::{
    Controller, Feedforward, Measurements, Param, Params, Status, VaDesign, TABLE_I, TABLE_II_5KW,
};
use proptest::prelude::*;
use std::f64::consts::PI;

/// A channel value: mostly plausible, sometimes the nastiest floats there are.
fn channel(nominal: f32) -> impl Strategy<Value = f32> {
    prop_oneof![
        40 => (-1.5f32..1.5).prop_map(move |x| x * nominal),
        2 => Just(f32::NAN),
        2 => Just(f32::INFINITY),
        2 => Just(f32::NEG_INFINITY),
        2 => Just(1e30f32),
        2 => Just(-1e30f32),
        2 => Just(f32::MIN_POSITIVE / 4.0), // subnormal
        2 => Just(-f32::MIN_POSITIVE / 3.0),
        1 => Just(f32::MAX),
        1 => Just(0.0f32),
        1 => Just(-0.0f32),
        4 => any::<f32>(),
    ]
}

fn measurement(i_peak: f32, v_peak: f32, v_dc: f32) -> impl Strategy<Value = Measurements<f32>> {
    (
        [channel(i_peak), channel(i_peak), channel(i_peak)],
        [channel(v_peak), channel(v_peak), channel(v_peak)],
        channel(v_dc),
    )
        .prop_map(|(i_abc_a, v_abc_v, v_dc_v)| Measurements {
            i_abc_a,
            v_abc_v,
            v_dc_v,
        })
}

/// One case: a parameter set, a design, and a 10 000-tick input sequence
/// with a reset every `reset_every` ticks.
fn case() -> impl Strategy<Value = (bool, bool, Vec<Measurements<f32>>, usize)> {
    (any::<bool>(), any::<bool>()).prop_flat_map(|(lab, imc)| {
        let p = if lab { TABLE_II_5KW } else { TABLE_I };
        let d = p.design().expect("built-in set is valid");
        let (i, v) = (d.bases.i_peak_a as f32, d.bases.v_peak_v as f32);
        let v_dc = (2.45 * d.bases.v_peak_v) as f32;
        (
            Just(lab),
            Just(imc),
            prop::collection::vec(measurement(i, v, v_dc), 10_000),
            50usize..2000,
        )
    })
}

fn check_tick(ctrl: &mut Controller<f32>, m: &Measurements<f32>) -> Result<(), TestCaseError> {
    let out = ctrl.tick(m);
    prop_assert!(
        out.duty
            .iter()
            .all(|d| d.is_finite() && (0.0..=1.0).contains(d)),
        "duty {:?}",
        out.duty
    );
    prop_assert!(out.e_ref_dq_v.re.is_finite() && out.e_ref_dq_v.im.is_finite());
    let non_finite = m
        .i_abc_a
        .iter()
        .chain(&m.v_abc_v)
        .chain([&m.v_dc_v])
        .any(|x| !x.is_finite());
    if non_finite {
        prop_assert!(
            matches!(out.status, Status::Fault(_)),
            "non-finite input gave {:?}",
            out.status
        );
    }
    if let Status::Fault(_) = out.status {
        prop_assert_eq!(out.duty, [0.5; 3]);
        prop_assert!(!out.gates_enabled);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 100, ..ProptestConfig::default() })]

    #[test]
    fn tick_survives_arbitrary_measurements((lab, imc, inputs, reset_every) in case()) {
        let mut p = if lab { TABLE_II_5KW } else { TABLE_I };
        p.va = if imc { VaDesign::Imc } else { VaDesign::Conventional };
        let mut ctrl = Controller::<f32>::new(&Params::from_f64(&p)).expect("valid");
        ctrl.set_power_references(0.5, 0.3).expect("valid");
        ctrl.enable();
        for (k, m) in inputs.iter().enumerate() {
            check_tick(&mut ctrl, m)?;
            if k % reset_every == reset_every - 1 {
                ctrl.reset();
                ctrl.enable();
            }
        }
        // A clean restart after reset: a plausible measurement runs again.
        ctrl.reset();
        ctrl.enable();
        let d = p.design().expect("valid");
        let v = d.bases.v_peak_v as f32;
        let ok = Measurements { i_abc_a: [0.0; 3], v_abc_v: [v, -0.5 * v, -0.5 * v], v_dc_v: 2.45 * v };
        let out = ctrl.tick(&ok);
        prop_assert!(matches!(out.status, Status::Running | Status::Limiting { .. }), "after reset: {:?}", out.status);
    }
}

// ---------------------------------------------------------------------------
// Random parameter sets from the accepted space, with adversarial input in
// the running and limiting states
// ---------------------------------------------------------------------------

/// `lo * (hi/lo)^u`: log-uniform in `[lo, hi]` for `u` in `[0, 1]`.
fn log_between(lo: f64, hi: f64, u: f64) -> f64 {
    lo * (hi / lo).powf(u)
}

/// A parameter set inside every plausibility bound and every relation
/// between fields (docs/parameters.md), drawn from 22 uniforms in `[0, 1]`,
/// with margins so that f32 rounding does not push it onto a bound.
fn accepted_params(u: &[f64; 22], imc: bool) -> Params<f64> {
    let r = |p: Param| p.plausible_range();
    let (i_lo, i_hi) = gfm_firmware::I_BASE_RANGE_A;
    let f_s = log_between(r(Param::FS).0 * 1.01, r(Param::FS).1 * 0.99, u[0]);
    let nyquist = f_s / 2.0;
    let f_base = log_between(10.1, (f_s / 8.0 * 0.99).min(990.0), u[1]);
    let v_ll = log_between(10.1, 0.99e6, u[2]);
    let v_peak = v_ll * gfm_firmware::PEAK_PER_LL_RMS;
    let s_lo = (1.01 * i_lo * 1.5 * v_peak).max(101.0);
    let s_hi = (0.99 * i_hi * 1.5 * v_peak).min(0.99e10);
    let s = log_between(s_lo, s_hi.max(s_lo), u[3]);
    let f_ireg = log_between(10.1, (f_s / 9.0 * 0.99).min(0.99e5), u[4]);
    let f_pq = log_between(0.0101, f_ireg / 10.0 * 0.99, u[5]);
    let f_pq_filter = if u[6] < 0.5 || 10.0 * f_pq * 1.01 >= nyquist * 0.99 {
        0.0
    } else {
        log_between(10.0 * f_pq * 1.01, nyquist * 0.99, u[7])
    };
    let feedforward = if u[8] < 0.15 {
        Feedforward::Unfiltered
    } else {
        Feedforward::LowPass {
            f_ff_hz: log_between(0.101, nyquist * 0.99, u[9]),
        }
    };
    let i_ref = log_between(0.101, 4.95, u[10]);
    let i_trip = log_between((i_ref * 1.01).max(0.202), 9.9, u[11]);
    let e_min = log_between(0.101, 1.49, u[12]);
    let e_max = log_between(e_min * 1.001, 2.99, u[13]);
    let e0 = e_min + (e_max - e_min) * u[14];
    let v_dc_min = log_between(0.101, 9.9, u[15]);
    let l_f = log_between(0.00505, 0.99, u[16]);
    // R_f/L_f at least MIN_POLE_TS f_s.
    let r_f_min = 1.01 * gfm_firmware::MIN_POLE_TS * f_s * l_f / (2.0 * PI * f_base);
    Params {
        s_base_va: s,
        v_base_ll_rms_v: v_ll,
        f_base_hz: f_base,
        l_f_pu: l_f,
        r_f_pu: log_between(r_f_min.max(1.01e-4), 0.495, u[17]),
        f_s_hz: f_s,
        l_v_pu: log_between(0.0101, 1.98, u[18]),
        r_v_pu: log_between(1.01e-3, 1.98, u[19]),
        f_ireg_hz: f_ireg,
        feedforward,
        f_pqreg_hz: f_pq,
        f_pq_filter_hz: f_pq_filter,
        va: if imc {
            VaDesign::Imc
        } else {
            VaDesign::Conventional
        },
        i_ref_limit_pu: i_ref,
        i_trip_pu: i_trip,
        e0_pu: e0,
        e_min_pu: e_min,
        e_max_pu: e_max,
        f_dev_max_hz: log_between(0.0101, f_base / 2.0 * 0.99, u[20]),
        v_meas_max_pu: log_between(1.111, 9.9, u[21]),
        v_dc_min_pu: v_dc_min,
        v_dc_max_pu: log_between(v_dc_min * 1.01, 99.0, u[0] * 0.5 + u[15] * 0.5),
        delay_compensation: u[6] > 0.8,
        // The supervisor's settings do not touch the tick's arithmetic
        // while running; the PLL bandwidth must stay within
        // min(f_base, f_s/20).
        f_pll_hz: 0.4 * f_base.min(f_s / 20.0),
        ..gfm_firmware::TABLE_I
    }
}

/// A small deterministic generator for the input sequence (xorshift64*).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    /// Uniform in `[-1, 1)`.
    fn sym(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }
}

/// One tick's input after warm-up: a plausible grid (with noise), finite
/// garbage inside every plausibility window (the controller keeps running
/// on it), a spike or a bit pattern outside them, or a non-finite value.
fn adversarial(rng: &mut Rng, ctrl: &Controller<f32>, theta: f32) -> Measurements<f32> {
    let d = ctrl.design();
    let (i_trip, v_max) = (d.limits.i_trip_a, d.limits.v_meas_max_v);
    let (dc_lo, dc_hi) = (d.limits.v_dc_min_v, d.limits.v_dc_max_v);
    let v = d.bases.v_peak_v;
    let third = 2.0 * core::f32::consts::FRAC_PI_3;
    let dc_mid = (2.45 * v).clamp(dc_lo * 1.01, dc_hi * 0.99);
    let plausible = Measurements {
        i_abc_a: [0.1 * i_trip * rng.sym(), 0.1 * i_trip * rng.sym(), 0.0],
        v_abc_v: [theta, theta - third, theta + third].map(|t| v * t.cos()),
        v_dc_v: dc_mid,
    };
    let mut m = plausible;
    m.i_abc_a[2] = -m.i_abc_a[0] - m.i_abc_a[1];
    match rng.next() % 100 {
        0..=39 => m,
        40..=84 => Measurements {
            i_abc_a: [
                0.99 * i_trip * rng.sym(),
                0.99 * i_trip * rng.sym(),
                0.99 * i_trip * rng.sym(),
            ],
            v_abc_v: [
                0.99 * v_max * rng.sym(),
                0.99 * v_max * rng.sym(),
                0.99 * v_max * rng.sym(),
            ],
            v_dc_v: dc_lo + (dc_hi - dc_lo) * (0.5 + 0.49 * rng.sym()),
        },
        85..=94 => {
            // One channel: a +-10 pu spike, a flipped bit or a huge value.
            let ch = (rng.next() % 7) as usize;
            let kind = rng.next() % 3;
            let mut all = [
                m.i_abc_a[0],
                m.i_abc_a[1],
                m.i_abc_a[2],
                m.v_abc_v[0],
                m.v_abc_v[1],
                m.v_abc_v[2],
                m.v_dc_v,
            ];
            all[ch] = match kind {
                0 => 10.0 * rng.sym().signum() * if ch < 3 { d.bases.i_peak_a } else { v },
                1 => f32::from_bits(all[ch].to_bits() ^ (1 << (rng.next() % 32))),
                _ => 1e30 * rng.sym(),
            };
            Measurements {
                i_abc_a: [all[0], all[1], all[2]],
                v_abc_v: [all[3], all[4], all[5]],
                v_dc_v: all[6],
            }
        }
        _ => {
            let mut m = m;
            m.v_abc_v[(rng.next() % 3) as usize] =
                [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][(rng.next() % 3) as usize];
            m
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Any accepted parameter set x plausible and adversarial input: the
    /// gates are never on with a non-finite output, the duties stay in
    /// `[0, 1]`, nothing panics, and most ticks run (a fault resets and
    /// re-enables the controller after it has been seen, so the running
    /// and limiting states get the adversarial input, not the latched one).
    #[test]
    fn accepted_parameters_never_give_a_non_finite_output_with_the_gates_on(
        u in prop::array::uniform22(0.0f64..=1.0),
        imc in any::<bool>(),
        seed in 1u64..u64::MAX,
        p_r in -1.0f32..1.0,
        q_r in -1.0f32..1.0,
    ) {
        let p = accepted_params(&u, imc);
        let p32 = Params::<f32>::from_f64(&p);
        let mut ctrl = match Controller::<f32>::new(&p32) {
            Ok(c) => c,
            Err(e) => return Err(TestCaseError::fail(format!("drawn from the accepted space, refused: {e}\n{p:?}"))),
        };
        ctrl.set_power_references(p_r, q_r).expect("within [-2, 2]");
        ctrl.enable();
        let mut rng = Rng(seed);
        let (mut active, mut ticks) = (0usize, 0usize);
        let d_theta = 2.0 * core::f32::consts::PI * p32.f_base_hz / p32.f_s_hz;
        let mut theta = 0.0f32;
        for k in 0..2000 {
            theta = gfm_firmware::wrap_angle(theta + d_theta);
            let m = if k < 100 {
                let mut m = adversarial(&mut Rng(seed ^ 1), &ctrl, theta);
                m.i_abc_a = [0.0; 3];
                m
            } else {
                adversarial(&mut rng, &ctrl, theta)
            };
            let out = ctrl.tick(&m);
            ticks += 1;

            prop_assert!(out.duty.iter().all(|d| d.is_finite() && (0.0..=1.0).contains(d)), "duty {:?}", out.duty);
            if out.gates_enabled {
                active += 1;
                prop_assert!(out.e_ref_dq_v.re.is_finite() && out.e_ref_dq_v.im.is_finite(), "e_ref {:?} with the gates on", out.e_ref_dq_v);
                prop_assert!(matches!(out.status, Status::Running | Status::Limiting { .. }), "{:?} with the gates on", out.status);
            } else {
                prop_assert!(
                    !matches!(out.status, Status::Running | Status::Limiting { .. }),
                    "{:?} with the gates off",
                    out.status
                );
            }
            if let Status::Fault(_) = out.status {
                ctrl.reset();
                ctrl.enable();
            }
        }
        prop_assert!(active * 2 > ticks, "only {active} of {ticks} ticks ran");
    }
}
