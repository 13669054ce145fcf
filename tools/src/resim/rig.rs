//! The replaying rig: a [`Rig`] that reads back one recorded tick's sensors
//! (its counts, raw cells, a failed read, the board's own faults, a failed
//! write) to the same tick code the daemon runs.

use drivers::mock::{GroundTruth, PlantForces};
use drivers::{
    BoardFaults, CELL_COUNT, Device, DriverError, Encoder, ErrorKind, LoadCells, Rig, VoltageOutput,
};

use daq_ipc::{TickState, flags};

/// What the rig plays back in one tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct Played {
    /// The recorded tick.
    pub tick: TickState,
    /// The board's own faults reported in this tick (a board trip's cause).
    pub board: BoardFaults,
    /// Whether writing the voltage failed in this tick (an output trip
    /// that was not the board's).
    pub write_fails: bool,
}

/// A rig that plays recorded ticks back.
#[derive(Debug, Default)]
pub struct ReplayRig {
    played: Played,
    /// Whether the driver's applied voltage is played back (the record's
    /// own configuration) or the asked one taken as applied (another).
    faithful: bool,
    enabled: bool,
}

impl ReplayRig {
    /// A rig that plays the driver's applied voltage back when `faithful`.
    pub fn new(faithful: bool) -> Self {
        Self {
            faithful,
            ..Self::default()
        }
    }

    /// The tick to play next.
    pub fn load(&mut self, played: Played) {
        self.played = played;
    }

    fn stale(&self) -> bool {
        self.played.tick.flags & flags::SENSOR_STALE != 0
    }
}

impl Encoder for ReplayRig {
    /// The recorded unwrapped count as the 32-bit counter it came from; a
    /// tick recorded stale fails (its count is then the last good one).
    fn read_counts(&mut self) -> Result<i32, DriverError> {
        if self.stale() {
            return Err(DriverError::new(Device::Encoder, ErrorKind::Stale));
        }
        Ok(self.played.tick.counts as i32)
    }
}

impl LoadCells for ReplayRig {
    fn read_raw(&mut self, raw: &mut [i32; CELL_COUNT]) -> Result<(), DriverError> {
        *raw = self.played.tick.cell_raw;
        Ok(())
    }
}

impl VoltageOutput for ReplayRig {
    /// The record's own applied voltage where its output drove (the
    /// driver's clamp and quantisation are the rig's), else `volts`.
    fn set_voltage(&mut self, volts: f64) -> Result<f64, DriverError> {
        if self.played.write_fails {
            self.enabled = false;
            return Err(DriverError::new(Device::Output, ErrorKind::Refused));
        }
        self.enabled = true;
        let t = &self.played.tick;
        if self.faithful && t.flags & flags::OUTPUT_ENABLED != 0 {
            Ok(t.v_applied)
        } else {
            Ok(volts)
        }
    }

    fn disable(&mut self) -> Result<(), DriverError> {
        self.enabled = false;
        Ok(())
    }

    fn is_enabled(&self) -> bool {
        self.enabled
    }
}

impl Rig for ReplayRig {
    fn wait_for_sample(&mut self, _timeout_ns: u64) -> Result<(), DriverError> {
        Ok(())
    }

    /// The recorded truth, where the record has one (a simulated rig's).
    fn truth(&self) -> Option<GroundTruth> {
        let t = &self.played.tick;
        (t.flags & flags::TRUTH_VALID != 0).then(|| GroundTruth {
            q: t.truth_q,
            qd: t.truth_qd,
            forces: PlantForces {
                tau_p: t.truth_tau_p,
                zmp_x: t.truth_zmp,
                ..PlantForces::default()
            },
            ..GroundTruth::default()
        })
    }

    fn board_faults(&self) -> BoardFaults {
        self.played.board
    }

    fn describe(&self) -> String {
        "a record played back".to_owned()
    }
}
