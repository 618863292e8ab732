//! Switching-period-averaged three-phase plant: converter filter, optional PCC
//! capacitor and a Thevenin grid, integrated exactly over each control period.
//! This page describes the L filter; the LCL filter and everything that
//! depends on the topology are in [`network`].
//!
//! # Circuit (per phase; three-wire, star; averaged over the switching period)
//!
//! ```text
//!          R_f    L_f      i_f ->   PCC (v)   i_g ->    R_g    L_g
//!   e  o--/\/\/--mmmm------------------o------------------/\/\/--mmmm--o  v_s
//!  (converter, held                    |                                (ideal sinusoidal
//!   constant over T_s)                === C_g  (optional, C_g = 0: none) source: V_LL, f, phase)
//!                                      |
//!   star point o-----------------------o-------------------------------o
//! ```
//!
//! Everything is simulated in the stationary alpha-beta frame with the
//! amplitude-invariant Clarke transform
//!
//! ```text
//! x_alpha = 2/3 (x_a - (x_b + x_c)/2),   x_beta = (x_b - x_c)/sqrt(3)
//! x_a = x_alpha,  x_b = -x_alpha/2 + sqrt(3)/2 x_beta,  x_c = -x_alpha/2 - sqrt(3)/2 x_beta
//! ```
//!
//! so alpha-beta amplitudes are phase peak values and the zero sequence (which
//! a three-wire network cannot carry) is discarded.
//!
//! # Equations (identical on the alpha and the beta axis)
//!
//! Sign convention: `i_f` flows from the converter into the PCC, `i_g` from the
//! PCC into the grid source.
//!
//! ```text
//! (P1)  L_f di_f/dt = e - R_f i_f - v
//! (P2)  C_g dv/dt   = i_f - i_g
//! (P3)  L_g di_g/dt = v - R_g i_g - v_s
//! ```
//!
//! Without capacitor (`c_g_f == 0`) the PCC voltage is algebraic, `i_f = i_g = i`:
//!
//! ```text
//! (P4)  (L_f + L_g) di/dt = e - v_s - (R_f + R_g) i
//! (P5)  v = (L_g e + L_f v_s)/(L_f + L_g) + (L_f R_g - L_g R_f)/(L_f + L_g) i
//! ```
//!
//! (P5) is the inductive divider including the resistances; it has a direct
//! feedthrough from `e` (see [feedthrough](#feedthrough-without-c_g)).
//! Rotated into a dq frame at `omega_g`, (P1) is the paper's `eq. (GLf)`.
//!
//! The grid source is `v_s = V_hat (cos theta, sin theta)` with
//! `V_hat = sqrt(2/3) V_LL,rms` and `theta(t) = 2 pi f t + phase`, i.e.
//! `v_s,a = V_hat cos(theta)` and phase b lagging by 120 degrees. It is carried
//! as the exact unit oscillator
//!
//! ```text
//! (P6)  du/dt = omega J u,   J = [0 -1; 1 0],   v_s = V_hat u
//! ```
//!
//! # Exact discretisation
//!
//! With the converter voltage held constant over each period (zero-order
//! hold), the network state `x = [i_f; v; i_g]` (alpha-beta pairs, see
//! [`IDX_I_F`], [`IDX_V`], [`IDX_I_G`]) and the source oscillator `u` obey
//!
//! ```text
//! (P7)  [x; u]_{k+1} = [Phi  V_hat Psi; 0  R(omega T_s)] [x; u]_k + [Gamma; 0] e_k
//!
//!       expm([A  B_e; 0  0] T_s) = [Phi  Gamma; 0  I]
//!       expm([A  B_s; 0  omega J] T_s) = [Phi  Psi; 0  R(omega T_s)]
//! ```
//!
//! which is exact for this linear network (no truncation error at any step
//! size). The matrix exponentials are computed once per parameter change
//! ([`expm`]: scaling and squaring with a degree-13 Padé approximant); the
//! rotation `R` is filled in from `cos`/`sin` so the oscillator keeps its
//! amplitude. The plant keeps `w = [x; u; e]` (state, oscillator, held
//! converter voltage), so the step is one fixed-size 12x14 matrix-vector
//! product `[x; u]_{k+1} = [Phi V_hat Psi Gamma; 0 R 0] w_k`: no allocation,
//! no branching on the network topology.
//!
//! Without capacitor the same 10-state layout is kept (one hot path for all
//! topologies): the `v` slot stays at zero and the `i_g` slot is a copy of
//! `i_f`; [`ContinuousModel`] documents this embedding.
//!
//! # Feedthrough without `C_g`
//!
//! The plant keeps the converter voltage currently held by the zero-order hold.
//! [`Plant::step`] latches its argument and advances one period, so right after
//! `step(e_k)` the plant sits at `t_{k+1}` still holding `e_k`, and the PCC
//! voltage (P5) returned by [`Plant::measure`] is the left limit
//! `v(t_{k+1}^-)`. To sample with the voltage of the period that *starts* at
//! the sample instant, `v(t_{k+1}^+)`, latch it first with
//! [`Plant::hold_converter_voltage`] (an engine with a one-period computation
//! delay knows it): `hold_converter_voltage(e_{k+1}); measure(); ...;
//! step(e_{k+1})`. A loop without delay cannot know `e_{k+1}` before sampling
//! (that would be an algebraic loop) and gets the left limit. With a PCC
//! capacitor the two limits coincide (`v` is a state).
//!
//! # Events
//!
//! | event                          | recomputed                          | continuity                       |
//! |--------------------------------|-------------------------------------|----------------------------------|
//! | [`Plant::set_source_amplitude`] | the `V_hat Psi` block (a scale)    | source angle                      |
//! | [`Plant::jump_source_phase`]   | nothing (rotates `u`)               | source amplitude                  |
//! | [`Plant::set_source_phases`]   | source columns (one 12x12 `expm`, for `-omega`) | source angle          |
//! | [`Plant::set_source_frequency`] | source columns (one 12x12 `expm`)    | source angle and amplitude        |
//! | [`Plant::start_frequency_ramp`] | source columns, every ramp step    | source angle and amplitude        |
//! | [`Plant::set_grid_impedance`]  | everything (two 12x12 `expm`)         | inductor currents, `v` (see there) |
//! | [`Plant::set_source_perturbation`] | one 12x12 `expm` per component    | everything (superposed)           |
//!
//! # Small-signal source perturbation
//!
//! For admittance measurements (the paper's Section V-A procedure) a small
//! perturbation can be superposed on the grid source: a sum of rotating
//! alpha-beta components ([`RotatingComponent`])
//!
//! ```text
//! (P8)  v_p,alpha + j v_p,beta = sum_k c_k exp(j omega_k (t - t_0)),   omega_k of either sign
//! ```
//!
//! each carried, like the source (P6), as an exact oscillator with its own
//! `Psi_k = Psi(omega_k)` of (P7), so the response over a period is exact
//! for the continuous sinusoid (no staircase). A dq-frame sinusoid at `f`
//! along a fixed axis of a frame rotating at `omega_1` is the pair
//! `omega_1 +- 2 pi f`. Without a perturbation (the default) the step costs
//! one extra predictable branch.
//!
//! # Example
//!
//! ```
//! use num_complex::Complex64;
//! use plant_sim::plant::{FilterParams, GridParams, Plant};
//!
//! let filter = FilterParams { l_f_h: 950e-6, r_f_ohm: 0.115 };
//! let grid = GridParams {
//!     l_g_h: 1.9e-3, r_g_ohm: 0.12, c_g_f: 170e-6,
//!     v_ll_rms_v: 100.0, f_hz: 50.0, phase_rad: 0.0,
//! };
//! let mut plant = Plant::new(filter, grid, 20e-6)?;
//! // Converter EMF 5 % above the source, 3 degrees ahead of it.
//! let e = plant.source_phasor_ab() * Complex64::from_polar(1.05, 3f64.to_radians());
//! plant.set_steady_state(e)?;
//! let m = plant.measure();
//! plant.step([0.0, 0.0, 0.0]);
//! assert!(m.i_abc_a.iter().all(|i| i.is_finite()));
//! # Ok::<(), plant_sim::plant::PlantError>(())
//! ```

