//! The daemon's tick on the real-time thread: read, estimate, control,
//! supervise, write, publish. Everything it needs is built before the first
//! tick; the tick itself allocates nothing, takes no lock and logs nothing.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU64, Ordering};

use crossbeam::queue::ArrayQueue;
use drivers::Rig;
use rt_loop::{DeviceWait, Flow, LoopStats, Pacing, Periodic, TickInfo};

use super::commands::{Outcome, Request};
use super::relay::{Outgoing, Relay};
use crate::config::Config;
use daq_core::control::ControllerMode;
use daq_core::excitation::Excitation;
use daq_core::stack::{ControlStack, Reading, TickOutput};
use daq_core::supervisor::{Observation, State, Supervisor, fault};
use daq_ipc::TripCauseInHealth;
use daq_ipc::{Event, Health, IPC_VERSION, TickState, command_kind, event_kind, flags, stop_code};

/// Commands the loop holds queued, and applies at most, in one tick.
const COMMANDS_PER_TICK: usize = 32;

/// The health report's period on the loop's clock, ns.
const HEALTH_PERIOD_NS: u64 = 1_000_000_000;

/// A command token and its request, housekeeping to loop.
pub type CommandIn = ArrayQueue<(u64, Request)>;
/// A command token and its outcome with the state after it, loop to
/// housekeeping.
pub type CommandOut = ArrayQueue<(u64, Outcome, State, u32)>;

/// What the loop shares with the housekeeping thread, all lock-free.
#[derive(Debug)]
pub struct Shared {
    /// Set by the SIGINT/SIGTERM handler itself (and by an embedder): the
    /// loop reads it every tick, so the output is off in the next tick
    /// whatever the other threads are doing.
    pub stop: Arc<AtomicBool>,
    /// Disarms asked for on the stop socket, counted (the stop thread adds
    /// one per request).
    pub disarm_requests: AtomicU64,
    /// The count of disarm requests the loop has applied (it stores this
    /// after the tick's state, so a reader then sees the state after it).
    pub disarms_applied: AtomicU64,
    /// Whether the loop has ended (its output is then off).
    pub stopped: AtomicBool,
    /// Commands for the loop.
    pub commands: CommandIn,
    /// Outcomes for the housekeeping thread.
    pub outcomes: CommandOut,
    /// The latest status, once a second.
    pub status: ArrayQueue<Status>,
    /// CLOCK_MONOTONIC at the end of the last tick, ns (the watchdog's
    /// heartbeat; wall time even in lockstep).
    pub heartbeat_ns: AtomicU64,
    /// Whether the loop has passed its first tick.
    pub running: AtomicBool,
    /// Supervisor state (high 32 bits) and latched faults (low 32 bits),
    /// every tick.
    pub state_word: AtomicU64,
}

impl Shared {
    /// Queues sized for the command rate a human or a script makes.
    pub fn new() -> Self {
        Self::with_stop(Arc::new(AtomicBool::new(false)))
    }

    /// The same, with `stop` as the stop flag (the one the signal handler
    /// sets).
    pub fn with_stop(stop: Arc<AtomicBool>) -> Self {
        Self {
            stop,
            disarm_requests: AtomicU64::new(0),
            disarms_applied: AtomicU64::new(0),
            stopped: AtomicBool::new(false),
            commands: ArrayQueue::new(COMMANDS_PER_TICK),
            outcomes: ArrayQueue::new(COMMANDS_PER_TICK),
            status: ArrayQueue::new(4),
            heartbeat_ns: AtomicU64::new(0),
            running: AtomicBool::new(false),
            state_word: AtomicU64::new(0),
        }
    }
}

impl Shared {
    /// The supervisor state and latched faults the last tick stored (as in
    /// `TickState::state` and `::faults`).
    pub fn state_now(&self) -> (u32, u32) {
        let word = self.state_word.load(Ordering::Acquire);
        ((word >> 32) as u32, word as u32)
    }
}

impl Default for Shared {
    fn default() -> Self {
        Self::new()
    }
}

/// A once-a-second status for the status line.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Status {
    /// Seconds since start.
    pub time_s: f64,
    /// The latest tick.
    pub state: TickState,
    /// The health figures.
    pub health: Health,
}

