use super::*;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// One damped cosine `a exp(sigma t) cos(2 pi f t + phi)`.
#[derive(Clone, Copy)]
struct Tone {
    a: f64,
    sigma_per_s: f64,
    f_hz: f64,
    phi: f64,
}

fn tone(a: f64, sigma_per_s: f64, f_hz: f64, phi: f64) -> Tone {
    Tone {
        a,
        sigma_per_s,
        f_hz,
        phi,
    }
}

fn synth(fs_hz: f64, t_s: f64, dc: f64, tones: &[Tone], noise_std: f64, seed: u64) -> Vec<f64> {
    let n = (fs_hz * t_s).round() as usize;
    let mut rng = StdRng::seed_from_u64(seed);
    let noise = Normal::new(0.0, noise_std.max(f64::MIN_POSITIVE)).expect("valid std");
    (0..n)
        .map(|k| {
            let t = k as f64 / fs_hz;
            let x: f64 = tones
                .iter()
                .map(|m| m.a * (m.sigma_per_s * t).exp() * (2.0 * PI * m.f_hz * t + m.phi).cos())
                .sum();
            dc + x
                + if noise_std > 0.0 {
                    noise.sample(&mut rng)
                } else {
                    0.0
                }
        })
        .collect()
}

fn assert_recovered(osc: &Oscillation, f_hz: f64, sigma_per_s: f64, what: &str) {
    let f_err = (osc.dominant_hz - f_hz).abs() / f_hz.abs();
    let g_tol = (0.1 * sigma_per_s.abs()).max(0.5);
    assert!(
        f_err < 0.01,
        "{what}: f {} vs {f_hz} ({osc:?})",
        osc.dominant_hz
    );
    assert!(
        (osc.growth_per_s - sigma_per_s).abs() < g_tol,
        "{what}: growth {} vs {sigma_per_s} ({osc:?})",
        osc.growth_per_s
    );
}

#[test]
fn recovers_110_hz_growing_and_decaying_modes_at_4_and_50_khz_with_offset_second_mode_and_noise() {
    for fs_hz in [4e3, 50e3] {
        for (sigma, a, second) in [
            (5.0, 0.01, tone(0.2, -3.0, 40.0, 0.3)),
            (-20.0, 1.0, tone(0.2, -30.0, 210.0, 1.1)),
        ] {
            let main = tone(a, sigma, 110.0, 0.7);
            let x = synth(fs_hz, 1.5, 350.0, &[main, second], 0.01, 7);
            let osc = estimate_oscillation(1.0 / fs_hz, &[&x], &OscillationOptions::default())
                .expect("valid segment");
            let what = format!("fs {fs_hz} Hz, sigma {sigma}");
            assert_recovered(&osc, 110.0, sigma, &what);
            assert!(
                (osc.amplitude - a).abs() < 0.05 * a,
                "{what}: amplitude {osc:?}"
            );
            assert_eq!(osc.is_stable(), sigma < 0.0);
        }
    }
}

#[test]
fn joint_fit_of_four_dq_channels_in_different_units_recovers_each_amplitude() {
    // i_d, i_q in A around 800 A; v_d, v_q in V around 5 kV: one mode.
    let fs_hz = 10e3;
    let (sigma, f_hz) = (-6.0, 110.0);
    let amps = [30.0, 12.0, 400.0, 150.0];
    let dcs = [800.0, -50.0, 5000.0, 20.0];
    let noise = [0.5, 0.5, 5.0, 5.0];
    let channels: Vec<Vec<f64>> = (0..4)
        .map(|c| {
            let m = tone(amps[c], sigma, f_hz, 0.4 * c as f64);
            synth(fs_hz, 2.0, dcs[c], &[m], noise[c], 11 + c as u64)
        })
        .collect();
    let refs: Vec<&[f64]> = channels.iter().map(Vec::as_slice).collect();
    let osc = estimate_oscillation(1.0 / fs_hz, &refs, &OscillationOptions::default())
        .expect("valid segment");
    assert_recovered(&osc, f_hz, sigma, "dq channels");
    for (got, want) in osc.channel_amplitudes.iter().zip(amps) {
        assert!((got - want).abs() < 0.03 * want, "{got} vs {want}");
    }
    assert_eq!(osc.amplitude, osc.channel_amplitudes[2]);
}

