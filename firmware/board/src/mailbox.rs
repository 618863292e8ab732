//! The hand-over between the main loop (or a communication task) and the
//! control ISR, which owns the `Controller`.
//!
//! The controller is never touched outside the ISR: the main loop *posts*
//! [`Command`]s into a [`Mailbox`] and reads a [`Snapshot`] back; the ISR,
//! each period, *takes* at most one queued command, [`apply`]s it, ticks,
//! and *publishes* the snapshot. On the MCU the mailbox sits in a
//! `critical_section::Mutex<RefCell<Mailbox>>`: `post`, `take_next`,
//! `publish` and `snapshot` are a few stores under a short critical
//! section; the command itself and the tick run outside it.
//!
//! - Commands keep their order (a `Reset` then `Start` restarts after a
//!   latched fault; a `Start` then `Disable` stops).
//! - Start-up, the reference ramp and the automatic restart after a trip
//!   are the firmware's supervisor's (`Controller::start`): the main loop
//!   posts `SetPowerReferences` and `Start` once and watches
//!   [`Snapshot::supervisor`]; it acts only on a latched fault.
//! - One command per period bounds the ISR: the worst case is a tick plus
//!   the dearest command, `set_feedforward` (see `docs/embedding.md` for
//!   the instruction counts).
//! - A full queue refuses the command ([`Mailbox::post`] returns it): the
//!   main loop retries later; nothing is dropped silently.
//! - A refused reference or feedforward comes back in the snapshot with the
//!   firmware's `ParamError` (which names the field).

use gfm_firmware::{Controller, Fault, Feedforward, Output, ParamError, Status, Supervisor};

/// What the main loop may ask of the controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// `Controller::set_angle` (from the application's own PLL, before
    /// `Enable`) \[rad\].
    SetAngle(f32),
    /// `Controller::set_power_references` `(P_r, Q_r)` \[pu\]: the targets
    /// the references in force ramp to.
    SetPowerReferences(f32, f32),
    /// `Controller::set_feedforward`.
    SetFeedforward(Feedforward<f32>),
    /// `Controller::start`: synchronise with the built-in PLL, enable, ramp.
    Start,
    /// `Controller::enable`: at the angle set, references in force at once.
    Enable,
    /// `Controller::disable`.
    Disable,
    /// `Controller::reset`: back to what `Controller::new` built (fault,
    /// restart history and references cleared; disabled afterwards).
    Reset,
}

/// Queue length of a [`Mailbox`].
pub const QUEUE: usize = 8;

/// ISR, outside the critical section: carries out `c` on the controller.
pub fn apply(c: Command, controller: &mut Controller<f32>) -> Result<(), ParamError> {
    match c {
        Command::SetAngle(theta) => {
            controller.set_angle(theta);
            Ok(())
        }
        Command::SetPowerReferences(p, q) => controller.set_power_references(p, q),
        Command::SetFeedforward(ff) => controller.set_feedforward(ff),
        Command::Start => {
            controller.start();
            Ok(())
        }
        Command::Enable => {
            controller.enable();
            Ok(())
        }
        Command::Disable => {
            controller.disable();
            Ok(())
        }
        Command::Reset => {
            controller.reset();
            Ok(())
        }
    }
}

/// What the ISR reports to the main loop after each tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Snapshot {
    /// Ticks run (wraps).
    pub ticks: u32,
    /// Commands applied (wraps).
    pub applied: u32,
    /// The last tick's status.
    pub status: Status,
    /// Whether the gates switch.
    pub gates_enabled: bool,
    /// The fault latched or waiting for its automatic restart, if any.
    pub fault: Option<Fault>,
    /// Where the supervisor is (`Latched` is the one state that needs the
    /// main loop: `Reset`, then `Start`).
    pub supervisor: Supervisor,
    /// Automatic restarts taken in the present restart window.
    pub restarts: u32,
    /// The power references in force `(P_r, Q_r)` \[pu\] (after the ramp).
    pub references_in_force: (f32, f32),
    /// Measured active and reactive power \[pu\].
    pub p_q_pu: (f32, f32),
    /// The last refused command and why (cleared by [`Mailbox::take_refusal`]).
    pub refused: Option<(Command, ParamError)>,
}

