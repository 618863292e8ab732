use super::*;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn c(re: f64, im: f64) -> Complex64 {
    Complex64::new(re, im)
}

fn s_of(f_hz: f64) -> Complex64 {
    c(0.0, 2.0 * PI * f_hz)
}

/// Scalar loop gain `L(s)` placed in the (d, d) entry: `Y_g = I`,
/// `Y_c = diag(L, 0)`, so `1 + L_m = 1 + L` exactly.
fn scalar_case(
    l: impl Fn(Complex64) -> Complex64,
    f_hz: &[f64],
) -> (Vec<Matrix2<Complex64>>, Vec<Matrix2<Complex64>>) {
    let y_g = vec![Matrix2::identity(); f_hz.len()];
    let y_c = f_hz
        .iter()
        .map(|&f| Matrix2::new(l(s_of(f)), c(0.0, 0.0), c(0.0, 0.0), c(0.0, 0.0)))
        .collect();
    (y_g, y_c)
}

/// Closed-loop poles of `1 + K/(s+1)^3 = 0`: `s = -1 + K^(1/3) e^(j pi (2n+1)/3)`.
fn rhp_roots_of_cubic_lag(k: f64) -> i64 {
    (0..3)
        .map(|n| -1.0 + k.cbrt() * (PI * (2 * n + 1) as f64 / 3.0).cos())
        .filter(|&re| re > 0.0)
        .count() as i64
}

/// RHP roots of a real polynomial (coefficients highest power first,
/// monic), from the eigenvalues of its companion matrix.
fn rhp_roots_of_polynomial(coeffs: &[f64]) -> i64 {
    let n = coeffs.len() - 1;
    let mut companion = DMatrix::<f64>::zeros(n, n);
    for k in 0..n {
        companion[(0, k)] = -coeffs[k + 1] / coeffs[0];
        if k + 1 < n {
            companion[(k + 1, k)] = 1.0;
        }
    }
    companion
        .complex_eigenvalues()
        .iter()
        .filter(|z| z.re > 0.0)
        .count() as i64
}

#[test]
fn log_space_has_exact_ends_and_constant_ratio() {
    let f = log_space(0.1, 10e3, 101);
    assert_eq!(f.len(), 101);
    assert_eq!((f[0], f[100]), (0.1, 10e3));
    for w in f.windows(2) {
        assert!((w[1] / w[0] - 10f64.powf(0.05)).abs() < 1e-12);
    }
    assert!(log_space(0.0, 1.0, 10).is_empty());
    assert!(log_space(2.0, 1.0, 10).is_empty());
    assert_eq!(log_space(3.0, 5.0, 1), vec![3.0]);
}

#[test]
fn l_m_of_identity_grid_is_determinant_minus_one() {
    let y_c = Matrix2::new(c(1.0, 1.0), c(2.0, 0.0), c(0.0, -1.0), c(3.0, 0.0));
    // det(I + Y_c) = (2 + j) 4 - 2 (-j) = 8 + 6j
    let l = l_m(&Matrix2::identity(), &y_c).expect("regular grid");
    assert!((l - c(7.0, 6.0)).norm() < 1e-14);
    assert!(l_m(&Matrix2::zeros(), &y_c).is_none());
}

#[test]
fn cubic_lag_counts_two_clockwise_encirclements_only_above_gain_eight() {
    let f = log_space(1e-3, 1e3, 3000);
    for k in [0.5, 4.0, 7.5, 8.5, 12.0, 100.0] {
        let (y_g, y_c) = scalar_case(|s| k / ((s + 1.0) * (s + 1.0) * (s + 1.0)), &f);
        let r = determinant_nyquist(&f, &y_g, &y_c, 0, &NyquistOptions::default())
            .expect("valid sweep");
        let expected = rhp_roots_of_cubic_lag(k);
        assert_eq!(r.encirclements_cw, expected, "K = {k}: {:?}", r.warnings);
        assert_eq!(r.closed_loop_rhp_poles, expected);
        let verdict = if expected == 0 {
            NyquistVerdict::Stable
        } else {
            NyquistVerdict::Unstable
        };
        assert_eq!(r.verdict, verdict, "K = {k}");
        assert!(r.warnings.is_empty(), "K = {k}: {:?}", r.warnings);
        assert_eq!((r.low_frequency_order, r.high_frequency_order), (0, 0));
    }
}

