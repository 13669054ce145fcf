//! The calibration tool's link to the daemon: the raw cell readings it
//! averages, the configuration it reads the geometry from, and the
//! commands it sends (the simulated rig's plate actions, loading the
//! result).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use daq::Config;

use crate::solver::{RAIL_MARGIN, rails};
use daq_ipc::{self as ipc, Command, CommandClient, IpcConfig, TickState};
use iceoryx2_types::{Node, StateSubscriber};

mod iceoryx2_types {
    pub type Node = iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>;
    pub type StateSubscriber = iceoryx2::port::subscriber::Subscriber<
        iceoryx2::prelude::ipc::Service,
        daq_ipc::TickState,
        (),
    >;
}

/// Ticks skipped after a change on the plate, before averaging starts (the
/// command takes effect within a tick; the rest lets the plate settle).
pub const SETTLE_TICKS: u64 = 50;

/// The body at rest upright, judged on the ticks' own clock (`time_ns`),
/// not wall time: `|q|` inside `max_q` rad and `|qd|` at most `max_qd`
/// rad/s on every tick for `hold_ns`. After a stand-up the estimator's
/// filtered rate spikes (the body jumps from lying to upright): arming
/// before it settles latches the rate limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rest {
    /// The largest |q|, rad.
    pub max_q: f64,
    /// The largest |qd|, rad/s.
    pub max_qd: f64,
    /// How long on the ticks' clock, ns.
    pub hold_ns: u64,
    since: Option<u64>,
}

impl Rest {
    /// Upright within `max_q` rad, `|qd|` at most `max_qd` rad/s, for
    /// `hold_ns` of the ticks' clock.
    pub fn new(max_q: f64, max_qd: f64, hold_ns: u64) -> Self {
        Self {
            max_q,
            max_qd,
            hold_ns,
            since: None,
        }
    }

    /// Takes the next tick; true once the body has been at rest for
    /// [`Self::hold_ns`].
    pub fn feed(&mut self, tick: &TickState) -> bool {
        let still = tick.q.abs() <= self.max_q && tick.qd.abs() <= self.max_qd;
        if !still {
            self.since = None;
            return false;
        }
        let since = *self.since.get_or_insert(tick.time_ns);
        tick.time_ns.saturating_sub(since) >= self.hold_ns
    }

    /// What it waits for, in words.
    pub fn wanted(&self) -> String {
        format!(
            "waited for |q| <= {:.2} deg and |qd| <= {} rad/s over {} ms of ticks",
            self.max_q.to_degrees(),
            self.max_qd,
            self.hold_ns / 1_000_000
        )
    }
}

/// Set by the tool's SIGINT/SIGTERM handler: the wait in progress ends in
/// a refusal, so that the tool undoes what it did before it exits.
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// A refusal if [`INTERRUPTED`] is set.
pub fn check_interrupted() -> Result<(), String> {
    if INTERRUPTED.load(Ordering::Relaxed) {
        Err("interrupted (SIGINT or SIGTERM)".to_owned())
    } else {
        Ok(())
    }
}

/// The mean and spread of each cell over a run of readings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Average {
    /// Mean raw reading, counts.
    pub mean: [f64; 4],
    /// Standard deviation, counts.
    pub std: [f64; 4],
    /// Smallest reading, counts.
    pub min: [i32; 4],
    /// Largest reading, counts.
    pub max: [i32; 4],
    /// Readings averaged.
    pub samples: usize,
    /// Standard uncertainty of each mean, counts: the larger of `std`
    /// over the square root of the samples and the spread of
    /// [`BATCHES`] consecutive batches' means over the square root of
    /// their number (readings that drift or move together, as a balancing
    /// rig's do, are not independent).
    pub mean_std: [f64; 4],
    /// The last tick averaged.
    pub last: TickState,
}

/// Batches of consecutive readings whose means estimate how well a mean is
/// known when the readings are correlated.
pub const BATCHES: usize = 10;

/// The standard uncertainty of the mean of `n` readings of spread `std`
/// whose batches had the means `batch_means`.
fn mean_uncertainty(std: f64, n: usize, batch_means: &[f64]) -> f64 {
    let independent = std / (n.max(1) as f64).sqrt();
    let k = batch_means.len();
    if k < 2 {
        return independent;
    }
    let m = batch_means.iter().sum::<f64>() / k as f64;
    let var = batch_means.iter().map(|b| (b - m).powi(2)).sum::<f64>() / (k - 1) as f64;
    independent.max((var / k as f64).sqrt())
}

