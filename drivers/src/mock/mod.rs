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
mod fault;
mod plant;

pub use cells::{CellArray, CellsConfig, NOMINAL_GAIN_N_PER_COUNT};
pub use disturbance::{
    Disturbance, DisturbanceConfig, DisturbanceError, PRESET_IMPULSE_DURATION_S,
    PRESET_IMPULSE_PEAK_NM, PRESET_START_S, leaning_push_n, preset_load_torque_nm,
};
pub use fault::{FaultConfig, FaultConfigError};
pub use plant::{Drive, Plant, PlantForces, PlantParams, PlantState};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::{CELL_COUNT, Device, DriverError, Encoder, ErrorKind, LoadCells, Rig, VoltageOutput};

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
    /// The fault scenario.
    pub fault: FaultConfig,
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
            fault: FaultConfig::None,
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
        /// What was expected, and what was got.
        expected: String,
    },
    /// The disturbance could not be set up.
    #[error(transparent)]
    Disturbance(#[from] DisturbanceError),
    /// The fault scenario is malformed.
    #[error(transparent)]
    Fault(#[from] FaultConfigError),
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
        if !self.q0_deg.is_finite() || self.q0_deg.abs() >= self.plant.end_stop_deg.min(180.0) {
            return Err(invalid(
                "q0_deg".into(),
                format!(
                    "an angle inside the end stops (|q0| below {} degrees), got {:e}",
                    self.plant.end_stop_deg.min(180.0),
                    self.q0_deg
                ),
            ));
        }
        if !(1..=1_000_000).contains(&self.encoder_lines) {
            return Err(invalid(
                "encoder_lines".into(),
                format!(
                    "a whole number from 1 to 1000000, got {}",
                    self.encoder_lines
                ),
            ));
        }
        if !(self.supply_v > 0.0 && self.supply_v <= 48.0) {
            return Err(invalid(
                "supply_v".into(),
                format!(
                    "a voltage above 0 and at most 48 V (the motor is a 24 V one), got {:e}",
                    self.supply_v
                ),
            ));
        }
        Disturbance::from_config(&self.disturbance)?;
        self.fault.validate()?;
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
    time_ns: u64,
    time: f64,
    drive: Drive,
    supply_v: f64,
    counts_per_rad: f64,
    fault: FaultConfig,
    stalled: bool,
    disturbance_offset: f64,
    next_sample: Option<std::time::Instant>,
    period_ns: u64,
    rig_on_plate: bool,
    masses: [Option<PlateMass>; MAX_MASSES],
    /// The initial angle, rad (where [`MockRig::stand_up`] puts the body).
    q0: f64,
}

/// Most test masses the mock's plate takes at once.
pub const MAX_MASSES: usize = 8;

/// A known mass lying on the mock's plate (calibration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlateMass {
    /// Mass, kg.
    pub kg: f64,
    /// Position on the plate, m.
    pub x: f64,
    /// Position on the plate, m.
    pub y: f64,
}

/// Why the simulated body was not stood up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum StandUpError {
    /// The output is driven: disarm first.
    #[error("the output is driven: disarm first")]
    Driven,
}