use core::f64::consts::TAU;

use nalgebra::{SVector, Vector2};
use num_complex::Complex64;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

mod discrete;
pub mod network;
mod numerics;
mod params;
#[cfg(test)]
mod tests;

use discrete::{discretise_source, Discretisation, FrequencyRamp, SourceMap, SourcePerturbation};
pub use discrete::{rotating_input_response, RotatingComponent};
pub use network::{
    phasor_gains, ContinuousModel, InputMatrix, LclParams, Network, NetworkMatrix, NetworkState,
    Topology, IDX_I_F, IDX_I_FG, IDX_I_G, IDX_V, IDX_V_PCC, N_PAIRS, N_STATES, VOLTAGE_PAIRS,
};
pub use numerics::expm;
use numerics::{clarke, inverse_clarke, rotation, wrap_angle};
use params::{check_amplitude, check_finite, check_frequency};
pub use params::{FilterParams, GridParams, PlantError, PlantMeasurements, SensorModel};

/// Size of `[x; u]`, the part of the plant vector that evolves.
const N_Z: usize = N_STATES + 2;
/// Size of the plant vector `w = [x; u; e_held]`.
const N_W: usize = N_Z + 2;
/// Index of the source oscillator `u_alpha` in `w`.
const IDX_U: usize = N_STATES;
/// Index of the held converter voltage `e_alpha` in `w`, V.
const IDX_E: usize = N_Z;
/// The plant vector `w = [x; u; e_held]`.
type WVector = SVector<f64, N_W>;

