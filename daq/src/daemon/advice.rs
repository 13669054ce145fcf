//! From a measured latency probe ([`rt_loop::measure_latency`]) to the two
//! limits that depend on how well the machine keeps time: the supervisor's
//! `timing_fault_ticks` (deadlines missed in a row before a timing fault)
//! and the board's `watchdog_ms` (how long the board drives on without a
//! fresh command), each with a margin, and a verdict on the machine.

use std::fmt;

use rt_loop::LatencyProbe;

use daq_core::plant::{BLIND_DRIVE_MAX_S, ticks_within};

use crate::config::{Config, DriverConfig};

/// The factor between what the machine showed and what is recommended.
pub const MARGIN: u64 = 2;

/// How fit the machine is for the loop, from the probe.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fitness {
    /// Every wake-up within a tenth of the tick, no deadline missed.
    RealTime,
    /// No deadline missed, but wake-ups late by more than a tenth of the tick.
    Usable,
    /// Deadlines missed in runs that the limits can still allow for.
    Marginal,
    /// Stalls longer than the voltage may stay on blind.
    Unfit,
}

/// The recommendation for this machine.
#[derive(Debug, Clone, PartialEq)]
pub struct Advice {
    /// The verdict.
    pub fitness: Fitness,
    /// Deadlines missed in a row the probe saw.
    pub missed_in_a_row: u64,
    /// The worst wake-up latency, us.
    pub max_latency_us: f64,
    /// The tick, us.
    pub period_us: f64,
    /// `[supervisor] timing_fault_ticks` to set (may exceed `ticks_limit`).
    pub timing_fault_ticks: u64,
    /// The most `timing_fault_ticks` may be at this rate.
    pub ticks_limit: u64,
    /// `[driver] watchdog_ms` to set (may exceed `watchdog_limit_ms`).
    pub watchdog_ms: u64,
    /// The most `watchdog_ms` may be.
    pub watchdog_limit_ms: u64,
    /// The configuration's own `timing_fault_ticks`.
    pub configured_ticks: u32,
    /// The configuration's own `watchdog_ms` (serial driver only).
    pub configured_watchdog_ms: Option<u16>,
}

impl Advice {
    /// The advice for `config` from `probe`.
    pub fn from_probe(probe: &LatencyProbe, config: &Config) -> Self {
        let period_us = probe.period_ns as f64 / 1000.0;
        let max_latency_us = probe.stats.wake.max_ns() as f64 / 1000.0;
        let missed = probe.missed_in_a_row;
        // Twice what was seen, and never fewer than two ticks in a row.
        let timing_fault_ticks = (MARGIN * missed).max(missed + 2);
        // The board waits for a command at most a tick plus the worst
        // wake-up after the sample that asked for it; twice that, whole ms.
        let gap_ms = (period_us + max_latency_us) / 1000.0;
        let watchdog_ms = ((MARGIN as f64 * gap_ms).ceil() as u64).max(2);
        let ticks_limit = u64::from(ticks_within(BLIND_DRIVE_MAX_S, config.loop_.rate_hz));
        let watchdog_limit_ms = (BLIND_DRIVE_MAX_S * 1e3) as u64;
        let fitness = if timing_fault_ticks > ticks_limit || watchdog_ms > watchdog_limit_ms {
            Fitness::Unfit
        } else if missed > 0 {
            Fitness::Marginal
        } else if max_latency_us > period_us / 10.0 {
            Fitness::Usable
        } else {
            Fitness::RealTime
        };
        Self {
            fitness,
            missed_in_a_row: missed,
            max_latency_us,
            period_us,
            timing_fault_ticks,
            ticks_limit,
            watchdog_ms,
            watchdog_limit_ms,
            configured_ticks: config.supervisor.timing_fault_ticks,
            configured_watchdog_ms: match &config.driver {
                DriverConfig::Serial(serial) => Some(serial.watchdog_ms),
                DriverConfig::Mock => None,
            },
        }
    }
}

