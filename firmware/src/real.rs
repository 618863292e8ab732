//! The scalar type the controller computes in: `f32` on the Cortex-M4F, `f64`
//! on the host when asked.
//!
//! Everything the hot path needs is plain IEEE arithmetic (`+ - * /`, `sqrt`,
//! `floor`, compare-and-select), which gives bit-identical results on every
//! target. The one
//! transcendental the hot path needs, `sin_cos` for the Park transform, is a
//! polynomial written here in that same arithmetic, so it neither widens to
//! `f64` on the M4F (as `libm::sinf` does) nor depends on which libm the host
//! links.

use crate::controller::{Controller, Measurements, Output};
use core::fmt::Debug;
use num_traits::{Float, FloatConst};

/// Floating-point scalar for the controller: `f32` or `f64`.
pub trait Real: Float + FloatConst + Debug + Default + Send + Sync + 'static {
    /// Taylor coefficients of `sin(r)/r` in `r^2`, in this type (compile-time
    /// constants, so no `f64` conversion happens at run time).
    const SIN_TAYLOR: [Self; 8];
    /// Taylor coefficients of `cos(r)` in `r^2`, in this type.
    const COS_TAYLOR: [Self; 8];
    /// How many of [`Self::SIN_TAYLOR`] and [`Self::COS_TAYLOR`] [`sin_cos`]
    /// evaluates: enough that the first term left out is below half an ulp
    /// of this type at `|r| = pi/4`.
    const SIN_COS_TERMS: usize;
    /// Converts a literal or design value given in `f64` (exact for `f64`,
    /// rounded to nearest for `f32`).
    fn lit(x: f64) -> Self;
    /// The integer `k` nearest `self` (ties to even), as `Self`, and
    /// `k mod 4` (the quadrant of [`sin_cos`]), for `|self| < 2^22` (`f32`;
    /// `2^51` for `f64`). Adding and subtracting `1.5 * 2^23` (`1.5 * 2^52`)
    /// rounds to an integer in round-to-nearest, the floating-point
    /// environment Rust assumes on every target, and leaves `k` in the low
    /// bits of the sum: two additions and a move of the bits, with no
    /// conversion to an integer and back (with Rust's saturating `as`, a
    /// dependent chain of a dozen instructions on x86-64; `Float::floor`
    /// is a library call on the Cortex-M4F, whose FPv4 has no rounding
    /// instruction).
    /// Outside the range the result is not `k` (no panic); NaN gives NaN.
    fn round_mod4(self) -> (Self, u32);
    /// `lo <= self <= hi` for finite `0 <= lo <= hi`, false for NaN, by
    /// integer compares of the bit patterns (IEEE 754 orders non-negative
    /// numbers as their bits; a negative number or a NaN of either sign
    /// falls outside): no FPU compare and status transfer per bound.
    fn within_bits(self, lo: Self, hi: Self) -> bool;
    /// `|self| <= max` for finite `max >= 0`, false for NaN, by one integer
    /// compare of the bit patterns with the sign cleared.
    fn abs_within_bits(self, max: Self) -> bool;
    /// `|self| < max` for finite `max >= 0`, false for NaN: as
    /// [`Self::abs_within_bits`], strict.
    fn abs_below_bits(self, max: Self) -> bool;
    /// `max(|self|, |other|)` by one integer compare of the bit patterns
    /// with the signs cleared: exactly the larger magnitude (as `+x`) for
    /// non-NaN operands; a NaN operand gives a NaN (its magnitude bits lie
    /// above infinity's), so a bound checked on the result catches it.
    fn max_abs(self, other: Self) -> Self;
    /// `1 / sqrt(self)` for `self > 0`.
    ///
    /// `f32`: a bit-level first guess refined by two Newton steps
    /// `y <- y (3/2 - (x/2) y^2)` in plain arithmetic (about 12
    /// instructions on the Cortex-M4F, where `sqrt` is a 51-instruction
    /// software routine and a division follows it), within a relative
    /// 4.8e-6 of the true value (a third step would take it to 2 ulp, for
    /// 4 instructions more), and bit-identical on every target. Every use
    /// scales a vector onto a limit or to unit length, where 4.8e-6 is far
    /// below what the limit means (the modulator's own margin is `2^-16`,
    /// 1.5e-5). `f64`: `1 / sqrt`.
    fn recip_sqrt(self) -> Self;
    /// Converts to `f64` (exact), for error reports and telemetry.
    fn to_f64_lossless(self) -> f64;
    /// [`Controller::tick`] in this type. On a host, for `f32` and `f64`, it
    /// is an ordinary function (neither generic nor `#[inline]`), so the
    /// tick is compiled once, in `gfm-firmware` and with that crate's
    /// optimisation settings, whichever crate calls it (the workspace's
    /// `Cargo.toml` says why it builds this crate at `opt-level = 2`). On
    /// the Arm targets it is `#[inline]`, compiled in the image that calls
    /// it. For another type this default is compiled where it is used.
    fn tick_controller(c: &mut Controller<Self>, m: &Measurements<Self>) -> Output<Self> {
        c.run_tick(m)
    }
}

