//! The controller: every block of Fig. 1 wired into one fixed-step
//! [`Controller::tick`] at `f_s`, in the order of the block diagram.
//!
//! Per tick (inputs in SI units, sampled at the start of the period):
//!
//! 1. **Guard.** Any non-finite or absurd measurement, or a phase current
//!    above the trip level, latches a [`Fault`]; from then on every output is
//!    safe (duties 0.5, `gates_enabled = false`) until [`Controller::reset`].
//! 2. **Transforms.** Clarke, then Park with the present angle `theta`.
//! 3. **Outer loops** ([`crate::power_loops`]): `P`, `Q` -> `omega`, `E`; the
//!    angle advances for the next tick.
//! 4. **Virtual admittance** ([`crate::virtual_admittance`]):
//!    `i_r = G_va (v_r - v)`, `v_r = E + j0`, limited to `|i_r| <= i_ref_limit`;
//!    then the current the loop actually drives the filter to,
//!    `i_t = (k_pe i_r + X - v)/(k_pe + R_f)` (`X`: the PI integrator plus the
//!    feedforward, see [`crate::current_controller`]), is limited too, so
//!    that the limit bounds the current for every `f_ff` (off, filtered,
//!    unfiltered) and while the feedforward lags a sag. Over each
//!    fundamental period the largest measured phase current cuts that limit
//!    if it exceeded `i_ref_limit` while limited ([`crate::peak_limit`]), so
//!    that the phase peaks stay bounded under unbalanced faults. While
//!    limited, the outer loops synchronise to the measured PCC-voltage
//!    direction.
//! 5. **Current loop** ([`crate::current_controller`]) with decoupling and
//!    the feedforward `G_ff v` ([`crate::feedforward`]), limited to the
//!    modulator's linear range `|e_r| <= V_dc / sqrt 3`.
//! 6. **Modulation.** Inverse Park (at `theta`, or `theta + 1.5 omega T_s`
//!    with delay compensation), inverse Clarke, min-max zero-sequence
//!    injection (the space-vector-equivalent choice, which gives the
//!    `V_dc/sqrt 3` linear range), duties `0.5 + v/V_dc`, inside `[0, 1]`
//!    by step 5's limit (which keeps a margin of `2^-16` for rounding), so
//!    without a clamp.
//!
//! 7. **Output guard.** If `e_r`, the filtered `P`, `Q` or the phase-peak
//!    cut is not finite (a NaN or an infinity), the tick latches
//!    [`Fault::NonFiniteState`] and returns the safe outputs instead. The
//!    clamps of steps 4-6 keep finite values in range, but a
//!    compare-and-select clamp maps NaN to its lower bound, so it cannot be
//!    relied on to catch one: the guard does. These values suffice: with
//!    finite measurements (step 1) a non-finite value can only come from a
//!    non-finite state, and every state reaches `e_r` the same tick through
//!    arithmetic, which keeps a NaN or an infinity non-finite (the VA
//!    sections, the IMC's among them its feedforward filter in every mode,
//!    the voltage feedforward filter while it is used, the PI integrator
//!    and last error, the angle through `sin`, `cos`, `E`'s integrator
//!    through `E`), except two: the outer loops' filter, which reaches
//!    `e_r` only through the clamps of the frequency and of `E`'s
//!    integrator, so `P` and `Q` are checked before them (a clamped
//!    integrator itself cannot hold a NaN past one tick: the clamp writes
//!    its bound); and the phase-peak cut, which reaches only the compare
//!    of the current limit (a NaN there would switch the limit off). A
//!    voltage feedforward filter whose output is not used (`f_ff` off or
//!    unfiltered) may hold a NaN unseen until a retune uses it; that tick
//!    trips. So no output with the gates on is ever computed from a
//!    non-finite value.
//!
//! The run time is bounded: no data-dependent loops, no allocation, no
//! panics (no indexing that can fail, no division by a runtime value that
//! can be zero: `V_dc` is checked first).

use crate::current_controller::{limit_norm, CurrentController, CurrentControllerState};
use crate::discretise::SectionState;
use crate::discretise::Tustin;
use crate::feedforward::{Feedforward, FeedforwardFilter};
use crate::params::{check_power_references, Design, ParamError, Params};
use crate::peak_limit::{peak_of, PhasePeakLimit, PhasePeakState};
use crate::power_loops::{PowerLoopGains, PowerLoopState};
use crate::real::{max2, min2, sin_cos, wrap_angle, Real};
use crate::supervisor::{ticks, Pll, PllState, Ramp, RestartBudget, Supervisor};
use crate::transforms::{clarke, inv_clarke, inv_park, park, Abc};
use crate::virtual_admittance::{VaContinuous, VaState, VirtualAdmittance};
use num_complex::Complex;

/// One tick's measurements, SI units.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurements<T> {
    /// Converter (filter inductor) phase currents \[A\].
    pub i_abc_a: Abc<T>,
    /// PCC phase voltages \[V\].
    pub v_abc_v: Abc<T>,
    /// Dc-link voltage \[V\].
    pub v_dc_v: T,
}

/// Why the controller tripped (latched until [`Controller::reset`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// A measurement was NaN or infinite.
    NonFiniteMeasurement,
    /// A phase current exceeded the trip level.
    Overcurrent,
    /// A phase voltage exceeded the plausible range.
    VoltageOutOfRange,
    /// The dc-link voltage was outside its window.
    DcLinkOutOfRange,
    /// The output guard found a non-finite (or overflowed) output or
    /// internal state after a tick's computation: the tick's result is
    /// discarded and the gates are turned off.
    NonFiniteState,
}

/// Controller status after a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// Not enabled: outputs safe, gates off.
    Disabled,
    /// Normal operation.
    Running,
    /// Running with the current reference or the voltage reference limited.
    Limiting {
        /// `|i_r|` was limited.
        current: bool,
        /// `|e_r|` was limited to the modulator's range.
        voltage: bool,
    },
    /// The PLL is locking onto the PCC voltage before enable (after
    /// [`Controller::start`] or a restart delay): outputs safe, gates off.
    Synchronising,
    /// Tripped on a restartable fault, waiting `t_restart_s` before
    /// re-synchronising: outputs safe, gates off.
    Waiting(Fault),
    /// The tick that trips, and a latched fault: outputs safe, gates off.
    Fault(Fault),
}

/// One tick's outputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Output<T> {
    /// Duty cycles of the three legs, in `[0, 1]`.
    pub duty: Abc<T>,
    /// Whether the PWM should switch (false: gates blocked).
    pub gates_enabled: bool,
    /// The dq converter-voltage reference `e_r` \[V\] (controller frame).
    pub e_ref_dq_v: Complex<T>,
    /// Status.
    pub status: Status,
}

