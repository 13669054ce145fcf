//! The emulated board's frames on their way out (the wire's faults, a
//! stall, a full port) and what it counts of them and of the host's
//! commands: the board logic's `Outbox`.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use super::counters::Shared;
use super::port::Port;
use super::{SimEvent, wire};
use crate::board::{Event, Outbox};
use crate::fdio::Io;
use crate::protocol::Message;

/// Lost samples remembered until an answer passes them.
const PENDING_LOST_MAX: usize = 65_536;

/// The wire between the board logic and the host, with the emulator's
/// counters and event log.
pub(super) struct Uplink<P, F> {
    pub(super) port: P,
    pub(super) wire: wire::Wire,
    pub(super) shared: Arc<Shared>,
    pub(super) on_event: F,
    /// The sample period, s (for the garbage rate).
    period_s: f64,
    /// Losses count from the first intact sample of a session.
    delivered_one: bool,
    /// The last frame's delimiter was flipped: the next frame merges with it.
    merge_next: bool,
    stall_left: u64,
    /// The last intact sample, and when it was written, until answered.
    awaiting: Option<(u32, Instant)>,
    /// Lost samples no answer has yet passed.
    pending_lost: VecDeque<u32>,
    /// A session began: the emulator's operator stands the body up.
    pub(super) session_began: bool,
    /// A CLEAR_FAULT came.
    pub(super) clear_fault: bool,
}

impl<P: Port, F: FnMut(SimEvent)> Uplink<P, F> {
    pub(super) fn new(
        port: P,
        wire: wire::Wire,
        shared: Arc<Shared>,
        on_event: F,
        period_s: f64,
    ) -> Self {
        Self {
            port,
            wire,
            shared,
            on_event,
            period_s,
            delivered_one: false,
            merge_next: false,
            stall_left: 0,
            awaiting: None,
            pending_lost: VecDeque::with_capacity(1024),
            session_began: false,
            clear_fault: false,
        }
    }

    /// A sample numbered but not to reach the host.
    fn lost(&mut self, seq: u32) {
        if self.delivered_one {
            self.shared.samples_lost.fetch_add(1, Ordering::Relaxed);
            if self.pending_lost.len() == PENDING_LOST_MAX {
                self.pending_lost.pop_front();
            }
            self.pending_lost.push_back(seq);
        }
    }

    /// A sample through the stall, the garbage and the drops; true unless
    /// the port had no room for it.
    fn send_sample(&mut self, seq: u32, frame: &[u8]) -> bool {
        let stall = self.shared.stall_samples.swap(0, Ordering::Relaxed);
        if stall > 0 {
            self.stall_left = stall;
            (self.on_event)(SimEvent::StallBegins { samples: stall });
        }
        if self.stall_left > 0 {
            self.stall_left -= 1;
            self.lost(seq);
            if self.stall_left == 0 {
                (self.on_event)(SimEvent::StallEnds);
            }
            return true;
        }
        let mut garbage = [0u8; 48];
        let n = self.wire.garbage(self.period_s, &mut garbage);
        if n > 0 && self.port.write(&garbage[..n]) == Io::Ready(n) {
            self.shared.garbage_bursts.fetch_add(1, Ordering::Relaxed);
            // The burst ends in a delimiter: no merge across it.
            self.merge_next = false;
        }
        if self.wire.drop_frame() {
            self.lost(seq);
            return true;
        }
        match self.write(frame) {
            Delivery::Intact => {
                self.awaiting = Some((seq, Instant::now()));
                self.delivered_one = true;
                self.shared.samples_sent.fetch_add(1, Ordering::Relaxed);
                true
            }
            Delivery::Corrupted => {
                self.shared.samples_sent.fetch_add(1, Ordering::Relaxed);
                self.lost(seq);
                true
            }
            Delivery::Unsent => {
                self.lost(seq);
                false
            }
        }
    }