/// Why the loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// SIGINT or SIGTERM.
    Signal,
    /// `--duration` reached.
    Duration,
}

/// What the loop hands back at the end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskOutput {
    /// Why it stopped.
    pub reason: StopReason,
    /// The last tick published.
    pub last: TickState,
    /// The last health figures.
    pub health: Health,
    /// Every fault bit that tripped during the run.
    pub faults_seen: u32,
    /// Why the run's first fault tripped (bits 0: none tripped).
    pub first_cause: daq_core::supervisor::TripCause,
    /// Whether the output was off when the loop ended.
    pub output_off: bool,
    /// The serial link's figures at the end (none on the mock rig).
    pub link: Option<drivers::LinkStats>,
}

/// The daemon's periodic task.
pub struct RigTask {
    rig: Box<dyn Rig>,
    stack: ControlStack,
    supervisor: Supervisor,
    excitation: Excitation,
    relay: Relay,
    config: Config,
    shared: Arc<Shared>,
    pacing: Pacing,
    period_ns: u64,
    start_ns: u64,
    /// The loop's time (since `start_ns`) at which the next health report
    /// is due.
    next_health_ns: u64,
    end_tick: Option<u64>,
    reading: Reading,
    seq: u64,
    event_seq: u64,
    health_seq: u64,
    last_state: State,
    last_faults: u32,
    faults_seen: u32,
    first_cause: daq_core::supervisor::TripCause,
    sensor_errors: u64,
    publish_failures: u64,
    missing_streak: u32,
    disarms_applied: u64,
    rt_granted: u32,
    calibration_hash: u64,
    recorder_failure: Option<Arc<AtomicI32>>,
    recorder_failed: bool,
    last: TickState,
    health: Health,
}

/// How the task is built (all of it before the first tick).
pub struct TaskParts {
    /// The rig.
    pub rig: Box<dyn Rig>,
    /// The configuration.
    pub config: Config,
    /// The hand-off to the publisher thread.
    pub relay: Relay,
    /// Shared with the housekeeping thread.
    pub shared: Arc<Shared>,
    /// Stop after this many seconds.
    pub duration_s: Option<f64>,
    /// The real-time grants (bits as in `Health::rt_granted`).
    pub rt_granted: u32,
    /// Hash of the calibration in force at start (0: the configuration's).
    pub calibration_hash: u64,
    /// The daemon's own recorder's failure (0: none; see
    /// `RecorderThread::failure`).
    pub recorder_failure: Option<Arc<AtomicI32>>,
}

impl RigTask {
    /// Builds the task. Arms at once if the configuration says so.
    pub fn new(parts: TaskParts) -> Self {
        let config = parts.config;
        let dt = config.loop_.period();
        Self {
            rig: parts.rig,
            stack: ControlStack::new(&config),
            supervisor: Supervisor::new(config.supervisor, config.model.half_base(), dt),
            excitation: Excitation::new(&config.excitation, config.loop_.rate_hz),
            relay: parts.relay,
            pacing: config.loop_.pacing.to_rt(),
            period_ns: config.loop_.period_ns().max(1),
            start_ns: 0,
            next_health_ns: HEALTH_PERIOD_NS,
            end_tick: parts
                .duration_s
                .map(|d| (d * config.loop_.rate_hz).round() as u64),
            reading: Reading::default(),
            seq: 0,
            event_seq: 0,
            health_seq: 0,
            last_state: State::Disabled,
            last_faults: 0,
            faults_seen: 0,
            first_cause: daq_core::supervisor::TripCause::default(),
            sensor_errors: 0,
            publish_failures: 0,
            missing_streak: 0,
            disarms_applied: 0,
            rt_granted: parts.rt_granted,
            calibration_hash: parts.calibration_hash,
            recorder_failure: parts.recorder_failure,
            recorder_failed: false,
            last: TickState::default(),
            health: Health::default(),
            shared: parts.shared,
            config,
        }
    }

    fn now_ns(&self, info: &TickInfo) -> u64 {
        match self.pacing {
            Pacing::Lockstep => info.deadline_ns,
            _ => info.deadline_ns + info.latency_ns,
        }
    }