/// The queue of commands and the last snapshot.
#[derive(Clone, Debug, PartialEq)]
pub struct Mailbox {
    queue: [Option<Command>; QUEUE],
    head: usize,
    len: usize,
    snapshot: Snapshot,
}

impl Default for Mailbox {
    fn default() -> Self {
        Self::new()
    }
}

impl Mailbox {
    /// Empty, with a disabled snapshot (`const`: it can be a `static`).
    pub const fn new() -> Self {
        Self {
            queue: [None; QUEUE],
            head: 0,
            len: 0,
            snapshot: Snapshot {
                ticks: 0,
                applied: 0,
                status: Status::Disabled,
                gates_enabled: false,
                fault: None,
                supervisor: Supervisor::Disabled,
                restarts: 0,
                references_in_force: (0.0, 0.0),
                p_q_pu: (0.0, 0.0),
                refused: None,
            },
        }
    }

    /// Main loop: queues `c`; a full queue gives it back.
    pub fn post(&mut self, c: Command) -> Result<(), Command> {
        if self.len == QUEUE {
            return Err(c);
        }
        let slot = (self.head + self.len) % QUEUE;
        if let Some(s) = self.queue.get_mut(slot) {
            *s = Some(c);
            self.len += 1;
            Ok(())
        } else {
            Err(c)
        }
    }

    /// Commands waiting.
    pub fn pending(&self) -> usize {
        self.len
    }

    /// ISR: the oldest command, removed from the queue.
    pub fn take_next(&mut self) -> Option<Command> {
        if self.len == 0 {
            return None;
        }
        let c = self.queue.get_mut(self.head).and_then(Option::take);
        self.head = (self.head + 1) % QUEUE;
        self.len -= 1;
        c
    }

    /// ISR, after the tick: the snapshot the main loop reads, with the
    /// command applied this period and its result.
    pub fn publish(
        &mut self,
        applied: Option<(Command, Result<(), ParamError>)>,
        out: &Output<f32>,
        controller: &Controller<f32>,
    ) {
        let t = controller.telemetry();
        let s = &mut self.snapshot;
        if let Some((c, r)) = applied {
            s.applied = s.applied.wrapping_add(1);
            if let Err(e) = r {
                s.refused = Some((c, e));
            }
        }
        s.ticks = s.ticks.wrapping_add(1);
        s.status = out.status;
        s.gates_enabled = out.gates_enabled;
        s.fault = controller.fault();
        s.supervisor = controller.supervisor();
        s.restarts = controller.restart_budget().used;
        s.references_in_force = controller.power_references_in_force();
        s.p_q_pu = (t.p_pu, t.q_pu);
    }

    /// Main loop: the last snapshot.
    pub fn snapshot(&self) -> Snapshot {
        self.snapshot
    }