/// Phase peak voltage per line-line rms voltage, `sqrt(2/3)`.
pub use gfm_firmware::PEAK_PER_LL_RMS;

/// Builds the continuous-time model (P1)-(P5) of the L filter `filter` and
/// the impedance part of `grid` (the source fields are not used). Errors
/// name the offending impedance parameter. [`Network::model`] for any
/// topology.
pub fn continuous_model(
    filter: &FilterParams,
    grid: &GridParams,
) -> Result<ContinuousModel, PlantError> {
    Ok(Network::new(*filter, Topology::L, grid)?.model())
}

/// The averaged three-phase plant, stepped once per control period `T_s`
/// with the exact discretisation (P7). See the [module docs](self) for the
/// circuit, conventions and events.
#[derive(Debug, Clone)]
pub struct Plant {
    network: Network,
    grid: GridParams,
    ts_s: f64,
    model: ContinuousModel,
    coeffs: Discretisation,
    /// `[i_f; v; i_g; v_pcc; i_fg; u; e_held]`, alpha-beta (A, V, A, V, A,
    /// unit oscillator, V):
    /// the network, the source oscillator and the converter voltage held by
    /// the zero-order hold.
    w: WVector,
    steps: u64,
    ramp: Option<FrequencyRamp>,
    sensor: SensorModel,
    rng: StdRng,
    /// Superposed source perturbation (P8); `None` in normal runs.
    perturbation: Option<Box<SourcePerturbation>>,
}

impl Plant {
    /// Builds the plant with an L filter at `t = 0` with zero currents and
    /// capacitor voltage, zero held converter voltage, the source at
    /// `grid.phase_rad`, and ideal sensors. `ts_s` is the control period, s
    /// (> 0).
    pub fn new(filter: FilterParams, grid: GridParams, ts_s: f64) -> Result<Self, PlantError> {
        Self::with_topology(filter, Topology::L, grid, ts_s)
    }

    /// [`Plant::new`] for any [`Topology`] after the converter-side filter.
    pub fn with_topology(
        filter: FilterParams,
        topology: Topology,
        grid: GridParams,
        ts_s: f64,
    ) -> Result<Self, PlantError> {
        let network = Network::new(filter, topology, &grid)?;
        grid.validate()?;
        if check_finite("ts_s", ts_s)? <= 0.0 {
            return Err(PlantError::NonPositiveSamplePeriod { ts_s });
        }
        let model = network.model();
        let coeffs = Discretisation::new(
            &model,
            TAU * grid.f_hz,
            ts_s,
            SourceMap::Balanced {
                v_peak_v: PEAK_PER_LL_RMS * grid.v_ll_rms_v,
            },
        )?;
        let mut w = WVector::zeros();
        let (s, c) = grid.phase_rad.sin_cos();
        w[IDX_U] = c;
        w[IDX_U + 1] = s;
        let sensor = SensorModel::default();
        Ok(Self {
            network,
            grid: GridParams {
                phase_rad: wrap_angle(grid.phase_rad),
                ..grid
            },
            ts_s,
            model,
            coeffs,
            w,
            steps: 0,
            ramp: None,
            sensor,
            rng: StdRng::seed_from_u64(sensor.seed),
            perturbation: None,
        })
    }

