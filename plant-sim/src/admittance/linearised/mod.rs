//! The linearised (z-domain, exact) view: the implemented closed loop —
//! the firmware's `Controller::tick()`, the exact plant step and the
//! engine's computation delay — linearised around its periodic steady
//! state by a numerical Jacobian of the one-period map.
//!
//! # The one-period map in the grid frame
//!
//! The engine's state after tick `k` is the plant's network `x` (alpha-beta),
//! the converter voltages queued for and held in the coming period, and the
//! controller's [`ControllerState`]. In the periodic steady state
//! everything alpha-beta rotates at the grid frequency `omega_1`, and the
//! controller's angle advances by `omega_1 T_s` per tick. In the frame
//!
//! ```text
//! vartheta_k = phi_k + delta_0      (phi_k: the grid source's angle at t_k)
//! ```
//!
//! every alpha-beta pair rotated by `-vartheta_k` is constant, and the
//! controller angle enters as the deviation `theta_k - vartheta_k`. So the
//! steady state is a fixed point `X*` of the time-invariant map
//! `X_{k+1} = F(X_k)`. `delta_0` is chosen so that at `X*` the controller's
//! angle is the frame's: the frame is the controller's dq frame at the
//! operating point (`d` along `v_r`), the frame of the analytic model
//! (`docs/admittance-model.md` §1). State names: [`full_state_names`].
//!
//! `X*` is found by Newton's method on `F(X) - X`, from the analytic
//! operating point ([`OperatingPoint::solve`]) mapped into the states
//! (plant phasors, the controller sections at their steady states, the
//! zero-order hold's `sinc` and `T_s/2` lag undone). Newton converges
//! whether or not the loop is stable, so an unstable loop is linearised as
//! well as a stable one. States that influence nothing the loop samples (a
//! section the design does not use, a capacitor slot without capacitor, the
//! queued voltage without computation delay) are dropped: they do not reach
//! the sampled PCC voltage and current through the Jacobian's sparsity.
//!
//! `A = dF/dX` at `X*` by central differences, `h_i = eps max(|X*_i|,
//! scale_i)` (`eps = 1e-6` for an `f64` controller, `1e-3` for `f32`,
//! whose own rounding is `6e-8`). The closed loop is stable iff every
//! eigenvalue of `A` lies inside the unit circle; a mode `z` has the dq
//! frequency `arg z / (2 pi T_s)` and the s-plane image `s = ln z / T_s`.
//!
//! # The sampled-data admittance
//!
//! The input is a perturbation of the grid source, `u(t) = U e^{s t}` in the
//! grid dq frame (`U` along `d` or `q`), a continuous signal. Its effect
//! over period `k`, rotated into the frame, is exactly
//!
//! ```text
//! B_u(s) U e^{s t_k},   B_u(s) = e^{-j omega_1 T_s} M(s + j omega_1) P_+ + e^{j omega_1 T_s} M(s - j omega_1) P_-
//! M(lambda) = int_0^T e^{A_c (T - tau)} B_s e^{lambda tau} d tau     (top-right block of expm([A_c T, B_s T; 0, lambda T]))
//! P_+- = (I -+ j J)/2                                                  (the two rotation senses of a dq vector)
//! ```
//!
//! (`A_c`, `B_s`: the plant's continuous network, [`ContinuousModel`]). The
//! sampled PCC voltage and converter current in the grid frame are
//! `y_k = C X_k + D u(t_k)` (`D`: the source feedthrough to the PCC voltage
//! without `C_g`, which the controller also samples). So
//!
//! ```text
//! [G_v; G_i](z) = C (z I - A)^-1 (B_u(s) + B_m D_v) + D,   z = e^{s T_s}
//! Y(z) = -G_i G_v^-1                                        (eq. ydef: i = -Y v)
//! ```
//!
//! with `B_m` the map's sensitivity to the sampled PCC voltage. `Y` is the
//! admittance of the code that runs, between the samples the controller
//! takes: no Tustin warping, no Pade, no continuous stand-in for the
//! zero-order hold. It does not depend on where in the grid the
//! perturbation enters.

