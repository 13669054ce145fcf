//! Load-cell calibration of the balance rig.
//!
//! [`solver`] turns a tare (the plate empty) and known masses at known
//! plate positions into per-cell gains with their uncertainty, by least
//! squares over the force balance and the two moment balances of every
//! placement. The `daq-calib` tool that collects the readings from the
//! daemon is the calibration issue's next step.

pub mod solver;
