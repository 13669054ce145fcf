//! What a record holds for re-simulation, gathered per tick: the run's
//! configuration as it started, the recorded ticks, the commands applied in
//! each (from the events), the board's own trips and the failed writes
//! (from the health's trip cause). What a record lacks for a bit-for-bit
//! replay is refused here, naming the tick.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use daq::tick::Start;
use daq::{Config, ConfigError};
use daq_core::control::ControllerMode;
use daq_core::supervisor::fault;
use daq_ipc::{TickState, command_kind, event_kind, flags};
use daq_record::Recording;
use drivers::BoardFaults;

/// Why a record cannot be re-simulated; every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum ResimError {
    /// The record could not be read.
    #[error(transparent)]
    Read(#[from] daq_record::ReadError),
    /// No `config` in the record's metadata, and no `--config`.
    #[error(
        "{}: no configuration in its metadata (key `config`): name the run's with --config",
        path.display()
    )]
    NoConfig {
        /// The record.
        path: PathBuf,
    },
    /// The metadata's configuration was refused.
    #[error("{}: metadata `config`: {error}", path.display())]
    BadConfig {
        /// The record.
        path: PathBuf,
        /// Why.
        error: ConfigError,
    },
    /// No tick at all.
    #[error("{}: holds no tick (channel rig/state): nothing to re-simulate", path.display())]
    NoTicks {
        /// The record.
        path: PathBuf,
    },
    /// The record does not start at the run's first tick.
    #[error(
        "{}: starts at tick seq {seq}: re-simulation needs the run from its first tick (seq 1), whose state every later tick carries on",
        path.display()
    )]
    NotFromStart {
        /// The record.
        path: PathBuf,
        /// Its first tick's seq.
        seq: u64,
    },
    /// Ticks are missing inside the record.
    #[error(
        "{}: tick seq {} to {} are missing (seq {after} is followed by seq {next}): re-simulation needs every tick",
        path.display(), after + 1, next - 1
    )]
    Gap {
        /// The record.
        path: PathBuf,
        /// The tick before the gap.
        after: u64,
        /// The tick after it.
        next: u64,
    },
    /// A command whose parameters the record does not carry.
    #[error("{}: tick seq {seq}: {what}", path.display())]
    NotCarried {
        /// The record.
        path: PathBuf,
        /// The tick it took effect in.
        seq: u64,
        /// What is not carried.
        what: &'static str,
    },
}

/// A record's inputs, tick by tick.
#[derive(Debug, Clone)]
pub struct Inputs {
    /// The configuration the run started with.
    pub config: Config,
    /// How its supervisor started (the daemon's, or the lockstep runner's
    /// for an experiment's record).
    pub start: Start,
    /// The recorded ticks from seq 1, the last sample of a stopped run
    /// (a copy of its last tick with the output shown off) left out.
    pub ticks: Vec<TickState>,
    /// The kinds of the commands applied in each tick, in order.
    pub commands: BTreeMap<u64, Vec<u32>>,
    /// The board's own faults, by the tick they tripped in.
    pub board: BTreeMap<u64, BoardFaults>,
    /// The ticks in which writing the voltage failed.
    pub write_fails: BTreeSet<u64>,
}