use super::closed_loop::{LoopError, LoopSetup};
use super::{Admittance, OperatingPoint};
use crate::engine::Engine;
use crate::plant::{
    ContinuousModel, GridParams, NetworkState, Topology, IDX_V, N_PAIRS, N_STATES, VOLTAGE_PAIRS,
};
use crate::scenario::Scenario;
use gfm_firmware::state_vector::{Quantity, StateVector};
use gfm_firmware::{
    clarke, inv_clarke, Complex, ControllerState, CurrentControllerState, Design, Feedforward,
    FeedforwardFilter, PowerLoopState, Real, SectionState, Tustin, VaState,
};
use nalgebra::{DMatrix, Matrix2, SMatrix};
use num_complex::Complex64;
use serde::Serialize;
use std::f64::consts::TAU;

mod state;
pub use state::full_state_names;
use state::{read_state, write_state, Layout};

/// The engine's own states before the controller's: the network, the
/// converter voltage queued for the coming period and the one held over the
/// last.
const N_ENGINE: usize = N_STATES + 4;
/// Number of states of the full (unpruned) map: the engine's, then every
/// number of [`ControllerState`] in the order its [`StateVector`] visits.
pub const N_FULL: usize = N_ENGINE + <ControllerState<f64> as StateVector<f64>>::LEN;

// Layout of the engine's states (dq pairs as consecutive `d`, `q`).
const NET: usize = 0; // N_STATES: i_f, v, i_g, v_pcc, i_fg
const E_NEXT: usize = N_STATES; // 2
const E_HELD: usize = N_STATES + 2; // 2
/// The controller's states start here.
const CTRL: usize = N_ENGINE;

/// The engine's states after the network's (whose names are
/// [`Topology::dq_state_names`]).
const ENGINE_NAMES: [&str; N_ENGINE - N_STATES] = ["e_next_d", "e_next_q", "e_held_d", "e_held_q"];

type Full = [f64; N_FULL];

/// One eigenvalue of the linearised loop (one per conjugate pair).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Mode {
    /// `|z|`: the mode decays iff it is below 1.
    pub abs_z: f64,
    /// Oscillation frequency in the dq frame, `|arg z| / (2 pi T_s)` \[Hz\]
    /// (`0 ..= f_s/2`).
    pub f_hz: f64,
    /// `Re s = ln|z| / T_s` \[1/s\] (positive: grows).
    pub growth_per_s: f64,
    /// Damping ratio `-Re s / |s|` of `s = ln z / T_s`.
    pub damping: f64,
    /// `Re z`.
    pub z_re: f64,
    /// `Im z` (>= 0: the upper member of a pair).
    pub z_im: f64,
}

impl Mode {
    /// Eigenvalues it stands for: 2 for a complex pair, 1 for a real one.
    pub fn eigenvalues(&self) -> usize {
        if self.z_im > 1e-12 * self.abs_z {
            2
        } else {
            1
        }
    }

    fn of(z: Complex64, ts_s: f64) -> Self {
        let z = if z.im < 0.0 { z.conj() } else { z };
        let abs_z = z.norm();
        let s = Complex64::new(abs_z.max(1e-300).ln(), z.im.atan2(z.re)) / ts_s;
        Self {
            abs_z,
            f_hz: s.im.abs() / TAU,
            growth_per_s: s.re,
            damping: if s.norm() > 0.0 {
                -s.re / s.norm()
            } else {
                0.0
            },
            z_re: z.re,
            z_im: z.im,
        }
    }
}

/// The eigenvalue verdict: the loop is stable iff `max |z| < 1`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EigenVerdict {
    /// Every mode inside the unit circle.
    pub stable: bool,
    /// Modes (pairs counted once) on or outside the unit circle.
    pub unstable_modes: usize,
    /// Eigenvalues on or outside the unit circle (a complex pair counted
    /// twice, as the closed-loop RHP poles `Z` of the Nyquist criterion
    /// count them).
    pub unstable_eigenvalues: usize,
    /// The mode with the largest `|z|`.
    pub dominant: Mode,
}