/// Why a calibration action on the mock plate was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PlateError {
    /// The mass is not a finite positive number or the position is off the plate.
    #[error(
        "the mass must be > 0 kg and at most 10 kg, the position finite and within 0.2 m of the centre"
    )]
    Invalid,
    /// Already as many masses as the plate takes.
    #[error("the plate already holds the most masses the mock takes")]
    Full,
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
            time_ns: 0,
            time: 0.0,
            drive: Drive::Open,
            supply_v: config.supply_v,
            counts_per_rad: f64::from(config.encoder_lines) * 4.0 / std::f64::consts::TAU,
            fault: config.fault.clone(),
            stalled: false,
            disturbance_offset: 0.0,
            next_sample: None,
            period_ns: 1_000_000,
            rig_on_plate: true,
            masses: [None; MAX_MASSES],
            q0: config.q0_deg.to_radians(),
        })
    }

    /// Stands the simulated body back up: at rest at its initial angle
    /// (`q0_deg`), the disturbance started again from now, the stall fault
    /// and the test masses left as they are. What an operator does by hand
    /// on the real rig after a fall; only with the output off.
    pub fn stand_up(&mut self) -> Result<(), StandUpError> {
        if self.drive != Drive::Open {
            return Err(StandUpError::Driven);
        }
        let q0 = self.q0;
        self.plant = Plant::new(*self.plant.params(), PlantState { q: q0, qd: 0.0 });
        self.disturbance_offset = self.time;
        Ok(())
    }

    /// Lifts the rig off the plate (`false`, for a tare or a calibration
    /// with masses alone) or puts it back (`true`).
    pub fn set_rig_on_plate(&mut self, on: bool) {
        self.rig_on_plate = on;
    }

    /// Whether the rig stands on the plate.
    pub fn rig_on_plate(&self) -> bool {
        self.rig_on_plate
    }

    /// Puts a known mass on the plate.
    pub fn place_mass(&mut self, mass: PlateMass) -> Result<(), PlateError> {
        let ok = mass.kg.is_finite()
            && mass.kg > 0.0
            && mass.kg <= 10.0
            && mass.x.is_finite()
            && mass.y.is_finite()
            && mass.x.hypot(mass.y) <= 0.2;
        if !ok {
            return Err(PlateError::Invalid);
        }
        let slot = self
            .masses
            .iter_mut()
            .find(|m| m.is_none())
            .ok_or(PlateError::Full)?;
        *slot = Some(mass);
        Ok(())
    }

    /// Takes every test mass off the plate.
    pub fn clear_masses(&mut self) {
        self.masses = [None; MAX_MASSES];
    }

    /// The cell forces now: the rig (when on the plate) and the masses.
    fn plate_forces(&self) -> [f64; CELL_COUNT] {
        let mut on_cells = [0.0; CELL_COUNT];
        if self.rig_on_plate {
            let forces = self.plant.forces(self.drive, self.disturbance_now());
            on_cells = self.cells.spread(forces.r_v, forces.zmp_x);
        }
        for m in self.masses.iter().flatten() {
            let f = self.cells.spread_at(m.kg * self.plant.params().g, m.x, m.y);
            for (total, add) in on_cells.iter_mut().zip(f) {
                *total += add;
            }
        }
        on_cells
    }

    /// Sets the period of the mock's own sample clock (device pacing), ns.
    pub fn set_sample_period_ns(&mut self, period_ns: u64) {
        self.period_ns = period_ns;
    }

    /// Replaces the disturbance with `config`, its times counted from now.
    /// Profiles (which read a file) are refused: they are for start-up.
    pub fn start_disturbance(
        &mut self,
        config: &DisturbanceConfig,
    ) -> Result<(), DisturbanceError> {
        if matches!(config, DisturbanceConfig::Profile { .. }) {
            return Err(DisturbanceError::Invalid {
                key: "kind",
                expected: "a scenario that needs no file (profiles are loaded at start)",
            });
        }
        self.disturbance = Disturbance::from_config(config)?;
        self.disturbance_offset = self.time;
        Ok(())
    }

    fn disturbance_now(&self) -> f64 {
        self.disturbance
            .torque_at(self.time - self.disturbance_offset)
    }

    /// Moves simulated time on to `t_ns` nanoseconds since start (no-op if
    /// that is not later than now).
    pub fn advance_to_ns(&mut self, t_ns: u64) {
        self.advance_ns(t_ns.saturating_sub(self.time_ns));
    }

    /// Blocks for the stall fault, once, when its time has come.
    fn stall_now(&mut self) {
        if let Some((start, duration)) = self.fault.stall()
            && !self.stalled
            && self.time >= start
        {
            self.stalled = true;
            std::thread::sleep(std::time::Duration::from_secs_f64(duration));
        }
    }

    /// Moves simulated time on by `dt` seconds with the output held
    /// (rounded to whole nanoseconds: simulated time is kept in ns so that
    /// every way of stepping it gives the same plant).
    pub fn advance(&mut self, dt: f64) {
        if dt > 0.0 {
            self.advance_ns((dt * 1e9).round() as u64);
        }
    }

    /// Moves simulated time on by `dt_ns` nanoseconds with the output held.
    pub fn advance_ns(&mut self, dt_ns: u64) {
        if dt_ns == 0 {
            return;
        }
        let t0 = self.time - self.disturbance_offset;
        let disturbance = &self.disturbance;
        self.plant.advance(dt_ns as f64 * 1e-9, self.drive, |s| {
            disturbance.torque_at(t0 + s)
        });
        self.time_ns += dt_ns;
        self.time = self.time_ns as f64 * 1e-9;
    }

    /// Simulated time since start, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The true state of the rig now.
    pub fn truth(&self) -> GroundTruth {
        let forces = self.plant.forces(self.drive, self.disturbance_now());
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
        self.stall_now();
        if let Some(kind) = self.fault.read_failure(Device::Encoder, self.time) {
            return Err(DriverError::new(Device::Encoder, kind));
        }
        // A quadrature counter changes at edges: the count is the floor.
        let counts = (self.plant.state().q * self.counts_per_rad).floor() as i64;
        Ok((counts as i32).wrapping_add(self.fault.encoder_offset(self.time)))
    }
}

impl LoadCells for MockRig {
    fn read_raw(&mut self, raw: &mut [i32; CELL_COUNT]) -> Result<(), DriverError> {
        if let Some(kind) = self.fault.read_failure(Device::LoadCells, self.time) {
            return Err(DriverError::new(Device::LoadCells, kind));
        }
        let on_cells = self.plate_forces();
        *raw = self.cells.read(&on_cells, &mut self.rng);
        if let Some((cell, counts)) = self.fault.stuck_cell(self.time) {
            raw[cell] = counts;
        }
        Ok(())
    }
}