#[test]
fn diagonal_pair_of_loops_adds_their_closed_loop_poles() {
    // det(I + diag(L1, L2)) = (1 + L1)(1 + L2): Z = Z1 + Z2.
    let f = log_space(1e-3, 1e3, 3000);
    let cube = |s: Complex64| (s + 1.0) * (s + 1.0) * (s + 1.0);
    for (k1, k2) in [(4.0, 12.0), (12.0, 20.0), (2.0, 6.0)] {
        let y_g = vec![Matrix2::identity(); f.len()];
        let y_c: Vec<_> = f
            .iter()
            .map(|&x| {
                let s = s_of(x);
                Matrix2::new(k1 / cube(s), c(0.0, 0.0), c(0.0, 0.0), k2 / cube(s))
            })
            .collect();
        let r = determinant_nyquist(&f, &y_g, &y_c, 0, &NyquistOptions::default())
            .expect("valid sweep");
        let expected = rhp_roots_of_cubic_lag(k1) + rhp_roots_of_cubic_lag(k2);
        assert_eq!(r.closed_loop_rhp_poles, expected, "K = {k1}, {k2}");
    }
}

#[test]
fn cubic_lag_at_gain_eight_touches_minus_one_at_root_three_rad_per_s() {
    let f = log_space(1e-3, 1e3, 3000);
    let (y_g, y_c) = scalar_case(|s| 8.0 / ((s + 1.0) * (s + 1.0) * (s + 1.0)), &f);
    let r =
        determinant_nyquist(&f, &y_g, &y_c, 0, &NyquistOptions::default()).expect("valid sweep");
    assert_eq!(r.verdict, NyquistVerdict::Marginal);
    assert!(
        r.min_distance_to_critical < 1e-4,
        "{}",
        r.min_distance_to_critical
    );
    let f_cross_hz = 3f64.sqrt() / (2.0 * PI);
    assert!(((r.f_closest_hz - f_cross_hz) / f_cross_hz).abs() < 1e-3);
    // (Passing through the origin of 1 + L_m also makes a phase step of ~pi.)
    assert!(r
        .warnings
        .iter()
        .any(|w| matches!(w, NyquistWarning::TouchesCriticalPoint { .. })));
}

/// `G(s) = K / (s + a - j w1)^3` acts on `x_d + j x_q`; its dq matrix is
/// not diagonal and its positive- and negative-frequency responses
/// differ. `det(I + Y_dq) = (1 + G(s)) (1 + conj G(conj s))`, so the
/// closed-loop poles are `s = -a + j w1 + K^(1/3) e^(j pi (2n+1)/3)` and
/// their conjugates.
#[test]
fn complex_vector_loop_counts_poles_of_both_sequences() {
    let (a, w1) = (1.0, 30.0);
    let f = log_space(1e-3, 1e3, 4000);
    for k in [4.0, 12.0] {
        let g = |s: Complex64| {
            let p = s + a - c(0.0, w1);
            k / (p * p * p)
        };
        let y_g = vec![Matrix2::identity(); f.len()];
        let y_c: Vec<_> = f
            .iter()
            .map(|&x| mat2::complex_vector_to_dq(g(s_of(x)), g(s_of(x).conj())))
            .collect();
        let r = determinant_nyquist(&f, &y_g, &y_c, 0, &NyquistOptions::default())
            .expect("valid sweep");
        let rhp_per_sequence = (0..3)
            .filter(|&n| -a + k.cbrt() * (PI * (2 * n + 1) as f64 / 3.0).cos() > 0.0)
            .count() as i64;
        assert_eq!(r.closed_loop_rhp_poles, 2 * rhp_per_sequence, "K = {k}");
    }
}

