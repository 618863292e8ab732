//! The closed loop: the firmware's own [`Controller::tick`] (in `f32`, as
//! on the MCU, or `f64`) against the averaged [`Plant`], one control period
//! at a time, with the scenario's events applied between ticks.
//!
//! # Timing (one control period `T_s`)
//!
//! ```text
//!   t_k: apply events due at t_k  ->  sample i(t_k), v(t_k)  ->  tick()  ->  duties d_k
//!   computation_delay_periods = 1:  e_k = (d_k - 0.5) V_dc is applied over [t_{k+1}, t_{k+2})
//!   computation_delay_periods = 0:  e_k is applied over [t_k, t_{k+1})
//! ```
//!
//! With the one-period computation delay the zero-order hold of the PWM adds
//! `T_s/2`, so `tau_d = 1.5 T_s` (the paper's 375 us at 4 kHz, 30 us at
//! 50 kHz); without, `tau_d = T_s/2`. The converter voltage is the averaged
//! leg voltage of an ideal dc source, `e_x = (d_x - 0.5) V_dc` for each phase
//! `x`; its zero sequence (the controller's min-max injection) does not
//! reach the three-wire network. Duties are clamped to `\[0, 1\]` by the
//! controller, so modulation saturation is honoured.
//!
//! # Start-up
//!
//! At `t = 0` the plant is in the sinusoidal steady state with the converter
//! voltage equal to the PCC voltage the grid would give with the converter
//! branch open, `e = v_s / (1 + Z_g Y_c)` (`Z_g = R_g + j omega L_g`,
//! `Y_c = j omega C_g`; `e = v_s` without `C_g`), so the converter current
//! is zero. The controller is synchronised to that voltage (`set_angle` to
//! its angle), enabled at `t = 0` with `P_r = Q_r = 0`, and the references
//! ramp linearly to the operating point over `operating_point.ramp_s`. The
//! back-EMF starts at `E_0`, so a PCC voltage away from 1 pu (the capacitor
//! of the Table I grid lifts it by about 10 %) gives a short reactive
//! transient that the Q loop removes. Analysis starts at
//! `analysis.settle_s` (see [`summary`]).
//!
//! # Blocked converter
//!
//! When the controller reports `gates_enabled = false` (a latched fault),
//! the converter is blocked. The plant has no open-branch mode, so the
//! engine approximates one: it applies, at once (no computation delay: the
//! gate block is hardware), the held converter voltage that brings the
//! converter current to exactly zero at the end of the period (a deadbeat
//! step computed on copies of the linear plant). The current is then zero
//! at every sample instant, with a small excursion within each period.
//! Freewheeling-diode conduction (an uncontrolled rectifier when the line
//! voltage exceeds `V_dc`) is not modelled.
//!
//! # An external controller in the loop
//!
//! [`Engine::step_with`] runs a period as [`Engine::step`] does (events,
//! ramp, the engine's own controller, telemetry, [`Sample`]s), then hands
//! the measurements and the engine controller's output to a closure whose
//! returned output drives the plant instead: the processor-in-the-loop test
//! (`hil-tests`, `docs/pil.md`) answers with the output of the same
//! firmware on an emulated Cortex-M4F. The closure also gets the
//! [`Command`]s the engine gave its own controller since the previous tick
//! (at start-up, the synchronisation and `enable`; then the reference ramp
//! and the events' `set_feedforward` and `set_power_references`), to give
//! them to the external controller, in order, before its tick.

pub mod overview;
mod probe;
pub mod summary;
pub mod trace;

use crate::plant::{Plant, PlantError, PlantMeasurements};
use crate::scenario::{ticks_until, Action, Channel, Scenario};
use gfm_firmware::{
    clarke, inv_clarke, park, Complex, Controller, Fault, Feedforward, Measurements, Output,
    ParamError, Params, Real, Status,
};
use std::f64::consts::TAU;
use std::fmt;

/// Why a run could not start or go on.
#[derive(Clone, Debug, PartialEq)]
pub enum EngineError {
    /// The controller refused its parameters or an event.
    Controller {
        /// Time \[s\].
        t_s: f64,
        /// The firmware's error.
        error: ParamError,
    },
    /// The plant refused its parameters or an event.
    Plant {
        /// Time \[s\].
        t_s: f64,
        /// The plant's error.
        error: PlantError,
    },
}

