//! What the emulated board counts, kept in atomics by its thread and read
//! as a snapshot by its handle.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use super::InjectedFault;

/// What the emulator has done, as a snapshot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimCounters {
    /// Host sessions begun (HOST_HELLOs answered).
    pub sessions: u64,
    /// Sample frames written whole to the wire.
    pub samples_sent: u64,
    /// Samples of the current session a host cannot have received, after
    /// the first intact one: dropped, cut by a full port, withheld by a
    /// stall, or corrupted by a flip (a flipped delimiter also costs the
    /// frame after it).
    pub samples_lost: u64,
    /// Of those, the ones older than the newest sample the host has
    /// answered: a host that numbers gaps has counted exactly these (the
    /// rest it cannot know of yet).
    pub samples_lost_seen: u64,
    /// Valid commands received.
    pub commands: u64,
    /// Of those, the ones answering a sample older than the board's last
    /// few: they feed no watchdog and never drive (an `enable = 0` among
    /// them still opens the bridge).
    pub stale_commands: u64,
    /// Runs of bytes from the host that were no valid frame.
    pub rejected_frames: u64,
    /// Bytes the wire flipped, board to host.
    pub bytes_flipped_up: u64,
    /// Bytes the wire flipped, host to board.
    pub bytes_flipped_down: u64,
    /// Garbage bursts sent.
    pub garbage_bursts: u64,
    /// Watchdog trips: no feeding command for the watchdog time while the
    /// output drove; the bridge opened and the trip latched. (The watchdog
    /// runs only while the output drives.)
    pub watchdog_trips: u64,
    /// FAULT reports sent.
    pub fault_reports: u64,
    /// Overcurrent trips.
    pub overcurrent_trips: u64,
    /// The largest armature current so far, A.
    pub peak_current_a: f64,
    /// The bridge drives now.
    pub output_enabled: bool,
    /// A trip (watchdog or overcurrent) is latched now.
    pub latched: bool,
    /// The plant's simulated time, s.
    pub time_s: f64,
    /// The plant's true angle, rad.
    pub q_rad: f64,
    /// Samples answered by a command naming them.
    pub answered: u64,
    /// From writing a sample to reading the command that answers it, us:
    /// median (5 us bins).
    pub answer_p50_us: f64,
    /// The same, 99th percentile.
    pub answer_p99_us: f64,
    /// The same, largest.
    pub answer_max_us: f64,
}

/// The counters the board's thread keeps and the handle reads, lock-free.
pub(super) struct Shared {
    pub(super) hang_up: AtomicBool,
    pub(super) stall_samples: AtomicU64,
    /// The `seq` the next sample takes (a board reset without a hello, or
    /// a jump), `u64::MAX` for none.
    pub(super) renumber: AtomicU64,
    pub(super) sessions: AtomicU64,
    pub(super) samples_sent: AtomicU64,
    pub(super) samples_lost: AtomicU64,
    pub(super) samples_lost_seen: AtomicU64,
    pub(super) commands: AtomicU64,
    pub(super) stale_commands: AtomicU64,
    pub(super) rejected_frames: AtomicU64,
    pub(super) bytes_flipped_up: AtomicU64,
    pub(super) bytes_flipped_down: AtomicU64,
    pub(super) garbage_bursts: AtomicU64,
    pub(super) watchdog_trips: AtomicU64,
    pub(super) fault_reports: AtomicU64,
    pub(super) overcurrent_trips: AtomicU64,
    pub(super) peak_current_a: AtomicU64,
    pub(super) output_enabled: AtomicBool,
    pub(super) latched: AtomicBool,
    pub(super) time_s: AtomicU64,
    pub(super) q_rad: AtomicU64,
    /// Answer times in [`ANSWER_BIN_US`] bins, the last one the overflow.
    pub(super) answer_bins: [AtomicU64; ANSWER_BINS + 1],
    pub(super) answer_max_ns: AtomicU64,
    /// Faults to report at the next period.
    pub(super) injected: Mutex<Vec<InjectedFault>>,
}

/// Width of an answer-time bin, us.
const ANSWER_BIN_US: u64 = 5;
/// Bins up to 2 ms.
const ANSWER_BINS: usize = 400;