#[test]
fn pole_at_origin_is_indented_and_not_counted_as_unstable() {
    // L = K / (s (s + 1) (s + 2)): closed loop s^3 + 3 s^2 + 2 s + K,
    // stable for 0 < K < 6 (Routh).
    let f = log_space(1e-4, 1e3, 4000);
    for k in [3.0, 10.0] {
        let (y_g, y_c) = scalar_case(|s| k / (s * (s + 1.0) * (s + 2.0)), &f);
        let r = determinant_nyquist(&f, &y_g, &y_c, 0, &NyquistOptions::default())
            .expect("valid sweep");
        assert_eq!(r.low_frequency_order, -1);
        let expected = rhp_roots_of_polynomial(&[1.0, 3.0, 2.0, k]);
        assert_eq!(
            r.closed_loop_rhp_poles, expected,
            "K = {k}: {:?}",
            r.warnings
        );
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    }
}

#[test]
fn improper_loop_gain_closes_through_the_large_arc() {
    // L = 0.5 s + b: 1 + L = 0 at s = -2 (1 + b).
    let f = log_space(1e-3, 1e4, 2000);
    for (b, expected) in [(1.0, 0), (-3.0, 1)] {
        let (y_g, y_c) = scalar_case(|s| s * 0.5 + b, &f);
        let r = determinant_nyquist(&f, &y_g, &y_c, 0, &NyquistOptions::default())
            .expect("valid sweep");
        assert_eq!(r.high_frequency_order, 1);
        assert_eq!(r.closed_loop_rhp_poles, expected, "b = {b}");
    }
}

#[test]
fn open_loop_rhp_poles_enter_the_verdict() {
    // L = K / (s - 1): one open-loop RHP pole; closed loop s - 1 + K is
    // stable for K > 1, which needs one counter-clockwise encirclement.
    let f = log_space(1e-3, 1e3, 2000);
    for (k, expected_z) in [(3.0, 0), (0.5, 1)] {
        let (y_g, y_c) = scalar_case(|s| k / (s - 1.0), &f);
        let r = determinant_nyquist(&f, &y_g, &y_c, 1, &NyquistOptions::default())
            .expect("valid sweep");
        assert_eq!(r.closed_loop_rhp_poles, expected_z, "K = {k}");
        // Claiming P = 0 for the stable case is detectably inconsistent.
        if expected_z == 0 {
            assert_eq!(r.encirclements_cw, -1);
            let wrong = determinant_nyquist(&f, &y_g, &y_c, 0, &NyquistOptions::default())
                .expect("valid sweep");
            assert_eq!(wrong.verdict, NyquistVerdict::Inconsistent);
        }
    }
}

struct StateSpace {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
}

impl StateSpace {
    fn response(&self, s: Complex64) -> Matrix2<Complex64> {
        let n = self.a.nrows();
        let si_a = DMatrix::from_fn(n, n, |i, k| {
            let delta = if i == k { s } else { c(0.0, 0.0) };
            delta - c(self.a[(i, k)], 0.0)
        });
        let b = self.b.map(|x| c(x, 0.0));
        let x = si_a.lu().solve(&b).unwrap_or_else(|| DMatrix::zeros(n, 2));
        let h = self.c.map(|v| c(v, 0.0)) * x + self.d.map(|v| c(v, 0.0));
        Matrix2::new(h[(0, 0)], h[(0, 1)], h[(1, 0)], h[(1, 1)])
    }
}

