//! One control tick's computation, from raw readings to the voltage and both
//! ZMPs: estimate, observe, control, voltage law, ZMP. No clock, no I/O, no
//! allocation: the caller reads the devices and writes the voltage.
//!
//! ```
//! use daq_core::{ControlStack, Reading, StackConfig};
//!
//! let mut stack = ControlStack::new(StackConfig::default());
//! let out = stack.step(&Reading { counts: 10, cells: [3500; 4] });
//! assert!(out.voltage.volts.abs() <= 24.0);
//! ```

use drivers::CELL_COUNT;

use crate::calibration::CellCalibration;
use crate::control::{
    ControlConfig, ControlError, Controller, ControllerMode, JointController, OperationalController,
};
use crate::estimator::{AngleEstimator, EstimatorConfig};
use crate::model::NominalModel;
use crate::observer::{DisturbanceObserver, ObserverConfig};
use crate::voltage::{VoltageCommand, VoltageLaw};
use crate::zmp::{ComputedZmp, MeasuredZmp, computed_zmp, measured_zmp};

/// Below this share of the rig's nominal weight on the plate the measured
/// ZMP is not valid.
const MIN_WEIGHT_SHARE: f64 = 0.25;

/// The raw readings of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// Encoder counter.
    pub counts: i32,
    /// Raw load-cell values.
    pub cells: [i32; CELL_COUNT],
}

/// Everything one tick computed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickOutput {
    /// Angle, rad.
    pub q: f64,
    /// Filtered rate, rad/s.
    pub qd: f64,
    /// Observer's estimate of `tau_fp`, N m.
    pub tau_hat: f64,
    /// `u` the controller asked for (compensation included), N m.
    pub u: f64,
    /// The voltage: requested, applied, and the `u` it delivers.
    pub voltage: VoltageCommand,
    /// Computed ZMP.
    pub zmp_computed: ComputedZmp,
    /// Measured ZMP.
    pub zmp_measured: MeasuredZmp,
    /// Set when the controller refused to produce a command (the voltage is
    /// then zero).
    pub control_error: Option<ControlError>,
}

/// What the stack is built from: the sections of the configuration it
/// reads, and the tick period. The daemon's configuration gives it
/// (`daq::Config` converts to it); the default is the paper's, at 1 kHz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StackConfig {
    /// The tick period, s.
    pub period_s: f64,
    /// The controller's nominal model.
    pub model: NominalModel,
    /// Angle and rate estimation.
    pub estimator: EstimatorConfig,
    /// Disturbance observer gains.
    pub observer: ObserverConfig,
    /// Controller choice, gains and voltage limit.
    pub control: ControlConfig,
    /// Load-cell calibration in force.
    pub calibration: CellCalibration,
}

impl Default for StackConfig {
    fn default() -> Self {
        Self {
            period_s: 1.0 / crate::plant::PAPER_RATE_HZ,
            model: NominalModel::default(),
            estimator: EstimatorConfig::default(),
            observer: ObserverConfig::default(),
            control: ControlConfig::default(),
            calibration: CellCalibration::default(),
        }
    }
}

impl From<&StackConfig> for StackConfig {
    fn from(config: &StackConfig) -> Self {
        *config
    }
}

/// The rig's control stack in its configured form.
#[derive(Debug, Clone)]
pub struct ControlStack {
    model: NominalModel,
    estimator: AngleEstimator,
    observer: DisturbanceObserver,
    controller: Controller,
    compensation: bool,
    law: VoltageLaw,
    calibration: CellCalibration,
    min_weight: f64,
}

impl ControlStack {
    /// The stack a configuration describes. The configuration must be valid
    /// (each section's `validate`, which `daq::Config::validate` calls).
    pub fn new(config: impl Into<StackConfig>) -> Self {
        let config: StackConfig = config.into();
        let dt = config.period_s;
        let model = config.model;
        let min_weight = MIN_WEIGHT_SHARE * (model.m1 + model.m2) * model.g;
        let mut stack = Self {
            model,
            estimator: AngleEstimator::new(&config.estimator, dt),
            observer: DisturbanceObserver::new(&config.observer, model.inertia(), dt),
            controller: Controller::Joint(JointController::new(config.control.joint)),
            compensation: config.control.compensation,
            law: VoltageLaw::new(model, config.control.v_max),
            calibration: config.calibration,
            min_weight,
        };
        stack.select(&config.control, config.control.mode);
        stack
    }

