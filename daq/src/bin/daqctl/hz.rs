//! `daqctl hz SERVICE`: a service's rate and gaps, as `ros2 topic hz`
//! shows a topic's: once a second the average rate over the latest
//! intervals, their shortest, longest and spread, and the messages missing
//! from the sequence numbers since it started.
//!
//! Intervals are those of the messages' own times (the daemon's clock:
//! what the loop did, whatever the delivery's batching); the configuration,
//! which carries none, is timed when it arrives.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use super::follow::Follow;

/// The intervals of the latest messages and the gaps seen so far.
#[derive(Debug, Default)]
pub struct Rate {
    intervals_ns: VecDeque<f64>,
    window: usize,
    last_ns: Option<u64>,
    last_seq: Option<u64>,
    /// Messages missing from the sequence numbers.
    pub missing: u64,
    /// Messages received.
    pub received: u64,
    /// How often the sequence numbers went back: a daemon that restarted
    /// (or a replay that began again). Intervals are then counted afresh.
    pub restarts: u64,
}

impl Rate {
    /// Over the latest `window` intervals.
    pub fn new(window: usize) -> Self {
        Self {
            window: window.max(1),
            ..Self::default()
        }
    }

    /// A message with this sequence number at this time.
    pub fn add(&mut self, seq: Option<u64>, time_ns: u64) {
        self.received += 1;
        if let (Some(seq), Some(last)) = (seq, self.last_seq) {
            if seq > last + 1 {
                self.missing += seq - last - 1;
            } else if seq <= last {
                // A new run: its first interval is not the loop's.
                self.restarts += 1;
                self.intervals_ns.clear();
                self.last_ns = None;
            }
        }
        if seq.is_some() {
            self.last_seq = seq;
        }
        if let Some(last) = self.last_ns
            && time_ns >= last
        {
            if self.intervals_ns.len() == self.window {
                self.intervals_ns.pop_front();
            }
            self.intervals_ns.push_back((time_ns - last) as f64);
        }
        self.last_ns = Some(time_ns);
    }

    /// The report line, `None` before two messages.
    pub fn line(&self) -> Option<String> {
        let n = self.intervals_ns.len();
        if n == 0 {
            return None;
        }
        let mean = self.intervals_ns.iter().sum::<f64>() / n as f64;
        let min = self
            .intervals_ns
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let max = self.intervals_ns.iter().copied().fold(0.0, f64::max);
        let var = self
            .intervals_ns
            .iter()
            .map(|d| (d - mean).powi(2))
            .sum::<f64>()
            / n as f64;
        let restarts = match self.restarts {
            0 => String::new(),
            n => format!("  restarts: {n} (seq went back: the figures are the latest run's)"),
        };
        Some(format!(
            "average rate: {:.3} Hz  min: {:.3} ms  max: {:.3} ms  std dev: {:.3} ms  window: {n}  missing: {}{restarts}",
            1e9 / mean,
            min * 1e-6,
            max * 1e-6,
            var.sqrt() * 1e-6,
            self.missing
        ))
    }
}

/// Reports once a second until the duration is over.
pub fn hz(follow: &Follow, window: usize) {
    let started = Instant::now();
    let mut rate = Rate::new(window);
    let mut reported = Instant::now();
    let mut received_then = 0;
    loop {
        for m in follow.pending() {
            let t = m
                .time_ns()
                .unwrap_or_else(|| started.elapsed().as_nanos() as u64);
            rate.add(m.seq(), t);
        }
        let over = follow.over();
        if reported.elapsed() >= Duration::from_secs(1) || over {
            reported = Instant::now();
            match rate.line() {
                Some(line) if rate.received > received_then => println!("{line}"),
                _ => println!("no new messages"),
            }
            received_then = rate.received;
        }
        if over {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restarted_daemon_is_counted_and_its_gap_is_no_interval() {
        let mut r = Rate::new(10);
        // A run to seq 3, then the daemon restarts 4.9 s later at seq 1.
        for (seq, t) in [
            (1, 0),
            (2, 1_000_000),
            (3, 2_000_000),
            (1, 4_902_000_000),
            (2, 4_903_000_000),
        ] {
            r.add(Some(seq), t);
        }
        assert_eq!((r.missing, r.restarts), (0, 1));
        let line = r.line().unwrap();
        assert!(
            line.starts_with("average rate: 1000.000 Hz") && line.contains("max: 1.000 ms"),
            "{line}"
        );
        assert!(line.contains("restarts: 1"), "{line}");
    }

    #[test]
    fn the_rate_is_over_the_window_and_gaps_are_counted() {
        let mut r = Rate::new(3);
        for (seq, t) in [
            (1, 0),
            (2, 1_000_000),
            (4, 3_000_000),
            (5, 4_000_000),
            (6, 5_000_000),
        ] {
            r.add(Some(seq), t);
        }
        assert_eq!(r.missing, 1);
        let line = r.line().unwrap();
        // The window holds the last three intervals: 2, 1, 1 ms.
        assert!(line.starts_with("average rate: 750.000 Hz"), "{line}");
        assert!(
            line.contains("window: 3") && line.contains("missing: 1"),
            "{line}"
        );
    }
}