    fn apply(&mut self, request: Request, out: &TickOutput) -> Outcome {
        match request {
            Request::Arm => match self.supervisor.arm(out.q) {
                Ok(()) => {
                    self.stack.reset_observer(out.q);
                    Outcome::Accepted("armed")
                }
                Err(e) => Outcome::Refused(match e {
                    daq_core::supervisor::ArmRefusal::Faulted => {
                        "a fault is latched: clear it first"
                    }
                    daq_core::supervisor::ArmRefusal::AlreadyArmed => "already armed",
                    daq_core::supervisor::ArmRefusal::NotUpright => {
                        "the body is not upright (beyond the arm window): hold it upright; the mock: stand-up, then arm"
                    }
                }),
            },
            Request::Disarm => {
                self.supervisor.disarm();
                Outcome::Accepted("disarmed: output off")
            }
            Request::ClearFault => {
                if self.supervisor.clear_fault() {
                    // The board's own latch goes with the operator's clear,
                    // never without it.
                    if self.rig.clear_fault().is_err() {
                        return Outcome::Accepted(
                            "fault cleared here, but the board could not be told (no link): a board trip stays until cleared again",
                        );
                    }
                    Outcome::Accepted("fault cleared: disabled, arm to drive again")
                } else {
                    Outcome::Refused("no fault is latched")
                }
            }
            Request::ZeroEncoder => {
                if self.supervisor.state() == State::Disabled {
                    self.stack.zero_encoder();
                    Outcome::Accepted("encoder zeroed here")
                } else {
                    Outcome::Refused("zeroing is allowed only while disabled")
                }
            }
            Request::SetController(mode) => {
                self.config.control.mode = mode;
                self.stack.select(&self.config.control, mode);
                Outcome::Accepted(match mode {
                    ControllerMode::Joint => "joint controller",
                    ControllerMode::Operational => "operational controller",
                })
            }
            Request::SetCompensation(on) => {
                self.stack.set_compensation(on);
                Outcome::Accepted(if on {
                    "compensation on"
                } else {
                    "compensation off"
                })
            }
            Request::SetGains { mode, kp, kv } => {
                match mode {
                    ControllerMode::Joint => {
                        self.config.control.joint.kp = kp;
                        self.config.control.joint.kv = kv;
                    }
                    ControllerMode::Operational => {
                        self.config.control.operational.kp = kp;
                        self.config.control.operational.kv = kv;
                    }
                }
                if self.stack.controller().mode() == mode {
                    self.stack.select(&self.config.control, mode);
                }
                Outcome::Accepted("gains set")
            }
            Request::StartScenario(experiment) => {
                let Some(sim) = self.rig.simulation() else {
                    return Outcome::Refused("scenarios exist only on the simulated rig");
                };
                let disturbance = experiment
                    .as_ref()
                    .map_or(drivers::mock::DisturbanceConfig::None, |e| {
                        e.disturbance.clone()
                    });
                if sim.start_disturbance(&disturbance).is_err() {
                    return Outcome::Refused("the scenario could not be started");
                }
                if let Some(e) = experiment {
                    self.config.control.mode = e.mode;
                    self.stack.select(&self.config.control, e.mode);
                    self.stack.set_compensation(e.compensation);
                }
                Outcome::Accepted("scenario started")
            }
            Request::SetCalibration(calibration, hash) => {
                self.stack.set_calibration(calibration);
                self.calibration_hash = hash;
                Outcome::Accepted("calibration in force")
            }
            Request::PlaceMass(mass) => match self.rig.simulation() {
                None => Outcome::Refused("test masses exist only on the simulated rig"),
                Some(sim) => match sim.place_mass(mass) {
                    Ok(()) => Outcome::Accepted("mass placed"),
                    Err(drivers::mock::PlateError::Invalid) => Outcome::Refused(
                        "the mass must be > 0 and at most 10 kg, within 0.2 m of the centre",
                    ),
                    Err(drivers::mock::PlateError::Full) => {
                        Outcome::Refused("the plate holds the most masses it takes")
                    }
                },
            },
            Request::ClearMasses => match self.rig.simulation() {
                None => Outcome::Refused("test masses exist only on the simulated rig"),
                Some(sim) => {
                    sim.clear_masses();
                    Outcome::Accepted("masses removed")
                }
            },
            Request::RigOnPlate(on) => {
                // The mock's "lift" only takes the rig's weight off the
                // cells: it may keep balancing in the air.
                match self.rig.simulation() {
                    None => Outcome::Refused("only the simulated rig can be lifted by command"),
                    Some(sim) => {
                        sim.set_rig_on_plate(on);
                        Outcome::Accepted(if on {
                            "rig on the plate"
                        } else {
                            "rig off the plate"
                        })
                    }
                }
            }
            Request::Excite(true) => {
                if self.supervisor.state() != State::Balancing {
                    Outcome::Refused("the excitation runs only while the rig balances: arm first")
                } else if self.excitation.running() {
                    Outcome::Refused("the excitation already runs")
                } else {
                    self.excitation.start();
                    Outcome::Accepted(
                        "excitation started: the [excitation] sequence on the voltage for its duration_s",
                    )
                }
            }
            Request::Excite(false) => {
                if self.excitation.running() {
                    self.excitation.stop();
                    Outcome::Accepted("excitation ended")
                } else {
                    Outcome::Refused("no excitation runs")
                }
            }
            Request::StandUp => match self.rig.simulation() {
                None => Outcome::Refused(
                    "only the simulated body stands up by command: stand the rig up by hand",
                ),
                Some(_) if self.supervisor.state().drives() => {
                    Outcome::Refused("the output is driven: disarm first")
                }
                Some(sim) => match sim.stand_up() {
                    Ok(()) => Outcome::Accepted("the simulated body stands upright at rest"),
                    Err(_) => Outcome::Refused("the output is driven: disarm first"),
                },
            },
        }
    }