/// The inputs of `rec` (read from `path`), with `config` instead of the
/// record's own configuration when given.
pub fn gather(path: &Path, rec: &Recording, config: Option<Config>) -> Result<Inputs, ResimError> {
    let ticks = ticks_of(path, rec)?;
    let mut commands: BTreeMap<u64, Vec<u32>> = BTreeMap::new();
    for e in rec.events.iter().filter(|e| e.kind == event_kind::COMMAND) {
        let what = match e.code {
            command_kind::SET_GAINS => Some(
                "a set-gains command took effect here, whose kp and kv the record does not carry (a command's event holds its kind only, the metadata the configuration as last announced): no bit-for-bit re-simulation of this run",
            ),
            command_kind::LOAD_CALIBRATION => Some(
                "a calibration was loaded here, whose values the record does not carry (a command's event holds its kind only, the metadata the calibration as last announced): no bit-for-bit re-simulation of this run",
            ),
            _ => None,
        };
        if let Some(what) = what {
            return Err(ResimError::NotCarried {
                path: path.to_path_buf(),
                seq: e.tick_seq,
                what,
            });
        }
        commands.entry(e.tick_seq).or_default().push(e.code);
    }
    let (board, write_fails) = trips_of(rec);
    let start = if rec.metadata.contains_key("experiment") {
        Start::Balancing
    } else {
        Start::Configured
    };
    let config = match config {
        Some(c) => c,
        None => own_config(path, rec, &ticks[0], commands.get(&1))?,
    };
    Ok(Inputs {
        config,
        start,
        ticks,
        commands,
        board,
        write_fails,
    })
}

/// The recorded ticks, checked whole from seq 1, without a stopped run's
/// last sample.
fn ticks_of(path: &Path, rec: &Recording) -> Result<Vec<TickState>, ResimError> {
    let first = rec.states.first().ok_or_else(|| ResimError::NoTicks {
        path: path.to_path_buf(),
    })?;
    if first.seq != 1 {
        return Err(ResimError::NotFromStart {
            path: path.to_path_buf(),
            seq: first.seq,
        });
    }
    for w in rec.states.windows(2) {
        if w[1].seq != w[0].seq + 1 {
            return Err(ResimError::Gap {
                path: path.to_path_buf(),
                after: w[0].seq,
                next: w[1].seq,
            });
        }
    }
    let mut ticks = rec.states.clone();
    // A stopped run's last sample repeats its last tick (the executor's
    // tick index included): it is no tick of its own.
    if let [.., before, last] = ticks.as_slice()
        && last.tick == before.tick
    {
        ticks.pop();
    }
    Ok(ticks)
}

/// The board's trips and the failed writes, from the trip causes the
/// health reports carry (the first fault of each latch).
fn trips_of(rec: &Recording) -> (BTreeMap<u64, BoardFaults>, BTreeSet<u64>) {
    let mut board = BTreeMap::new();
    let mut write_fails = BTreeSet::new();
    for h in rec.health.iter().filter(|h| h.trip_bits != 0) {
        if h.trip_board != 0 {
            board.insert(h.trip_tick_seq, BoardFaults::from_bits(h.trip_board as u8));
        } else if h.trip_bits == fault::OUTPUT {
            write_fails.insert(h.trip_tick_seq);
        }
    }
    (board, write_fails)
}

/// The record's own configuration as the run started: its metadata's
/// (the configuration as last announced), with the controller and the
/// compensation its first tick ran (a command may have changed them since).
fn own_config(
    path: &Path,
    rec: &Recording,
    first: &TickState,
    first_commands: Option<&Vec<u32>>,
) -> Result<Config, ResimError> {
    let text = rec
        .metadata
        .get("config")
        .ok_or_else(|| ResimError::NoConfig {
            path: path.to_path_buf(),
        })?;
    let mut config = Config::from_toml_str(text).map_err(|error| ResimError::BadConfig {
        path: path.to_path_buf(),
        error,
    })?;
    let changed_at_start = first_commands.is_some_and(|kinds| {
        kinds.iter().any(|k| {
            matches!(
                *k,
                command_kind::SET_CONTROLLER
                    | command_kind::SET_COMPENSATION
                    | command_kind::START_SCENARIO
            )
        })
    });
    if changed_at_start {
        return Err(ResimError::NotCarried {
            path: path.to_path_buf(),
            seq: 1,
            what: "the controller or the compensation changed in the first tick, so the record does not show what the run started with (the metadata holds the configuration as last announced)",
        });
    }
    config.control.compensation = first.flags & flags::COMPENSATION != 0;
    config.control.mode = if first.flags & flags::OPERATIONAL != 0 {
        ControllerMode::Operational
    } else {
        ControllerMode::Joint
    };
    Ok(config)
}
