//! Continuous transfer functions and their Tustin (bilinear) discretisation.
//!
//! Every dynamic block of the controller is realised as a sum or cascade of
//! **first-order complex-vector sections** `H(s) = r / (s - p)` acting on a
//! space vector `x = x_d + j x_q`. A complex pole `p = -sigma - j omega_g`
//! is how an isotropic dq-coupled pair of second-order transfer functions
//! (the paper's `G^dd = G^qq`, `G^dq = -G^qd`) looks in complex-vector form;
//! a real pole is an ordinary first-order lag applied to both axes. Never is a
//! high-order polynomial realised in direct form: at `f_s = 50 kHz` the poles
//! sit within `1e-3` of `z = 1`, where direct-form coefficients lose the
//! poles' positions in `f32`.
//!
//! ## Tustin
//!
//! `s <- c (z - 1)/(z + 1)`, with `c = 2/T_s`, or `c = omega_p / tan(omega_p T_s / 2)`
//! when prewarped at `omega_p` (the discrete response then equals the
//! continuous one at `omega_p`). Applied to one section:
//!
//! ```text
//! H(z) = g (1 + z^-1) / (1 - a z^-1),   a = (c + p)/(c - p),   g = r/(c - p)
//! y[n] = a y[n-1] + g (u[n] + u[n-1])
//! ```
//!
//! The state is the section's previous input and output — physical signals,
//! not coefficient-dependent internals — so swapping coefficients while
//! running (an online retune) is bumpless at steady state.

use crate::real::{tan, Real};
use num_complex::Complex;

/// The bilinear substitution `s <- c (z - 1)/(z + 1)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tustin<T> {
    /// `c` in `s <- c (z-1)/(z+1)` [1/s].
    pub c: T,
    /// Sample period `T_s` \[s\].
    pub ts_s: T,
}

impl<T: Real> Tustin<T> {
    /// Plain Tustin, `c = 2/T_s`. `ts_s` must be positive (the parameter
    /// validation guarantees it).
    pub fn new(ts_s: T) -> Self {
        Self {
            c: T::lit(2.0) / ts_s,
            ts_s,
        }
    }

    /// Tustin prewarped at `f_p_hz` (`0 < f_p_hz < 1/(2 T_s)`), so that the
    /// discrete response equals the continuous one at `f_p_hz`.
    pub fn prewarped(ts_s: T, f_p_hz: T) -> Self {
        let w = T::lit(2.0) * T::PI() * f_p_hz;
        Self {
            c: w / tan(w * ts_s / T::lit(2.0)),
            ts_s,
        }
    }

    /// The continuous-frequency point `s` that `z` maps to: `c (z-1)/(z+1)`.
    pub fn s_of_z(&self, z: Complex<T>) -> Complex<T> {
        (z - T::one()) / (z + T::one()) * self.c
    }

    /// Discretises one section `r/(s - p)`.
    pub fn section(&self, h: FirstOrder<T>) -> Section<T> {
        let c = Complex::new(self.c, T::zero());
        let den = c - h.p;
        Section {
            a: (c + h.p) / den,
            g: h.r / den,
        }
    }
}

/// A continuous first-order complex-vector section `H(s) = r / (s - p)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FirstOrder<T> {
    /// Pole `p` [rad/s] (complex; `Re p < 0` for a stable section).
    pub p: Complex<T>,
    /// Residue `r` (units: output per input per second).
    pub r: Complex<T>,
}

impl<T: Real> FirstOrder<T> {
    /// The first-order lag `omega / (s + omega)` (unity DC gain).
    pub fn lag(omega_rad_s: T) -> Self {
        Self {
            p: Complex::new(-omega_rad_s, T::zero()),
            r: Complex::new(omega_rad_s, T::zero()),
        }
    }

    /// `H(s)` at a complex frequency `s`.
    pub fn eval(&self, s: Complex<T>) -> Complex<T> {
        self.r / (s - self.p)
    }
}