    /// The next event, numbered, with the state and faults as they are.
    fn event(&mut self, kind: u32, code: u32, time_ns: u64) -> Event {
        self.event_seq += 1;
        Event {
            version: IPC_VERSION,
            kind,
            seq: self.event_seq,
            time_ns,
            tick_seq: self.seq,
            state: self.supervisor.state() as u32,
            faults: self.supervisor.faults(),
            code,
            reserved: 0,
        }
    }

    fn publish_event(&mut self, kind: u32, code: u32, time_ns: u64) {
        let event = self.event(kind, code, time_ns);
        if !self.send(Outgoing::Event(event)) {
            self.publish_failures += 1;
        }
    }

    /// The health figures as of `time_ns`, after `ticks` ticks run (in a
    /// tick: that tick included, so that `ticks - missing_samples` is the
    /// wake-up histogram's count).
    fn fill_health(&mut self, stats: &LoopStats, time_ns: u64, ticks: u64) {
        self.health_seq += 1;
        let q = [0.5, 0.99, 0.999, 1.0];
        self.health = Health {
            version: IPC_VERSION,
            state: self.supervisor.state() as u32,
            seq: self.health_seq,
            time_ns,
            ticks,
            overruns: stats.overruns,
            skipped: stats.skipped,
            missing_samples: stats.missing_samples,
            sensor_errors: self.sensor_errors,
            publish_failures: self.publish_failures,
            wake_us: stats.wake.quantiles_us(q),
            work_us: stats.work.quantiles_us(q),
            wake_log2_us: stats.wake.log2_bins(),
            faults: self.supervisor.faults(),
            rt_granted: self.rt_granted,
            ..Health::default()
        };
        self.supervisor.cause().write_to(&mut self.health);
        if let Some(link) = self.rig.link() {
            let h = &mut self.health;
            h.link_state = if link.connected { 1 } else { 2 };
            h.board_status = link.board_status.into();
            h.link_frames = link.frames;
            h.link_crc_errors = link.crc_errors;
            h.link_framing_errors = link.framing_errors;
            h.link_lost_samples = link.lost_samples;
            h.link_late_samples = link.late_samples;
            h.link_reconnects = link.reconnects;
            h.board_faults = link.board_faults;
            h.board_clock_ppm = link.board_clock_ppm;
        }
    }

    /// The last tick again, numbered, at `now`, with the output shown off:
    /// the last sample of a run.
    fn stopped_sample(&mut self, now: u64) -> TickState {
        self.seq += 1;
        let mut last = self.last;
        last.seq = self.seq;
        last.time_ns = now;
        last.v_applied = 0.0;
        last.flags &= !flags::OUTPUT_ENABLED;
        self.last = last;
        last
    }