/// Marks the path that calls it as the unusual one, for the code layout
/// (what `core::hint::cold_path` does, which is newer than the MSRV): an
/// empty call on that path, two instructions.
#[cold]
#[inline(never)]
pub(crate) fn cold() {}

const fn to_f32(x: [f64; 8]) -> [f32; 8] {
    let mut out = [0.0f32; 8];
    let mut k = 0;
    while k < 8 {
        out[k] = x[k] as f32;
        k += 1;
    }
    out
}

/// The methods of [`Real`] that go through integers, the same for `f32`
/// and `f64` up to the type and the mask of the sign bit.
macro_rules! integer_paths {
    ($t:ty, $abs_mask:expr) => {
        #[inline(always)]
        fn within_bits(self, lo: Self, hi: Self) -> bool {
            // Unsigned: a set sign bit makes a negative number or a
            // negative NaN larger than every positive one.
            let (x, lo, hi) = (self.to_bits(), lo.to_bits(), hi.to_bits());
            x.wrapping_sub(lo) <= hi.wrapping_sub(lo)
        }
        #[inline(always)]
        fn abs_within_bits(self, max: Self) -> bool {
            (self.to_bits() & $abs_mask) <= max.to_bits()
        }
        #[inline(always)]
        fn abs_below_bits(self, max: Self) -> bool {
            (self.to_bits() & $abs_mask) < max.to_bits()
        }
        #[inline(always)]
        fn max_abs(self, other: Self) -> Self {
            let (a, b) = (self.to_bits() & $abs_mask, other.to_bits() & $abs_mask);
            <$t>::from_bits(if a > b { a } else { b })
        }
    };
}

impl Real for f32 {
    const SIN_TAYLOR: [f32; 8] = to_f32(SIN_TAYLOR);
    const COS_TAYLOR: [f32; 8] = to_f32(COS_TAYLOR);
    // (pi/4)^11/11! = 1.6e-8 and (pi/4)^10/10! = 2.5e-8, below half an ulp
    // of 1 (6.0e-8).
    const SIN_COS_TERMS: usize = 5;
    #[inline(always)]
    fn lit(x: f64) -> Self {
        x as f32
    }
    integer_paths!(f32, 0x7fff_ffff);
    #[inline(always)]
    fn round_mod4(self) -> (Self, u32) {
        // 1.5 * 2^23: every sum lies in [2^23, 2^24), where the ulp is 1.
        const SHIFTER: f32 = 12_582_912.0;
        let t = self + SHIFTER;
        (t - SHIFTER, t.to_bits() & 3)
    }
    #[inline(always)]
    fn recip_sqrt(self) -> Self {
        // The first guess of "fast inverse square root" (relative error
        // below 3.5e-2); each Newton step squares the relative error
        // (times 3/2): 1.8e-3, then 4.7e-6 (4.8e-6 with rounding).
        let half = 0.5 * self;
        let y = f32::from_bits(0x5f37_5a86 - (self.to_bits() >> 1));
        let y = y * (1.5 - half * y * y);
        y * (1.5 - half * y * y)
    }
    #[inline(always)]
    fn to_f64_lossless(self) -> f64 {
        f64::from(self)
    }
    // The host's tick is compiled here (see the trait); on the Arm
    // targets it is compiled in the image, as the rest of the firmware.
    #[cfg_attr(target_arch = "arm", inline)]
    fn tick_controller(c: &mut Controller<f32>, m: &Measurements<f32>) -> Output<f32> {
        c.run_tick(m)
    }
}