    /// Passes the frame through the wire's flips and writes it.
    fn write(&mut self, frame: &[u8]) -> Delivery {
        let mut bytes = [0u8; crate::protocol::MAX_ENCODED];
        let bytes = &mut bytes[..frame.len()];
        bytes.copy_from_slice(frame);
        let (flipped, delimiter) = self.wire.flip(bytes);
        self.shared
            .bytes_flipped_up
            .fetch_add(flipped as u64, Ordering::Relaxed);
        let merged = std::mem::replace(&mut self.merge_next, false);
        match self.port.send_frame(bytes) {
            Io::Ready(k) if k == bytes.len() => {
                self.merge_next = delimiter;
                if flipped > 0 || merged {
                    Delivery::Corrupted
                } else {
                    Delivery::Intact
                }
            }
            _ => Delivery::Unsent,
        }
    }

    /// A COMMAND came: the losses it shows the host has seen, the answer's
    /// time, the stale count.
    fn command(&mut self, answers_seq: u32, fresh: bool) {
        self.shared.commands.fetch_add(1, Ordering::Relaxed);
        // The host answers a sample it received: it has seen the gap of
        // every lost one before it.
        while let Some(&seq) = self.pending_lost.front()
            && (answers_seq.wrapping_sub(seq) as i32) > 0
        {
            self.pending_lost.pop_front();
            self.shared
                .samples_lost_seen
                .fetch_add(1, Ordering::Relaxed);
        }
        if let Some((seq, sent)) = self.awaiting
            && seq == answers_seq
        {
            self.awaiting = None;
            self.shared.record_answer(sent.elapsed());
        }
        if !fresh {
            self.shared.stale_commands.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// A session began: its losses count afresh.
    fn session(&mut self) {
        self.delivered_one = false;
        self.shared.samples_lost.store(0, Ordering::Relaxed);
        self.shared.samples_lost_seen.store(0, Ordering::Relaxed);
        self.pending_lost.clear();
        self.shared.sessions.fetch_add(1, Ordering::Relaxed);
        self.session_began = true;
    }
}

impl<P: Port, F: FnMut(SimEvent)> Outbox for Uplink<P, F> {
    fn send(&mut self, message: &Message, frame: &[u8]) -> bool {
        match message {
            Message::Sample(s) => self.send_sample(s.seq, frame),
            Message::Fault(_) => {
                self.shared.fault_reports.fetch_add(1, Ordering::Relaxed);
                self.write(frame) != Delivery::Unsent
            }
            _ => self.write(frame) != Delivery::Unsent,
        }
    }

    fn event(&mut self, event: Event) {
        let sim = match event {
            Event::Session {
                host_version,
                watchdog_ms,
            } => {
                self.awaiting = None;
                self.session();
                SimEvent::Session {
                    host_version,
                    watchdog_ms,
                }
            }
            Event::VersionRefused { host_version } => {
                self.awaiting = None;
                SimEvent::VersionRefused { host_version }
            }
            Event::Command { answers_seq, fresh } => return self.command(answers_seq, fresh),
            Event::Rejected => {
                self.shared.rejected_frames.fetch_add(1, Ordering::Relaxed);
                return;
            }
            Event::OutputEnabled => SimEvent::OutputEnabled,
            Event::OutputDisabled => SimEvent::OutputDisabled,
            Event::WatchdogTripped { since_ms } => {
                self.shared.watchdog_trips.fetch_add(1, Ordering::Relaxed);
                SimEvent::WatchdogTripped { since_ms }
            }
            Event::Overcurrent { current_ma } => {
                self.shared
                    .overcurrent_trips
                    .fetch_add(1, Ordering::Relaxed);
                SimEvent::Overcurrent {
                    amps: f64::from(current_ma) / 1000.0,
                }
            }
            Event::ClearFault { cleared } => {
                self.clear_fault = true;
                if !cleared {
                    return;
                }
                SimEvent::FaultCleared
            }
        };
        (self.on_event)(sim);
    }
}

/// What became of a frame.
#[derive(Debug, PartialEq, Eq)]
enum Delivery {
    Intact,
    Corrupted,
    Unsent,
}