impl fmt::Display for EngineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EngineError::Controller { t_s, error } => {
                write!(f, "controller at t = {t_s} s: {error}")
            }
            EngineError::Plant { t_s, error } => write!(f, "plant at t = {t_s} s: {error}"),
        }
    }
}

impl std::error::Error for EngineError {}

/// The controller's status as a small code (for traces and CSV).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StatusCode {
    /// Not enabled.
    #[default]
    Disabled,
    /// Normal operation.
    Running,
    /// `|i_r|` limited.
    LimitingCurrent,
    /// `|e_r|` limited to the modulator's range.
    LimitingVoltage,
    /// Both limited.
    LimitingBoth,
    /// The firmware's PLL is synchronising before enable (gates blocked).
    Synchronising,
    /// Tripped, waiting for the automatic restart (gates blocked).
    Waiting(Fault),
    /// The tripping tick, or a latched fault (gates blocked).
    Fault(Fault),
}

impl StatusCode {
    /// From the firmware's [`Status`].
    pub fn from_status(s: Status) -> Self {
        match s {
            Status::Disabled => StatusCode::Disabled,
            Status::Running => StatusCode::Running,
            Status::Limiting {
                current: true,
                voltage: true,
            } => StatusCode::LimitingBoth,
            Status::Limiting { current: true, .. } => StatusCode::LimitingCurrent,
            Status::Limiting { .. } => StatusCode::LimitingVoltage,
            Status::Synchronising => StatusCode::Synchronising,
            Status::Waiting(f) => StatusCode::Waiting(f),
            Status::Fault(f) => StatusCode::Fault(f),
        }
    }

    /// A short lower-case name (`running`, `limiting_current`,
    /// `fault_overcurrent`, ...).
    pub fn name(self) -> &'static str {
        match self {
            StatusCode::Disabled => "disabled",
            StatusCode::Running => "running",
            StatusCode::LimitingCurrent => "limiting_current",
            StatusCode::LimitingVoltage => "limiting_voltage",
            StatusCode::LimitingBoth => "limiting_current_voltage",
            StatusCode::Fault(Fault::NonFiniteMeasurement) => "fault_non_finite",
            StatusCode::Fault(Fault::Overcurrent) => "fault_overcurrent",
            StatusCode::Fault(Fault::VoltageOutOfRange) => "fault_voltage",
            StatusCode::Fault(Fault::DcLinkOutOfRange) => "fault_dc_link",
            StatusCode::Fault(Fault::NonFiniteState) => "fault_non_finite_state",
            StatusCode::Synchronising => "synchronising",
            StatusCode::Waiting(Fault::NonFiniteMeasurement) => "waiting_non_finite",
            StatusCode::Waiting(Fault::Overcurrent) => "waiting_overcurrent",
            StatusCode::Waiting(Fault::VoltageOutOfRange) => "waiting_voltage",
            StatusCode::Waiting(Fault::DcLinkOutOfRange) => "waiting_dc_link",
            StatusCode::Waiting(Fault::NonFiniteState) => "waiting_non_finite_state",
        }
    }

    /// Whether the controller limited its current or voltage reference.
    pub fn is_limiting(self) -> bool {
        matches!(
            self,
            StatusCode::LimitingCurrent | StatusCode::LimitingVoltage | StatusCode::LimitingBoth
        )
    }

    /// Whether the controller computed this tick (running or limiting).
    pub fn is_active(self) -> bool {
        matches!(
            self,
            StatusCode::Running
                | StatusCode::LimitingCurrent
                | StatusCode::LimitingVoltage
                | StatusCode::LimitingBoth
        )
    }
}