    /// Sets the network state to the sinusoidal steady state reached when the
    /// converter applies the continuous balanced voltage
    ///
    /// ```text
    /// e_alpha(t) + j e_beta(t) = e_phasor_ab * exp(j omega t)
    /// ```
    ///
    /// with `t` = [`Plant::time_s`] (absolute plant time) and `omega` the
    /// current source frequency: `|e_phasor_ab|` is the phase peak voltage, V.
    /// The source in the same convention is [`Plant::source_phasor_ab`], so
    /// `source_phasor_ab() * k` is an EMF `k` relative to the grid. The held
    /// converter voltage becomes `e(t)`. Phasor analysis of (P1)-(P5), see
    /// `phasor_gains`.
    ///
    /// A zero-order-held staircase of this sinusoid is not the sinusoid (it
    /// lags by `T_s/2`, is scaled by `sinc(omega T_s/2)` and carries images at
    /// `omega + m 2 pi/T_s`), so stepping from here with sampled `e` drifts
    /// slightly to the discrete periodic steady state (see the tests).
    ///
    /// Errors with [`PlantError::NoSteadyState`] if an undamped resonance sits at
    /// the source frequency; the state is then unchanged.
    pub fn set_steady_state(&mut self, e_phasor_ab: Complex64) -> Result<(), PlantError> {
        let omega = TAU * self.grid.f_hz;
        let gains = phasor_gains(&self.model, omega).ok_or(PlantError::NoSteadyState {
            f_hz: self.grid.f_hz,
        })?;
        let e_now = e_phasor_ab * Complex64::from_polar(1.0, omega * self.time_s());
        let e_ab = Vector2::new(e_now.re, e_now.im);
        let v_s = self.source_ab_v();
        for r in 0..N_STATES {
            let (ge, gs) = (gains[(r, 0)], gains[(r, 1)]);
            self.w[r] = ge.re * e_ab[0] + ge.im * e_ab[1] + gs.re * v_s[0] + gs.im * v_s[1];
        }
        if let SourceMap::Unbalanced { pos, neg } = self.coeffs.source {
            // Each sequence through the gains at its own frequency, +-omega.
            let gains_neg = phasor_gains(&self.model, -omega).ok_or(PlantError::NoSteadyState {
                f_hz: self.grid.f_hz,
            })?;
            let u = self.w.fixed_rows::<2>(IDX_U).into_owned();
            let (v_pos, v_neg) = (pos * u, neg * u);
            for r in 0..N_STATES {
                let (ge, gp, gn) = (gains[(r, 0)], gains[(r, 1)], gains_neg[(r, 1)]);
                self.w[r] = ge.re * e_ab[0]
                    + ge.im * e_ab[1]
                    + gp.re * v_pos[0]
                    + gp.im * v_pos[1]
                    + gn.re * v_neg[0]
                    + gn.im * v_neg[1];
            }
        }
        self.w.fixed_rows_mut::<2>(IDX_E).copy_from(&e_ab);
        Ok(())
    }

    /// Measurements at the current sample instant through the sensor model
    /// (advances the noise generator when noise is configured). Without
    /// capacitor the PCC voltage uses the held converter voltage, see
    /// [feedthrough](self#feedthrough-without-c_g).
    pub fn measure(&mut self) -> PlantMeasurements {
        let truth = self.true_state();
        if self.sensor.is_ideal() {
            return truth;
        }
        let s = self.sensor;
        let mut m = truth;
        for p in 0..3 {
            m.i_abc_a[p] = s.gain_i[p] * truth.i_abc_a[p] + s.offset_i_a[p];
            m.v_abc_v[p] = s.gain_v[p] * truth.v_abc_v[p] + s.offset_v_v[p];
        }
        if s.noise_i_a > 0.0 {
            for i in &mut m.i_abc_a {
                *i += s.noise_i_a * self.rng.sample::<f64, _>(StandardNormal);
            }
        }
        if s.noise_v_v > 0.0 {
            for v in &mut m.v_abc_v {
                *v += s.noise_v_v * self.rng.sample::<f64, _>(StandardNormal);
            }
        }
        m
    }

