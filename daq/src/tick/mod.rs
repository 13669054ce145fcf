//! The tick, written once: read the sensors, take the board's own faults,
//! step the control stack, apply the commands, supervise, write the output,
//! and describe the tick as the [`TickState`] the daemon publishes.
//!
//! [`TickCore`] is the rig-independent part of a tick: the daemon's task
//! (`daemon::task`), the lockstep runner ([`crate::Lockstep`], and through
//! it the experiments) and re-simulation (`daq-resim`) each step it with
//! their own rig and their own source of commands, never a copy of it. The
//! phases allocate nothing, take no lock and log nothing.

mod apply;
mod phases;
mod simulated;

use drivers::Rig;
pub use rt_loop::TickInfo;

use crate::config::Config;
use daq_core::control::ControllerMode;
use daq_core::excitation::Excitation;
use daq_core::stack::{ControlStack, Reading, TickOutput};
use daq_core::supervisor::TripCause;
use daq_core::supervisor::{Supervisor, SupervisorConfig};
use daq_ipc::{IPC_VERSION, TickState, flags};

/// Commands the loop holds queued, and applies at most, in one tick.
pub const COMMANDS_PER_TICK: usize = 32;

/// How the supervisor starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Disabled; arms (with its ramp) in the first tick when
    /// `[supervisor] arm_at_start` says so: the daemon.
    Configured,
    /// Armed in the first tick with no ramp, so that the output is on from
    /// the first tick: the lockstep runner and the experiments.
    Balancing,
}

/// A tick in progress: what the sensors read and the stack computed, the
/// commands then act on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pending {
    /// What the stack computed.
    pub out: TickOutput,
    /// Whether every sensor read this tick.
    pub sensors_ok: bool,
}

/// What the write phase did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Written {
    /// Whether the output drives the motor this tick.
    pub enabled: bool,
    /// The excitation's voltage added this tick, V.
    pub excite: f64,
}

/// The rig-independent part of the daemon's tick (see the module doc).
#[derive(Debug, Clone)]
pub struct TickCore {
    stack: ControlStack,
    supervisor: Supervisor,
    excitation: Excitation,
    config: Config,
    start: Start,
    reading: Reading,
    seq: u64,
    missing_streak: u32,
    sensor_errors: u64,
    faults_seen: u32,
    first_cause: TripCause,
    calibration_hash: u64,
    applied: [u32; COMMANDS_PER_TICK + 1],
    n_applied: usize,
}

impl TickCore {
    /// The tick of `config` (which must be valid), its supervisor started
    /// as `start` says, with `calibration_hash` the hash of the calibration
    /// in force (0: the configuration's).
    pub fn new(config: Config, start: Start, calibration_hash: u64) -> Self {
        let dt = config.loop_.period();
        let supervisor = match start {
            Start::Configured => config.supervisor,
            Start::Balancing => SupervisorConfig {
                ramp_s: 0.0,
                ..config.supervisor
            },
        };
        Self {
            stack: ControlStack::new(&config),
            supervisor: Supervisor::new(supervisor, config.model.half_base(), dt),
            excitation: Excitation::new(&config.excitation, config.loop_.rate_hz),
            start,
            reading: Reading::default(),
            seq: 0,
            missing_streak: 0,
            sensor_errors: 0,
            faults_seen: 0,
            first_cause: TripCause::default(),
            calibration_hash,
            applied: [0; COMMANDS_PER_TICK + 1],
            n_applied: 0,
            config,
        }
    }

    /// The configuration in force (the commands change its controller and
    /// gains).
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The control stack.
    pub fn stack(&self) -> &ControlStack {
        &self.stack
    }

    /// The supervisor.
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// Whether the excitation runs.
    pub fn excitation_running(&self) -> bool {
        self.excitation.running()
    }

    /// The ticks completed (the last [`TickState::seq`]).
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// This tick's readings (the last good value of a sensor that failed).
    pub fn reading(&self) -> Reading {
        self.reading
    }

    /// Ticks in which a sensor failed to read.
    pub fn sensor_errors(&self) -> u64 {
        self.sensor_errors
    }

    /// Every fault bit that tripped so far.
    pub fn faults_seen(&self) -> u32 {
        self.faults_seen
    }

    /// Why the run's first fault tripped (bits 0: none tripped).
    pub fn first_cause(&self) -> TripCause {
        self.first_cause
    }

    /// The kinds (`command_kind`) of the commands applied this tick, in
    /// order.
    pub fn applied(&self) -> &[u32] {
        &self.applied[..self.n_applied]
    }

    /// The tick's [`TickState`] at `now_ns`, numbered (the one place a
    /// tick's state is built); `recorder_failed` sets its flag.
    pub fn state(
        &mut self,
        rig: &dyn Rig,
        info: &TickInfo,
        now_ns: u64,
        pending: &Pending,
        written: Written,
        recorder_failed: bool,
    ) -> TickState {
        self.seq += 1;
        let out = &pending.out;
        let state = self.supervisor.state();
        let faults = self.supervisor.faults();
        self.faults_seen |= faults;
        if self.first_cause.bits == 0 {
            self.first_cause = self.supervisor.cause();
        }
        let truth = rig.truth();
        let mut f = 0;
        for (bit, on) in [
            (flags::OUTPUT_ENABLED, written.enabled),
            (flags::SATURATED, out.voltage.saturated),
            (flags::COMPENSATION, self.stack.compensation()),
            (
                flags::OPERATIONAL,
                self.stack.controller().mode() == ControllerMode::Operational,
            ),
            (flags::ZMP_MEASURED_VALID, out.zmp_measured.valid),
            (flags::TRUTH_VALID, truth.is_some()),
            (flags::SENSOR_STALE, !pending.sensors_ok),
            (flags::RECORDER_FAILED, recorder_failed),
            (flags::EXCITED, written.enabled && written.excite != 0.0),
        ] {
            if on {
                f |= bit;
            }
        }
        let t = truth.unwrap_or_default();
        TickState {
            version: IPC_VERSION,
            state: state as u32,
            seq: self.seq,
            time_ns: now_ns,
            tick: info.index,
            counts: self.stack.counts(),
            q: out.q,
            qd: out.qd,
            u: out.u,
            tau_hat: out.tau_hat,
            v_cmd: out.voltage.requested,
            v_applied: if written.enabled {
                out.voltage.volts
            } else {
                0.0
            },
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
        }
    }
}