/// Tuning of the linearisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearisationOptions {
    /// Relative step of the central differences; `None`: `1e-6` for an
    /// `f64` controller, `1e-3` for `f32`.
    pub relative_step: Option<f64>,
    /// Newton iterations at most.
    pub max_newton_iterations: usize,
}

impl Default for LinearisationOptions {
    fn default() -> Self {
        Self {
            relative_step: None,
            max_newton_iterations: 20,
        }
    }
}

/// The closed loop linearised about its periodic steady state (see the
/// [module docs](self)).
#[derive(Clone, Debug)]
pub struct Linearised {
    /// Control period `T_s` \[s\].
    pub ts_s: f64,
    /// Grid (frame) frequency `omega_1` \[rad/s\].
    pub omega_1_rad_s: f64,
    /// `Z_base` \[Ohm\] (for per-unit admittances).
    pub z_base_ohm: f64,
    /// Loop delay `tau_d = (n + 1/2) T_s` \[s\].
    pub tau_d_s: f64,
    /// Indices into [`full_state_names`] of the states kept, in the order of `a`.
    pub kept: Vec<usize>,
    /// `A = dF/dX` over the kept states.
    pub a: DMatrix<f64>,
    /// `C`: rows `v_d, v_q, i_d, i_q` (V, A; grid frame, at the sample
    /// instant) over the kept states.
    pub c: DMatrix<f64>,
    /// `B_m`: the map's sensitivity to the PCC voltage the controller
    /// samples (per V, grid-frame `d`, `q`), kept states x 2.
    pub b_meas: DMatrix<f64>,
    /// The fixed point `X*` (all states).
    pub fixed_point: Vec<f64>,
    /// Scaled residual `max |F(X*) - X*| / scale` at the end of Newton.
    pub residual: f64,
    /// Newton iterations made.
    pub newton_iterations: usize,
    /// The operating point at `X*`: the sampled PCC voltage and converter
    /// current in the grid frame.
    pub operating_point: OperatingPoint,
    model: ContinuousModel,
    /// The network's topology (names its states).
    topology: Topology,
    /// `D_s` restricted to the PCC voltage (2x2, alpha = beta).
    d_v: f64,
}

/// Scale of each state for the difference steps and the residual.
fn scales(design: &Design<f64>, x: &Full) -> Full {
    let (v, i) = (design.bases.v_peak_v, design.bases.i_peak_a);
    let mut s = [1.0; N_FULL];
    for (pair, is_voltage) in s[NET..NET + N_STATES].chunks_mut(2).zip(VOLTAGE_PAIRS) {
        pair.fill(if is_voltage { v } else { i });
    }
    s[E_NEXT..E_HELD + 2].fill(v);
    for (e, q) in s.iter_mut().zip(&Layout::get().quantities) {
        if let Some(q) = q {
            *e = match q {
                Quantity::Angle | Quantity::PerUnit | Quantity::PowerPu => 1.0,
                Quantity::AngularFrequency => design.bases.omega_rad_s * 1e-2,
                Quantity::Voltage => v,
                Quantity::Current => i,
                Quantity::CurrentRate => i * design.k_i / design.k_p,
            };
        }
    }
    for (k, e) in s.iter_mut().enumerate() {
        *e = e.max(x[k].abs());
    }
    s
}

fn ct<T: Real>(z: Complex64) -> Complex<T> {
    Complex::new(T::lit(z.re), T::lit(z.im))
}

fn pair(x: &Full, at: usize) -> Complex64 {
    Complex64::new(x[at], x[at + 1])
}

fn set_pair(x: &mut Full, at: usize, z: Complex64) {
    x[at] = z.re;
    x[at + 1] = z.im;
}

/// An angle in `[-pi, pi)` ([`gfm_firmware::wrap_angle`]); a non-finite
/// one unchanged.
fn wrap(x: f64) -> f64 {
    let w = gfm_firmware::wrap_angle(x);
    if w.is_finite() {
        w
    } else {
        x
    }
}