impl VoltageOutput for MockRig {
    fn set_voltage(&mut self, volts: f64) -> Result<f64, DriverError> {
        if self.fault.output_refuses(self.time) || self.fault.disconnected(self.time) {
            self.drive = Drive::Open;
            return Err(DriverError::new(Device::Output, ErrorKind::Refused));
        }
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

impl Rig for MockRig {
    fn advance_to(&mut self, t_ns: u64) {
        self.advance_to_ns(t_ns);
    }

    fn wait_for_sample(&mut self, timeout_ns: u64) -> Result<(), DriverError> {
        use std::time::{Duration, Instant};
        let now = Instant::now();
        let due = *self.next_sample.get_or_insert(now);
        let limit = now + Duration::from_nanos(timeout_ns);
        let stalled_until = self.fault.stall().and_then(|(start, duration)| {
            (!self.stalled && self.time + self.period_ns as f64 * 1e-9 >= start)
                .then(|| due + Duration::from_secs_f64(duration))
        });
        let arrives = stalled_until.unwrap_or(due);
        if arrives > limit {
            std::thread::sleep(limit.saturating_duration_since(now));
            if stalled_until.is_some() && Instant::now() >= stalled_until.unwrap_or(now) {
                self.stalled = true;
            }
            return Err(DriverError::new(Device::SampleClock, ErrorKind::Timeout));
        }
        std::thread::sleep(arrives.saturating_duration_since(now));
        if stalled_until.is_some() {
            self.stalled = true;
        }
        // The sample clock ticks on whatever happened: the next sample is
        // one period after the one just taken.
        self.next_sample = Some(arrives + Duration::from_nanos(self.period_ns));
        self.advance_ns(self.period_ns);
        Ok(())
    }

    fn truth(&self) -> Option<GroundTruth> {
        Some(MockRig::truth(self))
    }

    fn simulation(&mut self) -> Option<&mut MockRig> {
        Some(self)
    }

    fn describe(&self) -> String {
        "mock rig (simulated plant)".to_owned()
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
    fn a_fallen_body_stands_up_at_rest_only_with_the_output_off() {
        let config = MockConfig {
            q0_deg: 10.0,
            ..MockConfig::default()
        };
        let mut rig = MockRig::new(&config).unwrap();
        // Left open, the body falls onto its end stop.
        rig.advance(3.0);
        let fallen = rig.truth().q.to_degrees();
        assert!(fallen > 45.0, "fell to {fallen} deg");
        rig.set_voltage(1.0).unwrap();
        assert_eq!(rig.stand_up(), Err(StandUpError::Driven));
        rig.disable().unwrap();
        rig.stand_up().unwrap();
        let t = rig.truth();
        assert_eq!((t.q.to_degrees(), t.qd), (10.0, 0.0), "back at q0, at rest");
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
    fn every_value_has_an_upper_bound_too() {
        // The outside tester's values: each had passed and run.
        type Set = fn(&mut MockConfig);
        let cases: [(Set, &str); 10] = [
            (
                |c| c.supply_v = 1e300,
                "mock.supply_v: expected a voltage above 0 and at most 48 V",
            ),
            (|c| c.plant.m1 = 1e300, "mock.plant.m1: expected"),
            (|c| c.plant.izz = 1e-300, "mock.plant.izz: expected"),
            (|c| c.plant.fc = 1e300, "mock.plant.fc: expected 0.000e0 to"),
            (|c| c.plant.g = 1e300, "mock.plant.g: expected 9.7 to 9.9"),
            (
                |c| c.plant.contact_height = 1e300,
                "mock.plant.contact_height: expected",
            ),
            (
                |c| c.plant.end_stop_deg = 1e300,
                "mock.plant.end_stop_deg: expected",
            ),
            (
                |c| c.cells.noise = 1e300,
                "mock.cells.noise: expected 0 to 32768 counts",
            ),
            (
                |c| c.cells.offset = [1e300; 4],
                "mock.cells.offset: expected",
            ),
            (
                |c| c.cells.mount_x = 1e9,
                "mock.cells.mount_x/mount_y: expected",
            ),
        ];
        for (set, want) in cases {
            let mut config = MockConfig::default();
            set(&mut config);
            let e = config.validate().unwrap_err().to_string();
            assert!(e.starts_with(want) && e.contains(", got "), "{e}");
        }
        let mut config = MockConfig::default();
        config.plant.end_stop_deg = 720.0;
        config.q0_deg = 700.0;
        assert!(config.validate().is_err());
    }

    #[test]
    fn bad_values_name_their_key() {
        let mut config = MockConfig::default();
        config.plant.ra = -1.0;
        assert_eq!(
            config.validate().unwrap_err().to_string(),
            "mock.plant.ra: expected 1.470e-1 to 1.470e3 ohm (within a factor 100 of Table 1's 1.47e1 ohm; further off is a slip of units), got -1e0"
        );
        config.plant.ra = f64::INFINITY;
        assert!(config.validate().is_err());
        config.plant.ra = MockConfig::default().plant.ra;
        // A step of 1e-12 s would be 1e9 RK4 steps a tick: the loop would hang.
        config.plant.step_s = 1e-12;
        assert!(
            config
                .validate()
                .unwrap_err()
                .to_string()
                .starts_with("mock.plant.step_s: expected 1e-6 to 0.001 s"),
        );
    }
}