/// Everything logged about one control period, at its sample instant
/// `t_k`. dq quantities are in the controller's frame (the angle it used
/// this tick; after a trip, that angle continued at the last frequency),
/// amplitude-invariant, per unit of the converter's peak phase bases.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// `t_k` \[s\].
    pub t_s: f64,
    /// Measured converter current `i_d + j i_q` \[pu\].
    pub i_dq_pu: [f64; 2],
    /// Measured PCC voltage `v_d + j v_q` \[pu\].
    pub v_dq_pu: [f64; 2],
    /// Current reference after limiting \[pu\].
    pub i_ref_dq_pu: [f64; 2],
    /// Converter-voltage reference `e_r` \[pu\].
    pub e_ref_dq_pu: [f64; 2],
    /// Measured phase currents \[A\].
    pub i_abc_a: [f64; 3],
    /// Measured PCC phase voltages \[V\].
    pub v_abc_v: [f64; 3],
    /// Active power `v_d i_d + v_q i_q` \[pu\].
    pub p_pu: f64,
    /// Reactive power `v_q i_d - v_d i_q` \[pu\].
    pub q_pu: f64,
    /// `P_r` in force \[pu\].
    pub p_r_pu: f64,
    /// `Q_r` in force \[pu\].
    pub q_r_pu: f64,
    /// Controller angle \[rad\].
    pub theta_rad: f64,
    /// Controller frequency \[Hz\].
    pub f_hz: f64,
    /// Back-EMF `E` \[pu\].
    pub e_pu: f64,
    /// Feedforward cut-off in force \[Hz\] (0 off, inf unfiltered).
    pub f_ff_hz: f64,
    /// Controller status.
    pub status: StatusCode,
    /// Pole slips counted so far ([`Engine::pole_slips`]).
    pub pole_slips: u64,
}

/// A call the engine made on its controller, with the arguments it passed:
/// what an external controller in lock step must be told too
/// ([`Engine::step_with`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command<T> {
    /// `Controller::set_angle` \[rad\].
    SetAngle(T),
    /// `Controller::set_power_references` \[pu\] (made whether or not the
    /// controller accepted them).
    PowerReferences {
        /// `P_r` \[pu\].
        p_r_pu: T,
        /// `Q_r` \[pu\].
        q_r_pu: T,
    },
    /// `Controller::set_feedforward`.
    Feedforward(Feedforward<T>),
    /// `Controller::enable`.
    Enable,
    /// `Controller::reset`.
    Reset,
}

/// The closed loop of one scenario, generic over the controller's scalar.
#[derive(Clone, Debug)]
pub struct Engine<T: Real> {
    controller: Controller<T>,
    /// Calls on `controller` since its last tick, in order.
    commands: Vec<Command<T>>,
    plant: Plant,
    ts_s: f64,
    v_dc_v: f64,
    v_dc: T,
    i_base_a: f64,
    v_base_v: f64,
    delayed: bool,
    /// Converter voltage computed last tick, applied over the coming period.
    e_next_abc_v: [f64; 3],
    k: u64,
    n_ticks: u64,
    /// `(tick, actions)` sorted by tick.
    events: Vec<(u64, Vec<Action>)>,
    next_event: usize,
    next_event_tick: u64,
    ramp_ticks: u64,
    target_pq_pu: (f64, f64),
    refs_pq_pu: (f64, f64),
    f_ff_hz: f64,
    last_m: PlantMeasurements,
    last_out: Output<T>,
    frame_theta_rad: f64,
    frame_omega_rad_s: f64,
    slips: PoleSlips,
    /// The channel the coming sample reads as NaN ([`Action::SensorNan`]).
    sensor_nan: Option<Channel>,
}

/// Counts pole slips as a running accumulator (nothing kept per period):
/// the angle `delta` from the grid source to the controller's frame,
/// unwrapped from one period to the next, and how many times it has passed
/// through an odd multiple of 180 deg.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoleSlips {
    /// `delta` unwrapped \[rad\].
    unwrapped_rad: f64,
    /// Passes through +-180 deg so far.
    count: u64,
}

impl PoleSlips {
    /// Starts at the angle `delta_rad` (wrapped).
    pub fn new(delta_rad: f64) -> Self {
        Self {
            unwrapped_rad: gfm_firmware::wrap_angle(delta_rad),
            count: 0,
        }
    }

    /// Takes the next period's `delta_rad` (wrapped; it must move by less
    /// than 180 deg per period, which any phase jump short of 180 deg does).
    pub fn update(&mut self, delta_rad: f64) {
        let before = self.unwrapped_rad;
        self.unwrapped_rad += gfm_firmware::wrap_angle(delta_rad - before);
        let turn = |x: f64| ((x + core::f64::consts::PI) / TAU).floor();
        self.count += (turn(self.unwrapped_rad) - turn(before)).abs() as u64;
    }

    /// Passes through +-180 deg so far.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The angle from the source to the frame now, unwrapped \[rad\].
    pub fn unwrapped_rad(&self) -> f64 {
        self.unwrapped_rad
    }
}