/// Discrete coefficients of one section: `y[n] = a y[n-1] + g (u[n] + u[n-1])`.
/// What the section *is*; `Copy`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section<T> {
    /// Discrete pole `a`.
    pub a: Complex<T>,
    /// Input gain `g`.
    pub g: Complex<T>,
}

/// What a section *remembers*: its previous input and output. `Clone`, not
/// `Copy`, so that no one forks a filter state by accident.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SectionState<T> {
    /// `u[n-1]`.
    pub u: Complex<T>,
    /// `y[n-1]`.
    pub y: Complex<T>,
}

impl<T: Real> Section<T> {
    /// One step: returns `y[n]` and stores `u[n]`, `y[n]`.
    #[inline(always)]
    pub fn tick(&self, state: &mut SectionState<T>, u: Complex<T>) -> Complex<T> {
        let y = self.a * state.y + self.g * (u + state.u);
        state.u = u;
        state.y = y;
        y
    }

    /// The value `y[n]` would take, without updating the state.
    #[inline(always)]
    pub fn peek(&self, state: &SectionState<T>, u: Complex<T>) -> Complex<T> {
        self.a * state.y + self.g * (u + state.u)
    }

    /// Frequency response at `z`: `g (1 + z^-1)/(1 - a z^-1)`.
    pub fn eval_z(&self, z: Complex<T>) -> Complex<T> {
        let zi = z.inv();
        self.g * (zi + T::one()) / (Complex::new(T::one(), T::zero()) - self.a * zi)
    }

    /// The steady-state state for a constant input `u` (`y = H(1) u`).
    pub fn steady_state(&self, u: Complex<T>) -> SectionState<T> {
        let one = Complex::new(T::one(), T::zero());
        SectionState {
            u,
            y: self.g * u * T::lit(2.0) / (one - self.a),
        }
    }
}

/// A section with a real pole and a real residue (a first-order lag, or
/// `1/(s + a)`) acting on a space vector: `y[n] = a y[n-1] + g (u[n] + u[n-1])`
/// with real `a`, `g`, two multiplications per axis where [`Section`] has
/// four. `Copy`; its state is a [`SectionState`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RealSection<T> {
    /// Discrete pole `a`.
    pub a: T,
    /// Input gain `g`.
    pub g: T,
}

impl<T: Real> Tustin<T> {
    /// Discretises `r/(s - p)` with real `p` and `r`: the [`Section`] of
    /// [`Self::section`] with zero imaginary parts, computed in real
    /// arithmetic.
    pub fn real_section(&self, p: T, r: T) -> RealSection<T> {
        let den = self.c - p;
        RealSection {
            a: (self.c + p) / den,
            g: r / den,
        }
    }
}

impl<T: Real> RealSection<T> {
    /// One step: returns `y[n]` and stores `u[n]`, `y[n]`.
    #[inline(always)]
    pub fn tick(&self, state: &mut SectionState<T>, u: Complex<T>) -> Complex<T> {
        let y = state.y * self.a + (u + state.u) * self.g;
        state.u = u;
        state.y = y;
        y
    }

    /// The same section with complex coefficients (for analysis).
    pub fn complex(&self) -> Section<T> {
        Section {
            a: Complex::new(self.a, T::zero()),
            g: Complex::new(self.g, T::zero()),
        }
    }

    /// Frequency response at `z`: `g (1 + z^-1)/(1 - a z^-1)`.
    pub fn eval_z(&self, z: Complex<T>) -> Complex<T> {
        self.complex().eval_z(z)
    }

    /// The steady-state state for a constant input `u` (`y = H(1) u`).
    pub fn steady_state(&self, u: Complex<T>) -> SectionState<T> {
        SectionState {
            u,
            y: u * (self.g * T::lit(2.0) / (T::one() - self.a)),
        }
    }
}

/// Evaluates a real polynomial, coefficients highest power first, at `s`.
pub fn polyval<T: Real>(coeffs: &[T], s: Complex<T>) -> Complex<T> {
    let mut acc = Complex::new(T::zero(), T::zero());
    for &c in coeffs {
        acc = acc * s + c;
    }
    acc
}