/// The map `F` and the output `y`, evaluated on clones of a base engine.
struct Map<T: Real> {
    base: Engine<T>,
    /// `vartheta_k = phi_k + delta_0`.
    delta_0: f64,
}

impl<T: Real> Map<T> {
    fn frame(&self, e: &Engine<T>) -> f64 {
        e.plant().source_angle_rad() + self.delta_0
    }

    /// Writes `x` (frame `vartheta`) into `e`.
    fn write(&self, e: &mut Engine<T>, x: &Full) {
        let r = Complex64::from_polar(1.0, self.frame(e));
        let mut net = NetworkState::zeros();
        for m in 0..N_PAIRS {
            let z = pair(x, NET + 2 * m) * r;
            net[2 * m] = z.re;
            net[2 * m + 1] = z.im;
        }
        e.plant_mut().set_network_state(&net);
        e.set_next_converter_voltage_abc_v(inv_clarke(pair(x, E_NEXT) * r));
        e.plant_mut()
            .hold_converter_voltage(inv_clarke(pair(x, E_HELD) * r));
        let frame = self.frame(e);
        write_state(e.controller_mut().state_mut(), frame, &x[CTRL..]);
    }

    fn read(&self, e: &Engine<T>) -> Full {
        let r = Complex64::from_polar(1.0, -self.frame(e));
        let mut x = [0.0; N_FULL];
        let net = e.plant().network_state();
        for m in 0..N_PAIRS {
            set_pair(
                &mut x,
                NET + 2 * m,
                Complex64::new(net[2 * m], net[2 * m + 1]) * r,
            );
        }
        set_pair(
            &mut x,
            E_NEXT,
            clarke(&e.next_converter_voltage_abc_v()) * r,
        );
        let h = e.plant().held_converter_voltage_ab();
        set_pair(&mut x, E_HELD, Complex64::new(h[0], h[1]) * r);
        read_state(e.controller().state(), self.frame(e), &mut x[CTRL..]);
        x
    }

    /// `F(x)` with an offset on the sampled PCC voltage.
    fn step(&self, x: &Full, v_offset: Complex64) -> Result<Full, LoopError> {
        let mut e = self.base.clone();
        self.write(&mut e, x);
        if v_offset == Complex64::new(0.0, 0.0) {
            e.step()?;
        } else {
            let r = Complex64::from_polar(1.0, self.frame(&e));
            e.step_with_sampled_voltage_offset(inv_clarke(v_offset * r))?;
        }
        Ok(self.read(&e))
    }

    /// `y(x)`: `[v_d, v_q, i_d, i_q]` as sampled (true values), grid frame.
    fn output(&self, x: &Full) -> [f64; 4] {
        let mut e = self.base.clone();
        self.write(&mut e, x);
        if e.is_delayed() {
            let next = e.next_converter_voltage_abc_v();
            e.plant_mut().hold_converter_voltage(next);
        }
        let m = e.plant().true_state();
        let r = Complex64::from_polar(1.0, -self.frame(&e));
        let v = clarke(&m.v_abc_v) * r;
        let i = clarke(&m.i_abc_a) * r;
        [v.re, v.im, i.re, i.im]
    }

    /// Jacobians of `F` (all states, plus the two sampled-voltage offset
    /// columns at the end) and of `y`, by central differences.
    fn jacobians(
        &self,
        x: &Full,
        h: &Full,
        v_scale: f64,
    ) -> Result<(DMatrix<f64>, DMatrix<f64>), LoopError> {
        let layout = Layout::get();
        let zero = Complex64::new(0.0, 0.0);
        let mut jf = DMatrix::zeros(N_FULL, N_FULL + 2);
        let mut jy = DMatrix::zeros(4, N_FULL);
        for i in 0..N_FULL {
            let (mut xp, mut xm) = (*x, *x);
            xp[i] += h[i];
            xm[i] -= h[i];
            let (fp, fm) = (self.step(&xp, zero)?, self.step(&xm, zero)?);
            let (yp, ym) = (self.output(&xp), self.output(&xm));
            let d = xp[i] - xm[i];
            for r in 0..N_FULL {
                let mut diff = fp[r] - fm[r];
                if layout.is_angle(r) {
                    diff = wrap(diff);
                }
                jf[(r, i)] = diff / d;
            }
            for r in 0..4 {
                jy[(r, i)] = (yp[r] - ym[r]) / d;
            }
        }
        for (k, dir) in [Complex64::new(1.0, 0.0), Complex64::new(0.0, 1.0)]
            .into_iter()
            .enumerate()
        {
            let hv = dir * v_scale;
            let (fp, fm) = (self.step(x, hv)?, self.step(x, -hv)?);
            for r in 0..N_FULL {
                let mut diff = fp[r] - fm[r];
                if layout.is_angle(r) {
                    diff = wrap(diff);
                }
                jf[(r, N_FULL + k)] = diff / (2.0 * v_scale);
            }
        }
        Ok((jf, jy))
    }
}