impl fmt::Display for Advice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let verdict = match self.fitness {
            Fitness::RealTime => format!(
                "real-time: every wake-up within a tenth of the {:.0} us tick, no deadline missed",
                self.period_us
            ),
            Fitness::Usable => format!(
                "usable: no deadline missed, but the worst wake-up took {:.0} % of the tick",
                100.0 * self.max_latency_us / self.period_us
            ),
            Fitness::Marginal => format!(
                "marginal: {} deadlines missed in a row (a {:.1} ms stall); not a real-time machine",
                self.missed_in_a_row,
                self.max_latency_us / 1000.0
            ),
            Fitness::Unfit => format!(
                "UNFIT: a {:.1} ms stall, beyond the {} ms the last voltage may stay on blind; this machine cannot keep the rig safe",
                self.max_latency_us / 1000.0,
                self.watchdog_limit_ms
            ),
        };
        writeln!(f, "verdict: {verdict}")?;
        let ticks = if self.timing_fault_ticks > self.ticks_limit {
            format!(
                "{} (beyond the limit {})",
                self.timing_fault_ticks, self.ticks_limit
            )
        } else {
            self.timing_fault_ticks.to_string()
        };
        let would_latch = if u64::from(self.configured_ticks) <= self.missed_in_a_row {
            ": this run would have latched a timing fault"
        } else {
            ""
        };
        writeln!(
            f,
            "recommended [supervisor] timing_fault_ticks = {ticks} (at most {} deadlines missed in a row here, the larger of x{MARGIN} and +2; configured {}{would_latch})",
            self.missed_in_a_row, self.configured_ticks
        )?;
        let watchdog = if self.watchdog_ms > self.watchdog_limit_ms {
            format!(
                "{} (beyond the limit {})",
                self.watchdog_ms, self.watchdog_limit_ms
            )
        } else {
            self.watchdog_ms.to_string()
        };
        let configured = match self.configured_watchdog_ms {
            Some(ms) => format!("configured {ms}"),
            None => "the mock rig has none".to_owned(),
        };
        write!(
            f,
            "recommended [driver] watchdog_ms = {watchdog} (a tick plus the worst wake-up, {:.2} ms, x{MARGIN}, whole ms; {configured})",
            (self.period_us + self.max_latency_us) / 1000.0
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rt_loop::{Grant, LoopStats, RtReport};

    fn probe(latencies_us: &[u64], missed_in_a_row: u64) -> LatencyProbe {
        let mut stats = LoopStats::default();
        for us in latencies_us {
            stats.wake.record(us * 1000);
            stats.ticks += 1;
        }
        LatencyProbe {
            rt: RtReport {
                affinity: Grant::NotRequested,
                fifo: Grant::NotRequested,
                memory_lock: Grant::NotRequested,
                cpu_dma_latency: Grant::NotRequested,
                stack_prefaulted: 0,
                rt_throttling: None,
            },
            period_ns: 1_000_000,
            stats,
            missed_in_a_row,
        }
    }

    #[test]
    fn the_limits_follow_what_the_machine_showed() {
        let config = Config::default();
        let tuned = Advice::from_probe(&probe(&[5, 8, 40], 0), &config);
        println!("{tuned}");
        assert_eq!(tuned.fitness, Fitness::RealTime);
        assert_eq!((tuned.timing_fault_ticks, tuned.watchdog_ms), (2, 3));
        let vm = Advice::from_probe(&probe(&[30, 90, 444], 0), &config);
        assert_eq!(vm.fitness, Fitness::Usable);
        assert_eq!((vm.timing_fault_ticks, vm.watchdog_ms), (2, 3));
        // A 9.5 ms stall: 9 deadlines gone in a row.
        let stalled = Advice::from_probe(&probe(&[30, 9_500], 9), &config);
        println!("{stalled}");
        assert_eq!(stalled.fitness, Fitness::Marginal);
        assert_eq!((stalled.timing_fault_ticks, stalled.watchdog_ms), (18, 21));
        assert!(
            stalled.to_string().contains("would have latched"),
            "{stalled}"
        );
        // 21 ms: the watchdog it would need is 44 ms, the ticks 42: within 50.
        let worse = Advice::from_probe(&probe(&[30, 21_000], 21), &config);
        assert_eq!(worse.fitness, Fitness::Marginal);
        let hopeless = Advice::from_probe(&probe(&[30, 30_000], 30), &config);
        println!("{hopeless}");
        assert_eq!(hopeless.fitness, Fitness::Unfit);
        assert!(
            hopeless.to_string().contains("beyond the limit 50"),
            "{hopeless}"
        );
    }
}