    /// Publishes [`Self::stopped_sample`].
    fn publish_stopped(&mut self, now: u64) {
        let last = self.stopped_sample(now);
        if !self.send(Outgoing::State(last)) {
            self.publish_failures += 1;
        }
    }

    /// Hands `message` to the publisher; in lockstep waits for room (until
    /// a stop), elsewhere drops it when there is none. False: not sent.
    fn send(&self, message: Outgoing) -> bool {
        if self.pacing == Pacing::Lockstep {
            self.relay.send_waiting(message, &self.shared.stop)
        } else {
            self.relay.send(message)
        }
    }

    /// Output off: called on every way out of the loop.
    fn output_off(&mut self) -> bool {
        self.rig.disable().is_ok() && !self.rig.is_enabled()
    }
}

impl Drop for RigTask {
    /// Whatever ends the task (a panic included), the motor is left off.
    /// A loop that unwinds (a bug: it ends by an error) says so on the bus
    /// as `finish` would: the last sample with the output off, then the
    /// stop event with code 3. Neither waits for room in the queue, even
    /// in lockstep: nothing may hold a loop that is failing.
    fn drop(&mut self) {
        let _ = self.rig.disable();
        if std::thread::panicking() {
            self.shared.stopped.store(true, Ordering::Release);
            let now = self.last.time_ns;
            let last = self.stopped_sample(now);
            let _ = self.relay.send(Outgoing::State(last));
            let stop = self.event(event_kind::STOP, stop_code::ERROR, now);
            let _ = self.relay.send(Outgoing::Event(stop));
        }
    }
}

impl Periodic for RigTask {
    type Output = TaskOutput;

    fn wait_for_sample(&mut self, timeout_ns: u64) -> DeviceWait {
        match self.rig.wait_for_sample(timeout_ns) {
            Ok(()) => DeviceWait::Sample,
            Err(_) => DeviceWait::Timeout,
        }
    }