    /// Main loop: the last refused command, cleared.
    pub fn take_refusal(&mut self) -> Option<(Command, ParamError)> {
        self.snapshot.refused.take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gfm_firmware::{Measurements, Param, Params, TABLE_II_5KW};

    fn controller() -> Controller<f32> {
        Controller::new(&Params::from_f64(&TABLE_II_5KW)).unwrap()
    }

    fn grid() -> Measurements<f32> {
        Measurements {
            i_abc_a: [0.0; 3],
            v_abc_v: [81.6, -40.8, -40.8],
            v_dc_v: 200.0,
        }
    }

    /// The grid at tick `n`: 50 Hz, Table II's 81.6 V peak, from angle 1 rad.
    fn grid_at(n: u32, c: &Controller<f32>) -> Measurements<f32> {
        let d = c.design();
        let theta = 1.0 + d.power.omega0_rad_s * d.ts_s * n as f32;
        let v = |k: f32| 81.6 * gfm_firmware::sin_cos(theta - k * 2.094_395_1).1;
        Measurements {
            v_abc_v: [v(0.0), v(1.0), v(2.0)],
            ..grid()
        }
    }

    /// One ISR on the rotating grid at tick `n`.
    fn isr_at(mb: &mut Mailbox, c: &mut Controller<f32>, n: u32) -> Output<f32> {
        let applied = mb.take_next().map(|cmd| (cmd, apply(cmd, c)));
        let out = c.tick(&grid_at(n, c));
        mb.publish(applied, &out, c);
        out
    }

    /// ISRs from tick `*n` until the snapshot's supervisor is `want`
    /// (panics after one simulated second); the ticks taken.
    fn until(mb: &mut Mailbox, c: &mut Controller<f32>, n: &mut u32, want: Supervisor) -> u32 {
        let start = *n;
        while mb.snapshot().supervisor != want {
            assert!(
                *n - start < 50_000,
                "no {want:?} within 1 s: {:?}",
                mb.snapshot()
            );
            isr_at(mb, c, *n);
            *n += 1;
        }
        *n - start
    }

    /// One ISR: take, apply, tick, publish.
    fn isr(mb: &mut Mailbox, c: &mut Controller<f32>) -> Output<f32> {
        let applied = mb.take_next().map(|cmd| (cmd, apply(cmd, c)));
        let out = c.tick(&grid());
        mb.publish(applied, &out, c);
        out
    }

    #[test]
    fn commands_keep_their_order_one_per_tick() {
        let mut mb = Mailbox::new();
        let mut c = controller();
        mb.post(Command::SetPowerReferences(0.5, 0.1)).unwrap();
        mb.post(Command::Enable).unwrap();
        mb.post(Command::Disable).unwrap();
        assert_eq!(mb.pending(), 3);
        assert_eq!(isr(&mut mb, &mut c).status, Status::Disabled);
        assert_eq!(c.power_references(), (0.5, 0.1));
        assert!(isr(&mut mb, &mut c).gates_enabled);
        assert!(!isr(&mut mb, &mut c).gates_enabled);
        assert_eq!(mb.pending(), 0);
        let s = mb.snapshot();
        assert_eq!((s.ticks, s.applied, s.status), (3, 3, Status::Disabled));
    }

    #[test]
    fn a_full_queue_gives_the_command_back_and_wraps_around() {
        let mut mb = Mailbox::new();
        let mut c = controller();
        for k in 0..QUEUE {
            mb.post(Command::SetAngle(k as f32 * 0.1)).unwrap();
        }
        assert_eq!(mb.post(Command::Enable), Err(Command::Enable));
        // Drain half, refill: the ring wraps and keeps the order.
        for _ in 0..QUEUE / 2 {
            isr(&mut mb, &mut c);
        }
        mb.post(Command::Reset).unwrap();
        mb.post(Command::Enable).unwrap();
        let mut order = std::vec::Vec::new();
        while let Some(cmd) = mb.take_next() {
            order.push(cmd);
        }
        assert_eq!(order.len(), QUEUE / 2 + 2);
        assert_eq!(&order[QUEUE / 2..], &[Command::Reset, Command::Enable]);
        assert_eq!(order[0], Command::SetAngle((QUEUE / 2) as f32 * 0.1));
    }

    #[test]
    fn a_refused_reference_comes_back_named_and_changes_nothing() {
        let mut mb = Mailbox::new();
        let mut c = controller();
        mb.post(Command::SetPowerReferences(0.2, 0.0)).unwrap();
        mb.post(Command::SetPowerReferences(3.0, 0.0)).unwrap();
        mb.post(Command::SetFeedforward(Feedforward::LowPass {
            f_ff_hz: 30e3,
        }))
        .unwrap();
        isr(&mut mb, &mut c);
        isr(&mut mb, &mut c);
        let (cmd, e) = mb.take_refusal().expect("refused");
        assert_eq!(cmd, Command::SetPowerReferences(3.0, 0.0));
        assert_eq!(e.param, Param::PRef);
        assert_eq!(c.power_references(), (0.2, 0.0));
        isr(&mut mb, &mut c);
        assert_eq!(mb.take_refusal().map(|(_, e)| e.param), Some(Param::FFf));
        assert_eq!(mb.take_refusal(), None);
    }

    #[test]
    fn start_synchronises_ramps_and_restarts_without_the_main_loop() {
        let mut mb = Mailbox::new();
        let mut c = controller();
        let mut n = 0;
        mb.post(Command::SetPowerReferences(0.4, 0.1)).unwrap();
        mb.post(Command::Start).unwrap();
        isr_at(&mut mb, &mut c, n);
        n += 1;
        assert_eq!(mb.snapshot().supervisor, Supervisor::Disabled);
        isr_at(&mut mb, &mut c, n);
        n += 1;
        // Synchronising: gates off until the PLL locks.
        assert_eq!(mb.snapshot().status, Status::Synchronising);
        assert!(!mb.snapshot().gates_enabled);
        let locked = until(&mut mb, &mut c, &mut n, Supervisor::Running);
        assert!(locked > 10, "the PLL takes time: {locked} ticks");
        // Then the references in force ramp up to those set.
        isr_at(&mut mb, &mut c, n);
        n += 1;
        let (p, q) = mb.snapshot().references_in_force;
        assert!(mb.snapshot().gates_enabled);
        assert!(p > 0.0 && p < 0.4 && q > 0.0 && q <= 0.1, "{p}, {q}");
        // A trip on an overcurrent sample: the supervisor waits, then
        // synchronises and runs again with no command from the main loop.
        let mut spike = grid_at(n, &c);
        spike.i_abc_a[0] = 1.1 * c.design().limits.i_trip_a;
        let out = c.tick(&spike);
        mb.publish(None, &out, &c);
        n += 1;
        assert_eq!(out.status, Status::Fault(Fault::Overcurrent));
        let s = mb.snapshot();
        assert_eq!(
            s.supervisor,
            Supervisor::Waiting {
                fault: Fault::Overcurrent
            }
        );
        assert_eq!((s.fault, s.restarts), (Some(Fault::Overcurrent), 1));
        isr_at(&mut mb, &mut c, n);
        n += 1;
        assert_eq!(mb.snapshot().status, Status::Waiting(Fault::Overcurrent));
        let waited = until(&mut mb, &mut c, &mut n, Supervisor::Synchronising);
        let t_restart = c.design().supervisor.t_restart_s / c.design().ts_s;
        assert!((waited as f32 - t_restart).abs() <= 2.0, "{waited} ticks");
        assert!(!mb.snapshot().gates_enabled);
        until(&mut mb, &mut c, &mut n, Supervisor::Running);
        isr_at(&mut mb, &mut c, n);
        assert!(mb.snapshot().gates_enabled);
        assert_eq!(mb.snapshot().fault, None);
        assert!(mb.snapshot().references_in_force.0 < 0.4, "ramps again");
    }

    #[test]
    fn with_no_restart_left_a_trip_latches_until_reset_and_start() {
        let mut p = Params::from_f64(&TABLE_II_5KW);
        p.restart_max = 0;
        let mut c = Controller::new(&p).unwrap();
        let mut mb = Mailbox::new();
        let mut n = 0;
        mb.post(Command::Start).unwrap();
        until(&mut mb, &mut c, &mut n, Supervisor::Running);
        let mut spike = grid_at(n, &c);
        spike.i_abc_a[1] = -1.1 * c.design().limits.i_trip_a;
        let out = c.tick(&spike);
        mb.publish(None, &out, &c);
        n += 1;
        let latched = Supervisor::Latched {
            fault: Fault::Overcurrent,
        };
        for _ in 0..20_000 {
            isr_at(&mut mb, &mut c, n);
            n += 1;
            assert_eq!(mb.snapshot().supervisor, latched);
            assert!(!mb.snapshot().gates_enabled);
        }
        mb.post(Command::Reset).unwrap();
        mb.post(Command::Start).unwrap();
        isr_at(&mut mb, &mut c, n);
        n += 1;
        assert_eq!(mb.snapshot().fault, None);
        until(&mut mb, &mut c, &mut n, Supervisor::Running);
    }

    #[test]
    fn a_fault_shows_in_the_snapshot_until_reset_and_enable() {
        let mut mb = Mailbox::new();
        let mut c = controller();
        mb.post(Command::Enable).unwrap();
        isr(&mut mb, &mut c);
        let mut bad = grid();
        bad.v_dc_v = f32::NAN;
        let out = c.tick(&bad);
        mb.publish(None, &out, &c);
        assert_eq!(mb.snapshot().fault, Some(Fault::NonFiniteMeasurement));
        mb.post(Command::Reset).unwrap();
        mb.post(Command::Enable).unwrap();
        isr(&mut mb, &mut c);
        assert_eq!(mb.snapshot().fault, None);
        assert!(isr(&mut mb, &mut c).gates_enabled);
    }
}
