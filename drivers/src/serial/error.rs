//! Why the board could not be brought into session, naming the port.

use crate::protocol::PROTOCOL_VERSION;

/// Why the board could not be brought into session. Every message names
/// the port.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SerialError {
    /// The port could not be opened or set up.
    #[error("{path}: cannot open the DAQ board's port: {reason}")]
    Open {
        /// The port.
        path: String,
        /// The system's reason.
        reason: String,
    },
    /// No BOARD_HELLO within the handshake time.
    #[error(
        "{path}: no BOARD_HELLO within {waited_ms} ms: is this the DAQ board, with its firmware running?"
    )]
    NoHello {
        /// The port.
        path: String,
        /// How long the driver waited.
        waited_ms: u64,
    },
    /// The board speaks another protocol version.
    #[error(
        "{path}: the board speaks protocol version {board}; this daemon speaks version {}: update the firmware or the daemon",
        PROTOCOL_VERSION
    )]
    Version {
        /// The port.
        path: String,
        /// The board's version.
        board: u16,
    },
    /// The board refused this host's protocol version.
    #[error(
        "{path}: the board refused protocol version {}: update the firmware or the daemon",
        PROTOCOL_VERSION
    )]
    VersionRefusedByBoard {
        /// The port.
        path: String,
    },
    /// The board's capabilities do not fit the configuration.
    #[error("{path}: the board {what}")]
    Board {
        /// The port.
        path: String,
        /// What does not fit.
        what: String,
    },
    /// The port failed during the handshake.
    #[error("{path}: {reason}")]
    Io {
        /// The port.
        path: String,
        /// What happened.
        reason: String,
    },
}
