//! The mock rig and the control stack wired tick by tick in virtual time: as
//! fast as the CPU allows, deterministic, for simulation and tests.
//!
//! ```
//! let config = daq::Config::default();
//! let mut sim = daq::Lockstep::new(&config).unwrap();
//! let tick = sim.step().unwrap();
//! assert_eq!(tick.tick, 0);
//! ```

use drivers::mock::{GroundTruth, MockRig};
use drivers::{DriverError, Encoder, LoadCells, VoltageOutput};

use crate::config::Config;
use daq_core::ConfigError;
use daq_core::stack::{ControlStack, Reading, TickOutput};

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
}

/// Mock rig plus control stack in virtual time.
#[derive(Debug, Clone)]
pub struct Lockstep {
    rig: MockRig,
    stack: ControlStack,
    dt: f64,
    period_ns: u64,
    tick: u64,
}

impl Lockstep {
    /// A run of `config` from its initial state, output enabled from the
    /// first tick.
    pub fn new(config: &Config) -> Result<Self, ConfigError> {
        config.validate()?;
        let rig = MockRig::new(&config.mock).map_err(|e| ConfigError::Syntax(e.to_string()))?;
        Ok(Self {
            rig,
            stack: ControlStack::new(config),
            dt: config.loop_.period(),
            period_ns: config.loop_.period_ns(),
            tick: 0,
        })
    }

    /// Reads, computes, writes, and moves the plant on by one period.
    pub fn step(&mut self) -> Result<LockstepTick, DriverError> {
        let mut reading = Reading {
            counts: self.rig.read_counts()?,
            ..Reading::default()
        };
        self.rig.read_raw(&mut reading.cells)?;
        let truth = self.rig.truth();
        let mut out = self.stack.step(&reading);
        let applied = self.rig.set_voltage(out.voltage.volts)?;
        if applied != out.voltage.volts {
            self.stack.override_applied(&mut out, Some(applied));
        }
        let tick = LockstepTick {
            tick: self.tick,
            time: truth.time,
            reading,
            out,
            truth,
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
        &self.stack
    }

    /// The tick period, s.
    pub fn period(&self) -> f64 {
        self.dt
    }
}
