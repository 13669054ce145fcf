//! The daemon's tick on the real-time thread: the one tick of
//! [`crate::tick::TickCore`] (read, board faults, step, commands,
//! supervise, write) with the daemon's own inputs and outputs around it
//! (the command queues, the stop socket's disarms, publishing, the end of a
//! run). Everything it needs is built before the first tick; the tick
//! itself allocates nothing, takes no lock and logs nothing.

mod publish;
mod shared;

use std::sync::Arc;
use std::sync::atomic::{AtomicI32, Ordering};

use drivers::Rig;
use rt_loop::{DeviceWait, Flow, LoopStats, Pacing, Periodic, TickInfo};

pub use shared::{CommandIn, CommandOut, Shared, Status, StopReason, TaskOutput};

use super::relay::{Outgoing, Relay};
use crate::config::Config;
use crate::tick::{COMMANDS_PER_TICK, Pending, Start, TickCore};
use daq_core::supervisor::State;
use daq_ipc::{Health, TickState, event_kind, stop_code};

/// The health report's period on the loop's clock, ns.
const HEALTH_PERIOD_NS: u64 = 1_000_000_000;

/// The daemon's periodic task.
pub struct RigTask {
    rig: Box<dyn Rig>,
    core: TickCore,
    relay: Relay,
    shared: Arc<Shared>,
    pacing: Pacing,
    period_ns: u64,
    start_ns: u64,
    /// The loop's time (since `start_ns`) at which the next health report
    /// is due.
    next_health_ns: u64,
    end_tick: Option<u64>,
    event_seq: u64,
    health_seq: u64,
    last_state: State,
    last_faults: u32,
    publish_failures: u64,
    disarms_applied: u64,
    rt_granted: u32,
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
    /// Hash of the calibration in force at start (0: the configuration's).
    pub calibration_hash: u64,
    /// The daemon's own recorder's failure (0: none; see
    /// `RecorderThread::failure`).
    pub recorder_failure: Option<Arc<AtomicI32>>,
}

impl RigTask {
    /// Builds the task, on the loop's thread once it knows the real-time
    /// grants it got (`rt_granted`, bits as in `Health::rt_granted`). Arms
    /// at once if the configuration says so.
    pub fn new(parts: TaskParts, rt_granted: u32) -> Self {
        let config = parts.config;
        Self {
            rig: parts.rig,
            relay: parts.relay,
            pacing: config.loop_.pacing.to_rt(),
            period_ns: config.loop_.period_ns().max(1),
            start_ns: 0,
            next_health_ns: HEALTH_PERIOD_NS,
            end_tick: parts
                .duration_s
                .map(|d| (d * config.loop_.rate_hz).round() as u64),
            event_seq: 0,
            health_seq: 0,
            last_state: State::Disabled,
            last_faults: 0,
            publish_failures: 0,
            disarms_applied: 0,
            rt_granted,
            recorder_failure: parts.recorder_failure,
            recorder_failed: false,
            last: TickState::default(),
            health: Health::default(),
            shared: parts.shared,
            core: TickCore::new(config, Start::Configured, parts.calibration_hash),
        }
    }

    fn now_ns(&self, info: &TickInfo) -> u64 {
        match self.pacing {
            Pacing::Lockstep => info.deadline_ns,
            _ => info.deadline_ns + info.latency_ns,
        }
    }

    /// The stop flag, read first: the output off before anything else,
    /// then said on the bus. True: the loop stops.
    fn stop_requested(&mut self, now: u64) -> bool {
        if !self.shared.stop.load(Ordering::Relaxed) {
            return false;
        }
        let _ = self.output_off();
        self.publish_stopped(now);
        true
    }

    /// The simulated rig moves on to `elapsed` (device pacing: the device's
    /// sample is the time).
    fn advance(&mut self, elapsed: u64) {
        if self.pacing != Pacing::Device {
            self.rig.advance_to(elapsed);
        }
    }

    /// The queued commands, at most a queue's worth a tick: the tick's work
    /// stays bounded however fast commands come; the rest wait for the
    /// next tick. Each outcome goes back with the state after it.
    fn commands(&mut self, pending: &Pending) {
        for _ in 0..COMMANDS_PER_TICK {
            let Some((token, request)) = self.shared.commands.pop() else {
                break;
            };
            let outcome = self.core.command(self.rig.as_mut(), request, pending);
            let supervisor = self.core.supervisor();
            let _ = self.shared.outcomes.force_push((
                token,
                outcome,
                supervisor.state(),
                supervisor.faults(),
            ));
        }
    }

    /// A disarm asked on the stop socket since the last tick, applied after
    /// the commands. Returns the count of disarm requests seen.
    fn socket_disarm(&mut self) -> u64 {
        let disarms = self.shared.disarm_requests.load(Ordering::Acquire);
        if disarms != self.disarms_applied {
            self.core.socket_disarm();
        }
        disarms
    }

    /// What the housekeeping thread reads every tick: the heartbeat, the
    /// state word, and the disarms applied (after the state, so that a
    /// reader then sees the state after them).
    fn share(&mut self, tick: &TickState, disarms: u64) {
        self.shared
            .heartbeat_ns
            .store(rt_loop::monotonic_ns(), Ordering::Relaxed);
        self.shared.state_word.store(
            u64::from(tick.state) << 32 | u64::from(tick.faults),
            Ordering::Relaxed,
        );
        self.shared.running.store(true, Ordering::Relaxed);
        if disarms != self.disarms_applied {
            self.disarms_applied = disarms;
            self.shared
                .disarms_applied
                .store(disarms, Ordering::Release);
        }
    }

    /// The end of a `--duration` run: output off, the last sample said.
    fn end_of_run(&mut self, now: u64) -> Flow {
        if self.end_tick.is_some_and(|end| self.core.seq() >= end) {
            let _ = self.output_off();
            self.publish_stopped(now);
            return Flow::Stop;
        }
        Flow::Continue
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
        if self.core.seq() == 0 {
            self.start_ns = now;
        }
        if self.stop_requested(now) {
            return Flow::Stop;
        }
        let elapsed = now - self.start_ns;
        self.advance(elapsed);
        let (sensors_ok, _) = self.core.read(self.rig.as_mut());
        self.core.board_faults(self.rig.as_ref());
        let mut pending = self.core.step(sensors_ok);
        self.commands(&pending);
        let disarms = self.socket_disarm();
        let verdict = self.core.supervise(info, &pending);
        let written = self.core.write(self.rig.as_mut(), verdict, &mut pending);
        let tick = self.core.state(
            self.rig.as_ref(),
            info,
            now,
            &pending,
            written,
            self.recorder_failed,
        );
        self.publish(&tick, now);
        self.health_due(stats, elapsed, &tick);
        self.share(&tick, disarms);
        self.end_of_run(now)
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
            faults_seen: self.core.faults_seen(),
            first_cause: self.core.first_cause(),
            output_off,
            link: self.rig.link(),
        }
    }
}
