//! Device traits of the balance rig, and the simulated rig that implements
//! them.
//!
//! The real-time loop reads an [`Encoder`] and four [`LoadCells`] and writes a
//! [`VoltageOutput`]; which device stands behind each is chosen at start from
//! the configuration. Every call returns a small `Copy` [`DriverError`] on
//! failure, so the loop never allocates to report one.

mod error;
pub mod mock;
mod traits;

pub use error::{Device, DriverError, ErrorKind};
pub use traits::{CELL_COUNT, Encoder, LoadCells, Rig, VoltageOutput};