impl<T: Real> Engine<T> {
    /// Builds the plant and the controller of `scenario` at the start-up
    /// state described in the [module docs](self).
    pub fn new(scenario: &Scenario) -> Result<Self, EngineError> {
        let plant_err = |error| EngineError::Plant { t_s: 0.0, error };
        let ctrl_err = |error| EngineError::Controller { t_s: 0.0, error };
        let design = &scenario.design;
        let ts_s = design.ts_s;
        let mut plant =
            Plant::with_topology(scenario.filter(), scenario.topology, scenario.grid, ts_s)
                .map_err(plant_err)?;
        plant
            .set_sensor_model(scenario.sensors)
            .map_err(plant_err)?;

        // Converter voltage = open-circuit voltage: zero converter current.
        let omega = TAU * scenario.grid.f_hz;
        let e0 =
            scenario
                .topology
                .open_circuit_voltage(&scenario.grid, plant.source_phasor_ab(), omega);
        plant.set_steady_state(e0).map_err(plant_err)?;
        let e_next_abc_v = inv_clarke(e0);

        let mut controller =
            Controller::<T>::new(&Params::from_f64(&scenario.converter)).map_err(ctrl_err)?;
        let mut commands = vec![Command::SetAngle(T::lit(e0.arg()))];
        controller.set_angle(T::lit(e0.arg()));
        let ramp_ticks = ticks_until(scenario.operating_point.ramp_s, ts_s);
        let op = scenario.operating_point;
        let refs = if ramp_ticks == 0 {
            (op.p_r_pu, op.q_r_pu)
        } else {
            (0.0, 0.0)
        };
        commands.push(Command::PowerReferences {
            p_r_pu: T::lit(refs.0),
            q_r_pu: T::lit(refs.1),
        });
        controller
            .set_power_references(T::lit(refs.0), T::lit(refs.1))
            .map_err(ctrl_err)?;
        commands.push(Command::Enable);
        controller.enable();

        let mut events: Vec<(u64, Vec<Action>)> = Vec::new();
        for ev in &scenario.events {
            let k = ticks_until(ev.t_s, ts_s);
            match events.last_mut() {
                Some((last, actions)) if *last == k => actions.extend(ev.actions.iter().copied()),
                _ => events.push((k, ev.actions.clone())),
            }
        }
        let next_event_tick = events.first().map_or(u64::MAX, |e| e.0);
        let last_m = plant.true_state();
        let slips = PoleSlips::new(e0.arg() - plant.source_angle_rad());
        Ok(Self {
            controller,
            commands,
            plant,
            ts_s,
            v_dc_v: scenario.v_dc_v,
            v_dc: T::lit(scenario.v_dc_v),
            i_base_a: design.bases.i_peak_a,
            v_base_v: design.bases.v_peak_v,
            delayed: scenario.computation_delay_periods == 1,
            e_next_abc_v,
            k: 0,
            n_ticks: scenario.ticks(),
            events,
            next_event: 0,
            next_event_tick,
            ramp_ticks,
            target_pq_pu: (op.p_r_pu, op.q_r_pu),
            refs_pq_pu: refs,
            f_ff_hz: scenario.feedforward().f_ff_hz(),
            last_m,
            last_out: Output {
                duty: [T::lit(0.5); 3],
                gates_enabled: false,
                e_ref_dq_v: Complex::new(T::zero(), T::zero()),
                status: Status::Disabled,
            },
            frame_theta_rad: e0.arg(),
            frame_omega_rad_s: omega,
            slips,
            sensor_nan: None,
        })
    }

    /// One control period (see the [module docs](self) for the order).
    #[inline]
    pub fn step(&mut self) -> Result<(), EngineError> {
        self.advance(|_| {}, |_, _, host| *host)
    }

    /// One control period with an external controller in the loop (see the
    /// [module docs](self#an-external-controller-in-the-loop)).
    ///
    /// `external(commands, measurements, host_output)` is called once, after
    /// the engine's controller has ticked on `measurements`; the plant then
    /// applies the output it returns (duties, gate state) as it would the
    /// host's. `commands` are the calls made on the engine's controller
    /// since its previous tick, in order, with the same arguments: applied
    /// to an identical controller before its tick, they make its output
    /// equal to `host_output`. The [`Sample`]'s status and `e_r` are those
    /// of the returned output; its dq frame and telemetry (`i_r`, `E`,
    /// angle) stay the engine controller's.
    pub fn step_with(
        &mut self,
        external: impl FnOnce(&[Command<T>], &Measurements<T>, &Output<T>) -> Output<T>,
    ) -> Result<(), EngineError> {
        self.advance(|_| {}, external)
    }

