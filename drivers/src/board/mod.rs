//! The DAQ board's logic, `no_std` and without allocation: the board's
//! side of docs/protocol.md on no particular MCU. Session and handshake
//! (B1-B3), the sample schedule (B4), commands and their freshness (B5,
//! B5a), the watchdog (B6), latched trips and CLEAR_FAULT (B7), the
//! current limit (B8), the watchdog's range (B9), the duty clamp, status
//! bits and fault reports.
//!
//! The firmware (crate `daq-board`, which re-exports this module) and the
//! emulator (`board_sim`, `daq-board-sim`) both run it: the emulator with
//! its simulated rig as the [`Hal`] and the pty as the [`Outbox`].
//!
//! Its caller owns time: a timer steps [`Board::period`] once per sample
//! period (the board's 1 kHz), and [`Board::on_bytes`] is given the
//! host's bytes as they arrive (a UART or USB interrupt, or a poll between
//! periods). The watchdog counts those periods; the [`Clock`] gives only
//! the samples' timestamps.

mod config;
mod hal;
mod input;
mod period;
mod state;

pub use config::{BoardConfig, ConfigError};
pub use hal::{
    CellAdc, Clock, CurrentSense, Event, HBridge, Hal, Outbox, Quadrature, SensorFailed,
};
pub use state::Board;
