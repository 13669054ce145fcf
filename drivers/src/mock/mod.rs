//! The simulated rig: the true plant, its encoder, its load cells and its
//! disturbances, behind the same traits as the real DAQ board.
//!
//! The mock owns its simulated time: [`MockRig::advance`] moves the plant on
//! with the voltage last written held (zero-order hold), and the reads return
//! the state at the current simulated time. Seeded: the same configuration
//! gives the same run, sample for sample.
//!
//! ```
//! use drivers::mock::{MockConfig, MockRig};
//! use drivers::{Encoder, VoltageOutput};
//!
//! let mut rig = MockRig::new(&MockConfig::default()).unwrap();
//! rig.set_voltage(3.0).unwrap();
//! rig.advance(0.05);
//! assert!(rig.read_counts().unwrap() > 0); // the motor turned the body towards q > 0
//! ```

mod cells;
mod disturbance;
mod plant;

pub use cells::{CellArray, CellsConfig, NOMINAL_GAIN_N_PER_COUNT};
pub use disturbance::{
    Disturbance, DisturbanceConfig, DisturbanceError, PRESET_IMPULSE_DURATION_S,
    PRESET_IMPULSE_PEAK_NM, PRESET_START_S, leaning_push_n, preset_load_torque_nm,
};
pub use plant::{Drive, Plant, PlantForces, PlantParams, PlantState};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::{CELL_COUNT, DriverError, Encoder, LoadCells, VoltageOutput};

/// The simulated rig's configuration (`[mock]` in the daemon's config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MockConfig {
    /// Seed of the noise generator.
    pub seed: u64,
    /// Initial angle, degrees.
    pub q0_deg: f64,
    /// Encoder lines per revolution (decoded x4).
    pub encoder_lines: u32,
    /// Supply voltage of the H-bridge, V: the most it can apply.
    pub supply_v: f64,
    /// The true plant.
    pub plant: PlantParams,
    /// The true load cells.
    pub cells: CellsConfig,
    /// The disturbance scenario.
    pub disturbance: DisturbanceConfig,
}

impl Default for MockConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            q0_deg: 0.0,
            encoder_lines: 1000,
            supply_v: 24.0,
            plant: PlantParams::default(),
            cells: CellsConfig::default(),
            disturbance: DisturbanceConfig::None,
        }
    }
}

/// Why a mock configuration was refused; the message names the key.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MockConfigError {
    /// A value outside its range.
    #[error("mock.{key}: expected {expected}")]
    Invalid {
        /// The key, relative to `[mock]`.
        key: String,
        /// What was expected.
        expected: &'static str,
    },
    /// The disturbance could not be set up.
    #[error(transparent)]
    Disturbance(#[from] DisturbanceError),
}

impl MockConfig {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), MockConfigError> {
        let invalid = |key: String, expected| MockConfigError::Invalid { key, expected };
        self.plant
            .validate()
            .map_err(|(k, e)| invalid(format!("plant.{k}"), e))?;
        self.cells
            .validate()
            .map_err(|(k, e)| invalid(format!("cells.{k}"), e))?;
        if !self.q0_deg.is_finite() || self.q0_deg.abs() >= self.plant.end_stop_deg {
            return Err(invalid(
                "q0_deg".into(),
                "a finite angle inside the end stops (degrees)",
            ));
        }
        if !(1..=1_000_000).contains(&self.encoder_lines) {
            return Err(invalid(
                "encoder_lines".into(),
                "a whole number from 1 to 1000000",
            ));
        }
        if !(self.supply_v > 0.0 && self.supply_v.is_finite()) {
            return Err(invalid("supply_v".into(), "a finite voltage > 0 (V)"));
        }
        Disturbance::from_config(&self.disturbance)?;
        Ok(())
    }
}

/// What really happened in the simulated rig at the current instant, for
/// evaluation: never available on the real rig.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GroundTruth {
    /// Simulated time, s.
    pub time: f64,
    /// True angle, rad.
    pub q: f64,
    /// True rate, rad/s.
    pub qd: f64,
    /// Torques, accelerations and the ground reaction.
    pub forces: PlantForces,
    /// What the disturbance observer estimates: `tau_p - fm` (Eq. 15).
    pub tau_fp: f64,
    /// Voltage across the armature, V (0 with the bridge open).
    pub voltage: f64,
    /// Whether the bridge drives the motor.
    pub enabled: bool,
}

/// The simulated rig: one device that is encoder, load cells and voltage
/// output at once.
#[derive(Debug, Clone)]
pub struct MockRig {
    plant: Plant,
    cells: CellArray,
    disturbance: Disturbance,
    rng: ChaCha8Rng,
    time: f64,
    drive: Drive,
    supply_v: f64,
    counts_per_rad: f64,
}

impl MockRig {
    /// A rig at rest at its initial angle, output disabled.
    pub fn new(config: &MockConfig) -> Result<Self, MockConfigError> {
        config.validate()?;
        let state = PlantState {
            q: config.q0_deg.to_radians(),
            qd: 0.0,
        };
        Ok(Self {
            plant: Plant::new(config.plant, state),
            cells: CellArray::new(config.cells.clone()),
            disturbance: Disturbance::from_config(&config.disturbance)?,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            time: 0.0,
            drive: Drive::Open,
            supply_v: config.supply_v,
            counts_per_rad: f64::from(config.encoder_lines) * 4.0 / std::f64::consts::TAU,
        })
    }