    #[inline(always)]
    pub(super) fn advance(
        &mut self,
        sense: impl FnOnce(&mut PlantMeasurements),
        external: impl FnOnce(&[Command<T>], &Measurements<T>, &Output<T>) -> Output<T>,
    ) -> Result<(), EngineError> {
        if self.k == self.next_event_tick {
            self.apply_due_events()?;
        }
        if self.k <= self.ramp_ticks && self.ramp_ticks > 0 {
            self.update_ramp();
        }
        if self.delayed {
            // Only the PCC voltage without C_g depends on it (feedthrough).
            self.plant.hold_converter_voltage(self.e_next_abc_v);
        }
        let theta_source = self.plant.source_angle_rad();
        let mut m = self.plant.measure();
        sense(&mut m);
        let mut sampled = Measurements {
            i_abc_a: m.i_abc_a.map(T::lit),
            v_abc_v: m.v_abc_v.map(T::lit),
            v_dc_v: self.v_dc,
        };
        if let Some(channel) = self.sensor_nan.take() {
            *channel.of(&mut sampled) = T::lit(f64::NAN);
        }
        let host = self.controller.tick(&sampled);
        let out = external(&self.commands, &sampled, &host);
        self.commands.clear();
        if out.gates_enabled {
            let half = T::lit(0.5);
            let e = out.duty.map(|d| (d - half).to_f64_lossless() * self.v_dc_v);
            if self.delayed {
                let now = core::mem::replace(&mut self.e_next_abc_v, e);
                self.plant.step(now);
            } else {
                self.plant.step(e);
            }
            let tel = self.controller.telemetry();
            self.frame_theta_rad = tel.theta_rad.to_f64_lossless();
            self.frame_omega_rad_s = tel.omega_rad_s.to_f64_lossless();
        } else {
            let e = self.blocked_voltage();
            self.e_next_abc_v = e;
            self.plant.step(e);
            if self.k > 0 {
                self.frame_theta_rad += self.frame_omega_rad_s * self.ts_s;
            }
        }
        if out.gates_enabled {
            // A blocked converter has no synchronism to lose: its frame only
            // coasts until the controller synchronises again.
            self.slips.update(self.frame_theta_rad - theta_source);
        }
        self.last_m = m;
        self.last_out = out;
        self.k += 1;
        Ok(())
    }

    /// Runs up to `n` periods (stopping at the end of the scenario), calling
    /// `each` after every one.
    pub fn run_for(&mut self, n: u64, mut each: impl FnMut(&Self)) -> Result<(), EngineError> {
        let end = self.k.saturating_add(n).min(self.n_ticks);
        while self.k < end {
            self.step()?;
            each(self);
        }
        Ok(())
    }

    /// Runs to the end of the scenario.
    pub fn run(&mut self, each: impl FnMut(&Self)) -> Result<(), EngineError> {
        self.run_for(u64::MAX, each)
    }

    /// Periods done.
    pub fn ticks_done(&self) -> u64 {
        self.k
    }

    /// Periods in the scenario.
    pub fn ticks_total(&self) -> u64 {
        self.n_ticks
    }

    /// Whether the run is over.
    pub fn is_done(&self) -> bool {
        self.k >= self.n_ticks
    }

    /// Control period \[s\].
    pub fn ts_s(&self) -> f64 {
        self.ts_s
    }

    /// The controller (read-only).
    pub fn controller(&self) -> &Controller<T> {
        &self.controller
    }

    /// The plant (read-only).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// How many times the angle from the grid source to the controller's
    /// frame has passed through +-180 deg (pole slips), so far, counted
    /// while the gates are enabled (across a trip the angle is unwrapped
    /// the short way from the last enabled period).
    pub fn pole_slips(&self) -> u64 {
        self.slips.count()
    }

    /// The angle from the grid source to the controller's frame at the last
    /// sample instant, unwrapped from the start \[rad\].
    pub fn frame_to_source_rad(&self) -> f64 {
        self.slips.unwrapped_rad()
    }

    /// Status of the last tick.
    pub fn status(&self) -> StatusCode {
        StatusCode::from_status(self.last_out.status)
    }

