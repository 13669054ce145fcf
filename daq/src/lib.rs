//! The balance rig's control stack: the nominal model, estimation, the
//! disturbance observer, the joint and operational controllers, the voltage
//! law and both ZMPs, as plain structs with a `step` and no I/O; the
//! configuration; the lockstep runner and the paper's experiments.
//!
//! The equations are those of the paper as restated, with its slips
//! corrected, in `shared/seed/NOTES.md`; each module quotes the ones it
//! implements.

pub mod calibration;
pub mod cli;
pub mod config;
pub mod control;
pub mod daemon;
pub mod estimator;
pub mod excitation;
pub mod experiment;
pub mod ipc;
pub mod lockstep;
pub mod model;
pub mod observer;
pub mod record;
pub mod stack;
pub mod supervisor;
pub mod tick;
pub mod trip;
pub mod voltage;
pub mod zmp;

pub use config::{Config, ConfigError};
pub use lockstep::{Lockstep, LockstepError, LockstepTick};
pub use stack::{ControlStack, Reading, TickOutput};