/// Internal signals of the last tick, for logging and plots.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Telemetry<T> {
    /// Angle used this tick \[rad\].
    pub theta_rad: T,
    /// Controller frequency \[rad/s\].
    pub omega_rad_s: T,
    /// Back-EMF `E` \[pu\].
    pub e_pu: T,
    /// Active power \[pu\].
    pub p_pu: T,
    /// Reactive power \[pu\].
    pub q_pu: T,
    /// Measured dq current \[A\].
    pub i_dq_a: Complex<T>,
    /// Measured dq PCC voltage \[V\].
    pub v_dq_v: Complex<T>,
    /// The current the current loop drives the filter to, after limiting,
    /// `i_t = (k_pe i_r + X - v)/(k_pe + R_f)` \[A\]; `|.| <= i_ref_limit`.
    pub i_ref_dq_a: Complex<T>,
    /// The virtual admittance's output `G_va (v_r - v)` after its limit \[A\].
    pub i_va_dq_a: Complex<T>,
}

/// Everything the controller remembers (`Clone`, not `Copy`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ControllerState<T> {
    /// Outer loops.
    pub power: PowerLoopState<T>,
    /// Virtual admittance.
    pub va: VaState<T>,
    /// Voltage feedforward filter.
    pub ff: SectionState<T>,
    /// Current controller.
    pub pi: CurrentControllerState<T>,
    /// Whether the last tick limited the current reference (the outer
    /// loops synchronise to the PCC voltage while it is set).
    pub current_limited: bool,
    /// The phase-peak correction of the current limit.
    pub peak: PhasePeakState<T>,
}

/// The grid-forming controller.
///
/// ```
/// use gfm_firmware::{Controller, Measurements, Params, Status, TABLE_II_5KW};
/// let mut c = Controller::<f32>::new(&Params::from_f64(&TABLE_II_5KW)).unwrap();
/// c.enable();
/// let out = c.tick(&Measurements { i_abc_a: [0.0; 3], v_abc_v: [81.6, -40.8, -40.8], v_dc_v: 200.0 });
/// assert_eq!(out.status, Status::Running);
/// let out = c.tick(&Measurements { v_dc_v: f32::NAN, ..Default::default() });
/// assert!(matches!(out.status, Status::Fault(_)) && out.duty == [0.5; 3]);
/// ```
#[derive(Clone, Debug)]
pub struct Controller<T> {
    design: Design<T>,
    tustin: Tustin<T>,
    va: VirtualAdmittance<T>,
    ff: FeedforwardFilter<T>,
    pi: CurrentController<T>,
    power: PowerLoopGains<T>,
    peak: PhasePeakLimit<T>,
    state: ControllerState<T>,
    p_r_pu: T,
    q_r_pu: T,
    mode: Supervisor,
    primed: bool,
    /// The references set by the caller; `p_r_pu`, `q_r_pu` follow them
    /// through the ramp.
    target_pq_pu: Complex<T>,
    /// Whether the references in force may differ from those set: the
    /// ramp runs only then (set by every change of either, cleared by the
    /// tick that reaches the targets).
    ramping: bool,
    /// True only while `mode` is `Running` and `ramping` is false: the
    /// tick then takes its common path, this flag and the measurement
    /// check. Cleared wherever either changes (`begin_running`, `disable`,
    /// `reset`, `set_power_references`, the output guard, the supervisor),
    /// set again only by [`Controller::supervise`].
    steady: bool,
    ramp: Ramp<T>,
    pll: Pll<T>,
    pll_state: PllState<T>,
    restarts: RestartBudget,
    /// Ticks left before re-synchronising (in `Waiting`).
    wait_left: u32,
    restart_ticks: u32,
    window_ticks: u32,
    telemetry: Telemetry<T>,
    /// `(1 / v_peak, 1 / i_peak)`, the per-unit scalings of the outer loops
    /// (computed once: a division is 14 cycles on the Cortex-M4F).
    inv_bases: (T, T),
}

impl<T: Real> Telemetry<T> {
    /// All zero, out of line (see [`ControllerState::zero`]).
    #[inline(never)]
    fn zero() -> Self {
        Self::default()
    }
}

/// The outputs of a tick with the gates off (out of line: one copy for the
/// supervisor's many exits).
#[inline(never)]
fn safe_output<T: Real>(status: Status) -> Output<T> {
    let half = T::lit(0.5);
    Output {
        duty: [half; 3],
        gates_enabled: false,
        e_ref_dq_v: Complex::new(T::zero(), T::zero()),
        status,
    }
}

impl<T: Real> ControllerState<T> {
    /// All zero, out of line: the zeroing is then one `__aeabi_memclr4`
    /// wherever the controller lives (inlined into a constructor whose
    /// `Result` is 8-aligned, it would link `__aeabi_memclr8` too, a second
    /// 174-byte routine on the Cortex-M4F).
    #[inline(never)]
    fn zero() -> Self {
        Self::default()
    }

    /// Sets every state to zero in place (out of line, as [`Self::zero`]).
    #[inline(never)]
    fn clear(&mut self) {
        *self = Self::default();
    }

    /// Whether every stored value is finite: their sum is finite exactly
    /// when none is NaN or infinite, unless finite values overflow it, which
    /// is out of range just as well (no state of a working converter comes
    /// near `f32::MAX`). Additions and one compare, in a fixed order: the
    /// same result on every target.
    pub fn is_finite(&self) -> bool {
        let section = |s: &SectionState<T>| s.u.re + s.u.im + s.y.re + s.y.im;
        let p = &self.power;
        let sum = p.theta_rad
            + p.omega_int_rad_s
            + p.e_int_pu
            + section(&p.filter)
            + section(&self.va.ff)
            + section(&self.va.s_a)
            + section(&self.va.s_c)
            + section(&self.ff)
            + self.pi.integ.re
            + self.pi.integ.im
            + self.pi.err_prev.re
            + self.pi.err_prev.im
            + self.peak.cut
            + self.peak.peak_a;
        sum.is_finite()
    }
}

impl<T: Real> Controller<T> {
    /// Validates `params` and builds a disabled controller.
    pub fn new(params: &Params<T>) -> Result<Self, ParamError> {
        params.validate()?;
        let design = params.derive();
        let tustin = Tustin::new(design.ts_s);
        Ok(Self {
            va: VirtualAdmittance::new(&design),
            ff: FeedforwardFilter::new(design.feedforward, &tustin),
            pi: CurrentController::new(
                design.k_p,
                design.k_i,
                design.omega_g_rad_s,
                design.l_f_h,
                design.ts_s,
            ),
            power: design.power,
            peak: PhasePeakLimit::new(
                crate::peak_limit::period_ticks(design.bases.omega_rad_s, design.ts_s),
                design.limits.i_ref_a,
            ),
            tustin,
            design,
            state: ControllerState::zero(),
            p_r_pu: T::zero(),
            q_r_pu: T::zero(),
            mode: Supervisor::Disabled,
            primed: false,
            target_pq_pu: Complex::new(T::zero(), T::zero()),
            ramping: false,
            steady: false,
            ramp: Ramp::new(design.supervisor.ramp_pu_per_s, design.ts_s),
            pll: Pll::new(
                design.supervisor.f_pll_hz,
                design.power.omega0_rad_s,
                design.power.d_omega_max_rad_s,
                design.ts_s,
                design.bases.v_peak_v,
            ),
            pll_state: PllState::default(),
            restarts: RestartBudget::default(),
            wait_left: 0,
            restart_ticks: ticks(design.supervisor.t_restart_s, design.ts_s),
            window_ticks: ticks(design.supervisor.restart_window_s, design.ts_s),
            telemetry: Telemetry::zero(),
            inv_bases: (
                T::one() / design.bases.v_peak_v,
                T::one() / design.bases.i_peak_a,
            ),
        })
    }

