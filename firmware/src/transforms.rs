//! Clarke and Park transforms (amplitude-invariant: a balanced set of phase
//! peak `V` maps to `|v_alpha + j v_beta| = |v_d + j v_q| = V`).
//!
//! Sign convention: `theta` is the angle of the controller's d axis in the
//! stationary frame; `d + jq = (alpha + j beta) e^{-j theta}`.

use crate::real::Real;
use num_complex::Complex;

/// Peak phase voltage per line-line rms voltage of a balanced set,
/// `sqrt(2/3)`: `V_peak = sqrt(2/3) V_ll,rms`.
pub const PEAK_PER_LL_RMS: f64 = 0.816_496_580_927_726;

/// Three phase quantities `[a, b, c]`.
pub type Abc<T> = [T; 3];

/// A space vector: `re` is alpha (stationary) or d (rotating), `im` is beta or q.
pub type Vector<T> = Complex<T>;

/// Clarke transform: `alpha = 2/3 (a - (b + c)/2)`, `beta = (b - c)/sqrt 3`.
/// The zero sequence `(a + b + c)/3` is dropped.
///
/// ```
/// let ab = gfm_firmware::clarke(&[1.0_f64, -0.5, -0.5]);
/// assert!((ab.re - 1.0).abs() < 1e-15 && ab.im.abs() < 1e-15);
/// ```
#[inline]
pub fn clarke<T: Real>(x: &Abc<T>) -> Vector<T> {
    let [a, b, c] = *x;
    let two_thirds = T::lit(2.0 / 3.0);
    let inv_sqrt3 = T::lit(0.577_350_269_189_625_8);
    Complex::new(
        two_thirds * (a - T::lit(0.5) * (b + c)),
        inv_sqrt3 * (b - c),
    )
}

/// Inverse Clarke transform (zero sequence 0).
#[inline]
pub fn inv_clarke<T: Real>(v: Vector<T>) -> Abc<T> {
    let half_sqrt3 = T::lit(0.866_025_403_784_438_6);
    let half_alpha = T::lit(0.5) * v.re;
    [
        v.re,
        -half_alpha + half_sqrt3 * v.im,
        -half_alpha - half_sqrt3 * v.im,
    ]
}

/// Park transform with a precomputed rotor `(sin theta, cos theta)`:
/// `d = alpha cos + beta sin`, `q = -alpha sin + beta cos`.
#[inline]
pub fn park<T: Real>(v: Vector<T>, sin_cos: (T, T)) -> Vector<T> {
    let (s, c) = sin_cos;
    Complex::new(v.re * c + v.im * s, v.im * c - v.re * s)
}

/// Inverse Park transform: `alpha = d cos - q sin`, `beta = d sin + q cos`.
#[inline]
pub fn inv_park<T: Real>(v: Vector<T>, sin_cos: (T, T)) -> Vector<T> {
    let (s, c) = sin_cos;
    Complex::new(v.re * c - v.im * s, v.re * s + v.im * c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::real::sin_cos;

    #[test]
    fn clarke_then_inverse_returns_a_zero_sequence_free_set() {
        let x = [3.0_f64, -1.0, -2.0];
        let y = inv_clarke(clarke(&x));
        for k in 0..3 {
            assert!((x[k] - y[k]).abs() < 1e-12);
        }
    }

    #[test]
    fn balanced_set_maps_to_a_constant_dq_vector_of_its_peak() {
        let (amp, phi) = (325.0_f64, 0.3);
        for n in 0..50 {
            let th = 0.1 * f64::from(n);
            let abc = [
                amp * (th + phi).cos(),
                amp * (th + phi - 2.0 * core::f64::consts::FRAC_PI_3).cos(),
                amp * (th + phi + 2.0 * core::f64::consts::FRAC_PI_3).cos(),
            ];
            let dq = park(clarke(&abc), sin_cos(th));
            assert!((dq.re - amp * phi.cos()).abs() < 1e-9);
            assert!((dq.im - amp * phi.sin()).abs() < 1e-9);
            let back = inv_clarke(inv_park(dq, sin_cos(th)));
            for k in 0..3 {
                assert!((back[k] - abc[k]).abs() < 1e-9);
            }
        }
    }
}
