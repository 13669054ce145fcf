//! The mock rig and the daemon's own tick ([`crate::tick::TickCore`]: the
//! control stack and the supervisor) wired tick by tick in virtual time: as
//! fast as the CPU allows, deterministic, for simulation and tests. The
//! supervisor is armed in the first tick with no ramp, so the output is on
//! from the first tick (while nothing trips).
//!
//! ```
//! let config = daq::Config::default();
//! let mut sim = daq::Lockstep::new(&config).unwrap();
//! let tick = sim.step().unwrap();
//! assert_eq!(tick.tick, 0);
//! ```

use drivers::DriverError;
use drivers::mock::{GroundTruth, MockConfigError, MockRig};
use rt_loop::TickInfo;

use crate::config::Config;
use crate::tick::{Start, TickCore};
use daq_core::ConfigError;
use daq_core::stack::{ControlStack, Reading, TickOutput};
use daq_ipc::TickState;

/// Why a lockstep run could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    /// The configuration was refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The `[mock]` section could not build the simulated rig.
    #[error(transparent)]
    Mock(#[from] MockConfigError),
}

/// One tick of a lockstep run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LockstepTick {
    /// Tick number from 0.
    pub tick: u64,
    /// Virtual time of the readings, s.
    pub time: f64,
    /// What the devices read.
    pub reading: Reading,
    /// What the stack computed.
    pub out: TickOutput,
    /// What really happened at the readings' instant.
    pub truth: GroundTruth,
    /// The tick as the daemon would have published it.
    pub state: TickState,
}

/// Mock rig plus the daemon's tick in virtual time.
#[derive(Debug, Clone)]
pub struct Lockstep {
    rig: MockRig,
    core: TickCore,
    dt: f64,
    period_ns: u64,
    tick: u64,
}

impl Lockstep {
    /// A run of `config` from its initial state, output enabled from the
    /// first tick.
    pub fn new(config: &Config) -> Result<Self, LockstepError> {
        config.validate()?;
        let rig = MockRig::new(&config.mock)?;
        Ok(Self {
            rig,
            core: TickCore::new(config.clone(), Start::Balancing, 0),
            dt: config.loop_.period(),
            period_ns: config.loop_.period_ns(),
            tick: 0,
        })
    }

    /// Reads, computes, supervises, writes, and moves the plant on by one
    /// period. A failed read ends the run with its error.
    pub fn step(&mut self) -> Result<LockstepTick, DriverError> {
        let info = TickInfo {
            index: self.tick,
            deadline_ns: self.tick * self.period_ns,
            ..TickInfo::default()
        };
        let (sensors_ok, error) = self.core.read(&mut self.rig);
        if let Some(e) = error {
            return Err(e);
        }
        let truth = self.rig.truth();
        self.core.board_faults(&self.rig);
        let mut pending = self.core.step(sensors_ok);
        let verdict = self.core.supervise(&info, &pending);
        let written = self.core.write(&mut self.rig, verdict, &mut pending);
        let state = self
            .core
            .state(&self.rig, &info, info.deadline_ns, &pending, written, false);
        let tick = LockstepTick {
            tick: self.tick,
            time: truth.time,
            reading: self.core.reading(),
            out: pending.out,
            truth,
            state,
        };
        self.rig.advance_ns(self.period_ns);
        self.tick += 1;
        Ok(tick)
    }

    /// Runs for `duration` seconds of virtual time, handing each tick to
    /// `on_tick`.
    pub fn run(
        &mut self,
        duration: f64,
        mut on_tick: impl FnMut(&LockstepTick),
    ) -> Result<(), DriverError> {
        let ticks = (duration / self.dt).round() as u64;
        for _ in 0..ticks {
            let tick = self.step()?;
            on_tick(&tick);
        }
        Ok(())
    }

    /// The simulated rig.
    pub fn rig(&self) -> &MockRig {
        &self.rig
    }

    /// The control stack.
    pub fn stack(&self) -> &ControlStack {
        self.core.stack()
    }

    /// The tick it steps (its supervisor and configuration).
    pub fn core(&self) -> &TickCore {
        &self.core
    }

    /// The tick period, s.
    pub fn period(&self) -> f64 {
        self.dt
    }
}

/// The event a recorded lockstep run ends with: the stop at its duration
/// after its `last` tick, as a daemon's `--duration` says it (docs/ipc.md,
/// E4), so that readers know the record is whole to its end.
pub fn duration_stop(last: &TickState) -> daq_ipc::Event {
    daq_ipc::Event {
        version: daq_ipc::IPC_VERSION,
        kind: daq_ipc::event_kind::STOP,
        seq: 1,
        time_ns: last.time_ns,
        tick_seq: last.seq,
        state: last.state,
        faults: last.faults,
        code: daq_ipc::stop_code::DURATION,
        reserved: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use daq_core::supervisor::State;
    use daq_ipc::flags;

    #[test]
    fn an_experiments_ticks_carry_its_controller_and_compensation_flags() {
        for (name, compensation, operational) in [
            ("e1", false, false),
            ("e2", true, false),
            ("e3", true, true),
        ] {
            let config = crate::experiment::find(name)
                .unwrap()
                .configure(&Config::default());
            let mut sim = Lockstep::new(&config).unwrap();
            let first = sim.step().unwrap().state;
            assert_eq!(
                first.flags & flags::COMPENSATION != 0,
                compensation,
                "{name}"
            );
            assert_eq!(first.flags & flags::OPERATIONAL != 0, operational, "{name}");
            assert_eq!(first.flags & flags::OUTPUT_ENABLED, flags::OUTPUT_ENABLED);
            assert_eq!(first.state, State::Balancing as u32, "{name}");
        }
    }

    #[test]
    fn a_refused_mock_section_is_a_typed_error_naming_its_key() {
        let mut config = Config::default();
        config.mock.q0_deg = f64::NAN;
        match Lockstep::new(&config) {
            Err(LockstepError::Config(e)) => assert!(e.to_string().contains("q0_deg"), "{e}"),
            Err(other) => panic!("refused as {other:?}, not by the configuration's check"),
            Ok(_) => panic!("a NaN q0_deg was taken"),
        }
    }
}
