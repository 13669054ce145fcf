//! Load-cell calibration of the balance rig.
//!
//! - [`solver`]: a tare (the plate empty) and known masses at known plate
//!   positions in, per-cell gains with their uncertainty out, by least
//!   squares over the force and the two moment balances of every placement.
//! - [`plan`]: the steps `daq-calib --plan FILE` runs without prompts.
//! - [`safety`]: what the daemon's ticks must show before the plate is
//!   touched (the motor not driven) and before the rig is weighed
//!   (balancing upright, no fault), and the weight check.
//! - [`session`]: the link to the running daemon (raw readings, its
//!   configuration, commands).
//!
//! - [`ident`]: identification of the rig's own model (Eq. 12) from an
//!   excitation record, and the `daq-ident` tool's `[model]` fragment.
//!
//! The `daq-calib` binary runs the steps (tare, placements, solve, verify
//! with the rig on the plate) and writes the calibration file
//! ([`daq::calibration_file::CalibrationFile`]) that the daemon loads.

pub mod ident;
pub mod plan;
pub mod safety;
pub mod session;
pub mod solver;