impl Shared {
    /// What the board has done so far.
    pub(super) fn snapshot(&self) -> SimCounters {
        let s = self;
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let (answered, answer_p50_us, answer_p99_us, answer_max_us) = s.answers();
        SimCounters {
            sessions: get(&s.sessions),
            samples_sent: get(&s.samples_sent),
            samples_lost: get(&s.samples_lost),
            samples_lost_seen: get(&s.samples_lost_seen),
            commands: get(&s.commands),
            stale_commands: get(&s.stale_commands),
            rejected_frames: get(&s.rejected_frames),
            bytes_flipped_up: get(&s.bytes_flipped_up),
            bytes_flipped_down: get(&s.bytes_flipped_down),
            garbage_bursts: get(&s.garbage_bursts),
            watchdog_trips: get(&s.watchdog_trips),
            fault_reports: get(&s.fault_reports),
            overcurrent_trips: get(&s.overcurrent_trips),
            peak_current_a: f64::from_bits(get(&s.peak_current_a)),
            output_enabled: s.output_enabled.load(Ordering::Relaxed),
            latched: s.latched.load(Ordering::Relaxed),
            time_s: f64::from_bits(get(&s.time_s)),
            q_rad: f64::from_bits(get(&s.q_rad)),
            answered,
            answer_p50_us,
            answer_p99_us,
            answer_max_us,
        }
    }

    /// Keeps the largest armature current seen, A.
    pub(super) fn peak_current(&self, amps: f64) {
        if amps > f64::from_bits(self.peak_current_a.load(Ordering::Relaxed)) {
            self.peak_current_a.store(amps.to_bits(), Ordering::Relaxed);
        }
    }

    pub(super) fn record_answer(&self, took: Duration) {
        let ns = took.as_nanos().min(u128::from(u64::MAX)) as u64;
        let bin = ((ns / 1000 / ANSWER_BIN_US) as usize).min(ANSWER_BINS);
        self.answer_bins[bin].fetch_add(1, Ordering::Relaxed);
        self.answer_max_ns.fetch_max(ns, Ordering::Relaxed);
    }

    /// (answered, p50 us, p99 us, max us).
    fn answers(&self) -> (u64, f64, f64, f64) {
        let bins: Vec<u64> = self
            .answer_bins
            .iter()
            .map(|b| b.load(Ordering::Relaxed))
            .collect();
        let total: u64 = bins.iter().sum();
        let max = self.answer_max_ns.load(Ordering::Relaxed) as f64 * 1e-3;
        let quantile = |q: f64| {
            let want = (q * total as f64).ceil().max(1.0) as u64;
            let mut seen = 0;
            for (i, n) in bins.iter().enumerate() {
                seen += n;
                if seen >= want {
                    // The bin's upper edge, but never above the maximum.
                    return (((i as u64 + 1) * ANSWER_BIN_US) as f64).min(max);
                }
            }
            max
        };
        if total == 0 {
            return (0, 0.0, 0.0, 0.0);
        }
        (total, quantile(0.5), quantile(0.99), max)
    }
}

impl Default for Shared {
    fn default() -> Self {
        Self {
            hang_up: AtomicBool::new(false),
            stall_samples: AtomicU64::new(0),
            renumber: AtomicU64::new(u64::MAX),
            sessions: AtomicU64::new(0),
            samples_sent: AtomicU64::new(0),
            samples_lost: AtomicU64::new(0),
            samples_lost_seen: AtomicU64::new(0),
            commands: AtomicU64::new(0),
            stale_commands: AtomicU64::new(0),
            rejected_frames: AtomicU64::new(0),
            bytes_flipped_up: AtomicU64::new(0),
            bytes_flipped_down: AtomicU64::new(0),
            garbage_bursts: AtomicU64::new(0),
            watchdog_trips: AtomicU64::new(0),
            fault_reports: AtomicU64::new(0),
            overcurrent_trips: AtomicU64::new(0),
            peak_current_a: AtomicU64::new(0),
            output_enabled: AtomicBool::new(false),
            latched: AtomicBool::new(false),
            time_s: AtomicU64::new(0),
            q_rad: AtomicU64::new(0),
            answer_bins: std::array::from_fn(|_| AtomicU64::new(0)),
            answer_max_ns: AtomicU64::new(0),
            injected: Mutex::new(Vec::new()),
        }
    }
}