    /// The validated design (SI values, gains).
    pub fn design(&self) -> &Design<T> {
        &self.design
    }

    /// Starts control on the next tick at the present angle (set it with
    /// [`Self::set_angle`] from your own synchroniser first), from a reset
    /// state, with the references set so far in force at once (later
    /// changes follow at `ramp_pu_per_s`). Only from `Disabled`; see
    /// [`Self::start`] for start-up with the built-in PLL and a ramp from
    /// zero.
    pub fn enable(&mut self) {
        if self.mode == Supervisor::Disabled {
            let theta = self.state.power.theta_rad;
            self.begin_running(theta, T::zero());
            self.p_r_pu = self.target_pq_pu.re;
            self.q_r_pu = self.target_pq_pu.im;
            self.ramping = false;
        }
    }

    /// Start-up with pre-synchronisation: from `Disabled`, the SRF-PLL
    /// locks onto the measured PCC voltage (`Status::Synchronising`, gates
    /// off), then the controller enables at the PLL's angle and frequency
    /// and ramps the references in force from zero to those set, at
    /// `ramp_pu_per_s`, as after an automatic restart.
    pub fn start(&mut self) {
        if self.mode == Supervisor::Disabled {
            self.pll_state = self.pll.start(self.state.power.theta_rad);
            self.mode = Supervisor::Synchronising;
        }
    }

    fn begin_running(&mut self, theta_rad: T, d_omega_rad_s: T) {
        self.state.clear();
        self.state.power.theta_rad = theta_rad;
        self.state.power.omega_int_rad_s = d_omega_rad_s;
        self.p_r_pu = T::zero();
        self.q_r_pu = T::zero();
        self.ramping = true;
        self.primed = false;
        self.steady = false;
        self.mode = Supervisor::Running;
    }

    /// Stops control: safe outputs, gates off (a latched fault stays
    /// latched; a pending restart is cancelled).
    pub fn disable(&mut self) {
        if !matches!(self.mode, Supervisor::Latched { .. }) {
            self.mode = Supervisor::Disabled;
        }
        self.steady = false;
    }

    /// Back to the state [`Self::new`] built: disabled, no fault, restart
    /// history cleared, every state zero (angle 0), references (set and in
    /// force) zero. Set the references and the angle again, then
    /// [`Self::enable`] or [`Self::start`].
    pub fn reset(&mut self) {
        self.mode = Supervisor::Disabled;
        self.state.clear();
        self.target_pq_pu = Complex::new(T::zero(), T::zero());
        self.p_r_pu = T::zero();
        self.q_r_pu = T::zero();
        self.ramping = false;
        self.pll_state = PllState::default();
        self.restarts = RestartBudget::default();
        self.wait_left = 0;
        self.primed = false;
        self.steady = false;
    }

    /// Where the supervisor is.
    pub fn supervisor(&self) -> Supervisor {
        self.mode
    }

    /// The automatic-restart budget: restarts taken in the present window
    /// and the ticks left in it.
    pub fn restart_budget(&self) -> RestartBudget {
        self.restarts
    }

    /// The synchroniser's state (angle, frequency, lock count).
    pub fn pll_state(&self) -> &PllState<T> {
        &self.pll_state
    }

    /// Sets the angle `theta` (synchronisation before enabling, e.g. from a
    /// PLL on the grid voltage). Non-finite values are ignored.
    pub fn set_angle(&mut self, theta_rad: T) {
        if theta_rad.is_finite() {
            self.state.power.theta_rad = crate::real::wrap_angle(theta_rad);
        }
    }

    /// Sets the power references `P_r`, `Q_r` \[pu\], each within `[-2, 2]`;
    /// the references in force ([`Self::power_references_in_force`]) follow
    /// at most at `ramp_pu_per_s`. A refused value changes neither.
    ///
    /// ```
    /// use gfm_firmware::{Controller, Param, Params, TABLE_II_5KW};
    /// let mut c = Controller::<f32>::new(&Params::from_f64(&TABLE_II_5KW)).unwrap();
    /// c.set_power_references(0.5, -0.1).unwrap();
    /// let e = c.set_power_references(2.5, 0.0).unwrap_err();
    /// assert_eq!(e.param, Param::PRef);
    /// assert_eq!(c.power_references(), (0.5, -0.1));
    /// ```
    pub fn set_power_references(&mut self, p_r_pu: T, q_r_pu: T) -> Result<(), ParamError> {
        let (p, q) = check_power_references(p_r_pu, q_r_pu)?;
        let target = Complex::new(p, q);
        // The same references again (a caller that sets them every tick)
        // change nothing: the tick keeps its common path.
        if target != self.target_pq_pu {
            self.target_pq_pu = target;
            self.ramping = true;
            self.steady = false;
        }
        Ok(())
    }

    /// Changes the voltage feedforward while running. For the IMC design the
    /// VA coefficients, which depend on `f_ff`, are recomputed too; all
    /// states are kept, so the transfer is bumpless. No heap, bounded time
    /// (122-211 instructions on a Cortex-M4F, `docs/embedding.md`).
    ///
    /// ```
    /// use gfm_firmware::{Controller, Feedforward, Measurements, Params, TABLE_I};
    /// let mut c = Controller::<f32>::new(&Params::from_f64(&TABLE_I)).unwrap();
    /// c.enable();
    /// let m = Measurements { i_abc_a: [0.0; 3], v_abc_v: [326e3, -163e3, -163e3], v_dc_v: 800e3 };
    /// c.tick(&m);
    /// let state = c.state().clone();
    /// c.set_feedforward(Feedforward::LowPass { f_ff_hz: 1500.0 }).unwrap();
    /// // Bumpless: new coefficients, the same states.
    /// assert_eq!(c.design().feedforward, Feedforward::LowPass { f_ff_hz: 1500.0 });
    /// assert_eq!(c.state(), &state);
    /// // At or above Nyquist (2 kHz for Table I's 4 kHz) it is refused.
    /// assert!(c.set_feedforward(Feedforward::LowPass { f_ff_hz: 2000.0 }).is_err());
    /// ```
    pub fn set_feedforward(&mut self, feedforward: Feedforward<T>) -> Result<(), ParamError> {
        let ff = Params::check_feedforward(feedforward, T::one() / self.design.ts_s)?;
        self.design.feedforward = ff;
        self.ff = FeedforwardFilter::new(ff, &self.tustin);
        self.va = VaContinuous::new(&self.design).discretise(&self.tustin);
        Ok(())
    }

    /// Turns the output-angle delay compensation on or off.
    pub fn set_delay_compensation(&mut self, on: bool) {
        self.design.delay_compensation = on;
    }

