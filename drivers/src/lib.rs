//! Device traits of the balance rig, and what implements them: the
//! simulated rig ([`mock`]) and the USB DAQ board's driver ([`serial`]),
//! with the board's wire protocol ([`protocol`]) and an emulator of the
//! board ([`board_sim`]) that serves it on a pseudo-terminal.
//!
//! The real-time loop reads an [`Encoder`] and four [`LoadCells`] and writes a
//! [`VoltageOutput`]; which device stands behind each is chosen at start from
//! the configuration. Every call returns a small `Copy` [`DriverError`] on
//! failure, so the loop never allocates to report one.
//!
//! Without its default `std` feature the crate is `no_std`: the traits, the
//! error, the DAQ board's wire protocol ([`protocol`]) and its logic
//! ([`board`]), for the board's firmware to share.

#![cfg_attr(not(feature = "std"), no_std)]

pub mod board;
#[cfg(feature = "std")]
pub mod board_sim;
mod error;
#[cfg(feature = "std")]
mod fdio;
#[cfg(feature = "std")]
pub mod mock;
pub mod protocol;
#[cfg(feature = "std")]
pub mod serial;
#[cfg(feature = "std")]
pub mod textfile;
mod traits;

pub use error::{Device, DriverError, ErrorKind};
#[cfg(feature = "std")]
pub use traits::Rig;
pub use traits::{
    BoardFaults, CELL_COUNT, Encoder, LinkStats, LoadCells, NOMINAL_GAIN_N_PER_COUNT, VoltageOutput,
};
