//! What the task says on the bus: the tick's state and its events, the
//! health once a second, the last sample of a run.

use daq_ipc::TripCauseInHealth;
use std::sync::atomic::Ordering;

use rt_loop::{LoopStats, Pacing};

use super::{HEALTH_PERIOD_NS, RigTask, Status};
use crate::daemon::relay::Outgoing;
use crate::tick::COMMANDS_PER_TICK;
use daq_ipc::{Event, Health, IPC_VERSION, TickState, event_kind, flags};

impl RigTask {
    /// Publishes the tick's state, then its events: the commands applied
    /// (so that an event's `tick_seq` is the tick the command took effect
    /// in), a change of state, the recorder's failure, new faults.
    pub(super) fn publish(&mut self, tick: &TickState, now: u64) {
        if !self.send(Outgoing::State(*tick)) {
            self.publish_failures += 1;
        }
        self.last = *tick;
        // A copy on the stack: the events are numbered by the task.
        let mut kinds = [0u32; COMMANDS_PER_TICK + 1];
        let n = self.core.applied().len();
        kinds[..n].copy_from_slice(self.core.applied());
        for &kind in &kinds[..n] {
            self.publish_event(event_kind::COMMAND, kind, now);
        }
        let state = self.core.supervisor().state();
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
        let faults = tick.faults;
        if faults != self.last_faults {
            self.publish_event(event_kind::FAULT, faults & !self.last_faults, now);
            self.last_faults = faults;
        }
    }

    /// Health once a second of the loop's clock (wall time in timer and
    /// device pacing, virtual in lockstep), with the tick that completes
    /// each second since the first tick: skipped deadlines do not stretch
    /// it, and a stall of several seconds sends one report, not a burst.
    pub(super) fn health_due(&mut self, stats: &LoopStats, elapsed: u64, tick: &TickState) {
        if elapsed + self.period_ns < self.next_health_ns {
            return;
        }
        let behind = (elapsed + self.period_ns - self.next_health_ns) / HEALTH_PERIOD_NS;
        self.next_health_ns += (behind + 1) * HEALTH_PERIOD_NS;
        self.fill_health(stats, tick.time_ns, stats.ticks + 1);
        if !self.send(Outgoing::Health(self.health)) {
            self.publish_failures += 1;
        }
        let _ = self.shared.status.force_push(Status {
            time_s: elapsed as f64 * 1e-9,
            state: *tick,
            health: self.health,
        });
    }

    /// The next event, numbered, with the state and faults as they are.
    pub(super) fn event(&mut self, kind: u32, code: u32, time_ns: u64) -> Event {
        self.event_seq += 1;
        let supervisor = self.core.supervisor();
        Event {
            version: IPC_VERSION,
            kind,
            seq: self.event_seq,
            time_ns,
            tick_seq: self.last.seq,
            state: supervisor.state() as u32,
            faults: supervisor.faults(),
            code,
            reserved: 0,
        }
    }

    pub(super) fn publish_event(&mut self, kind: u32, code: u32, time_ns: u64) {
        let event = self.event(kind, code, time_ns);
        if !self.send(Outgoing::Event(event)) {
            self.publish_failures += 1;
        }
    }

    /// The health figures as of `time_ns`, after `ticks` ticks run (in a
    /// tick: that tick included, so that `ticks - missing_samples` is the
    /// wake-up histogram's count).
    pub(super) fn fill_health(&mut self, stats: &LoopStats, time_ns: u64, ticks: u64) {
        self.health_seq += 1;
        let q = [0.5, 0.99, 0.999, 1.0];
        let supervisor = self.core.supervisor();
        self.health = Health {
            version: IPC_VERSION,
            state: supervisor.state() as u32,
            seq: self.health_seq,
            time_ns,
            ticks,
            overruns: stats.overruns,
            skipped: stats.skipped,
            missing_samples: stats.missing_samples,
            sensor_errors: self.core.sensor_errors(),
            publish_failures: self.publish_failures,
            wake_us: stats.wake.quantiles_us(q),
            work_us: stats.work.quantiles_us(q),
            wake_log2_us: stats.wake.log2_bins(),
            faults: supervisor.faults(),
            rt_granted: self.rt_granted,
            ..Health::default()
        };
        supervisor.cause().write_to(&mut self.health);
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
    pub(super) fn stopped_sample(&mut self, now: u64) -> TickState {
        let mut last = self.last;
        last.seq += 1;
        last.time_ns = now;
        last.v_applied = 0.0;
        last.flags &= !flags::OUTPUT_ENABLED;
        self.last = last;
        last
    }

    /// Publishes [`Self::stopped_sample`].
    pub(super) fn publish_stopped(&mut self, now: u64) {
        let last = self.stopped_sample(now);
        if !self.send(Outgoing::State(last)) {
            self.publish_failures += 1;
        }
    }

    /// Hands `message` to the publisher; in lockstep waits for room (until
    /// a stop), elsewhere drops it when there is none. False: not sent.
    pub(super) fn send(&self, message: Outgoing) -> bool {
        if self.pacing == Pacing::Lockstep {
            self.relay.send_waiting(message, &self.shared.stop)
        } else {
            self.relay.send(message)
        }
    }
}