impl Average {
    /// Whether these readings are a measurement: no cell at or within
    /// [`RAIL_MARGIN`] of full scale from an ADC rail of `adc_bits`, none
    /// stuck (the same reading every time, over more than 10), none
    /// noisier than `max_noise` counts. `what` names the step in the
    /// refusal, which also names the cell and its readings.
    pub fn check(&self, what: &str, adc_bits: u32, max_noise: f64) -> Result<(), String> {
        let (lo, hi) = rails(adc_bits);
        let near = RAIL_MARGIN * hi as f64;
        for i in 0..4 {
            let (min, max) = (f64::from(self.min[i]), f64::from(self.max[i]));
            if max >= hi as f64 - near || min <= lo as f64 + near {
                return Err(format!(
                    "{what} refused: cell {i} is saturated: it reads {} to {} counts (mean {:.0}), at or within {:.0} % of full scale from the ADC's rails {lo} and {hi}",
                    self.min[i],
                    self.max[i],
                    self.mean[i],
                    100.0 * RAIL_MARGIN
                ));
            }
            if self.std[i] == 0.0 && self.samples > 10 {
                return Err(format!(
                    "{what} refused: cell {i} reads {} counts in every one of {} samples: stuck or disconnected?",
                    self.min[i], self.samples
                ));
            }
            if self.std[i] > max_noise {
                return Err(format!(
                    "{what} refused: cell {i} is too noisy: spread {:.1} counts (mean {:.0}), above max_noise_counts = {max_noise}",
                    self.std[i], self.mean[i]
                ));
            }
        }
        Ok(())
    }
}

/// Why a command did not go through: the daemon answered no, or nothing
/// answered (then it may not have been carried out, or, when a server is
/// connected but slow, may have been).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CommandError {
    /// The daemon answered and refused, for this reason.
    Refused(String),
    /// No answer came: nothing serves commands, or no reply in time.
    Unanswered(String),
}

impl std::fmt::Display for CommandError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Refused(r) => write!(f, "the daemon refused: {r}"),
            Self::Unanswered(r) => write!(f, "no answer from the daemon: {r}"),
        }
    }
}

type CommandFactory = iceoryx2::service::port_factory::request_response::PortFactory<
    iceoryx2::prelude::ipc::Service,
    Command,
    (),
    daq_ipc::Reply,
    (),
>;

/// A connection to the running daemon.
pub struct Session {
    _node: Node,
    state: StateSubscriber,
    client: CommandClient,
    commands: CommandFactory,
    config: Option<Config>,
    config_sub: iceoryx2::port::subscriber::Subscriber<
        iceoryx2::prelude::ipc::Service,
        daq_ipc::ConfigText,
        (),
    >,
}

impl Session {
    /// Connects to the daemon's services.
    pub fn connect(ipc_config: &IpcConfig) -> Result<Self, String> {
        let node = ipc::node(ipc_config, "daq_calib").map_err(|e| e.to_string())?;
        let state = ipc::open_state_subscriber(&node, ipc_config, ipc_config.state_buffer)
            .map_err(|e| e.to_string())?;
        let client = ipc::command_client(&node, ipc_config).map_err(|e| e.to_string())?;
        let command_name = ipc::service_name(ipc_config, "command");
        let commands = iceoryx2::prelude::ServiceName::new(&command_name)
            .map_err(|e| format!("service name {command_name}: {e:?}"))
            .and_then(|name| {
                node.service_builder(&name)
                    .request_response::<Command, daq_ipc::Reply>()
                    .open()
                    .map_err(|e| format!("{command_name}: {e:?}"))
            })?;
        let config_sub =
            ipc::open_config_subscriber(&node, ipc_config).map_err(|e| e.to_string())?;
        if let Some(line) = daq::cli::waiting_unless_served("daq-calib", ipc_config) {
            eprintln!("{line}");
        }
        Ok(Self {
            _node: node,
            state,
            client,
            commands,
            config: None,
            config_sub,
        })
    }

    /// The daemon's effective configuration (waits up to `wait` for it).
    pub fn daemon_config(&mut self, wait: Duration) -> Option<&Config> {
        if self.config.is_none() {
            self.config = daq::receive_config(&self.config_sub, wait);
        }
        self.config.as_ref()
    }

    /// Whether anything serves commands on the prefix: a daqd does, a
    /// `daq-replay` (which publishes a record's ticks in its place) does
    /// not, nor does a daemon that has ended.
    pub fn commands_served(&self) -> bool {
        use iceoryx2::service::port_factory::PortFactory as _;
        self.commands.dynamic_config().number_of_servers() > 0
    }