    /// True values at the current sample instant, `y = C x + D_e e_held + D_s v_s`.
    pub fn true_state(&self) -> PlantMeasurements {
        let v_s = self.source_ab_v() + self.source_perturbation_ab_v();
        let x = self.w.fixed_rows::<N_STATES>(0);
        let e = self.w.fixed_rows::<2>(IDX_E);
        let y = self.model.c * x + self.model.d_e * e + self.model.d_s * v_s;
        let pair = |i: usize| inverse_clarke(Vector2::new(y[i], y[i + 1]));
        PlantMeasurements {
            i_abc_a: pair(IDX_I_F),
            v_abc_v: pair(IDX_V),
            i_g_abc_a: pair(IDX_I_G),
            v_g_abc_v: inverse_clarke(v_s),
            v_pcc_abc_v: pair(IDX_V_PCC),
        }
    }

    /// Advances one control period with the converter phase voltages
    /// `e_abc_v` (V) held constant (zero-order hold; the zero sequence is
    /// ignored: three-wire). Exact, (P7). The caller decides the delay between
    /// computing and applying `e`. Non-finite `e` propagates into the state.
    #[inline]
    pub fn step(&mut self, e_abc_v: [f64; 3]) {
        if self.ramp.is_some() {
            self.ramp_retune_for_step();
        }
        self.w
            .fixed_rows_mut::<2>(IDX_E)
            .copy_from(&clarke(e_abc_v));
        let z = self.coeffs.m * self.w;
        self.w.fixed_rows_mut::<N_Z>(0).copy_from(&z);
        if self.perturbation.is_some() {
            self.perturbation_step();
        }
        self.steps += 1;
        if self.ramp.is_some() {
            self.ramp_finish_step();
        }
    }

    /// Latches `e_abc_v` (V) into the zero-order hold for the period starting
    /// now, without advancing time; only the PCC voltage without capacitor
    /// depends on it (see [feedthrough](self#feedthrough-without-c_g)).
    pub fn hold_converter_voltage(&mut self, e_abc_v: [f64; 3]) {
        self.w
            .fixed_rows_mut::<2>(IDX_E)
            .copy_from(&clarke(e_abc_v));
    }

