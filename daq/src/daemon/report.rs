//! What the daemon says about a run: the once-a-second status line and the
//! summary at exit (printed, and as JSON with `--summary-json`).

use std::time::Duration;

use rt_loop::{Finished, RtReport};
use serde::Serialize;

use super::relay::PublisherReport;
use super::task::{Status, StopReason, TaskOutput};
use crate::config::Config;
use daq_core::supervisor::TripCause;
use daq_core::supervisor::{State, SupervisorConfig, fault};
use daq_ipc::TripCauseInHealth;

/// One status line: time, q, v, both ZMPs, wake-up p99 and max, overruns,
/// supervisor state; with a fault latched, why it tripped (its figures and
/// the key of its limit in `limits`) and the way out (`simulated`: the
/// mock rig, whose body `daqctl stand-up` stands up).
pub fn status_line(s: &Status, limits: &SupervisorConfig, simulated: bool) -> String {
    let t = &s.state;
    let state = State::from_code(t.state).map_or("?", State::as_str);
    let faults = if t.faults == 0 {
        String::new()
    } else {
        let cause = TripCause::from_health(&s.health);
        let why = if cause.bits == 0 {
            fault::describe(t.faults)
        } else {
            cause.explain(limits)
        };
        format!(" ({why}) -- {}", TripCause::way_out(t.q, limits, simulated))
    };
    let link = s
        .health
        .link_text()
        .map_or(String::new(), |l| format!(" {l}"));
    let recording = if t.flags & daq_ipc::flags::RECORDER_FAILED != 0 {
        " RECORDING FAILED"
    } else {
        ""
    };
    format!(
        "t={:7.1}s q={:+6.2}deg v={:+6.2}V pxc={:+6.2}mm pxm={:+6.2}mm wake p99={:.0}us max={:.0}us overruns={} {state}{faults}{link}{recording}",
        s.time_s,
        t.q.to_degrees(),
        t.v_applied,
        t.pxc * 1e3,
        t.pxm * 1e3,
        s.health.wake_us[1],
        s.health.wake_us[3],
        s.health.overruns,
    )
}

/// Percentiles of a latency distribution, us.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
}

impl Percentiles {
    fn of(q: [f64; 4]) -> Self {
        Self {
            p50: q[0],
            p99: q[1],
            p999: q[2],
            max: q[3],
        }
    }
}

/// What real-time conditions the loop ran under.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RtSummary {
    /// SCHED_FIFO granted.
    pub fifo: bool,
    /// mlockall granted.
    pub memory_locked: bool,
    /// CPU pinning granted.
    pub pinned: bool,
    /// The CPU latency QoS (`/dev/cpu_dma_latency`) held.
    pub cpu_latency_held: bool,
    /// One line per request, as reported at start.
    pub detail: Vec<String>,
}

/// The run's summary (`--summary-json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// Pacing used.
    pub pacing: String,
    /// Ticks run.
    pub ticks: u64,
    /// Ticks that overran.
    pub overruns: u64,
    /// Deadlines skipped after overruns.
    pub skipped: u64,
    /// Device samples missing.
    pub missing_samples: u64,
    /// Tick samples produced (the last sequence number).
    pub published: u64,
    /// Messages (ticks, health, events) that did not reach the bus: the
    /// hand-off queue was full, or iceoryx2 had no free sample.
    pub publish_failures: u64,
    /// Sensor reads that failed.
    pub sensor_errors: u64,
    /// Wake-up latency, us.
    pub wake_latency_us: Percentiles,
    /// Work time per tick, us.
    pub work_us: Percentiles,
    /// Every fault that tripped, by name.
    pub faults: Vec<String>,
    /// The fault bits.
    pub fault_bits: u32,
    /// Why the run's first fault tripped, with its figures (`None`: no
    /// fault tripped).
    pub first_fault: Option<String>,
    /// Supervisor state at the end.
    pub final_state: String,
    /// Whether the output was off at the end.
    pub output_off: bool,
    /// Why it stopped: `signal` or `duration`.
    pub stopped_by: String,
    /// Wall time, s.
    pub wall_s: f64,
    /// Real-time grants.
    pub rt: RtSummary,
    /// What `--record` wrote.
    pub record: Option<daq_record::RecordReport>,
    /// Why `--record` failed, if it did (the loop went on without it).
    pub record_error: Option<String>,
    /// The serial link's figures (absent on the mock rig).
    pub link: Option<drivers::LinkStats>,
}

