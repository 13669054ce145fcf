//! The emulated board's hardware: the simulated rig behind the board
//! logic's traits (`crate::board::Hal`), and the board's clock.

use std::time::Instant;

use super::BoardSimConfig;
use crate::board::{CellAdc, Clock, CurrentSense, HBridge, Quadrature, SensorFailed};
use crate::mock::MockRig;
use crate::{CELL_COUNT, Encoder, LoadCells, VoltageOutput};

/// Where a sample's timestamp comes from.
#[derive(Debug, Clone, Copy)]
pub(super) enum TimeBase {
    /// Real time since the board's timer started, as its crystal counts
    /// it, whenever the firmware gets to take the sample.
    Real(Instant),
    /// The periods stepped so far, at the nominal period.
    Stepped,
}

/// The simulated rig as the board's encoder, cells, bridge and current
/// sense, with the emulator's operator's hand on the body.
pub(super) struct Plant {
    pub(super) rig: MockRig,
    /// The duty the bridge drives, or `None`: open.
    pub(super) output: Option<i16>,
    /// The operator's hand holds the body at rest, upright, until the
    /// bridge first drives in a session.
    pub(super) held: bool,
    supply_v: f64,
    pwm_max: f64,
    rate_hz: u64,
    clock_ppm: f64,
    time: TimeBase,
    /// Periods stepped (for the stepped clock).
    pub(super) periods: u64,
}

impl Plant {
    pub(super) fn new(rig: MockRig, config: &BoardSimConfig, time: TimeBase) -> Self {
        Self {
            rig,
            output: None,
            held: true,
            supply_v: config.mock.supply_v,
            pwm_max: f64::from(config.pwm_max),
            rate_hz: u64::from(config.rate_hz),
            clock_ppm: config.clock_ppm,
            time,
            periods: 0,
        }
    }

    /// One period of the plant under the bridge's present output (one
    /// period of zero-order hold); the body does not move while held.
    pub(super) fn advance(&mut self, period_ns: u64) {
        self.periods += 1;
        if self.held {
            return;
        }
        match self.output {
            Some(duty) => {
                let _ = self
                    .rig
                    .set_voltage(f64::from(duty) / self.pwm_max * self.supply_v);
            }
            None => {
                let _ = self.rig.disable();
            }
        }
        self.rig.advance_ns(period_ns);
    }

    /// The emulator's operator stands the body back up at rest and holds
    /// it until the bridge drives (a session's start; a clear with the
    /// bridge open).
    pub(super) fn stand_up(&mut self) {
        let _ = self.rig.disable();
        let _ = self.rig.stand_up();
        self.held = true;
    }

    /// The link is gone: the bridge opens.
    pub(super) fn stand_down(&mut self) {
        self.output = None;
        let _ = self.rig.disable();
    }

    /// The armature current's magnitude, A.
    pub(super) fn amps(&self) -> f64 {
        self.rig.truth().forces.current.abs()
    }
}

impl Quadrature for Plant {
    fn count(&mut self) -> Result<i32, SensorFailed> {
        self.rig.read_counts().map_err(|_| SensorFailed)
    }
}

impl CellAdc for Plant {
    fn read(&mut self, raw: &mut [i32; CELL_COUNT]) -> Result<(), SensorFailed> {
        self.rig.read_raw(raw).map_err(|_| SensorFailed)
    }
}

impl HBridge for Plant {
    fn drive(&mut self, duty: i16) {
        self.output = Some(duty);
        self.held = false;
    }
    fn open(&mut self) {
        self.output = None;
    }
}

impl CurrentSense for Plant {
    fn current_ma(&mut self) -> u32 {
        (self.amps() * 1000.0) as u32
    }
}

impl Clock for Plant {
    fn now_us(&mut self) -> u32 {
        match self.time {
            // In its crystal's microseconds.
            TimeBase::Real(started) => {
                (started.elapsed().as_secs_f64() * 1e6 / (1.0 + self.clock_ppm * 1e-6)) as u64
                    as u32
            }
            TimeBase::Stepped => (self.periods * 1_000_000 / self.rate_hz) as u32,
        }
    }
}
