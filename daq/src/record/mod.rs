//! Recording the daemon's services as MCAP, and reading recordings back.
//!
//! Messages are JSON, each channel's schema a JSON Schema embedded in the
//! file (see [`schema`]): Foxglove and the official Python `mcap` readers
//! decode them with nothing of ours. Chunks are zstd-compressed, closed and
//! synced to disk at least once a second.

mod logger;
mod read;
pub mod schema;
mod shrink;
mod verify;
mod writer;

pub use logger::{LogOptions, RecorderThread, record};
pub use read::{ReadError, Recording, Recovered, read_recording, recover};
pub use schema::{EVENTS_TOPIC, GAPS_TOPIC, HEALTH_TOPIC, STATE_TOPIC};
pub use verify::{Damage, Part};
pub use writer::{
    Held, METADATA_NAME, RecordError, RecordReport, Recorder, Restart, SPLIT_KEY, Split,
    split_continues,
};