/// Two independent routes to the closed-loop RHP pole count of
/// random MIMO loops `L = C (sI - A)^-1 B + D` with `u = -L u`:
/// the determinant Nyquist test on `Y_g = W`, `Y_c = W L` (so
/// `Y_g^-1 Y_c = L`), and the eigenvalues of
/// `A_cl = A - B (I + D)^-1 C`.
#[test]
fn random_mimo_loops_agree_with_closed_loop_state_space_eigenvalues() {
    let mut rng = StdRng::seed_from_u64(0x6e79);
    let w = Matrix2::new(c(2.0, 0.0), c(-0.7, 0.0), c(0.4, 0.0), c(1.5, 0.0));
    let (mut checked, mut unstable) = (0, 0);
    for _ in 0..400 {
        let n = 4;
        let scale = 10f64.powf(rng.random_range(0.0..2.0));
        let mut a = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0) * scale);
        let open_loop = a.complex_eigenvalues();
        let max_re = open_loop.iter().map(|z| z.re).fold(f64::MIN, f64::max);
        // Shift to a stable open loop with margin.
        let shift = max_re + scale * rng.random_range(0.05..0.5);
        for i in 0..n {
            a[(i, i)] -= shift;
        }
        let gain = 10f64.powf(rng.random_range(-0.5..1.5));
        let b = DMatrix::from_fn(n, 2, |_, _| rng.random_range(-1.0..1.0) * scale);
        let cm = DMatrix::from_fn(2, n, |_, _| rng.random_range(-1.0..1.0) * gain);
        let d = DMatrix::from_fn(2, 2, |_, _| rng.random_range(-0.3..0.3));
        let i_plus_d = DMatrix::<f64>::identity(2, 2) + &d;
        let Some(inv) = i_plus_d.try_inverse() else {
            continue;
        };
        let a_cl = &a - &b * inv * &cm;
        let cl = a_cl.complex_eigenvalues();
        // Skip loops with a closed-loop pole too near the axis to count.
        if cl.iter().any(|z| z.re.abs() < 1e-2 * scale) {
            continue;
        }
        let expected = cl.iter().filter(|z| z.re > 0.0).count() as i64;
        let sys = StateSpace { a, b, c: cm, d };
        let r = determinant_nyquist_adaptive(
            |f| (w, w * sys.response(s_of(f))),
            1e-5 * scale,
            1e4 * scale,
            0,
            &AdaptiveOptions::default(),
        )
        .expect("regular grid admittance");
        if r.verdict == NyquistVerdict::Marginal {
            continue;
        }
        assert_ne!(r.verdict, NyquistVerdict::Uncertain, "{:?}", r.warnings);
        assert_eq!(
            r.closed_loop_rhp_poles, expected,
            "closed loop {cl:?}, warnings {:?}",
            r.warnings
        );
        checked += 1;
        unstable += (expected > 0) as usize;
    }
    // Make sure the sample exercised both outcomes.
    assert!(
        checked > 300 && unstable > 30 && checked - unstable > 30,
        "{checked} {unstable}"
    );
}

#[test]
fn adaptive_refinement_resolves_a_resonance_the_coarse_grid_misses() {
    // Band-pass loop gain peaking at L(j w0) = -3 in a 2 Hz wide resonance
    // at 100 Hz: its curve is a circle through 0 and -3 around -1, which a
    // coarse grid steps over.
    let w0 = 2.0 * PI * 100.0;
    let zeta = 0.01;
    let l = move |s: Complex64| -6.0 * zeta * w0 * s / (s * s + 2.0 * zeta * w0 * s + w0 * w0);
    let coarse = log_space(1.0, 1e4, 60);
    let (y_g, y_c) = scalar_case(l, &coarse);
    let r_coarse = determinant_nyquist(&coarse, &y_g, &y_c, 0, &NyquistOptions::default())
        .expect("valid sweep");
    let r_fine = determinant_nyquist_adaptive(
        |f| {
            (
                Matrix2::identity(),
                Matrix2::new(l(s_of(f)), c(0.0, 0.0), c(0.0, 0.0), c(0.0, 0.0)),
            )
        },
        1.0,
        1e4,
        0,
        &AdaptiveOptions {
            n_initial: 60,
            ..AdaptiveOptions::default()
        },
    )
    .expect("valid sweep");
    // Closed loop: s^2 + 2 zeta w0 (1 - 3) s + w0^2 -> two RHP poles.
    let expected = rhp_roots_of_polynomial(&[1.0, 2.0 * zeta * w0 * (1.0 - 3.0), w0 * w0]);
    assert_eq!(expected, 2);
    assert_eq!(
        r_fine.closed_loop_rhp_poles, expected,
        "{:?}",
        r_fine.warnings
    );
    assert_ne!(r_coarse.closed_loop_rhp_poles, expected);
    assert!(r_fine.f_hz.len() > 60);
}

