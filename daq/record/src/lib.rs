//! Recording the daemon's services as MCAP, and reading recordings back.
//!
//! Messages are JSON, each channel's schema a JSON Schema embedded in the
//! file (see [`schema`]): Foxglove and the official Python `mcap` readers
//! decode them with nothing of ours. Chunks are zstd-compressed, closed and
//! synced to disk at least once a second.

mod damage;
mod error;
mod file;
mod held;
mod logger;
mod read;
mod recover;
mod report;
pub mod schema;
mod shrink;
mod verify;
mod writer;

pub use damage::{Damage, Part};
pub use error::{ReadError, RecordError};
pub use file::{METADATA_NAME, SPLIT_KEY, split_continues};
pub use held::Held;
pub use logger::{LogOptions, RecorderThread, record};
pub use read::{Recording, read_recording};
pub use recover::{Recovered, recover};
pub use report::{RecordReport, Restart};
pub use schema::{EVENTS_TOPIC, GAPS_TOPIC, HEALTH_TOPIC, STATE_TOPIC};
pub use writer::{Recorder, Split};