/// The states that reach the sampled outputs: those the outputs depend on,
/// then, repeatedly, those any of these depend on (a backward closure over
/// the Jacobians' sparsity). The rest influence nothing the loop sees (a
/// section the design does not run, a slot the timing does not read).
fn kept_states(jf: &DMatrix<f64>, jy: &DMatrix<f64>) -> Vec<usize> {
    let mut kept: Vec<bool> = (0..N_FULL)
        .map(|i| (0..4).any(|r| jy[(r, i)] != 0.0))
        .collect();
    loop {
        let mut changed = false;
        for i in 0..N_FULL {
            if !kept[i] && (0..N_FULL).any(|r| r != i && kept[r] && jf[(r, i)] != 0.0) {
                kept[i] = true;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    (0..N_FULL).filter(|&i| kept[i]).collect()
}

/// `sin(x)/x`.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-8 {
        1.0
    } else {
        x.sin() / x
    }
}

impl Linearised {
    /// Linearises the closed loop of `scenario` under `setup` with the
    /// controller in `T` (`f64` for the reference Jacobian; `f32` is what the
    /// MCU runs).
    ///
    /// ```no_run
    /// use plant_sim::admittance::linearised::Linearised;
    /// use plant_sim::admittance::LoopSetup;
    /// use plant_sim::scenario::Scenario;
    /// let s = Scenario::load("params/scenarios/sim-conv-ff1500.toml")?;
    /// let lin = Linearised::new::<f64>(&s, &LoopSetup::default(), &Default::default())?;
    /// let v = lin.verdict();
    /// println!("max |z| = {} at {} Hz", v.dominant.abs_z, v.dominant.f_hz);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new<T: Real>(
        scenario: &Scenario,
        setup: &LoopSetup,
        options: &LinearisationOptions,
    ) -> Result<Self, LoopError> {
        let mut s = setup.apply(scenario)?;
        s.operating_point.ramp_s = 0.0;
        let design = s.design;
        let eps = options
            .relative_step
            .unwrap_or(if core::mem::size_of::<T>() < 8 {
                1e-3
            } else {
                1e-6
            });
        let op = OperatingPoint::solve_network(
            &design,
            &s.topology,
            &s.grid,
            s.operating_point.p_r_pu,
            s.operating_point.q_r_pu,
        )?;
        let v_src = op.v_source_v.unwrap_or(op.v_v);
        let mut base = Engine::<T>::new(&s)?;
        // The first tick primes the controller's filters; the state is
        // overwritten next.
        base.step()?;
        let delayed = base.is_delayed();
        let model = *base.plant().model();
        let mut map = Map {
            base,
            delta_0: -v_src.arg(),
        };
        let mut x = initial_guess(&map, &design, &op, delayed, &s.topology, &s.grid);

        // Newton on the kept states.
        let v_scale = eps * design.bases.v_peak_v;
        let mut iterations = 0;
        let mut best = f64::INFINITY;
        let mut stalls = 0;
        let mut kept = Vec::new();
        let tol = if core::mem::size_of::<T>() < 8 {
            1e-7
        } else {
            1e-13
        };
        let mut recentred = false;
        let theta = Layout::get().theta;
        loop {
            let sc = scales(&design, &x);
            let h: Full = core::array::from_fn(|i| eps * sc[i]);
            let (jf, jy) = map.jacobians(&x, &h, v_scale)?;
            if kept.is_empty() {
                kept = kept_states(&jf, &jy);
            }
            let f = map.step(&x, Complex64::new(0.0, 0.0))?;
            let r: Vec<f64> = kept
                .iter()
                .map(|&i| {
                    if i == theta {
                        wrap(f[i] - x[i])
                    } else {
                        f[i] - x[i]
                    }
                })
                .collect();
            let res = kept
                .iter()
                .zip(&r)
                .map(|(&i, ri)| (ri / sc[i]).abs())
                .fold(0.0, f64::max);
            let done = res < tol || iterations >= options.max_newton_iterations || stalls >= 2;
            if done && !recentred {
                // Centre the frame on the controller's steady angle, once.
                recentred = true;
                let d = x[theta];
                map.delta_0 += d;
                let rot = Complex64::from_polar(1.0, -d);
                for at in (NET..E_HELD + 2).step_by(2) {
                    let z = pair(&x, at) * rot;
                    set_pair(&mut x, at, z);
                }
                x[theta] = 0.0;
                if res < 1e-3 {
                    continue;
                }
            }
            if done {
                // NaN fails too.
                if res.partial_cmp(&1e-4) != Some(std::cmp::Ordering::Less) {
                    return Err(LoopError::NoFixedPoint {
                        residual: res,
                        iterations,
                    });
                }
                let n = kept.len();
                let a = DMatrix::from_fn(n, n, |r, c| jf[(kept[r], kept[c])]);
                let c = DMatrix::from_fn(4, n, |r, c| jy[(r, kept[c])]);
                let b_meas = DMatrix::from_fn(n, 2, |r, c| jf[(kept[r], N_FULL + c)]);
                let y0 = map.output(&x);
                let operating_point = OperatingPoint::from_pcc(
                    &design,
                    Complex64::new(y0[0], y0[1]),
                    Complex64::new(y0[2], y0[3]),
                    op.omega_1_rad_s,
                )?;
                return Ok(Self {
                    ts_s: design.ts_s,
                    omega_1_rad_s: op.omega_1_rad_s,
                    z_base_ohm: design.bases.z_ohm,
                    tau_d_s: setup.tau_d_s(scenario),
                    kept,
                    a,
                    c,
                    b_meas,
                    fixed_point: x.to_vec(),
                    residual: res,
                    newton_iterations: iterations,
                    operating_point,
                    model,
                    topology: s.topology,
                    d_v: model.d_s[(IDX_V, 0)],
                });
            }
            if res < best * 0.5 {
                best = res;
                stalls = 0;
            } else {
                stalls += 1;
            }
            // (J - I) dx = -r
            let n = kept.len();
            let m = DMatrix::from_fn(n, n, |rr, cc| {
                jf[(kept[rr], kept[cc])] - if rr == cc { 1.0 } else { 0.0 }
            });
            let rhs = nalgebra::DVector::from_iterator(n, r.iter().map(|v| -v));
            let Some(dx) = m.lu().solve(&rhs) else {
                return Err(LoopError::NoFixedPoint {
                    residual: res,
                    iterations,
                });
            };
            for (k, &i) in kept.iter().enumerate() {
                x[i] += dx[k];
            }
            x[theta] = wrap(x[theta]);
            iterations += 1;
        }
    }

    /// Names of the kept states, in the order of [`Linearised::a`].
    pub fn state_names(&self) -> Vec<&'static str> {
        let names = full_state_names();
        let network = self.topology.dq_state_names();
        self.kept
            .iter()
            .map(|&i| {
                i.checked_sub(NET)
                    .and_then(|k| network.get(k))
                    .copied()
                    .unwrap_or(names[i].as_str())
            })
            .collect()
    }

    /// Eigenvalues of `A`.
    pub fn eigenvalues(&self) -> Vec<Complex64> {
        self.a
            .clone()
            .complex_eigenvalues()
            .iter()
            .copied()
            .collect()
    }

    /// The modes (one per conjugate pair), largest `|z|` first.
    pub fn modes(&self) -> Vec<Mode> {
        let mut m: Vec<Mode> = self
            .eigenvalues()
            .into_iter()
            .filter(|z| z.im > 0.0 || z.im.abs() <= 1e-12 * z.norm())
            .map(|z| Mode::of(z, self.ts_s))
            .collect();
        m.sort_by(|a, b| b.abs_z.total_cmp(&a.abs_z));
        m
    }

    /// Stable iff `max |z| < 1`.
    pub fn verdict(&self) -> EigenVerdict {
        let modes = self.modes();
        let dominant = modes
            .first()
            .copied()
            .unwrap_or(Mode::of(Complex64::new(0.0, 0.0), self.ts_s));
        let unstable: Vec<&Mode> = modes.iter().filter(|m| m.abs_z >= 1.0).collect();
        EigenVerdict {
            stable: dominant.abs_z < 1.0,
            unstable_modes: unstable.len(),
            unstable_eigenvalues: unstable.iter().map(|m| m.eigenvalues()).sum(),
            dominant,
        }
    }
}