#[test]
fn coarse_grid_and_short_sweep_raise_warnings() {
    let cube = |s: Complex64| 12.0 / ((s + 1.0) * (s + 1.0) * (s + 1.0));
    let coarse = log_space(1e-3, 1e3, 12);
    let (y_g, y_c) = scalar_case(cube, &coarse);
    let r = determinant_nyquist(&coarse, &y_g, &y_c, 0, &NyquistOptions::default())
        .expect("valid sweep");
    assert!(r
        .warnings
        .iter()
        .any(|w| matches!(w, NyquistWarning::PhaseStepTooLarge { .. })));
    let short = log_space(1e-3, 0.3, 500);
    let (y_g, y_c) = scalar_case(cube, &short);
    let r = determinant_nyquist(&short, &y_g, &y_c, 0, &NyquistOptions::default())
        .expect("valid sweep");
    assert!(r
        .warnings
        .iter()
        .any(|w| matches!(w, NyquistWarning::HighFrequencyClosureUncertain { .. })));
    assert_eq!(r.verdict, NyquistVerdict::Uncertain);
    // Starting above the dynamics near w = 0 is flagged the same way.
    let late = log_space(0.1, 1e3, 500);
    let (y_g, y_c) = scalar_case(cube, &late);
    let r =
        determinant_nyquist(&late, &y_g, &y_c, 0, &NyquistOptions::default()).expect("valid sweep");
    assert_eq!(r.verdict, NyquistVerdict::Uncertain, "{:?}", r.warnings);
}

#[test]
fn closed_curve_is_mirror_symmetric_and_ordered_by_signed_frequency() {
    let f = log_space(0.1, 100.0, 50);
    let (y_g, y_c) = scalar_case(|s| 4.0 / ((s + 1.0) * (s + 1.0) * (s + 1.0)), &f);
    let r =
        determinant_nyquist(&f, &y_g, &y_c, 0, &NyquistOptions::default()).expect("valid sweep");
    let curve = r.closed_curve();
    assert_eq!(curve.len(), 100);
    for (k, &(f_k, l_k)) in curve.iter().enumerate() {
        let (f_m, l_m) = curve[curve.len() - 1 - k];
        assert_eq!(f_k, -f_m);
        assert_eq!(l_k, l_m.conj());
    }
    assert!(curve.windows(2).all(|p| p[0].0 < p[1].0));
}

#[test]
fn result_round_trips_through_json_with_complex_points_as_pairs() {
    let f = log_space(1e-3, 1e3, 200);
    let (y_g, y_c) = scalar_case(|s| 4.0 / ((s + 1.0) * (s + 1.0) * (s + 1.0)), &f);
    let r =
        determinant_nyquist(&f, &y_g, &y_c, 0, &NyquistOptions::default()).expect("valid sweep");
    let json = serde_json::to_value(&r).expect("serialisable");
    assert_eq!(json["l_m"][0][0].as_f64(), Some(r.l_m[0].re));
    assert_eq!(json["l_m"][0][1].as_f64(), Some(r.l_m[0].im));
    let back: NyquistDeterminant = serde_json::from_value(json).expect("deserialisable");
    assert_eq!(back.verdict, NyquistVerdict::Stable);
    assert_eq!(back.l_m, r.l_m);
    assert_eq!(back.f_hz, r.f_hz);
}

#[test]
fn invalid_inputs_are_errors_not_panics() {
    let f = log_space(1.0, 10.0, 5);
    let (y_g, y_c) = scalar_case(|s| 1.0 / (s + 1.0), &f);
    let opts = NyquistOptions::default();
    assert!(matches!(
        determinant_nyquist(&f[..4], &y_g, &y_c, 0, &opts),
        Err(NyquistError::LengthMismatch { .. })
    ));
    assert!(matches!(
        determinant_nyquist(&f[..1], &y_g[..1], &y_c[..1], 0, &opts),
        Err(NyquistError::TooFewPoints { n: 1 })
    ));
    let mut unsorted = f.clone();
    unsorted.swap(1, 2);
    assert!(matches!(
        determinant_nyquist(&unsorted, &y_g, &y_c, 0, &opts),
        Err(NyquistError::BadFrequencyGrid { index: 2, .. })
    ));
    let mut open_grid = y_g.clone();
    open_grid[3] = Matrix2::zeros();
    assert_eq!(
        determinant_nyquist(&f, &open_grid, &y_c, 0, &opts),
        Err(NyquistError::SingularGridAdmittance { f_hz: f[3] })
    );
    let mut nan = y_c.clone();
    nan[2][(0, 0)] = c(f64::NAN, 0.0);
    assert!(matches!(
        determinant_nyquist(&f, &y_g, &nan, 0, &opts),
        Err(NyquistError::NonFinite { .. })
    ));
}