#[test]
fn complex_channel_tells_negative_from_positive_rotation() {
    // x_d + j x_q = 2 exp((-4 - j 2 pi 110) t) + 0.5 exp(j 2 pi 60 t) + 300:
    // the dominant vector turns clockwise at 110 Hz.
    let fs_hz = 8e3;
    let x: Vec<Complex64> = (0..(fs_hz * 1.5) as usize)
        .map(|k| {
            let t = k as f64 / fs_hz;
            Complex64::from_polar(2.0 * (-4.0 * t).exp(), -2.0 * PI * 110.0 * t)
                + Complex64::from_polar(0.5, 2.0 * PI * 60.0 * t)
                + 300.0
        })
        .collect();
    let osc = estimate_oscillation_complex(1.0 / fs_hz, &[&x], &OscillationOptions::default())
        .expect("valid segment");
    assert_recovered(&osc, -110.0, -4.0, "complex");
    assert!((osc.amplitude - 2.0).abs() < 0.02, "{osc:?}");
    // The same data as two real channels only knows |f|.
    let (d, q): (Vec<f64>, Vec<f64>) = x.iter().map(|v| (v.re, v.im)).unzip();
    let real = estimate_oscillation(1.0 / fs_hz, &[&d, &q], &OscillationOptions::default())
        .expect("valid segment");
    assert_recovered(&real, 110.0, -4.0, "real pair");
}

#[test]
fn transient_that_decays_into_rounding_noise_is_clearly_decaying() {
    // 4 s at 50 kHz on a 1 kV operating point: after ~1.7 s the mode is
    // below the rounding of the operating point.
    let fs_hz = 50e3;
    let x = synth(fs_hz, 4.0, 1000.0, &[tone(1.0, -20.0, 110.0, 0.0)], 0.0, 0);
    let osc = estimate_oscillation(1.0 / fs_hz, &[&x], &OscillationOptions::default())
        .expect("valid segment");
    assert_recovered(&osc, 110.0, -20.0, "into rounding noise");
    assert!((osc.amplitude - 1.0).abs() < 0.01, "{osc:?}");
    let env = osc.envelope_growth_per_s.expect("envelope available");
    assert!((env + 20.0).abs() < 2.0, "envelope {env}");
}

#[test]
fn steady_state_segment_after_start_up_reports_the_decaying_mode() {
    // Start-up: a non-oscillatory settling (trend, not an oscillation)
    // plus the lightly damped 110 Hz mode, over 4 s with noise.
    let fs_hz = 20e3;
    let mut x = synth(fs_hz, 4.0, 230.0, &[tone(3.0, -8.0, 110.0, 1.0)], 0.02, 3);
    for (k, v) in x.iter_mut().enumerate() {
        *v -= 40.0 * (-15.0 * k as f64 / fs_hz).exp();
    }
    let osc = estimate_oscillation(1.0 / fs_hz, &[&x], &OscillationOptions::default())
        .expect("valid segment");
    assert_recovered(&osc, 110.0, -8.0, "start-up");
    assert!(osc.is_stable());
}

/// `a(t) = a0 e^(sigma t) / sqrt(1 + (a0 e^(sigma t) / a_sat)^2)`: exponential
/// growth that levels off at `a_sat`.
fn saturating(fs_hz: f64, t_s: f64, sigma: f64, noise_std: f64) -> Vec<f64> {
    let (a0, a_sat) = (1e-3, 1.0);
    let mut x = synth(fs_hz, t_s, 0.0, &[], noise_std, 5);
    for (k, v) in x.iter_mut().enumerate() {
        let t = k as f64 / fs_hz;
        let free = a0 * (sigma * t).exp();
        let a = free / (1.0 + (free / a_sat).powi(2)).sqrt();
        *v += 50.0 + a * (2.0 * PI * 110.0 * t).cos();
    }
    x
}