    /// The last period as a [`Sample`] (at its sample instant).
    pub fn sample(&self) -> Sample {
        let (s, c) = self.frame_theta_rad.sin_cos();
        let m = &self.last_m;
        let (ib, vb) = (1.0 / self.i_base_a, 1.0 / self.v_base_v);
        let i = park(clarke(&m.i_abc_a), (s, c)) * ib;
        let v = park(clarke(&m.v_abc_v), (s, c)) * vb;
        let tel = self.controller.telemetry();
        let out = &self.last_out;
        let active = StatusCode::from_status(out.status).is_active();
        let f64_of = |x: T| x.to_f64_lossless();
        let (i_ref, e_ref) = if active {
            (
                [
                    f64_of(tel.i_ref_dq_a.re) * ib,
                    f64_of(tel.i_ref_dq_a.im) * ib,
                ],
                [
                    f64_of(out.e_ref_dq_v.re) * vb,
                    f64_of(out.e_ref_dq_v.im) * vb,
                ],
            )
        } else {
            ([0.0; 2], [0.0; 2])
        };
        Sample {
            t_s: (self.k.saturating_sub(1)) as f64 * self.ts_s,
            i_dq_pu: [i.re, i.im],
            v_dq_pu: [v.re, v.im],
            i_ref_dq_pu: i_ref,
            e_ref_dq_pu: e_ref,
            i_abc_a: m.i_abc_a,
            v_abc_v: m.v_abc_v,
            p_pu: v.re * i.re + v.im * i.im,
            q_pu: v.im * i.re - v.re * i.im,
            p_r_pu: self.refs_pq_pu.0,
            q_r_pu: self.refs_pq_pu.1,
            theta_rad: gfm_firmware::wrap_angle(self.frame_theta_rad),
            f_hz: self.frame_omega_rad_s / TAU,
            e_pu: if active { f64_of(tel.e_pu) } else { 0.0 },
            f_ff_hz: self.f_ff_hz,
            status: StatusCode::from_status(out.status),
            pole_slips: self.slips.count(),
        }
    }

    fn t_s(&self) -> f64 {
        self.k as f64 * self.ts_s
    }

    fn update_ramp(&mut self) {
        let x = (self.k as f64 / self.ramp_ticks as f64).min(1.0);
        self.set_refs(self.target_pq_pu.0 * x, self.target_pq_pu.1 * x);
    }

    fn set_refs(&mut self, p: f64, q: f64) {
        // Validated at load (|P_r|, |Q_r| <= 2) and scaled by at most 1.
        self.commands.push(Command::PowerReferences {
            p_r_pu: T::lit(p),
            q_r_pu: T::lit(q),
        });
        if self
            .controller
            .set_power_references(T::lit(p), T::lit(q))
            .is_ok()
        {
            self.refs_pq_pu = (p, q);
        }
    }

    #[cold]
    fn apply_due_events(&mut self) -> Result<(), EngineError> {
        let t_s = self.t_s();
        while let Some((k, actions)) = self.events.get(self.next_event) {
            if *k != self.k {
                break;
            }
            for a in actions.clone() {
                self.apply(a).map_err(|e| match e {
                    Either::Controller(error) => EngineError::Controller { t_s, error },
                    Either::Plant(error) => EngineError::Plant { t_s, error },
                })?;
            }
            self.next_event += 1;
        }
        self.next_event_tick = self.events.get(self.next_event).map_or(u64::MAX, |e| e.0);
        Ok(())
    }