    /// Moves simulated time on by `dt` seconds with the output held.
    pub fn advance(&mut self, dt: f64) {
        let t0 = self.time;
        let disturbance = &self.disturbance;
        self.plant
            .advance(dt, self.drive, |s| disturbance.torque_at(t0 + s));
        self.time += dt;
    }

    /// Simulated time since start, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The true state of the rig now.
    pub fn truth(&self) -> GroundTruth {
        let forces = self
            .plant
            .forces(self.drive, self.disturbance.torque_at(self.time));
        let state = self.plant.state();
        GroundTruth {
            time: self.time,
            q: state.q,
            qd: state.qd,
            forces,
            tau_fp: forces.tau_p - forces.friction,
            voltage: match self.drive {
                Drive::Open => 0.0,
                Drive::Volts(v) => v,
            },
            enabled: matches!(self.drive, Drive::Volts(_)),
        }
    }

    /// The true plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The true load cells.
    pub fn cells(&self) -> &CellArray {
        &self.cells
    }
}

impl Encoder for MockRig {
    fn read_counts(&mut self) -> Result<i32, DriverError> {
        // A quadrature counter changes at edges: the count is the floor.
        let counts = (self.plant.state().q * self.counts_per_rad).floor() as i64;
        Ok(counts as i32)
    }
}

impl LoadCells for MockRig {
    fn read_raw(&mut self, raw: &mut [i32; CELL_COUNT]) -> Result<(), DriverError> {
        let forces = self
            .plant
            .forces(self.drive, self.disturbance.torque_at(self.time));
        let on_cells = self.cells.spread(forces.r_v, forces.zmp_x);
        *raw = self.cells.read(&on_cells, &mut self.rng);
        Ok(())
    }
}

impl VoltageOutput for MockRig {
    fn set_voltage(&mut self, volts: f64) -> Result<f64, DriverError> {
        let applied = if volts.is_finite() {
            volts.clamp(-self.supply_v, self.supply_v)
        } else {
            0.0
        };
        if !volts.is_finite() {
            self.drive = Drive::Open;
            return Err(DriverError::new(
                crate::Device::Output,
                crate::ErrorKind::OutOfRange,
            ));
        }
        self.drive = Drive::Volts(applied);
        Ok(applied)
    }

    fn disable(&mut self) -> Result<(), DriverError> {
        self.drive = Drive::Open;
        Ok(())
    }

    fn is_enabled(&self) -> bool {
        matches!(self.drive, Drive::Volts(_))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoder_quantises_at_four_thousand_counts_per_rev() {
        let config = MockConfig {
            q0_deg: 0.2,
            ..MockConfig::default()
        };
        let mut rig = MockRig::new(&config).unwrap();
        // 0.2 deg / 0.09 deg per count = 2.22 counts: floor gives 2.
        assert_eq!(rig.read_counts().unwrap(), 2);
        let config = MockConfig {
            q0_deg: -0.2,
            ..MockConfig::default()
        };
        let mut rig = MockRig::new(&config).unwrap();
        assert_eq!(rig.read_counts().unwrap(), -3);
    }

    #[test]
    fn same_seed_gives_same_readings_and_other_seed_differs() {
        let read = |seed| {
            let mut rig = MockRig::new(&MockConfig {
                seed,
                ..MockConfig::default()
            })
            .unwrap();
            let mut raw = [0; CELL_COUNT];
            let mut all = Vec::new();
            for _ in 0..100 {
                rig.read_raw(&mut raw).unwrap();
                all.extend_from_slice(&raw);
            }
            all
        };
        assert_eq!(read(7), read(7));
        assert_ne!(read(7), read(8));
    }

    #[test]
    fn cells_read_the_rig_weight_through_their_true_gains() {
        let config = MockConfig {
            cells: CellsConfig {
                noise: 0.0,
                ..CellsConfig::default()
            },
            ..MockConfig::default()
        };
        let mut rig = MockRig::new(&config).unwrap();
        let mut raw = [0; CELL_COUNT];
        rig.read_raw(&mut raw).unwrap();
        let c = &config.cells;
        let weight: f64 = (0..CELL_COUNT)
            .map(|i| (f64::from(raw[i]) - c.offset[i]) * c.gain[i])
            .sum();
        let p = &config.plant;
        let expected = (p.m1 + p.m2) * p.g;
        assert!(
            (weight - expected).abs() < 4.0 * 0.5 * c.gain[0],
            "{weight} vs {expected}"
        );
    }

    #[test]
    fn non_finite_voltage_is_refused_and_opens_the_bridge() {
        let mut rig = MockRig::new(&MockConfig::default()).unwrap();
        rig.set_voltage(3.0).unwrap();
        assert!(rig.is_enabled());
        assert!(rig.set_voltage(f64::NAN).is_err());
        assert!(!rig.is_enabled());
    }

    #[test]
    fn bad_values_name_their_key() {
        let mut config = MockConfig::default();
        config.plant.ra = -1.0;
        assert_eq!(
            config.validate().unwrap_err().to_string(),
            "mock.plant.ra: expected a number > 0"
        );
    }
}