    /// The fault that tripped the converter, latched or waiting for its
    /// restart.
    pub fn fault(&self) -> Option<Fault> {
        match self.mode {
            Supervisor::Waiting { fault } | Supervisor::Latched { fault } => Some(fault),
            _ => None,
        }
    }

    /// Internal signals of the last tick.
    pub fn telemetry(&self) -> &Telemetry<T> {
        &self.telemetry
    }

    /// The present state (for inspection and tests).
    pub fn state(&self) -> &ControllerState<T> {
        &self.state
    }

    /// The present state, writable: for analysis tools (the numerical
    /// linearisation of the closed loop perturbs it). Writing a state the
    /// controller could not have reached is the caller's responsibility.
    pub fn state_mut(&mut self) -> &mut ControllerState<T> {
        &mut self.state
    }

    /// The power references set `(P_r, Q_r)` \[pu\] (the ramp's targets).
    pub fn power_references(&self) -> (T, T) {
        (self.target_pq_pu.re, self.target_pq_pu.im)
    }

    /// The power references in force `(P_r, Q_r)` \[pu\], after the ramp.
    pub fn power_references_in_force(&self) -> (T, T) {
        (self.p_r_pu, self.q_r_pu)
    }

    /// The discrete VA in use.
    pub fn virtual_admittance(&self) -> &VirtualAdmittance<T> {
        &self.va
    }

    /// The measurement guard: the largest phase-current and phase-voltage
    /// magnitudes by integer compares of the bit patterns
    /// ([`Real::max_abs`]; the current's, `i_peak_a`, is the phase-peak
    /// limit's sample too), then one integer compare per bound
    /// (`|x| <= limit` is false for NaN and for an infinity as well as for
    /// a value out of range); [`Self::classify`] names the fault of a
    /// sample that fails.
    #[inline(always)]
    fn measurements_ok(&self, m: &Measurements<T>, i_peak_a: T) -> bool {
        let lim = &self.design.limits;
        // Non-short-circuit `&`: no branch between the compares.
        i_peak_a.abs_within_bits(lim.i_trip_a)
            & peak_of(&m.v_abc_v).abs_within_bits(lim.v_meas_max_v)
            & m.v_dc_v.within_bits(lim.v_dc_min_v, lim.v_dc_max_v)
    }

    /// Which fault a measurement that fails [`Self::measurements_ok`] is, in
    /// order of precedence: non-finite, overcurrent, voltage, dc link; `None`
    /// for one that passes.
    #[inline(never)]
    fn classify(&self, m: &Measurements<T>) -> Option<Fault> {
        let lim = &self.design.limits;
        // A peak (`peak_of`) is NaN or infinite exactly when one of its
        // values is, so the first test covers all seven values; for finite
        // values the integer compares are the comparisons their names say
        // (`v_dc_min_v > 0`).
        let (i_peak_a, v_peak_v) = (peak_of(&m.i_abc_a), peak_of(&m.v_abc_v));
        if !(i_peak_a.is_finite() & v_peak_v.is_finite() & m.v_dc_v.is_finite()) {
            Some(Fault::NonFiniteMeasurement)
        } else if !i_peak_a.abs_within_bits(lim.i_trip_a) {
            Some(Fault::Overcurrent)
        } else if !v_peak_v.abs_within_bits(lim.v_meas_max_v) {
            Some(Fault::VoltageOutOfRange)
        } else if !m.v_dc_v.within_bits(lim.v_dc_min_v, lim.v_dc_max_v) {
            Some(Fault::DcLinkOutOfRange)
        } else {
            None
        }
    }

    /// The supervisor, for every tick that is not steady (see the field
    /// `steady`): a latched fault, a failed measurement check (trip,
    /// restart wait), `Disabled`, `Waiting`, `Synchronising`; and, running,
    /// the reference ramp. Returns the output of a tick that does not run
    /// the chain, `None` for one that does.
    #[inline(never)]
    fn supervise(&mut self, m: &Measurements<T>) -> Option<Output<T>> {
        if self.mode != Supervisor::Running {
            // A gates-off tick: the restart window elapses by it (while
            // running, by the fundamental period, in the chain).
            self.restarts.tick();
        }
        self.steady = false;
        if let Supervisor::Latched { fault } = self.mode {
            return Some(safe_output(Status::Fault(fault)));
        }
        let fault = self.classify(m);
        match (self.mode, fault) {
            (_, Some(f @ Fault::NonFiniteMeasurement)) | (Supervisor::Disabled, Some(f)) => {
                self.mode = Supervisor::Latched { fault: f };
                return Some(safe_output(Status::Fault(f)));
            }
            (Supervisor::Running, Some(f)) => {
                self.mode = if self
                    .restarts
                    .take(self.design.supervisor.restart_max, self.window_ticks)
                {
                    self.wait_left = self.restart_ticks;
                    Supervisor::Waiting { fault: f }
                } else {
                    Supervisor::Latched { fault: f }
                };
                return Some(safe_output(Status::Fault(f)));
            }
            // Gates off: a voltage or dc-link fault restarts the wait.
            (Supervisor::Waiting { .. } | Supervisor::Synchronising, Some(f)) => {
                self.wait_left = self.restart_ticks;
                self.mode = Supervisor::Waiting { fault: f };
                return Some(safe_output(Status::Waiting(f)));
            }
            (Supervisor::Disabled, None) => return Some(safe_output(Status::Disabled)),
            (Supervisor::Waiting { fault }, None) => {
                // The angle runs on at the last frequency, so the PLL starts
                // near the grid's angle.
                let pw = &mut self.state.power;
                let omega = self.design.power.omega0_rad_s + pw.omega_int_rad_s;
                pw.theta_rad = wrap_angle(pw.theta_rad + omega * self.design.ts_s);
                if self.wait_left > 0 {
                    self.wait_left -= 1;
                } else {
                    self.pll_state = self.pll.start(self.state.power.theta_rad);
                    self.mode = Supervisor::Synchronising;
                }
                return Some(safe_output(Status::Waiting(fault)));
            }
            (Supervisor::Synchronising, None) => {
                if self.pll.tick(&mut self.pll_state, &m.v_abc_v) {
                    let d_omega = self.pll_state.omega_rad_s - self.design.power.omega0_rad_s;
                    self.begin_running(self.pll_state.theta_rad, d_omega);
                }
                return Some(safe_output(Status::Synchronising));
            }
            (Supervisor::Running, None) | (Supervisor::Latched { .. }, _) => {}
        }
        if self.ramping {
            let pq_r = self
                .ramp
                .tick(Complex::new(self.p_r_pu, self.q_r_pu), self.target_pq_pu);
            self.p_r_pu = pq_r.re;
            self.q_r_pu = pq_r.im;
            self.ramping = pq_r != self.target_pq_pu;
        }
        self.steady = !self.ramping;
        None
    }

    /// One control period. Never panics; see the module docs for the chain.
    ///
    /// For `f32` and `f64` the chain is compiled in this crate
    /// ([`Real::tick_controller`]).
    #[inline]
    pub fn tick(&mut self, m: &Measurements<T>) -> Output<T> {
        T::tick_controller(self, m)
    }