#[cfg(feature = "state-vector")]
impl<T> SectionState<T> {
    /// Passes `u[n-1]` and `y[n-1]` to `v` as the sub-state `name`, with the
    /// quantities of the section's input and output.
    pub fn visit_as<V: crate::state_vector::Visitor<T>>(
        &mut self,
        v: &mut V,
        name: &'static str,
        u: crate::state_vector::Quantity,
        y: crate::state_vector::Quantity,
    ) {
        let Self {
            u: u_prev,
            y: y_prev,
        } = self;
        v.enter(name);
        v.complex("u", u, u_prev);
        v.complex("y", y, y_prev);
        v.leave();
    }

    /// The number of reals [`SectionState::visit_as`] passes.
    pub const LEN: usize = 4;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jw(f_hz: f64) -> Complex<f64> {
        Complex::new(0.0, 2.0 * core::f64::consts::PI * f_hz)
    }

    #[test]
    fn tustin_matches_continuous_at_prewarp_frequency() {
        let ts = 1.0 / 4000.0;
        let h = FirstOrder {
            p: Complex::new(-300.0, -314.0),
            r: Complex::new(50.0, 20.0),
        };
        for f_p in [10.0, 160.0, 1500.0] {
            let t = Tustin::prewarped(ts, f_p);
            let d = t.section(h);
            let z = (jw(f_p) * ts).exp();
            let err = (d.eval_z(z) - h.eval(jw(f_p))).norm() / h.eval(jw(f_p)).norm();
            assert!(err < 1e-12, "f_p = {f_p}: {err}");
        }
    }

    #[test]
    fn tustin_equals_continuous_response_at_the_warped_frequency() {
        // Without prewarping, H_d(e^{jwT}) = H_c(j (2/T) tan(wT/2)).
        let ts = 1.0 / 50_000.0;
        let h = FirstOrder::lag(2.0 * core::f64::consts::PI * 150.0);
        let t = Tustin::new(ts);
        let d = t.section(h);
        for f in [1.0, 100.0, 5000.0, 20_000.0] {
            let w = 2.0 * core::f64::consts::PI * f;
            let z = Complex::new(0.0, w * ts).exp();
            let s = Complex::new(0.0, 2.0 / ts * (w * ts / 2.0).tan());
            assert!((d.eval_z(z) - h.eval(s)).norm() < 1e-12);
            assert!((t.s_of_z(z) - s).norm() < 1e-6 * s.norm());
        }
    }

    #[test]
    fn section_tick_reproduces_its_frequency_response() {
        let ts = 1.0 / 4000.0;
        let d = Tustin::new(ts).section(FirstOrder {
            p: Complex::new(-100.0, -314.0),
            r: Complex::new(100.0, 0.0),
        });
        let w = 2.0 * core::f64::consts::PI * 110.0;
        let mut st = SectionState::default();
        let mut y = Complex::new(0.0, 0.0);
        let n_total = 40_000;
        for n in 0..n_total {
            y = d.tick(&mut st, Complex::new(0.0, w * ts * f64::from(n)).exp());
        }
        let z = Complex::new(0.0, w * ts).exp();
        let expected = d.eval_z(z) * Complex::new(0.0, w * ts * f64::from(n_total - 1)).exp();
        assert!((y - expected).norm() < 1e-9 * expected.norm());
    }

    #[test]
    fn steady_state_is_a_fixed_point() {
        let d = Tustin::new(1e-4).section(FirstOrder::lag(500.0_f64));
        let u = Complex::new(2.0, -1.0);
        let mut st = d.steady_state(u);
        let y = d.tick(&mut st, u);
        assert!((y - u).norm() < 1e-12);
    }

    #[test]
    fn polyval_evaluates_highest_power_first() {
        let v = polyval(&[1.0, -3.0, 2.0], Complex::new(2.0, 0.0));
        assert!(v.norm() < 1e-15);
    }
}
