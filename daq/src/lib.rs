//! The balance rig's daemon and what runs the paper's computation on a rig:
//! the configuration file (every section's keys, the aggregate's
//! cross-section rules, the embedded default), the calibration file, the
//! lockstep runner and the paper's experiments, the daemon `daqd` (its
//! real-time tick, housekeeping, stop socket, relay and recorder) and the
//! operator's `daqctl`.
//!
//! The layers below, each a crate with one concern:
//!
//! | crate | holds | may not |
//! |---|---|---|
//! | `daq-core` | the paper's computation: model, estimator, observer, controllers, voltage law, ZMP, supervisor, excitation; each section's config and its checks | read a clock, start a thread, open a file, publish |
//! | `daq-ipc` | the wire: payloads, iceoryx2 services, the IPC root, the stop socket | know the daemon's configuration type |
//! | `daq-record` | the record: MCAP schema, writer, reader with its CRC checks, recover | start a daemon |
//! | `daq` (this) | the configuration file, lockstep, experiments, daqd, daqctl | |
//!
//! The equations are those of `docs/model.md` (the paper's, with its slips
//! corrected).
//!
//! ```
//! let config = daq::Config::default();
//! let mut sim = daq::Lockstep::new(&config).unwrap();
//! let tick = sim.step().unwrap();
//! assert_eq!(tick.tick, 0);
//! ```

pub mod calibration_file;
pub mod cli;
pub mod config;
pub mod daemon;
pub mod experiment;
pub mod lockstep;
pub mod tick;
pub mod toml_file;

pub use config::{Config, receive_config};
pub use daq_core::ConfigError;
pub use lockstep::{Lockstep, LockstepError, LockstepTick};