    /// The chain of [`Self::tick`].
    #[inline(always)]
    pub(crate) fn run_tick(&mut self, m: &Measurements<T>) -> Output<T> {
        let i_peak_a = peak_of(&m.i_abc_a);
        // The common case takes one flag and the measurement check; every
        // other goes through the supervisor, which returns the output of a
        // tick that does not run the chain.
        if !(self.steady && self.measurements_ok(m, i_peak_a)) {
            if let Some(out) = self.supervise(m) {
                return out;
            }
        }
        let d = &self.design;
        let v_base = d.bases.v_peak_v;
        let (inv_v_base, inv_i_base) = self.inv_bases;

        // Transforms at the present angle.
        let rotor = sin_cos(self.state.power.theta_rad);
        let i = park(clarke(&m.i_abc_a), rotor);
        let v = park(clarke(&m.v_abc_v), rotor);
        // The telemetry is written as each value is computed: gathered at
        // the end, the values would be held through the chain, which spills
        // them to the stack and loads them back (x86-64 has 16 vector
        // registers; 8-13 instructions a tick on the Cortex-M4F). Every
        // tick that gets here writes every field.
        let tm = &mut self.telemetry;
        tm.i_dq_a = i;
        tm.v_dq_v = v;

        // Outer loops. While the current is limited both loops run on the
        // powers of the virtual source into the measured PCC-voltage
        // direction (see `power_loops`): the converter neither winds its
        // angle away nor stays where a phase jump left it.
        let pq = self.power.tick(
            &mut self.state.power,
            self.p_r_pu,
            self.q_r_pu,
            v * inv_v_base,
            i * inv_i_base,
            self.state.current_limited,
        );
        let v_r = Complex::new(pq.e_pu * v_base, T::zero());
        let tm = &mut self.telemetry;
        tm.theta_rad = pq.theta_rad;
        tm.omega_rad_s = pq.omega_rad_s;
        tm.e_pu = pq.e_pu;
        tm.p_pu = pq.p_pu;
        tm.q_pu = pq.q_pu;

        // First tick after enable: start the filters at steady state for
        // the present signals instead of from zero.
        if !self.primed {
            self.state.va = self.va.steady_state(v_r - v);
            self.state.ff = self.ff.steady_state(v);
            // Without feedforward the integrator carries the PCC voltage at
            // steady state; start it there.
            if self.design.feedforward == Feedforward::Off {
                self.state.pi.integ = v;
            }
            self.primed = true;
        }

        // Virtual admittance, limited (this bounds the VA's own states).
        let i_va_raw = self.va.tick(&mut self.state.va, v_r - v);
        let (i_va, va_limited) = self
            .va
            .limit(&mut self.state.va, i_va_raw, d.limits.i_ref_a);
        self.telemetry.i_va_dq_a = i_va;

        // The current the loop really drives the filter to,
        // `i_t = (k_pe i_r + X - v) / (k_pe + R_f)` with `X` the integrator
        // and the feedforward (`current_controller` module docs): it differs
        // from `i_r` while the feedforward lags a fast voltage change or is
        // off, and the integrator has not yet taken its place. Limit that, so
        // the limit bounds the current for every `f_ff`; while limited the
        // reference given to the loop is the one whose tracked current is on
        // the limit, and the integrator, advancing with it, settles at
        // `v + R_f i - v_ff`: limiting ends when its cause does. Unlimited,
        // `i_r` is the VA's output unchanged.
        let v_ff = self.ff.tick(&mut self.state.ff, v);
        let i_track_raw = self.pi.tracked(&self.state.pi, i_va, v_ff, v);
        // The limit, cut by the phase-peak correction under unbalance
        // (`peak_limit`; exactly `i_ref_limit` otherwise).
        let i_lim = d.limits.i_ref_a * self.state.peak.scale();
        let (i_track, track_limited) = limit_norm(i_track_raw, i_lim);
        self.telemetry.i_ref_dq_a = i_track;
        let i_r = if track_limited {
            self.pi.reference_for(&self.state.pi, i_track, v_ff, v)
        } else {
            i_va
        };
        // Non-short-circuit `|`: both flags are at hand, no branch.
        let i_limited = va_limited | track_limited;
        self.state.current_limited = i_limited;
        if self
            .peak
            .tick_peak(&mut self.state.peak, i_peak_a, i_limited)
        {
            // While running, the restart window elapses a fundamental
            // period at a time (the supervisor counts the gates-off ticks).
            self.restarts.elapse(self.peak.period_ticks);
        }

        // Current loop with decoupling and feedforward, limited to the
        // modulator's linear range `V_dc/sqrt 3`, less `2^-16` of it: the
        // margin that keeps the duties inside `[0, 1]` through the rounding
        // of the limit and the modulation (below), so they need no clamp.
        let e_max = m.v_dc_v * T::lit(0.577_350_269_189_625_8 * (1.0 - 1.0 / 65_536.0));
        let (e_r, v_limited) = self.pi.tick(&mut self.state.pi, i_r, i, v_ff, e_max);

        // Modulation.
        let rotor_out = if d.delay_compensation {
            sin_cos(pq.theta_rad + T::lit(1.5) * pq.omega_rad_s * d.ts_s)
        } else {
            rotor
        };
        let e_abc = inv_clarke(inv_park(e_r, rotor_out));
        // One compare orders the first two legs, two more place the third.
        let (hi, lo) = if e_abc[0] > e_abc[1] {
            (e_abc[0], e_abc[1])
        } else {
            (e_abc[1], e_abc[0])
        };
        let (max, min) = (max2(hi, e_abc[2]), min2(lo, e_abc[2]));
        let v0 = -(max + min) * T::lit(0.5);
        // v_dc >= v_dc_min > 0 was checked above. With min-max injection
        // `|e_k + v0| <= (max - min)/2 <= (sqrt 3 / 2) |e_r|`, so
        // `|e_r| <= e_max` gives `|e_k + v0| / V_dc <= (1 - 2^-16)/2`: the
        // duties lie in `[0, 1]` with a margin (`1.5e-5`) far above the
        // rounding of the chain (a few `1e-7` in f32).
        let inv_vdc = T::one() / m.v_dc_v;
        // `0.5 + (e_k + v0)/V_dc` with the legs' common part formed once.
        let offset = T::lit(0.5) + v0 * inv_vdc;
        let duty = e_abc.map(|e| offset + e * inv_vdc);

        // Output guard (step 7, module docs): `e_r`, which every state but
        // two reaches, the filtered `P`, `Q`, which carry the outer loops'
        // filter past their clamps, and the phase-peak cut, which reaches
        // only the compare of the current limit.
        let guarded = e_r.re + e_r.im + pq.p_pu + pq.q_pu + self.state.peak.cut;
        if !guarded.is_finite() {
            self.steady = false;
            self.mode = Supervisor::Latched {
                fault: Fault::NonFiniteState,
            };
            return safe_output(Status::Fault(Fault::NonFiniteState));
        }
        let status = if i_limited || v_limited {
            Status::Limiting {
                current: i_limited,
                voltage: v_limited,
            }
        } else {
            Status::Running
        };
        Output {
            duty,
            gates_enabled: true,
            e_ref_dq_v: e_r,
            status,
        }
    }
}