impl Real for f64 {
    const SIN_TAYLOR: [f64; 8] = SIN_TAYLOR;
    const COS_TAYLOR: [f64; 8] = COS_TAYLOR;
    const SIN_COS_TERMS: usize = 8;
    #[inline(always)]
    fn lit(x: f64) -> Self {
        x
    }
    integer_paths!(f64, 0x7fff_ffff_ffff_ffff);
    #[inline(always)]
    fn round_mod4(self) -> (Self, u32) {
        // 1.5 * 2^52: every sum lies in [2^52, 2^53), where the ulp is 1.
        const SHIFTER: f64 = 6_755_399_441_055_744.0;
        let t = self + SHIFTER;
        (t - SHIFTER, (t.to_bits() & 3) as u32)
    }
    #[inline(always)]
    fn recip_sqrt(self) -> Self {
        1.0 / Float::sqrt(self)
    }
    #[inline(always)]
    fn to_f64_lossless(self) -> f64 {
        self
    }
    // The host's tick is compiled here (see the trait); on the Arm
    // targets it is compiled in the image, as the rest of the firmware.
    #[cfg_attr(target_arch = "arm", inline)]
    fn tick_controller(c: &mut Controller<f64>, m: &Measurements<f64>) -> Output<f64> {
        c.run_tick(m)
    }
}

/// Taylor coefficients of `sin(r)/r` in `r^2`: `1, -1/3!, 1/5!, ... , -1/15!`.
const SIN_TAYLOR: [f64; 8] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
];
/// Taylor coefficients of `cos(r)` in `r^2`: `1, -1/2!, 1/4!, ... , -1/14!`.
const COS_TAYLOR: [f64; 8] = [
    1.0,
    -1.0 / 2.0,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
];

