//! The converter's small-signal dq admittance `Y(s)`, eq. (ydef):
//!
//! ```text
//! i_hat(s) = -Y(s) v_hat(s),   Y = [[Y_dd, Y_dq], [Y_qd, Y_qq]]
//! ```
//!
//! `i` is the converter (filter-inductor) current, positive out of the
//! converter into the PCC, and `v` the PCC voltage, both as dq 2-vectors in
//! the frame that rotates at the steady grid frequency `omega_1` and
//! coincides with the controller frame at the operating point. So `Y` is the
//! admittance of the converter seen as a load from the PCC: `Y` passive
//! (`lambda_min >= 0`, eq. lamda) means it absorbs power at that frequency.
//! The grid admittance [`analytic::y_grid`] uses the matching convention
//! `i = Y_g v` (current from the PCC into the grid), so the closed loop is
//! `(Y_g + Y) v = 0`, the minor loop gain of eq. (Lm) is `Y_g^-1 Y`.
//!
//! Complex-vector form: a dq pair `x = [x_d, x_q]` is also `x_d + j x_q`.
//! An isotropic block `G` (complex-coefficient transfer function on
//! `x_d + j x_q`) has the dq matrix
//! [`crate::analysis::mat2::complex_vector_to_dq`]`(G(s), G(conj s))`.
//! Everything up to the outer loops is isotropic; the power loops are not
//! (they see `P = v_d i_d + v_q i_q` etc.), so `Y` is handled as a full
//! 2x2 matrix throughout.
//!
//! - [`analytic`]: the s-domain model, `Y_inner` of eq. (y) and `Y_outer`
//!   with the power loops the firmware implements, the operating point they
//!   are linearised at, and the grid admittance. Derivation:
//!   `docs/admittance-model.md`.
//! - [`linearised`]: the z-domain view, the implemented closed loop
//!   (firmware `tick()`, exact plant step, computation delay) linearised
//!   about its periodic steady state: eigenvalues and the exact
//!   sampled-data `Y(e^{j w T_s})`.
//! - [`measured`]: the paper's Section V-A injection procedure on the
//!   simulated loop (d and q runs per frequency, DFT, in parallel;
//!   multitone).
//! - [`methods`]: a scenario's per-unit Y by the analytic model or the
//!   measurement at given frequencies (the CLI's and Python's entry).
//! - [`stability`]: eigenvalue, Nyquist (eq. Lm) and time-domain verdicts.
//! - [`closed_loop`]: which variant of a scenario's loop ([`LoopSetup`]) and
//!   the errors ([`LoopError`]). Methods and numbers:
//!   `docs/linearised-and-measured.md`.
//!
//! Everything here returns data (siemens unless `_pu`); [`to_pu`] and
//! [`sweep`] give the per-unit rows the CLI writes.

pub mod analytic;
pub mod closed_loop;
pub mod linearised;
pub mod measured;
pub mod methods;
pub mod stability;

pub use analytic::{
    delay_sweep, y_grid, y_inner, y_outer, AnalyticError, InnerBlocks, InnerLoops, OperatingPoint,
    OuterLoops,
};
pub use closed_loop::{LoopError, LoopSetup};
pub use linearised::{EigenVerdict, LinearisationOptions, Linearised, Mode};
pub use measured::{MeasureOptions, MeasuredPoint, Measurement};
pub use methods::{analytic_pu, measured_pu};

use crate::analysis::{nyquist::log_space, passivity::lambda_min};
use nalgebra::Matrix2;
use num_complex::Complex64;
use std::f64::consts::PI;

/// Anything that has a 2x2 dq admittance at a complex frequency `s`
/// \[S\] (`s` in rad/s, in the dq frame).
pub trait Admittance {
    /// `Y(s)` \[S\]. At a pole of the model the entries are non-finite.
    fn y(&self, s: Complex64) -> Matrix2<Complex64>;
}

/// Per-unit admittance `Y Z_base` (`z_base_ohm = V_ll,rms^2 / S_base`).
pub fn to_pu(y_s: &Matrix2<Complex64>, z_base_ohm: f64) -> Matrix2<Complex64> {
    y_s * Complex64::new(z_base_ohm, 0.0)
}

/// `s = j 2 pi f` for a dq-frame perturbation frequency `f_hz`.
pub fn s_of_hz(f_hz: f64) -> Complex64 {
    Complex64::new(0.0, 2.0 * PI * f_hz)
}

/// One frequency of a sweep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepRow {
    /// Perturbation frequency in the dq frame \[Hz\] (`s = j 2 pi f_hz`).
    pub f_hz: f64,
    /// `Y(j 2 pi f_hz) Z_base` \[pu\].
    pub y_pu: Matrix2<Complex64>,
    /// `lambda_min` of eq. (lamda) of `y_pu` \[pu\].
    pub lambda_min_pu: f64,
}

/// `Y` and `lambda_min` in per unit at the given dq frequencies \[Hz\].
pub fn sweep_at<A: Admittance + ?Sized>(model: &A, z_base_ohm: f64, f_hz: &[f64]) -> Vec<SweepRow> {
    f_hz.iter()
        .map(|&f| {
            let y_pu = to_pu(&model.y(s_of_hz(f)), z_base_ohm);
            SweepRow {
                f_hz: f,
                y_pu,
                lambda_min_pu: lambda_min(&y_pu),
            }
        })
        .collect()
}

/// [`sweep_at`] over `n` log-spaced frequencies from `f_min_hz` to
/// `f_max_hz` (both included; empty unless `0 < f_min_hz <= f_max_hz`).
///
/// ```
/// use gfm_firmware::TABLE_I;
/// use plant_sim::admittance::{sweep, InnerLoops};
/// let d = TABLE_I.design().unwrap();
/// let rows = sweep(&InnerLoops::new(&d, 375e-6).unwrap(), d.bases.z_ohm, 1.0, 2000.0, 50);
/// assert_eq!(rows.len(), 50);
/// assert!(rows.iter().all(|r| r.lambda_min_pu.is_finite()));
/// ```
pub fn sweep<A: Admittance + ?Sized>(
    model: &A,
    z_base_ohm: f64,
    f_min_hz: f64,
    f_max_hz: f64,
    n: usize,
) -> Vec<SweepRow> {
    sweep_at(model, z_base_ohm, &log_space(f_min_hz, f_max_hz, n))
}