    /// Sends a command: `Ok` the daemon's reply, `Err` its reason for a
    /// refusal or why no answer came.
    pub fn command(&self, command: Command) -> Result<String, CommandError> {
        let reply = ipc::request(&self.client, command, Duration::from_secs(3))
            .map_err(CommandError::Unanswered)?;
        if reply.accepted == 1 {
            Ok(reply.reason())
        } else {
            Err(CommandError::Refused(reply.reason()))
        }
    }

    /// The newest tick, after what was buffered (waits up to 3 s for one).
    pub fn latest(&mut self) -> Result<TickState, String> {
        let mut last = None;
        let deadline = Instant::now() + Duration::from_secs(3);
        loop {
            check_interrupted()?;
            while let Ok(Some(sample)) = self.state.receive() {
                last = Some(*sample.payload());
            }
            if let Some(s) = last {
                return Ok(s);
            }
            if Instant::now() > deadline {
                return Err("no tick state from the daemon for 3 s: is daqd running?".into());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Waits up to `wait` for a tick in supervisor state `state`; the
    /// refusal names the state it stayed in.
    pub fn wait_for_state(&mut self, state: u32, wait: Duration) -> Result<TickState, String> {
        let deadline = Instant::now() + wait;
        loop {
            let tick = self.latest()?;
            if tick.state == state {
                return Ok(tick);
            }
            if Instant::now() > deadline {
                return Err(format!(
                    "the daemon stayed {} for {} s, not {}",
                    crate::safety::state_name(tick.state),
                    wait.as_secs_f64(),
                    crate::safety::state_name(state)
                ));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits up to `wait` (wall time) until the published state shows the
    /// body upright and at rest, judged on the ticks' own clock by `rest`;
    /// the refusal says the last tick's angle and rate and what was waited
    /// for.
    pub fn wait_at_rest(&mut self, mut rest: Rest, wait: Duration) -> Result<TickState, String> {
        let deadline = Instant::now() + wait;
        let mut last = None;
        loop {
            check_interrupted()?;
            while let Ok(Some(sample)) = self.state.receive() {
                let tick = *sample.payload();
                last = Some(tick);
                if rest.feed(&tick) {
                    return Ok(tick);
                }
            }
            if Instant::now() > deadline {
                return Err(match last {
                    Some(t) => format!(
                        "the body did not come to rest upright in {} s: at tick seq {} q = {:.2} deg, |qd| = {:.3} rad/s ({})",
                        wait.as_secs_f64(),
                        t.seq,
                        t.q.to_degrees(),
                        t.qd.abs(),
                        rest.wanted()
                    ),
                    None => format!(
                        "no tick state from the daemon for {} s: is daqd running?",
                        wait.as_secs_f64()
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Averages `n` readings of every cell, after dropping what was
    /// buffered and [`SETTLE_TICKS`] more; `progress` hears the count.
    pub fn average(
        &mut self,
        n: usize,
        mut progress: impl FnMut(usize),
    ) -> Result<Average, String> {
        while let Ok(Some(_)) = self.state.receive() {}
        let mut skip = SETTLE_TICKS;
        let mut sum = [0.0; 4];
        let mut sq = [0.0; 4];
        let mut min = [i32::MAX; 4];
        let mut max = [i32::MIN; 4];
        let mut got = 0;
        let mut last = TickState::default();
        let batch = if n >= 2 * BATCHES { n / BATCHES } else { n };
        let mut batch_sum = [0.0; 4];
        let mut batch_means: [Vec<f64>; 4] = Default::default();
        let mut idle = Instant::now();
        while got < n {
            check_interrupted()?;
            let Ok(Some(sample)) = self.state.receive() else {
                if idle.elapsed() > Duration::from_secs(3) {
                    return Err("no tick state from the daemon for 3 s: is daqd running?".into());
                }
                std::thread::sleep(Duration::from_millis(1));
                continue;
            };
            idle = Instant::now();
            if skip > 0 {
                skip -= 1;
                continue;
            }
            let s = *sample.payload();
            for i in 0..4 {
                let r = s.cell_raw[i];
                sum[i] += f64::from(r);
                sq[i] += f64::from(r) * f64::from(r);
                min[i] = min[i].min(r);
                max[i] = max[i].max(r);
                batch_sum[i] += f64::from(r);
            }
            last = s;
            got += 1;
            if got % batch == 0 && got / batch <= BATCHES {
                for i in 0..4 {
                    batch_means[i].push(batch_sum[i] / batch as f64);
                    batch_sum[i] = 0.0;
                }
            }
            if got % 25 == 0 || got == n {
                progress(got);
            }
        }
        let mean = sum.map(|v| v / n as f64);
        let std = std::array::from_fn(|i| (sq[i] / n as f64 - mean[i] * mean[i]).max(0.0).sqrt());
        Ok(Average {
            mean,
            std,
            min,
            max,
            samples: n,
            mean_std: std::array::from_fn(|i| mean_uncertainty(std[i], n, &batch_means[i])),
            last,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn average(mean: f64, std: f64, min: i32, max: i32) -> Average {
        Average {
            mean: [120.0, mean, -40.0, 15.0],
            std: [80.0, std, 80.0, 80.0],
            min: [-200, min, -300, -250],
            max: [400, max, 250, 300],
            samples: 500,
            mean_std: [4.0; 4],
            last: TickState::default(),
        }
    }

    #[test]
    fn rest_is_judged_on_the_ticks_clock_and_broken_by_a_moving_tick() {
        let tick = |ms: u64, q: f64, qd: f64| TickState {
            time_ns: ms * 1_000_000,
            q,
            qd,
            ..TickState::default()
        };
        let mut rest = Rest::new(0.05, 0.5, 100_000_000);
        // Lying at rest: not upright.
        assert!(!rest.feed(&tick(0, 1.4, 0.0)));
        // Stood up: the filtered rate spikes, then settles.
        assert!(!rest.feed(&tick(1, 0.0, 25.0)));
        assert!(!rest.feed(&tick(2, 0.0, 0.1)));
        assert!(!rest.feed(&tick(101, 0.0, 0.1)));
        assert!(!rest.feed(&tick(102, 0.0, 0.6)));
        assert!(!rest.feed(&tick(103, 0.0, 0.1)));
        assert!(!rest.feed(&tick(202, 0.0, -0.2)));
        // 100 ms of the ticks' clock at rest, however few ticks (skipped
        // deadlines) carried them.
        assert!(rest.feed(&tick(203, 0.01, -0.2)));
    }

    #[test]
    fn correlated_readings_make_a_mean_less_certain() {
        // Independent: the batch means scatter as the readings do.
        assert!((mean_uncertainty(80.0, 1000, &[0.0; 10]) - 80.0 / 1000f64.sqrt()).abs() < 1e-12);
        // A slow swing: batch means from -30 to +30 counts.
        let swing: Vec<f64> = (0..10).map(|k| -30.0 + 60.0 * k as f64 / 9.0).collect();
        let u = mean_uncertainty(80.0, 1000, &swing);
        assert!(u > 5.0 && u < 7.0, "{u}");
        assert_eq!(mean_uncertainty(80.0, 100, &[]), 8.0);
    }

    #[test]
    fn a_cell_at_its_rail_stuck_or_noisy_is_refused_naming_the_step_and_the_reading() {
        let what = "placement 2 (400 g at (+30, +30) mm)";
        average(1200.0, 80.0, 900, 1500)
            .check(what, 16, 400.0)
            .unwrap();
        let e = average(32767.0, 0.0, 32767, 32767)
            .check(what, 16, 400.0)
            .unwrap_err();
        assert_eq!(
            e,
            "placement 2 (400 g at (+30, +30) mm) refused: cell 1 is saturated: it reads 32767 to 32767 counts (mean 32767), at or within 5 % of full scale from the ADC's rails -32768 and 32767"
        );
        // Near the rail is refused too: 31 500 counts, 96 % of full scale.
        let e = average(31000.0, 80.0, 30700, 31500)
            .check(what, 16, 400.0)
            .unwrap_err();
        assert!(
            e.contains("cell 1 is saturated: it reads 30700 to 31500"),
            "{e}"
        );
        let e = average(-32000.0, 80.0, -32300, -31700)
            .check(what, 16, 400.0)
            .unwrap_err();
        assert!(e.contains("cell 1 is saturated"), "{e}");
        let e = average(5000.0, 0.0, 5000, 5000)
            .check(what, 16, 400.0)
            .unwrap_err();
        assert_eq!(
            e,
            "placement 2 (400 g at (+30, +30) mm) refused: cell 1 reads 5000 counts in every one of 500 samples: stuck or disconnected?"
        );
        let e = average(5000.0, 950.0, 2000, 8000)
            .check(what, 16, 400.0)
            .unwrap_err();
        assert_eq!(
            e,
            "placement 2 (400 g at (+30, +30) mm) refused: cell 1 is too noisy: spread 950.0 counts (mean 5000), above max_noise_counts = 400"
        );
    }
}