/// The state at the analytic operating point (see the module docs).
fn initial_guess<T: Real>(
    map: &Map<T>,
    d: &Design<f64>,
    op: &OperatingPoint,
    delayed: bool,
    topology: &Topology,
    grid: &GridParams,
) -> Full {
    let mut x = [0.0; N_FULL];
    let (t, w1) = (d.ts_s, op.omega_1_rad_s);
    let j = Complex64::new(0.0, 1.0);
    let (v0, i0) = (op.v_v, op.i_a);
    for (k, z) in topology
        .steady_state_pairs(grid, v0, i0, w1)
        .into_iter()
        .enumerate()
    {
        set_pair(&mut x, NET + 2 * k, z);
    }
    // The held value whose zero-order-hold fundamental is e0, in the frame
    // at the start of its period; queued (next period) and held (last).
    let h = op.e_v * Complex64::from_polar(1.0 / sinc(0.5 * w1 * t), 0.5 * w1 * t);
    set_pair(&mut x, E_NEXT, h * Complex64::from_polar(1.0, w1 * t));
    set_pair(&mut x, E_HELD, h * Complex64::from_polar(1.0, -w1 * t));
    let tau_c = if d.delay_compensation { 1.5 * t } else { 0.0 };
    let n_d = if delayed { 1.0 } else { 0.0 };
    let e_r0 = h * Complex64::from_polar(1.0, w1 * (n_d * t - tau_c));
    let g = &d.power;
    let pq = Complex64::new(op.p_pu, op.q_pu);
    let v_ff = match d.feedforward {
        Feedforward::Off => Complex64::new(0.0, 0.0),
        _ => v0,
    };
    let mut st = ControllerState::<f64> {
        power: PowerLoopState {
            // The deviation from the frame.
            theta_rad: 0.0,
            omega_int_rad_s: w1 - g.omega0_rad_s,
            e_int_pu: op.e_pu - g.e0_pu,
            filter: SectionState { u: pq, y: pq },
        },
        va: VaState::default(),
        ff: FeedforwardFilter::new(d.feedforward, &Tustin::new(t)).steady_state(v0),
        pi: CurrentControllerState {
            integ: e_r0 - j * (d.omega_g_rad_s * d.l_f_h) * i0 - v_ff,
            err_prev: Complex64::new(0.0, 0.0),
        },
        current_limited: false,
        peak: Default::default(),
    };
    // The VA's steady state as the controller in `T` computes it.
    let v_r = Complex64::new(op.e_pu * d.bases.v_peak_v, 0.0);
    let va = map
        .base
        .controller()
        .virtual_admittance()
        .steady_state(ct::<T>(v_r - v0));
    let mut va_x = [0.0; <VaState<f64> as StateVector<f64>>::LEN];
    read_state(&va, 0.0, &mut va_x);
    write_state(&mut st.va, 0.0, &va_x);
    read_state(&st, 0.0, &mut x[CTRL..]);
    x
}

mod sampled;
#[cfg(test)]
mod tests;