impl RunSummary {
    /// The summary of a finished run.
    pub fn new(
        config: &Config,
        rt: &RtReport,
        finished: &Finished<TaskOutput>,
        publisher: PublisherReport,
        wall: Duration,
    ) -> Self {
        let out = &finished.output;
        let h = &out.health;
        Self {
            pacing: config.loop_.pacing.to_rt().as_str().to_owned(),
            ticks: finished.stats.ticks,
            overruns: finished.stats.overruns,
            skipped: finished.stats.skipped,
            missing_samples: finished.stats.missing_samples,
            published: out.last.seq,
            publish_failures: h.publish_failures + publisher.failed,
            sensor_errors: h.sensor_errors,
            wake_latency_us: Percentiles::of(h.wake_us),
            work_us: Percentiles::of(h.work_us),
            faults: fault::NAMES
                .iter()
                .filter(|(b, _)| out.faults_seen & b != 0)
                .map(|(_, n)| (*n).to_owned())
                .collect(),
            fault_bits: out.faults_seen,
            first_fault: (out.first_cause.bits != 0).then(|| {
                format!(
                    "at seq {}: {}",
                    out.first_cause.tick_seq,
                    out.first_cause.explain(&config.supervisor)
                )
            }),
            final_state: State::from_code(out.last.state)
                .map_or("?", State::as_str)
                .to_owned(),
            output_off: out.output_off,
            stopped_by: match out.reason {
                StopReason::Signal => "signal",
                StopReason::Duration => "duration",
            }
            .to_owned(),
            wall_s: wall.as_secs_f64(),
            rt: RtSummary {
                fifo: rt.fifo.is_granted(),
                memory_locked: rt.memory_lock.is_granted(),
                pinned: rt.affinity.is_granted(),
                cpu_latency_held: rt.cpu_dma_latency.is_granted(),
                detail: rt.to_string().lines().map(str::to_owned).collect(),
            },
            record: None,
            record_error: None,
            link: out.link,
        }
    }

    /// The summary as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// The summary as a few lines for the terminal.
    pub fn to_text(&self) -> String {
        let w = &self.wake_latency_us;
        let k = &self.work_us;
        let first = self
            .first_fault
            .as_ref()
            .map_or(String::new(), |f| format!("\ndaqd: first fault {f}"));
        let record = self.record.as_ref().map_or(String::new(), |r| {
            format!(
                "\ndaqd: recorded {} ticks, {} health, {} events, {} bytes in {}\ndaqd: record lacks {} ticks: {}",
                r.states,
                r.health,
                r.events,
                r.bytes,
                r.files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
                r.lost(),
                r.coverage_text()
            )
        });
        let record = match &self.record_error {
            Some(e) => format!("{record}\ndaqd: RECORDING FAILED: {e}"),
            None => record,
        };
        let link = self.link.map_or(String::new(), |l| {
            format!(
                "\ndaqd: link: {} frames, {} CRC errors, {} framing errors, {} samples lost, {} late, {} reconnects, {} board faults, board clock {:+.0} ppm; {}",
                l.frames,
                l.crc_errors,
                l.framing_errors,
                l.lost_samples,
                l.late_samples,
                l.reconnects,
                l.board_faults,
                l.board_clock_ppm,
                if l.connected { "in session" } else { "disconnected" }
            )
        });
        format!(
            "daqd: {} ticks ({} pacing) in {:.1} s, {} overruns, {} skipped, {} published, {} publish failures, {} sensor errors\n\
             daqd: wake-up latency us: p50 {:.0}, p99 {:.0}, p99.9 {:.0}, max {:.0}\n\
             daqd: tick work us:       p50 {:.1}, p99 {:.1}, p99.9 {:.1}, max {:.1}\n\
             daqd: faults: {}; final state {}; output {}; stopped by {}{first}{link}{record}",
            self.ticks,
            self.pacing,
            self.wall_s,
            self.overruns,
            self.skipped,
            self.published,
            self.publish_failures,
            self.sensor_errors,
            w.p50,
            w.p99,
            w.p999,
            w.max,
            k.p50,
            k.p99,
            k.p999,
            k.max,
            if self.faults.is_empty() {
                "none".to_owned()
            } else {
                self.faults.join(", ")
            },
            self.final_state,
            if self.output_off { "off" } else { "ON (!)" },
            self.stopped_by,
        )
    }
}