    /// Switches to the `mode` controller with the gains in `control`.
    pub fn select(&mut self, control: &ControlConfig, mode: ControllerMode) {
        self.controller = match mode {
            ControllerMode::Joint => Controller::Joint(JointController::new(control.joint)),
            ControllerMode::Operational => Controller::Operational(OperationalController::new(
                control.operational,
                self.model.inertia(),
            )),
        };
    }

    /// Turns the disturbance compensation on or off.
    pub fn set_compensation(&mut self, on: bool) {
        self.compensation = on;
    }

    /// Replaces the load-cell calibration.
    pub fn set_calibration(&mut self, calibration: CellCalibration) {
        self.calibration = calibration;
    }

    /// The controller in force.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// Whether compensation is on.
    pub fn compensation(&self) -> bool {
        self.compensation
    }

    /// The nominal model.
    pub fn model(&self) -> &NominalModel {
        &self.model
    }

    /// One tick: readings in, voltage and ZMPs out. The returned voltage is
    /// what the observer was told was applied, so the caller must write
    /// exactly `voltage.volts` (or tell the stack otherwise with
    /// [`Self::override_applied`]).
    pub fn step(&mut self, reading: &Reading) -> TickOutput {
        let (q, qd) = self.estimator.step(reading.counts);
        let tau_hat = self.observer.step(q);
        let (u, control_error) = match self.controller.command(q, qd) {
            Ok(u) if self.compensation => (u - tau_hat, None),
            Ok(u) => (u, None),
            Err(e) => (0.0, Some(e)),
        };
        let voltage = match control_error {
            None => self.law.command(u, q, qd),
            Some(_) => self.zero_volts(q, qd),
        };
        self.observer.applied(voltage.u_applied);
        TickOutput {
            q,
            qd,
            tau_hat,
            u,
            voltage,
            zmp_computed: computed_zmp(
                &self.model,
                q,
                qd,
                self.model.motor_torque(voltage.volts, qd),
                tau_hat,
            ),
            zmp_measured: measured_zmp(&self.calibration, &reading.cells, self.min_weight),
            control_error,
        }
    }

    fn zero_volts(&self, q: f64, qd: f64) -> VoltageCommand {
        VoltageCommand {
            requested: 0.0,
            volts: 0.0,
            u_applied: self.law.applied_u(0.0, q, qd),
            saturated: false,
        }
    }

    /// Tells the stack that this tick's output was not what [`Self::step`]
    /// returned (the supervisor cut it, the device clamped it): the observer
    /// is fed what really reached the plant. `volts = None` means the bridge
    /// was open (no current), so the plant received only gravity.
    pub fn override_applied(&mut self, out: &mut TickOutput, volts: Option<f64>) {
        let u = match volts {
            Some(v) => self.law.applied_u(v, out.q, out.qd),
            None => self.model.gravity_torque(out.q),
        };
        self.observer.applied(u);
        out.voltage.volts = volts.unwrap_or(0.0);
        out.voltage.u_applied = u;
        // The torque the motor gave: u less gravity (zero with the bridge open).
        let tau_m = u - self.model.gravity_torque(out.q);
        out.zmp_computed = computed_zmp(&self.model, out.q, out.qd, tau_m, out.tau_hat);
    }

    /// Makes the current encoder position the zero and settles the observer
    /// there.
    pub fn zero_encoder(&mut self) {
        self.estimator.zero_here();
        self.observer.settle_at(0.0);
    }

    /// Restarts the observer from rest at `q` (on arming: never from a stale
    /// state), keeping this tick's input for the next step.
    pub fn reset_observer(&mut self, q: f64) {
        self.observer.restart_at(q);
    }

    /// The unwrapped encoder count.
    pub fn counts(&self) -> i64 {
        self.estimator.counts()
    }
}
