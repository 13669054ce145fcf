//! What the loop shares with the housekeeping thread (all lock-free), and
//! what it hands back at the end.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crossbeam::queue::ArrayQueue;

use crate::daemon::commands::{Outcome, Request};
use crate::tick::COMMANDS_PER_TICK;
use daq_core::supervisor::State;
use daq_ipc::{Health, TickState};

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