    /// Time of the current sample instant, `k T_s`, s.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.ts_s
    }

    /// Control period `T_s`, s.
    pub fn ts_s(&self) -> f64 {
        self.ts_s
    }

    /// Angle `theta` of the grid source now (`v_s,a = V_hat cos theta`), in (-pi, pi].
    pub fn source_angle_rad(&self) -> f64 {
        self.w[IDX_U + 1].atan2(self.w[IDX_U])
    }

    /// The source as a phasor in the convention of [`Plant::set_steady_state`]:
    /// `v_s,alpha + j v_s,beta = source_phasor_ab() * exp(j omega t)`, V peak.
    ///
    /// With an unbalanced source ([`Plant::set_source_phases`]) this is its
    /// positive sequence.
    pub fn source_phasor_ab(&self) -> Complex64 {
        let angle = self.source_angle_rad() - TAU * self.grid.f_hz * self.time_s();
        match self.coeffs.source {
            SourceMap::Balanced { .. } => {
                Complex64::from_polar(PEAK_PER_LL_RMS * self.grid.v_ll_rms_v, angle)
            }
            unbalanced => unbalanced.positive_sequence() * Complex64::from_polar(1.0, angle),
        }
    }

    /// Sets the source amplitude, line-line rms, V (>= 0), keeping its angle.
    /// Rescales the source columns only. The source is balanced afterwards
    /// (this ends an unbalance set by [`Plant::set_source_phases`]).
    pub fn set_source_amplitude(&mut self, v_ll_rms_v: f64) -> Result<(), PlantError> {
        check_amplitude(v_ll_rms_v)?;
        self.grid.v_ll_rms_v = v_ll_rms_v;
        self.coeffs.set_amplitude(PEAK_PER_LL_RMS * v_ll_rms_v);
        self.renormalise_oscillator();
        Ok(())
    }

    /// Sets the source phase voltages one by one (an asymmetrical fault):
    /// `v_x(t) = v_peak_abc_v[x] cos(theta(t) + angle_abc_rad[x])` for
    /// `x = a, b, c`, peak V (>= 0) and rad, `theta` the source angle
    /// ([`Plant::source_angle_rad`], which runs on unchanged). Balanced is
    /// `[V, V, V]` at `[0, -2 pi/3, 2 pi/3]`; a bolted phase-a-to-ground
    /// fault `[0, V, V]`; a bolted b-c fault `[V, V/2, V/2]` at `[0, pi, pi]`.
    /// The network is three-wire, so the zero sequence of these voltages
    /// does not act (the measured source voltages are without it).
    ///
    /// Phase jumps, frequency steps and ramps act on all three phases
    /// alike; [`Plant::set_source_amplitude`] makes the source balanced
    /// again. While unbalanced, `grid().v_ll_rms_v` is the amplitude of the
    /// positive sequence (line-line rms) and the step needs the source's
    /// response at `-omega` too (one more 12x12 matrix exponential here, and
    /// per ramp step).
    pub fn set_source_phases(
        &mut self,
        v_peak_abc_v: [f64; 3],
        angle_abc_rad: [f64; 3],
    ) -> Result<(), PlantError> {
        for v in v_peak_abc_v {
            check_amplitude(v)?;
        }
        for a in angle_abc_rad {
            check_finite("angle_abc_rad", a)?;
        }
        let source = SourceMap::from_phases(v_peak_abc_v, angle_abc_rad);
        let omega = TAU * self.grid.f_hz;
        let psi_neg = discretise_source(&self.model, -omega, self.ts_s)?;
        self.coeffs.source = source;
        self.coeffs
            .set_source(self.coeffs.psi_s, psi_neg, omega * self.ts_s);
        self.grid.v_ll_rms_v = source.positive_sequence().norm() / PEAK_PER_LL_RMS;
        self.renormalise_oscillator();
        Ok(())
    }

    /// Whether the source is balanced (no [`Plant::set_source_phases`] in
    /// force).
    pub fn source_is_balanced(&self) -> bool {
        self.coeffs.source.is_balanced()
    }

    /// Advances the source angle by `delta_rad` (a phase jump), keeping its
    /// amplitude and frequency. Recomputes nothing.
    pub fn jump_source_phase(&mut self, delta_rad: f64) -> Result<(), PlantError> {
        check_finite("delta_rad", delta_rad)?;
        let u = rotation(delta_rad) * self.w.fixed_rows::<2>(IDX_U);
        self.w.fixed_rows_mut::<2>(IDX_U).copy_from(&u);
        self.renormalise_oscillator();
        self.grid.phase_rad = wrap_angle(self.grid.phase_rad + delta_rad);
        Ok(())
    }

    /// Sets the source frequency, Hz (> 0), continuing from the present angle
    /// (phase continuous). Cancels a running frequency ramp. Recomputes the
    /// source columns (one 12x12 matrix exponential).
    pub fn set_source_frequency(&mut self, f_hz: f64) -> Result<(), PlantError> {
        check_frequency("f_hz", f_hz)?;
        self.retune_source(f_hz)?;
        self.ramp = None;
        self.grid.f_hz = f_hz;
        self.update_phase_rad();
        Ok(())
    }

    /// Ramps the source frequency linearly at `rocof_hz_s` (Hz/s) for
    /// `duration_s` (s, >= 0; rounded to whole control periods), starting from
    /// the present frequency, phase continuous. Replaces a running ramp.
    ///
    /// Each ramp step uses the frequency at its midpoint, so the source angle
    /// at every sample instant is exact, `theta_k = theta_0 + omega_0 t +
    /// pi rocof t^2`; within a step the angle error is at most
    /// `pi rocof T_s^2 / 4` (e.g. 5e-8 rad at 1 Hz/s and 250 us). The source
    /// columns are recomputed (one 12x12 matrix exponential, some microseconds)
    /// on every ramp step and once more at its end.
    pub fn start_frequency_ramp(
        &mut self,
        rocof_hz_s: f64,
        duration_s: f64,
    ) -> Result<(), PlantError> {
        check_finite("rocof_hz_s", rocof_hz_s)?;
        if check_finite("duration_s", duration_s)? < 0.0 {
            return Err(PlantError::NegativeDuration { duration_s });
        }
        let n_steps = (duration_s / self.ts_s).round() as u64;
        let f_end_hz = self.grid.f_hz + rocof_hz_s * n_steps as f64 * self.ts_s;
        check_frequency("frequency at the end of the ramp", f_end_hz)?;
        self.ramp = (n_steps > 0 && rocof_hz_s != 0.0).then_some(FrequencyRamp {
            f_start_hz: self.grid.f_hz,
            rocof_hz_s,
            n_steps,
            k: 0,
        });
        Ok(())
    }

    /// Changes the grid impedance (`l_g_h > 0` H, `r_g_ohm >= 0` ohm,
    /// `c_g_f >= 0` F, 0 = no capacitor) and
    /// recomputes the discretisation. What stays continuous:
    /// [`Network::carry_state`].
    pub fn set_grid_impedance(
        &mut self,
        l_g_h: f64,
        r_g_ohm: f64,
        c_g_f: f64,
    ) -> Result<(), PlantError> {
        let network = Network::with_impedance(
            self.network.filter,
            self.network.topology,
            l_g_h,
            r_g_ohm,
            c_g_f,
        )?;
        let model = network.model();
        let coeffs =
            Discretisation::new(&model, TAU * self.grid.f_hz, self.ts_s, self.coeffs.source)?;
        let v_pcc = clarke(self.true_state().v_pcc_abc_v);
        let mut x = self.network_state();
        self.network
            .carry_state(&network, &mut x, [v_pcc[0], v_pcc[1]]);
        self.set_network_state(&x);
        let perturbation = match &self.perturbation {
            Some(p) => Some(Box::new(p.rediscretise(&model, self.ts_s)?)),
            None => None,
        };
        self.network = network;
        self.model = model;
        self.coeffs = coeffs;
        self.perturbation = perturbation;
        self.grid.l_g_h = l_g_h;
        self.grid.r_g_ohm = r_g_ohm;
        self.grid.c_g_f = c_g_f;
        Ok(())
    }

    /// Replaces the sensor model and reseeds its noise generator with `s.seed`.
    pub fn set_sensor_model(&mut self, s: SensorModel) -> Result<(), PlantError> {
        s.validate()?;
        self.sensor = s;
        self.rng = StdRng::seed_from_u64(s.seed);
        Ok(())
    }

    /// Grid parameters now (events update them).
    pub fn grid(&self) -> &GridParams {
        &self.grid
    }

    /// Converter-side filter parameters.
    pub fn filter(&self) -> &FilterParams {
        &self.network.filter
    }

    /// The network simulated now (filter, topology, grid impedance).
    pub fn network(&self) -> &Network {
        &self.network
    }

    /// The continuous-time model currently simulated.
    pub fn model(&self) -> &ContinuousModel {
        &self.model
    }

    /// Sensor model in use.
    pub fn sensor_model(&self) -> &SensorModel {
        &self.sensor
    }

    /// The network state `x = [i_f; v; i_g; v_pcc; i_fg]` now (alpha-beta
    /// pairs, A, V, A, V, A; see [`IDX_I_F`] and the other indices).
    pub fn network_state(&self) -> NetworkState {
        self.w.fixed_rows::<N_STATES>(0).into_owned()
    }

    /// Overwrites the network state (for analysis tools, e.g. a numerical
    /// linearisation; the caller keeps it consistent: without capacitor the
    /// `v` slot is unused and the `i_g` slot should equal `i_f`).
    /// Non-finite values propagate.
    pub fn set_network_state(&mut self, x: &NetworkState) {
        self.w.fixed_rows_mut::<N_STATES>(0).copy_from(x);
    }

    /// The converter voltage held by the zero-order hold now, alpha-beta, V.
    pub fn held_converter_voltage_ab(&self) -> Vector2<f64> {
        self.w.fixed_rows::<2>(IDX_E).into_owned()
    }

    /// Superposes the perturbation (P8) on the grid source from now on,
    /// replacing any previous one; an empty slice removes it. Each component
    /// costs one 12x12 matrix exponential here and one 10x2 product per step.
    /// The phasors are the components' values now (`t_0` = [`Plant::time_s`]).
    pub fn set_source_perturbation(
        &mut self,
        components: &[RotatingComponent],
    ) -> Result<(), PlantError> {
        if components.is_empty() {
            self.perturbation = None;
            return Ok(());
        }
        for c in components {
            check_finite("omega_rad_s", c.omega_rad_s)?;
            check_finite("phasor_ab_v.re", c.phasor_ab_v.re)?;
            check_finite("phasor_ab_v.im", c.phasor_ab_v.im)?;
        }
        let p = SourcePerturbation::new(&self.model, self.ts_s, components)?;
        self.perturbation = Some(Box::new(p));
        Ok(())
    }

    /// Removes the source perturbation.
    pub fn clear_source_perturbation(&mut self) {
        self.perturbation = None;
    }

    /// Whether a source perturbation is active.
    pub fn has_source_perturbation(&self) -> bool {
        self.perturbation.is_some()
    }

    /// The source perturbation's value now, alpha-beta, V (zero without one).
    pub fn source_perturbation_ab_v(&self) -> Vector2<f64> {
        match &self.perturbation {
            Some(p) => p.value(),
            None => Vector2::zeros(),
        }
    }

    /// Adds the perturbation's exact response over the period just stepped
    /// and advances its oscillators.
    fn perturbation_step(&mut self) {
        if let Some(p) = self.perturbation.as_deref_mut() {
            let dx = p.advance();
            let mut x = self.w.fixed_rows_mut::<N_STATES>(0);
            x += dx;
        }
    }

    /// Source voltage now, V, alpha-beta.
    fn source_ab_v(&self) -> Vector2<f64> {
        match self.coeffs.source {
            SourceMap::Balanced { .. } => {
                self.w.fixed_rows::<2>(IDX_U) * (PEAK_PER_LL_RMS * self.grid.v_ll_rms_v)
            }
            unbalanced => unbalanced.matrix() * self.w.fixed_rows::<2>(IDX_U),
        }
    }

    /// Recomputes the source columns for `f_hz` (one matrix exponential).
    fn retune_source(&mut self, f_hz: f64) -> Result<(), PlantError> {
        let omega = TAU * f_hz;
        let psi_s = discretise_source(&self.model, omega, self.ts_s)?;
        let psi_neg = if self.coeffs.source.is_balanced() {
            self.coeffs.psi_neg
        } else {
            discretise_source(&self.model, -omega, self.ts_s)?
        };
        self.coeffs.set_source(psi_s, psi_neg, omega * self.ts_s);
        Ok(())
    }

    /// Resets the oscillator to unit length (removes rounding drift).
    fn renormalise_oscillator(&mut self) {
        let angle = self.source_angle_rad();
        let (s, c) = angle.sin_cos();
        self.w[IDX_U] = c;
        self.w[IDX_U + 1] = s;
    }

    /// `phase_rad` such that `theta(t) = 2 pi f t + phase_rad` from now on.
    fn update_phase_rad(&mut self) {
        self.grid.phase_rad =
            wrap_angle(self.source_angle_rad() - TAU * self.grid.f_hz * self.time_s());
    }

    /// Before a ramp step: source columns at the step's midpoint frequency.
    #[cold]
    fn ramp_retune_for_step(&mut self) {
        if let Some(r) = self.ramp {
            let f_mid_hz = r.f_start_hz + r.rocof_hz_s * (r.k as f64 + 0.5) * self.ts_s;
            // Validated parameters cannot fail here; on failure the previous
            // columns (one step's frequency increment off) are kept.
            let _ = self.retune_source(f_mid_hz);
        }
    }

    /// After a ramp step: update the frequency, end the ramp when done.
    #[cold]
    fn ramp_finish_step(&mut self) {
        if let Some(mut r) = self.ramp {
            r.k += 1;
            self.grid.f_hz = r.f_start_hz + r.rocof_hz_s * r.k as f64 * self.ts_s;
            if r.k >= r.n_steps {
                self.ramp = None;
                let _ = self.retune_source(self.grid.f_hz);
                self.renormalise_oscillator();
                self.update_phase_rad();
            } else {
                self.ramp = Some(r);
            }
        }
    }
}