#[test]
fn growth_that_saturates_is_fitted_before_the_envelope_levels_off() {
    let fs_hz = 10e3;
    let x = saturating(fs_hz, 4.0, 5.0, 1e-4);
    let osc = estimate_oscillation(1.0 / fs_hz, &[&x], &OscillationOptions::default())
        .expect("valid segment");
    assert_recovered(&osc, 110.0, 5.0, "saturating");
    // Free growth reaches a_sat at ln(1000)/5 = 1.38 s; the fit stops before.
    assert!(osc.fit_end_s < 1.38 && osc.fit_end_s > 0.5, "{osc:?}");
    let env = osc.envelope_growth_per_s.expect("envelope available");
    assert!((env - 5.0).abs() < 1.0, "envelope {env}");
    // Over the whole segment the saturated part dominates the fit.
    let untrimmed = estimate_oscillation(
        1.0 / fs_hz,
        &[&x],
        &OscillationOptions {
            trim_saturation: false,
            ..OscillationOptions::default()
        },
    )
    .expect("valid segment");
    assert!(untrimmed.growth_per_s < 2.5, "{untrimmed:?}");
}

#[test]
fn growth_clipped_by_a_hard_limit_is_still_positive_and_accurate() {
    let fs_hz = 10e3;
    let x: Vec<f64> = synth(fs_hz, 3.0, 0.0, &[tone(1e-3, 5.0, 110.0, 0.2)], 1e-4, 9)
        .into_iter()
        .map(|v| v.clamp(-0.5, 0.5) + 100.0)
        .collect();
    let osc = estimate_oscillation(1.0 / fs_hz, &[&x], &OscillationOptions::default())
        .expect("valid segment");
    assert_recovered(&osc, 110.0, 5.0, "clipped");
    assert!(!osc.is_stable());
}

#[test]
fn constant_and_ramp_signals_have_no_oscillation() {
    let ts_s = 1.0 / 4000.0;
    let constant = vec![1234.5; 8000];
    let ramp: Vec<f64> = (0..8000).map(|k| 3.0 + 0.01 * k as f64).collect();
    for x in [&constant, &ramp] {
        let osc = estimate_oscillation(ts_s, &[x], &OscillationOptions::default())
            .expect("valid segment");
        assert!(!osc.is_detected());
        assert!(osc.is_stable());
        assert_eq!(osc.growth_per_s, NO_OSCILLATION_GROWTH_PER_S);
        assert_eq!((osc.dominant_hz, osc.amplitude), (0.0, 0.0));
    }
}

#[test]
fn white_noise_alone_is_not_an_oscillation() {
    for (fs_hz, seed) in [(4e3, 1), (50e3, 2), (10e3, 3)] {
        let x = synth(fs_hz, 2.0, 10.0, &[], 1.0, seed);
        let osc = estimate_oscillation(1.0 / fs_hz, &[&x], &OscillationOptions::default())
            .expect("valid segment");
        assert!(!osc.is_detected(), "fs {fs_hz}: {osc:?}");
    }
}

#[test]
fn weak_mode_in_strong_noise_is_still_found() {
    // Amplitude 0.3 in white noise of std 1 (-13 dB per sample) at 50 kHz;
    // decimation to 2.5 kHz and the pencil lift it well above the floor.
    let fs_hz = 50e3;
    let x = synth(fs_hz, 4.0, 0.0, &[tone(0.3, -0.5, 110.0, 0.0)], 1.0, 21);
    let osc = estimate_oscillation(1.0 / fs_hz, &[&x], &OscillationOptions::default())
        .expect("valid segment");
    assert_recovered(&osc, 110.0, -0.5, "weak mode");
    assert!((osc.amplitude - 0.3).abs() < 0.05, "{osc:?}");
}

#[test]
fn invalid_inputs_are_errors() {
    let opts = OscillationOptions::default();
    let x = vec![0.0; 1000];
    let short = vec![0.0; 999];
    assert_eq!(
        estimate_oscillation(0.0, &[&x], &opts),
        Err(OscillationError::InvalidSamplePeriod { ts_s: 0.0 })
    );
    assert_eq!(
        estimate_oscillation(1e-4, &[], &opts),
        Err(OscillationError::NoChannels)
    );
    assert!(matches!(
        estimate_oscillation(1e-4, &[&x, &short], &opts),
        Err(OscillationError::LengthMismatch { channel: 1, .. })
    ));
    let mut nan = x.clone();
    nan[17] = f64::NAN;
    assert_eq!(
        estimate_oscillation(1e-4, &[&x, &nan], &opts),
        Err(OscillationError::NonFinite {
            channel: 1,
            index: 17
        })
    );
    assert!(matches!(
        estimate_oscillation(1e-4, &[&x[..20]], &opts),
        Err(OscillationError::TooShort { .. })
    ));
    let bad = OscillationOptions {
        f_max_hz: 0.5,
        ..opts
    };
    assert_eq!(
        estimate_oscillation(1e-4, &[&x], &bad),
        Err(OscillationError::InvalidOptions)
    );
}

