//! Numerics of the exact discretisation and the frame helpers.

use nalgebra::{Const, DimMin, SMatrix, Vector2};

///
/// Returns `None` for a non-finite input or a singular denominator. Fixed
/// size: nothing is allocated.
pub fn expm<const N: usize>(a: &SMatrix<f64, N, N>) -> Option<SMatrix<f64, N, N>>
where
    Const<N>: DimMin<Const<N>, Output = Const<N>>,
{
    const B: [f64; 14] = [
        64_764_752_532_480_000.0,
        32_382_376_266_240_000.0,
        7_771_770_303_897_600.0,
        1_187_353_796_428_800.0,
        129_060_195_264_000.0,
        10_559_470_521_600.0,
        670_442_572_800.0,
        33_522_128_640.0,
        1_323_241_920.0,
        40_840_800.0,
        960_960.0,
        16_380.0,
        182.0,
        1.0,
    ];
    const THETA_13: f64 = 5.371_920_351_148_152;

    if !a.iter().all(|x| x.is_finite()) {
        return None;
    }
    let norm = one_norm(a);
    if !norm.is_finite() {
        return None;
    }
    // norm is finite, so the exponent is below 1100 and the cast is exact.
    let s = if norm > THETA_13 {
        (norm / THETA_13).log2().ceil() as i32
    } else {
        0
    };
    let a = a * 2f64.powi(-s);
    let id = SMatrix::<f64, N, N>::identity();
    let a2 = a * a;
    let a4 = a2 * a2;
    let a6 = a4 * a2;
    let u = a
        * (a6 * (a6 * B[13] + a4 * B[11] + a2 * B[9])
            + a6 * B[7]
            + a4 * B[5]
            + a2 * B[3]
            + id * B[1]);
    let v =
        a6 * (a6 * B[12] + a4 * B[10] + a2 * B[8]) + a6 * B[6] + a4 * B[4] + a2 * B[2] + id * B[0];
    let mut r = (v - u).lu().solve(&(v + u))?;
    for _ in 0..s {
        r = r * r;
    }
    Some(r)
}

/// Maximum absolute column sum.
pub(super) fn one_norm<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>) -> f64 {
    a.column_iter()
        .map(|c| c.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// Counter-clockwise rotation by `angle_rad`: `[cos -sin; sin cos]`.
pub(super) fn rotation(angle_rad: f64) -> SMatrix<f64, 2, 2> {
    let (s, c) = angle_rad.sin_cos();
    SMatrix::<f64, 2, 2>::new(c, -s, s, c)
}

/// Wraps an angle into `(-pi, pi]`: [`gfm_firmware::wrap_angle`] (which
/// lands in `[-pi, pi)`) mirrored.
pub(super) fn wrap_angle(angle_rad: f64) -> f64 {
    -gfm_firmware::wrap_angle(-angle_rad)
}

/// The firmware's amplitude-invariant Clarke transform
/// ([`gfm_firmware::clarke`]), abc to alpha-beta (zero sequence dropped),
/// as a vector of the plant's state.
pub(super) fn clarke(abc: [f64; 3]) -> Vector2<f64> {
    let ab = gfm_firmware::clarke(&abc);
    Vector2::new(ab.re, ab.im)
}

/// The firmware's inverse Clarke transform ([`gfm_firmware::inv_clarke`]),
/// alpha-beta to abc.
pub(super) fn inverse_clarke(ab: Vector2<f64>) -> [f64; 3] {
    gfm_firmware::inv_clarke(gfm_firmware::Complex::new(ab[0], ab[1]))
}
