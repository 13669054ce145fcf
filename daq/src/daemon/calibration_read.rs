//! Reading a calibration file for `load-calibration` off the housekeeping
//! thread: the read runs on a thread of its own and the housekeeping thread
//! only polls for its result, so a FIFO, a slow network disk or a huge file
//! cannot hold the thread that answers commands and prints status.
//!
//! One read at a time; a read that has not finished within [`READ_LIMIT`]
//! is refused (its thread is left to end by itself, and what it reads then
//! is thrown away).

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::time::{Duration, Instant};

use daq_core::calibration::CellCalibration;

use crate::calibration_file::CalibrationFile;

/// The longest a calibration read may take before it is refused.
pub const READ_LIMIT: Duration = Duration::from_secs(1);

/// A checked calibration and its hash, or why it was refused.
pub type ReadResult = Result<(CellCalibration, u64), String>;

/// A read in flight.
pub struct CalibrationRead {
    path: PathBuf,
    started: Instant,
    result: Receiver<ReadResult>,
}

impl CalibrationRead {
    /// Starts reading and checking `path` on a thread of its own.
    pub fn start(path: PathBuf) -> Result<Self, String> {
        let (tx, rx) = channel();
        let thread_path = path.clone();
        std::thread::Builder::new()
            .name("daqd-calread".into())
            .spawn(move || {
                let result = CalibrationFile::load(&thread_path)
                    .map(|(file, hash)| (file.to_cells(), hash))
                    .map_err(|e| e.to_string());
                let _ = tx.send(result);
            })
            .map_err(|e| format!("load calibration: cannot start a reader thread: {e}"))?;
        Ok(Self {
            path,
            started: Instant::now(),
            result: rx,
        })
    }

    /// The result once there is one (a read past [`READ_LIMIT`] is a
    /// refusal); `None` while it is still reading.
    pub fn poll(&self) -> Option<ReadResult> {
        match self.result.try_recv() {
            Ok(result) => Some(result),
            Err(TryRecvError::Disconnected) => Some(Err(format!(
                "{}: the reader stopped without a result",
                self.path.display()
            ))),
            Err(TryRecvError::Empty) if self.started.elapsed() > READ_LIMIT => Some(Err(format!(
                "{}: not read within {} s (a calibration must be a regular local file)",
                self.path.display(),
                READ_LIMIT.as_secs()
            ))),
            Err(TryRecvError::Empty) => None,
        }
    }
}