#[cfg(feature = "state-vector")]
impl<T> crate::state_vector::StateVector<T> for ControllerState<T> {
    const LEN: usize = <PowerLoopState<T> as crate::state_vector::StateVector<T>>::LEN
        + <VaState<T> as crate::state_vector::StateVector<T>>::LEN
        + SectionState::<T>::LEN
        + <CurrentControllerState<T> as crate::state_vector::StateVector<T>>::LEN;

    fn visit<V: crate::state_vector::Visitor<T>>(&mut self, v: &mut V) {
        use crate::state_vector::Quantity;
        let Self {
            power,
            va,
            ff,
            pi,
            current_limited,
            // The phase-peak correction is no continuous state: it acts
            // only while limited, in steps (a cut in one tick, a rise at a
            // period's end), and below the limit its cut is exactly 0.
            peak: _,
        } = self;
        v.enter("power");
        power.visit(v);
        v.leave();
        v.enter("va");
        va.visit(v);
        v.leave();
        ff.visit_as(v, "ff", Quantity::Voltage, Quantity::Voltage);
        v.enter("pi");
        pi.visit(v);
        v.leave();
        v.flag("current_limited", current_limited);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{Param, TABLE_I, TABLE_II_5KW};
    use crate::testbench::Bench;
    use crate::virtual_admittance::VaDesign;

    /// Table I with `feedforward` and `va`, on the stiff grid of the test
    /// bench, ramped to `(P_r, Q_r)` over 0.5 s and run for `t_s`.
    fn running_bench(ff: Feedforward<f64>, va: VaDesign, pq: (f64, f64), t_s: f64) -> Bench {
        let mut p = TABLE_I;
        p.feedforward = ff;
        p.va = va;
        let mut b = Bench::new(Controller::new(&p).unwrap());
        b.ctrl.enable();
        let ramp = b.ticks(0.5);
        for k in 0..b.ticks(t_s) {
            let x = (k as f64 / ramp as f64).min(1.0);
            b.ctrl.set_power_references(pq.0 * x, pq.1 * x).unwrap();
            b.step();
        }
        b
    }

    const FEEDFORWARDS: [Feedforward<f64>; 3] = [
        Feedforward::Off,
        Feedforward::LowPass { f_ff_hz: 50.0 },
        Feedforward::Unfiltered,
    ];

    #[test]
    fn without_feedforward_the_limit_does_not_latch_and_the_references_are_met() {
        for va in [VaDesign::Imc, VaDesign::Conventional] {
            let mut b = running_bench(Feedforward::Off, va, (0.5, 0.3), 2.0);
            for _ in 0..b.ticks(1.0) {
                let out = b.step();
                assert_eq!(out.status, Status::Running, "{va:?}");
            }
            let t = *b.ctrl.telemetry();
            assert!((t.p_pu - 0.5).abs() < 0.01, "{va:?}: P = {}", t.p_pu);
            assert!((t.q_pu - 0.3).abs() < 0.01, "{va:?}: Q = {}", t.q_pu);
        }
    }

    /// `|i|` \[pu\] after a sag of the stiff bench grid to `depth` pu, over
    /// the sag from `t_from_s` on; the sag must limit the current.
    fn peak_current_in_a_sag(b: &mut Bench, depth: f64, t_sag_s: f64, t_from_s: f64) -> f64 {
        let v_nominal = b.v_g_v;
        b.v_g_v = depth * v_nominal;
        let (mut limited, mut peak) = (0, 0.0f64);
        for k in 0..b.ticks(t_sag_s) {
            let out = b.step();
            assert!(
                !matches!(out.status, Status::Fault(_)),
                "tripped in the sag"
            );
            limited += usize::from(matches!(out.status, Status::Limiting { current: true, .. }));
            if k >= b.ticks(t_from_s) {
                peak = peak.max(b.i_ab.norm() / b.ctrl.design().bases.i_peak_a);
            }
        }
        assert!(limited > b.ticks(t_sag_s) / 2, "the sag did not limit");
        b.v_g_v = v_nominal;
        peak
    }

    #[test]
    fn the_limit_bounds_the_measured_current_for_every_feedforward() {
        for ff in FEEDFORWARDS {
            let mut b = running_bench(ff, VaDesign::Imc, (0.5, 0.3), 2.0);
            let peak = peak_current_in_a_sag(&mut b, 0.2, 0.15, 0.02);
            // The issue's ride-through bound: 1.1 i_ref_limit from 20 ms on.
            assert!(
                peak <= 1.1 * TABLE_I.i_ref_limit_pu,
                "{ff:?}: |i| = {peak} pu in the sag"
            );
        }
    }

    #[test]
    fn limiting_ends_with_its_cause_and_the_references_are_met_again() {
        for ff in FEEDFORWARDS {
            for (depth, t_sag_s) in [(0.2, 0.15), (0.5, 0.5), (0.0, 0.15)] {
                let mut b = running_bench(ff, VaDesign::Imc, (0.5, 0.3), 2.0);
                peak_current_in_a_sag(&mut b, depth, t_sag_s, 0.02);
                let mut last_limited = 0;
                for k in 0..b.ticks(2.0) {
                    if matches!(b.step().status, Status::Limiting { .. }) {
                        last_limited = k;
                    }
                }
                let what = (ff, depth, t_sag_s);
                assert!(
                    last_limited < b.ticks(0.5),
                    "{what:?}: limiting {last_limited} ticks after"
                );
                let t = *b.ctrl.telemetry();
                assert!(
                    (t.p_pu - 0.5).abs() < 0.01 && (t.q_pu - 0.3).abs() < 0.01,
                    "{what:?}: {t:?}"
                );
            }
        }
    }

    #[test]
    fn a_phase_jump_at_full_power_is_ridden_through_in_synchronism() {
        for va in [VaDesign::Imc, VaDesign::Conventional] {
            for jump_deg in [-30.0f64, 30.0] {
                let mut b =
                    running_bench(Feedforward::LowPass { f_ff_hz: 50.0 }, va, (0.9, 0.0), 2.0);
                let theta_g0 = b.theta_g_rad;
                let theta_c0 = b.ctrl.state().power.theta_rad;
                b.theta_g_rad += jump_deg.to_radians();
                let mut limited = 0;
                for _ in 0..b.ticks(2.0) {
                    let out = b.step();
                    assert!(
                        !matches!(out.status, Status::Fault(_)),
                        "{va:?} {jump_deg}: tripped"
                    );
                    limited += usize::from(matches!(out.status, Status::Limiting { .. }));
                }
                assert!(limited > 0, "{va:?} {jump_deg}: the jump did not limit");
                // Same angle to the grid as before the jump: no pole slipped.
                let d0 = theta_c0 - theta_g0;
                let d1 = b.ctrl.state().power.theta_rad - (b.theta_g_rad - jump_deg.to_radians());
                let slip = crate::real::wrap_angle(d1 - d0 - jump_deg.to_radians());
                assert!(
                    slip.abs() < 0.01,
                    "{va:?} {jump_deg}: angle off by {slip} rad"
                );
                let t = *b.ctrl.telemetry();
                assert!(
                    (t.p_pu - 0.9).abs() < 0.018 && t.q_pu.abs() < 0.018,
                    "{va:?} {jump_deg}: {t:?}"
                );
            }
        }
    }

    /// Ticks the bench until `until(status)`, at most `t_max_s`; returns the
    /// number of ticks, and checks the gates are off on every tick before.
    fn ticks_until(b: &mut Bench, t_max_s: f64, until: impl Fn(Status) -> bool) -> usize {
        for n in 0..b.ticks(t_max_s) {
            let out = b.step();
            if until(out.status) {
                return n;
            }
            assert!(!out.gates_enabled, "gates on in {:?}", out.status);
        }
        panic!("not reached in {t_max_s} s");
    }

    fn overcurrent(b: &Bench) -> Measurements<f64> {
        let mut m = b.measure();
        m.i_abc_a[0] = 1.01 * b.ctrl.design().limits.i_trip_a;
        m
    }

    #[test]
    fn start_synchronises_with_the_pll_then_enables_and_ramps_the_references() {
        let mut b = Bench::new(Controller::new(&TABLE_I).unwrap());
        b.theta_g_rad = 2.0; // the controller's angle starts at 0
        b.ctrl.set_power_references(0.5, 0.3).unwrap();
        assert_eq!(b.step().status, Status::Disabled);
        b.ctrl.start();
        assert_eq!(b.ctrl.supervisor(), Supervisor::Synchronising);
        let n = ticks_until(&mut b, 1.0, |s| s != Status::Synchronising);
        assert!(n > 20, "locked after {n} ticks");
        assert_eq!(b.ctrl.supervisor(), Supervisor::Running);
        // Enabled in phase with the grid.
        let err = crate::real::wrap_angle(
            b.ctrl.telemetry().theta_rad - (b.theta_g_rad - b.omega_g_rad_s * 2.5e-4),
        );
        assert!(err.abs() < 0.05, "angle off by {err} rad");
        // The references in force ramp from zero at ramp_pu_per_s.
        let step = TABLE_I.ramp_pu_per_s * 2.5e-4;
        let mut prev = b.ctrl.power_references_in_force();
        assert!(prev.0 <= step && prev.1 <= step);
        for _ in 0..b.ticks(2.0) {
            let out = b.step();
            assert!(out.gates_enabled);
            let now = b.ctrl.power_references_in_force();
            assert!(now.0 - prev.0 <= step * (1.0 + 1e-9) && now.1 - prev.1 <= step * (1.0 + 1e-9));
            prev = now;
        }
        assert_eq!(prev, (0.5, 0.3));
        let t = *b.ctrl.telemetry();
        assert!(
            (t.p_pu - 0.5).abs() < 0.01 && (t.q_pu - 0.3).abs() < 0.01,
            "{t:?}"
        );
    }

    #[test]
    fn a_trip_waits_resynchronises_and_ramps_back_then_the_budget_latches() {
        let mut p = TABLE_I;
        p.restart_max = 2;
        let mut b = Bench::new(Controller::new(&p).unwrap());
        b.ctrl.set_power_references(0.5, 0.3).unwrap();
        b.ctrl.start();
        ticks_until(&mut b, 1.0, |s| s != Status::Synchronising);
        for _ in 0..b.ticks(1.5) {
            b.step();
        }
        for restart in 0..3 {
            let trip = overcurrent(&b);
            assert_eq!(b.ctrl.tick(&trip).status, Status::Fault(Fault::Overcurrent));
            if restart == 2 {
                // The third trip within the window: no restart left.
                assert_eq!(
                    b.ctrl.supervisor(),
                    Supervisor::Latched {
                        fault: Fault::Overcurrent
                    }
                );
                for _ in 0..b.ticks(1.0) {
                    assert_eq!(b.step().status, Status::Fault(Fault::Overcurrent));
                }
                return;
            }
            assert_eq!(b.ctrl.fault(), Some(Fault::Overcurrent));
            let waited = ticks_until(&mut b, 1.0, |s| s != Status::Waiting(Fault::Overcurrent));
            assert_eq!(waited, b.ticks(p.t_restart_s) + 1, "restart {restart}");
            ticks_until(&mut b, 1.0, |s| s != Status::Synchronising);
            assert_eq!(b.ctrl.fault(), None);
            for _ in 0..b.ticks(1.5) {
                assert!(b.step().gates_enabled);
            }
            let t = *b.ctrl.telemetry();
            assert!(
                (t.p_pu - 0.5).abs() < 0.01 && (t.q_pu - 0.3).abs() < 0.01,
                "restart {restart}: {t:?}"
            );
        }
    }

    #[test]
    fn a_non_finite_measurement_latches_with_restarts_left_and_reset_is_a_fresh_start() {
        let mut b = Bench::new(Controller::new(&TABLE_I).unwrap());
        b.ctrl.set_power_references(0.5, 0.3).unwrap();
        b.ctrl.enable();
        for _ in 0..100 {
            b.step();
        }
        let mut m = b.measure();
        m.v_abc_v[2] = f64::NAN;
        assert_eq!(
            b.ctrl.tick(&m).status,
            Status::Fault(Fault::NonFiniteMeasurement)
        );
        for _ in 0..b.ticks(1.0) {
            assert_eq!(b.step().status, Status::Fault(Fault::NonFiniteMeasurement));
        }
        b.ctrl.start();
        b.ctrl.enable();
        assert_eq!(b.step().status, Status::Fault(Fault::NonFiniteMeasurement));
        b.ctrl.reset();
        assert_eq!(b.ctrl.supervisor(), Supervisor::Disabled);
        assert_eq!(b.ctrl.fault(), None);
        assert_eq!(b.ctrl.power_references_in_force(), (0.0, 0.0));
        assert_eq!(*b.ctrl.state(), ControllerState::default());
        // The references were cleared too: enabling delivers nothing.
        b.ctrl.enable();
        for _ in 0..b.ticks(1.0) {
            assert!(b.step().gates_enabled);
        }
        assert_eq!(b.ctrl.power_references_in_force(), (0.0, 0.0));
    }

    #[test]
    fn disable_cancels_a_pending_restart() {
        let mut b = Bench::new(Controller::new(&TABLE_I).unwrap());
        b.ctrl.enable();
        b.step();
        let trip = overcurrent(&b);
        b.ctrl.tick(&trip);
        assert_eq!(
            b.ctrl.supervisor(),
            Supervisor::Waiting {
                fault: Fault::Overcurrent
            }
        );
        b.ctrl.disable();
        for _ in 0..b.ticks(1.0) {
            assert_eq!(b.step().status, Status::Disabled);
        }
    }

    fn balanced(amp: f64, th: f64) -> [f64; 3] {
        let t = 2.0 * core::f64::consts::FRAC_PI_3;
        [amp * th.cos(), amp * (th - t).cos(), amp * (th + t).cos()]
    }

    #[test]
    fn non_finite_input_latches_a_fault_with_safe_outputs_until_reset() {
        let mut c = Controller::<f64>::new(&TABLE_I).unwrap();
        c.enable();
        let good = Measurements {
            i_abc_a: [0.0; 3],
            v_abc_v: balanced(326e3, 0.0),
            v_dc_v: 800e3,
        };
        assert_eq!(c.tick(&good).status, Status::Running);
        let mut bad = good;
        bad.i_abc_a[1] = f64::NAN;
        let out = c.tick(&bad);
        assert_eq!(out.status, Status::Fault(Fault::NonFiniteMeasurement));
        assert_eq!(out.duty, [0.5; 3]);
        assert!(!out.gates_enabled);
        // Latched: good input does not clear it.
        assert_eq!(
            c.tick(&good).status,
            Status::Fault(Fault::NonFiniteMeasurement)
        );
        c.reset();
        assert_eq!(c.tick(&good).status, Status::Disabled);
        c.enable();
        assert_eq!(c.tick(&good).status, Status::Running);
    }

    #[test]
    fn a_non_finite_state_latches_a_fault_with_the_gates_off() {
        type Poison = fn(&mut ControllerState<f32>);
        let poison: [(&str, Poison); 4] = [
            ("PI integrator NaN", |s| s.pi.integ.re = f32::NAN),
            ("VA section infinite", |s| s.va.s_c.y.im = f32::INFINITY),
            ("feedforward state NaN", |s| s.ff.y.re = f32::NAN),
            ("angle NaN", |s| s.power.theta_rad = f32::NAN),
        ];
        for (what, poison) in poison {
            let mut c = Controller::<f32>::new(&Params::from_f64(&TABLE_II_5KW)).unwrap();
            c.set_power_references(0.5, 0.3).unwrap();
            c.enable();
            let v = c.design().bases.v_peak_v;
            let th = 2.0 * core::f32::consts::FRAC_PI_3;
            let good = Measurements {
                i_abc_a: [0.0; 3],
                v_abc_v: [v, v * (-th).cos(), v * th.cos()],
                v_dc_v: 2.45 * v,
            };
            for _ in 0..10 {
                assert!(c.tick(&good).gates_enabled, "{what}");
            }
            poison(c.state_mut());
            let out = c.tick(&good);
            assert_eq!(out.status, Status::Fault(Fault::NonFiniteState), "{what}");
            assert!(!out.gates_enabled && out.duty == [0.5; 3], "{what}");
            assert_eq!(c.tick(&good).status, Status::Fault(Fault::NonFiniteState));
            c.reset();
            c.enable();
            assert!(c.tick(&good).gates_enabled, "{what}: after reset");
        }
    }

    #[test]
    fn overcurrent_trips_at_the_documented_level() {
        let mut c = Controller::<f64>::new(&TABLE_I).unwrap();
        c.enable();
        let trip = c.design().limits.i_trip_a;
        let i_base = c.design().bases.i_peak_a;
        assert!((trip / i_base - 2.0).abs() < 1e-12);
        let mut m = Measurements {
            i_abc_a: [0.99 * trip, -0.5 * trip, -0.49 * trip],
            v_abc_v: balanced(326e3, 0.0),
            v_dc_v: 800e3,
        };
        assert!(!matches!(c.tick(&m).status, Status::Fault(_)));
        m.i_abc_a[0] = 1.01 * trip;
        assert_eq!(c.tick(&m).status, Status::Fault(Fault::Overcurrent));
    }

    #[test]
    fn duties_stay_in_range_and_average_to_the_reference() {
        let mut c = Controller::<f64>::new(&TABLE_II_5KW).unwrap();
        c.set_power_references(0.5, 0.3).unwrap();
        c.enable();
        for n in 0..1000 {
            let th = f64::from(n) * 2.0 * core::f64::consts::PI * 50.0 / 50_000.0;
            let out = c.tick(&Measurements {
                i_abc_a: balanced(10.0, th),
                v_abc_v: balanced(81.6, th + 0.1),
                v_dc_v: 200.0,
            });
            assert!(out.duty.iter().all(|d| (0.0..=1.0).contains(d)));
            // The line-line voltages the duties make equal the reference's.
            let e = inv_clarke(inv_park(out.e_ref_dq_v, sin_cos(c.telemetry().theta_rad)));
            let ab = (out.duty[0] - out.duty[1]) * 200.0;
            if !matches!(out.status, Status::Limiting { voltage: true, .. }) {
                assert!((ab - (e[0] - e[1])).abs() < 1e-9 * 200.0);
            }
        }
    }

    #[test]
    fn duties_stay_in_range_in_f32_on_the_voltage_limit_without_a_clamp() {
        // The dc link at its lowest accepted value: the reference sits on
        // the voltage limit, the duties at the edge of the linear range,
        // at every angle (the grid drifts against the controller).
        let mut c = Controller::<f32>::new(&Params::from_f64(&TABLE_II_5KW)).unwrap();
        c.set_power_references(0.9, 0.4).unwrap();
        c.enable();
        let v = c.design().bases.v_peak_v;
        let v_dc = c.design().limits.v_dc_min_v;
        let (mut limited, mut edge) = (0, 0.0f32);
        let ticks = 200_000;
        for n in 0..ticks {
            let th = n as f32 * 0.0071;
            let s = 0.1 * (n as f32 * 0.37).sin();
            let out = c.tick(&Measurements {
                i_abc_a: balanced(20.0 + 10.0 * f64::from(s), f64::from(th + s)).map(|x| x as f32),
                v_abc_v: balanced(f64::from(v), f64::from(th)).map(|x| x as f32),
                v_dc_v: v_dc,
            });
            assert!(out.gates_enabled, "tick {n}: {:?}", out.status);
            assert!(
                out.duty.iter().all(|d| (0.0..=1.0).contains(d)),
                "tick {n}: {:?}",
                out.duty
            );
            limited += usize::from(matches!(out.status, Status::Limiting { voltage: true, .. }));
            edge = edge.max(out.duty.iter().fold(0.0f32, |m, d| m.max((d - 0.5).abs())));
        }
        assert!(limited > ticks * 9 / 10, "limited on {limited} ticks");
        // On the limit the duties do reach the edge of the range.
        assert!(edge > 0.4999, "largest |d - 0.5| = {edge}");
    }

    #[test]
    fn bad_references_are_refused_with_their_name() {
        let mut c = Controller::<f32>::new(&Params::from_f64(&TABLE_I)).unwrap();
        assert_eq!(
            c.set_power_references(f32::NAN, 0.0).unwrap_err().param,
            Param::PRef
        );
        assert_eq!(
            c.set_power_references(0.5, 7.0).unwrap_err().param,
            Param::QRef
        );
        let e = c
            .set_feedforward(Feedforward::LowPass { f_ff_hz: 2500.0 })
            .unwrap_err();
        assert_eq!(e.param, Param::FFf);
    }
}