#[test]
fn dft_bin_of_whole_periods_gives_amplitude_and_phase() {
    let fs_hz = 4e3;
    let ts_s = 1.0 / fs_hz;
    // 110 Hz: 0.1 s holds 11 periods; 37.5 Hz at 50 kHz: 0.08 s holds 3.
    for (fs, f_hz, t_s) in [(fs_hz, 110.0, 0.1), (50e3, 37.5, 0.08)] {
        let x = synth(fs, t_s, 0.0, &[tone(3.0, 0.0, f_hz, -1.2)], 0.0, 0);
        let bin = dft_bin(&x, 1.0 / fs, f_hz);
        assert!(
            (bin - Complex64::from_polar(3.0, -1.2)).norm() < 1e-12,
            "{bin}"
        );
    }
    // A DC offset and another whole-period tone do not leak into the bin.
    let x = synth(
        fs_hz,
        0.1,
        7.0,
        &[tone(1.0, 0.0, 110.0, 0.0), tone(5.0, 0.0, 50.0, 0.3)],
        0.0,
        0,
    );
    assert!((dft_bin(&x, ts_s, 110.0) - Complex64::new(1.0, 0.0)).norm() < 1e-12);
    assert_eq!(dft_bin(&[], ts_s, 110.0), Complex64::new(0.0, 0.0));
}

#[test]
fn complex_dft_bin_separates_the_two_rotation_senses() {
    let ts_s = 1.0 / 4000.0;
    // 2 e^(j(w t + 0.3)) + 0.5 e^(-j w t), w = 2 pi 110, 11 periods.
    let x: Vec<Complex64> = (0..400)
        .map(|k| {
            let wt = 2.0 * PI * 110.0 * k as f64 * ts_s;
            Complex64::from_polar(2.0, wt + 0.3) + Complex64::from_polar(0.5, -wt)
        })
        .collect();
    assert!((dft_bin_complex(&x, ts_s, 110.0) - Complex64::from_polar(2.0, 0.3)).norm() < 1e-12);
    assert!((dft_bin_complex(&x, ts_s, -110.0) - Complex64::new(0.5, 0.0)).norm() < 1e-12);
    assert_eq!(dft_bin_complex(&[], ts_s, 1.0), Complex64::new(0.0, 0.0));
}

#[test]
fn anti_alias_filter_has_unit_dc_gain_and_boxcar_cascade_response() {
    // Reference: [(1/D) (1 - z^-D) / (1 - z^-1)]^3 at z = e^(j w).
    let d = 20;
    let taps = cic_taps(d, CIC_ORDER);
    assert_eq!(taps.len(), CIC_ORDER * (d - 1) + 1);
    assert!((taps.iter().sum::<f64>() - 1.0).abs() < 1e-14);
    let z = Complex64::from_polar(1.0, 0.37);
    let boxcar = (1.0 - z.powi(-(d as i32))) / (1.0 - 1.0 / z) / d as f64;
    assert!((filter_gain(&taps, z) - boxcar.powi(3)).norm() < 1e-13);
}

#[test]
fn hankel_gram_recursion_matches_direct_sum() {
    let x: Vec<Complex64> = (0..50)
        .map(|k| Complex64::new((k as f64 * 0.7).sin(), (k as f64 * 0.3).cos() * 0.5))
        .collect();
    let p = 9;
    let mut g = DMatrix::zeros(p, p);
    add_hankel_gram(&x, p, &mut g);
    let rows = x.len() + 1 - p;
    for i in 0..p {
        for k in 0..p {
            let direct: Complex64 = (0..rows).map(|n| x[n + i] * x[n + k].conj()).sum();
            assert!((g[(i, k)] - direct).norm() < 1e-12);
        }
    }
}