/// `(sin x, cos x)` for `|x| <= 4 pi`, in plain arithmetic (deterministic on
/// every target, no `f64` on an `f32` target).
///
/// Range reduction to `r = x - k pi/2` with `|r| <= pi/4`, then the Taylor
/// series, evaluated by Horner's rule, to the `r^15` term in `f64` and the
/// `r^9` term in `f32` ([`Real::SIN_COS_TERMS`]: the truncation is below
/// half an ulp). Error: a few ulp of `T` over the stated range. Arguments
/// outside `|x| <= 4 pi` lose accuracy gracefully (no panic, no loop), and
/// beyond `|x| = 2^22 pi/2` (`6.6e6`, `f32`; [`Real::round_mod4`]) the
/// quadrant is wrong; the power loop keeps its angle in `[-pi, pi)`.
///
/// ```
/// let (s, c) = gfm_firmware::sin_cos(0.5_f64);
/// assert!((s - 0.5_f64.sin()).abs() < 1e-15 && (c - 0.5_f64.cos()).abs() < 1e-15);
/// ```
#[inline]
pub fn sin_cos<T: Real>(x: T) -> (T, T) {
    let (kf, quadrant) = (x * T::FRAC_2_PI()).round_mod4();
    // Cody-Waite: pi/2 = head + tail, the head with 18 significant bits so
    // that `k * head` is exact in f32 for every k this range produces.
    let r = (x - kf * T::lit(1.570_793_151_855_468_8)) - kf * T::lit(3.174_939_427_807_999e-6);
    let r2 = r * r;
    let n = T::SIN_COS_TERMS;
    let mut s = T::SIN_TAYLOR[n - 1];
    let mut c = T::COS_TAYLOR[n - 1];
    for j in (0..n - 1).rev() {
        s = s * r2 + T::SIN_TAYLOR[j];
        c = c * r2 + T::COS_TAYLOR[j];
    }
    let s = s * r;
    match quadrant {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// `tan x` for `|x| < pi/2`, from [`sin_cos`] (design path: prewarping).
#[inline]
pub fn tan<T: Real>(x: T) -> T {
    let (s, c) = sin_cos(x);
    s / c
}

/// `exp(x)` for the design path (discrete pole placement checks), by
/// range reduction `x = n ln2 + r` and a Taylor series in `r`; plain
/// arithmetic, deterministic on every target. Valid for `|x| < 80`.
pub fn exp<T: Real>(x: T) -> T {
    let ln2 = T::LN_2();
    let n = (x / ln2 + T::lit(0.5)).floor();
    let r = x - n * ln2;
    let mut term = T::one();
    let mut sum = T::one();
    let mut k = 1;
    while k < 20 {
        term = term * r / T::lit(k as f64);
        sum = sum + term;
        k += 1;
    }
    // 2^n by repeated squaring on a bounded exponent.
    let mut p = T::one();
    let mut base = if n < T::zero() {
        T::lit(0.5)
    } else {
        T::lit(2.0)
    };
    let mut e = n.abs().min(T::lit(255.0)).to_f64_lossless() as u32;
    while e > 0 {
        if e & 1 == 1 {
            p = p * base;
        }
        base = base * base;
        e >>= 1;
    }
    sum * p
}

/// `x` limited to `[lo, hi]` by compare-and-select (`lo <= hi`); NaN maps
/// to `lo`. Unlike `f32::max`/`min`, which are library calls on the
/// Cortex-M4F and order `-0`/`+0` differently there than on x86_64, this is
/// two comparisons, identical on every target.
#[inline(always)]
pub fn clamp<T: Real>(x: T, lo: T, hi: T) -> T {
    if x >= lo {
        if x <= hi {
            x
        } else {
            hi
        }
    } else {
        lo
    }
}

/// `clamp(x, -max, max)` for finite `max >= 0` (NaN maps to `-max`, as
/// there), with one integer compare on the path where `x` is inside
/// ([`Real::abs_within_bits`]) instead of two FPU compares.
#[inline(always)]
pub fn clamp_sym<T: Real>(x: T, max: T) -> T {
    if x.abs_within_bits(max) {
        x
    } else if x > T::zero() {
        max
    } else {
        -max
    }
}

/// The larger of `a` and `b` by compare-and-select (`b` if either is NaN).
#[inline(always)]
pub fn max2<T: Real>(a: T, b: T) -> T {
    if a > b {
        a
    } else {
        b
    }
}

/// The smaller of `a` and `b` by compare-and-select (`b` if either is NaN).
#[inline(always)]
pub fn min2<T: Real>(a: T, b: T) -> T {
    if a < b {
        a
    } else {
        b
    }
}

/// Wraps an angle into `[-pi, pi)` without a loop. An angle inside
/// (`|x| < pi`, the usual case) takes one integer compare
/// ([`Real::abs_below_bits`]); one at most one turn outside
/// (`-3 pi <= x < 3 pi`: one in range advanced by less than a turn, as
/// every tick does) one compare-and-select step more; any other finite
/// angle one `floor`. NaN stays NaN.
#[inline]
pub fn wrap_angle<T: Real>(x: T) -> T {
    let (pi, two_pi) = (T::PI(), T::PI() + T::PI());
    if x.abs_below_bits(pi) {
        return x;
    }
    let y = if x >= pi {
        x - two_pi
    } else if x < -pi {
        x + two_pi
    } else {
        x
    };
    if y >= -pi && y < pi {
        y
    } else {
        y - ((y + pi) / two_pi).floor() * two_pi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_mod4_is_the_nearest_integer_ties_to_even_and_its_residue() {
        fn check<T: Real>(y: T, limit: f64) {
            let (kf, q) = y.round_mod4();
            let want = y.to_f64_lossless().round_ties_even();
            assert_eq!(kf.to_f64_lossless(), want, "{y:?}");
            assert_eq!(f64::from(q), want.rem_euclid(4.0), "{y:?}");
            assert!(want.abs() <= limit);
        }
        // Every quarter between -64 and 64 (the ties among them), and the
        // neighbours of the ties and of the range's ends.
        for i in -256..=256 {
            let y = f64::from(i) / 4.0;
            check(y as f32, 64.0);
            check(y, 64.0);
            // Positive or negative, the neighbours in magnitude.
            let b = (y as f32).to_bits();
            for y in [b, b + 1, b.saturating_sub(1)].map(f32::from_bits) {
                check(y, 65.0);
            }
        }
        let top32 = f32::from_bits(4_194_304.0f32.to_bits() - 1);
        for y in [top32, -top32, top32 - 0.5, -top32 + 0.5] {
            check(y, 4_194_304.0);
        }
        let top64 = f64::from_bits(2_251_799_813_685_248.0f64.to_bits() - 1);
        for y in [top64, -top64, top64 - 0.5, -top64 + 0.5] {
            check(y, 2_251_799_813_685_248.0);
        }
        assert!(f32::NAN.round_mod4().0.is_nan() && f64::NAN.round_mod4().0.is_nan());
    }

    #[test]
    fn sin_cos_matches_std_to_a_few_ulp_over_the_angle_range() {
        let mut worst64 = 0.0_f64;
        let mut worst32 = 0.0_f64;
        for i in -20000..=20000 {
            let x = f64::from(i) * 4.0 * core::f64::consts::PI / 20000.0;
            let (s, c) = sin_cos(x);
            worst64 = worst64.max((s - x.sin()).abs()).max((c - x.cos()).abs());
            let (s32, c32) = sin_cos(x as f32);
            let xr = f64::from(x as f32);
            worst32 = worst32
                .max((f64::from(s32) - xr.sin()).abs())
                .max((f64::from(c32) - xr.cos()).abs());
        }
        assert!(worst64 < 2e-15, "f64 error {worst64}");
        assert!(worst32 < 4e-7, "f32 error {worst32}");
    }

    #[test]
    fn max_abs_is_the_larger_magnitude_and_a_nan_stays_a_nan() {
        let xs = [
            0.0f32,
            -0.0,
            1.5,
            -2.5,
            f32::MIN_POSITIVE,
            -1e-40,
            3.0e38,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        for a in xs {
            for b in xs {
                let want = if a.abs() > b.abs() { a.abs() } else { b.abs() };
                assert_eq!(a.max_abs(b).to_bits(), want.to_bits(), "{a} {b}");
                if b.is_sign_positive() {
                    assert_eq!(a.abs_below_bits(b), a.abs() < b, "{a} {b}");
                }
            }
            assert!(a.max_abs(f32::NAN).is_nan() && (-f32::NAN).max_abs(a).is_nan());
            assert!(!f32::NAN.abs_below_bits(f32::INFINITY));
        }
    }

    #[test]
    fn recip_sqrt_is_within_its_stated_error_for_every_f32_input() {
        // Four times the input halves the first guess exactly and scales
        // the Newton steps by powers of two, so the relative error repeats
        // every two binades: [1, 4) is every normal input.
        let (mut worst, mut x) = (0.0f64, 1.0f32);
        while x < 4.0 {
            let exact = 1.0 / f64::from(x).sqrt();
            worst = worst.max((f64::from(x.recip_sqrt()) - exact).abs() / exact);
            x = f32::from_bits(x.to_bits() + 1);
        }
        assert!(worst < 4.8e-6, "relative error {worst:e}");
        for x in [1e-30f32, 0.25, 3.0e5, 1.1e11, 2.0e30] {
            let exact = 1.0 / f64::from(x).sqrt();
            assert!(
                (f64::from(x.recip_sqrt()) - exact).abs() / exact < 4.8e-6,
                "{x}"
            );
        }
    }

    #[test]
    fn clamp_sym_is_clamp_on_a_symmetric_range() {
        let xs = [
            -3.0f32,
            -2.0,
            -1.999_999_9,
            -0.0,
            0.0,
            1e-40,
            1.5,
            2.0,
            2.000_000_2,
            7.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
        ];
        for x in xs {
            let (a, b) = (clamp_sym(x, 2.0), clamp(x, -2.0, 2.0));
            assert_eq!(a.to_bits(), b.to_bits(), "{x}");
            let (a, b) = (clamp_sym(f64::from(x), 2.0), clamp(f64::from(x), -2.0, 2.0));
            assert_eq!(a.to_bits(), b.to_bits(), "{x}");
        }
    }

    #[test]
    fn exp_matches_std() {
        for i in -400..=400 {
            let x = f64::from(i) * 0.1;
            let rel = (exp(x) - x.exp()).abs() / x.exp();
            assert!(rel < 1e-14, "x = {x}: rel {rel}");
        }
    }

    #[test]
    fn wrap_angle_lands_in_half_open_interval() {
        for i in -100..100 {
            let x = f64::from(i) * 0.37;
            let w = wrap_angle(x);
            assert!((-core::f64::consts::PI..core::f64::consts::PI).contains(&w));
            assert!(((x - w) / (2.0 * core::f64::consts::PI)).fract().abs() < 1e-12);
        }
    }

    #[test]
    fn tan_matches_std() {
        for i in -150..150 {
            let x = f64::from(i) * 0.01;
            assert!((tan(x) - x.tan()).abs() < 1e-14 * (1.0 + x.tan().abs()));
        }
    }
}