    fn apply(&mut self, a: Action) -> Result<(), Either> {
        let p = &mut self.plant;
        match a {
            Action::Feedforward(ff) => {
                self.commands.push(Command::Feedforward(ff.cast::<T>()));
                self.controller
                    .set_feedforward(ff.cast::<T>())
                    .map_err(Either::Controller)?;
                self.f_ff_hz = ff.f_ff_hz();
            }
            Action::PowerReferences { p_r_pu, q_r_pu } => {
                let (p0, q0) = self.target_pq_pu;
                self.target_pq_pu = (p_r_pu.unwrap_or(p0), q_r_pu.unwrap_or(q0));
                let x = if self.k < self.ramp_ticks {
                    self.k as f64 / self.ramp_ticks as f64
                } else {
                    1.0
                };
                let (p_r_pu, q_r_pu) = (
                    T::lit(self.target_pq_pu.0 * x),
                    T::lit(self.target_pq_pu.1 * x),
                );
                self.commands
                    .push(Command::PowerReferences { p_r_pu, q_r_pu });
                self.controller
                    .set_power_references(p_r_pu, q_r_pu)
                    .map_err(Either::Controller)?;
                self.refs_pq_pu = (self.target_pq_pu.0 * x, self.target_pq_pu.1 * x);
            }
            Action::GridVoltage { v_ll_rms_v } => {
                p.set_source_amplitude(v_ll_rms_v).map_err(Either::Plant)?
            }
            Action::GridPhases {
                v_peak_v,
                angle_rad,
            } => p
                .set_source_phases(v_peak_v, angle_rad)
                .map_err(Either::Plant)?,
            Action::PhaseJump { delta_rad } => {
                p.jump_source_phase(delta_rad).map_err(Either::Plant)?
            }
            Action::GridFrequency { f_hz } => {
                p.set_source_frequency(f_hz).map_err(Either::Plant)?
            }
            Action::FrequencyRamp {
                rocof_hz_s,
                duration_s,
            } => p
                .start_frequency_ramp(rocof_hz_s, duration_s)
                .map_err(Either::Plant)?,
            Action::GridImpedance {
                l_g_h,
                r_g_ohm,
                c_g_f,
            } => p
                .set_grid_impedance(l_g_h, r_g_ohm, c_g_f)
                .map_err(Either::Plant)?,
            Action::DcLinkVoltage { v_dc_v } => {
                self.v_dc_v = v_dc_v;
                self.v_dc = T::lit(v_dc_v);
            }
            Action::SensorNan { channel } => self.sensor_nan = Some(channel),
            Action::ResetEnable => self.reset_enable().map_err(Either::Controller)?,
        }
        Ok(())
    }

    /// [`Action::ResetEnable`]: `reset`, the references in force again,
    /// `set_angle` to the PCC voltage's angle at this sample, `enable`.
    fn reset_enable(&mut self) -> Result<(), ParamError> {
        self.commands.push(Command::Reset);
        self.controller.reset();
        let (p_r_pu, q_r_pu) = (T::lit(self.refs_pq_pu.0), T::lit(self.refs_pq_pu.1));
        self.commands
            .push(Command::PowerReferences { p_r_pu, q_r_pu });
        self.controller.set_power_references(p_r_pu, q_r_pu)?;
        let theta_rad = T::lit(clarke(&self.plant.true_state().v_abc_v).arg());
        self.commands.push(Command::SetAngle(theta_rad));
        self.controller.set_angle(theta_rad);
        self.commands.push(Command::Enable);
        self.controller.enable();
        Ok(())
    }

    /// The converter voltage that opens the converter branch (see the
    /// [module docs](self#blocked-converter)): the plant is linear, so the
    /// converter current at the end of the period is affine in the held
    /// voltage, `i(e) = i_0 + G e` (alpha-beta); three trial steps of copies
    /// of the plant give `i_0` and `G`, and `e = -G^-1 i_0`. The trial
    /// voltages are one base voltage, so that the differences that give `G`
    /// are of the size of `i_0` and keep its precision.
    #[cold]
    fn blocked_voltage(&self) -> [f64; 3] {
        let end_current = |e_ab: Complex<f64>| {
            let mut p = self.plant.clone();
            p.step(inv_clarke(e_ab));
            clarke(&p.true_state().i_abc_a)
        };
        let trial_v = self.v_base_v;
        let i0 = end_current(Complex::new(0.0, 0.0));
        let g_a = (end_current(Complex::new(trial_v, 0.0)) - i0) * (1.0 / trial_v);
        let g_b = (end_current(Complex::new(0.0, trial_v)) - i0) * (1.0 / trial_v);
        // Solve [g_a g_b] (e_a, e_b)^T = -i0 by Cramer's rule.
        let det = g_a.re * g_b.im - g_b.re * g_a.im;
        if !(det.is_finite() && det.abs() > 0.0) {
            return [0.0; 3];
        }
        let e_a = (-i0.re * g_b.im + g_b.re * i0.im) / det;
        let e_b = (-g_a.re * i0.im + i0.re * g_a.im) / det;
        inv_clarke(Complex::new(e_a, e_b))
    }

    /// The feedforward in force.
    pub fn feedforward(&self) -> Feedforward<f64> {
        Feedforward::from_f_ff_hz(self.f_ff_hz)
    }
}

enum Either {
    Controller(ParamError),
    Plant(PlantError),
}

#[cfg(test)]
mod tests;
