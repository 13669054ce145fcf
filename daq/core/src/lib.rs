//! The paper's computation, as plain structs with a `step` and no I/O: the
//! nominal model (Eq. 12), angle and rate estimation, the disturbance
//! observer (Eq. 16-19), the joint and operational pose controllers
//! (Eq. 20, 23), the voltage law (Eq. 14), the computed and the measured
//! ZMP (Eq. 24-26), the safety supervisor and the identification
//! excitation; each section's configuration beside its code, checked
//! against ranges that name their key.
//!
//! What this crate may do: compute. What it may not: read a clock, start a
//! thread, open a file or a port, publish, log or parse a file format.
//! The daemon (`daq`) reads the devices and the configuration file, and
//! hands this crate numbers; a guard in `.ci/run` keeps the dependency
//! tree free of iceoryx2, mcap and clap. The equations are those of
//! `docs/model.md` (the paper's, its slips corrected); each module quotes
//! the ones it implements.
//!
//! ```
//! use daq_core::{ControlStack, Reading, StackConfig};
//!
//! let mut stack = ControlStack::new(StackConfig::default());
//! let out = stack.step(&Reading { counts: 10, cells: [3500; 4] });
//! assert!(out.voltage.volts.abs() <= 24.0);
//! ```
//!
//! The layers above: `daq-ipc` (the wire), `daq-record` (the record), `daq`
//! (the configuration file, the daemon, lockstep and the experiments).

pub mod calibration;
pub mod check;
pub mod control;
pub mod estimator;
pub mod excitation;
pub mod model;
pub mod observer;
pub mod plant;
pub mod stack;
pub mod supervisor;
pub mod voltage;
pub mod zmp;

pub use check::ConfigError;
pub use stack::{ControlStack, Reading, StackConfig, TickOutput};