    fn tick(&mut self, info: &TickInfo, stats: &LoopStats) -> Flow {
        let now = self.now_ns(info);
        if self.seq == 0 {
            self.start_ns = now;
        }
        if self.shared.stop.load(Ordering::Relaxed) {
            // Output off before anything else, then say so on the bus.
            let _ = self.output_off();
            self.publish_stopped(now);
            return Flow::Stop;
        }
        let elapsed = now - self.start_ns;
        if self.pacing != Pacing::Device {
            self.rig.advance_to(elapsed);
        }
        // Read; a failed read keeps the last good value and is counted.
        let mut sensors_ok = true;
        match self.rig.read_counts() {
            Ok(c) => self.reading.counts = c,
            Err(_) => sensors_ok = false,
        }
        let mut cells = self.reading.cells;
        match self.rig.read_raw(&mut cells) {
            Ok(()) => self.reading.cells = cells,
            Err(_) => sensors_ok = false,
        }
        if !sensors_ok {
            self.sensor_errors += 1;
        }
        // A fault the board reported of itself (latched by the driver until
        // clear-fault) trips now: the output is off in this very tick.
        let board = self.rig.board_faults();
        if !board.is_empty() {
            self.supervisor
                .trip_external(fault::from_board(board), board, self.seq + 1);
        }
        let mut out = self.stack.step(&self.reading);
        if self.seq == 0 && self.config.supervisor.arm_at_start {
            let _ = self.apply(Request::Arm, &out);
        }
        // The kinds of the commands applied this tick, for their events
        // (published after the tick's state, so that an event's `tick_seq`
        // is the tick the command took effect in).
        let mut applied = [0u32; COMMANDS_PER_TICK + 1];
        let mut n_applied = 0;
        // At most a queue's worth a tick: the tick's work stays bounded
        // however fast commands come; the rest wait for the next tick.
        for _ in 0..COMMANDS_PER_TICK {
            let Some((token, request)) = self.shared.commands.pop() else {
                break;
            };
            let kind = request.kind();
            let outcome = self.apply(request, &out);
            if let Outcome::Accepted(_) = outcome {
                applied[n_applied] = kind;
                n_applied += 1;
            }
            let _ = self.shared.outcomes.force_push((
                token,
                outcome,
                self.supervisor.state(),
                self.supervisor.faults(),
            ));
        }
        // A disarm from the stop socket, after the commands so that it
        // wins over an arm in the same tick.
        let disarms = self.shared.disarm_requests.load(Ordering::Acquire);
        if disarms != self.disarms_applied {
            self.supervisor.disarm();
            applied[n_applied] = command_kind::DISARM;
            n_applied += 1;
        }
        // Supervise.
        self.missing_streak = if info.sample_missing {
            self.missing_streak + 1
        } else {
            0
        };
        let finite = [
            out.u,
            out.tau_hat,
            out.voltage.volts,
            out.voltage.requested,
            out.zmp_computed.x,
        ]
        .iter()
        .all(|v| v.is_finite());
        let observation = Observation {
            q: out.q,
            qd: out.qd,
            values_finite: finite,
            sensors_ok,
            // Deadlines missed in a row: overruns, the ticks one overrun
            // skipped, or device samples that did not come.
            consecutive_overruns: info
                .consecutive_overruns
                .max(info.skipped.min(u64::from(u32::MAX)) as u32)
                .max(self.missing_streak),
            zmp_x: out.zmp_measured.valid.then_some(out.zmp_measured.x),
            control_refused: out.control_error.is_some(),
            stall_ns: info.latency_ns.max(info.last_work_ns),
            seq: self.seq + 1,
        };
        let verdict = self.supervisor.check(&observation);
        // The excitation: only while balancing (a fault, a disarm, the ramp
        // of a new arm end it, and nothing starts it again but a command or,
        // once, `at_start`), added to Eq. 14's voltage within the limit.
        if verdict.state == State::Balancing {
            if self.config.excitation.at_start && !self.excitation.ever_started() {
                self.excitation.start();
            }
        } else {
            self.excitation.stop();
        }
        let excite = self.excitation.volts();
        // Write, or keep the output off.
        let mut enabled = false;
        if verdict.state.drives() {
            let v_max = self.config.control.v_max;
            let volts = (out.voltage.volts * verdict.scale + excite).clamp(-v_max, v_max);
            out.voltage.saturated |= excite != 0.0 && volts.abs() == v_max;
            match self.rig.set_voltage(volts) {
                Ok(applied) => {
                    enabled = true;
                    if applied != out.voltage.volts {
                        self.stack.override_applied(&mut out, Some(applied));
                    }
                }
                Err(_) => {
                    self.supervisor.trip_external(
                        fault::OUTPUT,
                        drivers::BoardFaults::NONE,
                        self.seq + 1,
                    );
                    let _ = self.rig.disable();
                    self.stack.override_applied(&mut out, None);
                }
            }
        } else {
            let _ = self.rig.disable();
            self.stack.override_applied(&mut out, None);
        }
        let state = self.supervisor.state();
        let faults = self.supervisor.faults();
        self.faults_seen |= faults;
        if self.first_cause.bits == 0 {
            self.first_cause = self.supervisor.cause();
        }
        // Publish.
        self.seq += 1;
        let truth = self.rig.truth();
        let mut f = 0;
        for (bit, on) in [
            (flags::OUTPUT_ENABLED, enabled),
            (flags::SATURATED, out.voltage.saturated),
            (flags::COMPENSATION, self.stack.compensation()),
            (
                flags::OPERATIONAL,
                self.stack.controller().mode() == ControllerMode::Operational,
            ),
            (flags::ZMP_MEASURED_VALID, out.zmp_measured.valid),
            (flags::TRUTH_VALID, truth.is_some()),
            (flags::SENSOR_STALE, !sensors_ok),
            (flags::RECORDER_FAILED, self.recorder_failed),
            (flags::EXCITED, enabled && excite != 0.0),
        ] {
            if on {
                f |= bit;
            }
        }
        let t = truth.unwrap_or_default();
        let tick = TickState {
            version: IPC_VERSION,
            state: state as u32,
            seq: self.seq,
            time_ns: now,
            tick: info.index,
            counts: self.stack.counts(),
            q: out.q,
            qd: out.qd,
            u: out.u,
            tau_hat: out.tau_hat,
            v_cmd: out.voltage.requested,
            v_applied: if enabled { out.voltage.volts } else { 0.0 },
            pxc: out.zmp_computed.x,
            pxm: out.zmp_measured.x,
            pym: out.zmp_measured.y,
            cell_force: out.zmp_measured.forces,
            cell_raw: self.reading.cells,
            faults,
            warnings: self.supervisor.warnings(),
            flags: f,
            wake_latency_ns: info.latency_ns.min(u64::from(u32::MAX)) as u32,
            work_ns: info.last_work_ns.min(u64::from(u32::MAX)) as u32,
            skipped: info.skipped.min(u64::from(u32::MAX)) as u32,
            truth_q: t.q,
            truth_qd: t.qd,
            truth_tau_p: t.forces.tau_p,
            truth_zmp: t.forces.zmp_x,
            calibration_hash: self.calibration_hash,
        };
        if !self.send(Outgoing::State(tick)) {
            self.publish_failures += 1;
        }
        self.last = tick;
        for &kind in &applied[..n_applied] {
            self.publish_event(event_kind::COMMAND, kind, now);
        }
        if state != self.last_state {
            self.publish_event(event_kind::STATE, state as u32, now);
            self.last_state = state;
        }
        if !self.recorder_failed
            && let Some(code) = self
                .recorder_failure
                .as_ref()
                .map(|f| f.load(Ordering::Relaxed))
                .filter(|code| *code != 0)
        {
            // The record's failure is news, not a fault: the output's
            // decision never depends on it.
            self.recorder_failed = true;
            self.publish_event(event_kind::RECORDER, code.max(0) as u32, now);
        }
        if faults != self.last_faults {
            self.publish_event(event_kind::FAULT, faults & !self.last_faults, now);
            self.last_faults = faults;
        }
        // Health once a second of the loop's clock (wall time in timer and
        // device pacing, virtual in lockstep), with the tick that completes
        // each second since the first tick: skipped deadlines do not
        // stretch it, and a stall of several seconds sends one report, not
        // a burst.
        if elapsed + self.period_ns >= self.next_health_ns {
            let behind = (elapsed + self.period_ns - self.next_health_ns) / HEALTH_PERIOD_NS;
            self.next_health_ns += (behind + 1) * HEALTH_PERIOD_NS;
            self.fill_health(stats, now, stats.ticks + 1);
            if !self.send(Outgoing::Health(self.health)) {
                self.publish_failures += 1;
            }
            let _ = self.shared.status.force_push(Status {
                time_s: elapsed as f64 * 1e-9,
                state: tick,
                health: self.health,
            });
        }
        self.shared
            .heartbeat_ns
            .store(rt_loop::monotonic_ns(), Ordering::Relaxed);
        self.shared.state_word.store(
            u64::from(state as u32) << 32 | u64::from(faults),
            Ordering::Relaxed,
        );
        self.shared.running.store(true, Ordering::Relaxed);
        if disarms != self.disarms_applied {
            self.disarms_applied = disarms;
            self.shared
                .disarms_applied
                .store(disarms, Ordering::Release);
        }
        if self.end_tick.is_some_and(|end| self.seq >= end) {
            let _ = self.output_off();
            self.publish_stopped(now);
            return Flow::Stop;
        }
        Flow::Continue
    }

    fn finish(mut self, stats: &LoopStats) -> TaskOutput {
        let output_off = self.output_off();
        self.shared.stopped.store(true, Ordering::Release);
        let reason = if self.shared.stop.load(Ordering::Relaxed) {
            StopReason::Signal
        } else {
            StopReason::Duration
        };
        self.fill_health(stats, self.last.time_ns, stats.ticks);
        self.publish_event(
            event_kind::STOP,
            match reason {
                StopReason::Signal => stop_code::SIGNAL,
                StopReason::Duration => stop_code::DURATION,
            },
            self.last.time_ns,
        );
        TaskOutput {
            reason,
            last: self.last,
            health: self.health,
            faults_seen: self.faults_seen,
            first_cause: self.first_cause,
            output_off,
            link: self.rig.link(),
        }
    }
}
