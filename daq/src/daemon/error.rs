//! Why a daemon run could not start, or ended by an error: one variant per
//! step of the start, each said as the step's own layer says it.

use daq_core::ConfigError;
use drivers::mock::MockConfigError;
use drivers::serial::SerialError;

use crate::calibration_file::CalibrationError;

/// Why the rig the configuration names could not be built.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// The simulated rig's configuration was refused.
    #[error("{0}")]
    Mock(#[from] MockConfigError),
    /// The serial board could not be opened or did not answer its
    /// handshake.
    #[error("{0}")]
    Serial(#[from] SerialError),
}

/// Why [`super::run`] did not run, or did not end well.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The configuration was refused (the checks of `daqd --check`).
    #[error("configuration: {0}")]
    Config(#[from] ConfigError),
    /// The calibration file could not be used.
    #[error("calibration: {0}")]
    Calibration(#[from] CalibrationError),
    /// The stop signals' handlers could not be installed.
    #[error("{0}")]
    Signals(String),
    /// The IPC root is not the daemon's to use.
    #[error("{0}")]
    IpcRoot(String),
    /// The daemon's own recorder (`--record`) could not start.
    #[error("recording: {0}")]
    Recording(String),
    /// The publisher (the IPC services) could not start.
    #[error("{0}")]
    Publisher(String),
    /// The stop socket could not be served.
    #[error("{0}")]
    StopSocket(String),
    /// The rig could not be built.
    #[error(transparent)]
    Rig(#[from] RigError),
    /// The real-time loop could not start (a refused `--require-rt`, a
    /// thread that could not be spawned).
    #[error("{0}")]
    Loop(#[from] rt_loop::StartError),
    /// The command service could not be served.
    #[error("{0}")]
    Commands(#[from] daq_ipc::IpcError),
    /// The real-time loop panicked; its output was switched off.
    #[error("the real-time loop panicked (output switched off): {0}")]
    LoopPanicked(String),
}
