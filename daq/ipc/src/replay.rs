//! A replay's mark on the configuration it announces.
//!
//! `daq-replay` republishes a record in the daemon's place; a recorder of
//! the replay must know that the ticks it gets are a record's, and when
//! that record's run began, not the replay's. The mark is the first line
//! of the [`ConfigText`](super::ConfigText)'s text, a TOML comment,
//! `# daq-replay: {JSON}`: every TOML reader skips it, so to every other
//! client the configuration is the record's own (docs/ipc.md, ConfigText;
//! docs/recording.md, "A record of a replay").

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The mark's line starts so.
pub const MARK: &str = "# daq-replay: ";

/// What a replay tells its recorders of the record it replays.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ReplayOrigin {
    /// The record replayed, as daq-replay was given it.
    pub file: String,
    /// daq-replay's version.
    pub replayer_version: String,
    /// The record's own metadata that a live daemon's announcement does
    /// not carry: those of [`ReplayOrigin::CARRIED`] it holds.
    pub original: BTreeMap<String, String>,
}

impl ReplayOrigin {
    /// The keys of a record's `daqd` metadata that travel in
    /// [`ReplayOrigin::original`] (the configuration, the calibration's
    /// hash and the daemon's version travel in the `ConfigText` itself).
    pub const CARRIED: [&'static str; 3] =
        ["wall_clock_start", "wall_clock_start_unix_s", "experiment"];

    /// The origin of a replay of `file`, whose metadata is `metadata`.
    pub fn of(file: &str, metadata: &BTreeMap<String, String>) -> Self {
        Self {
            file: file.to_owned(),
            replayer_version: env!("CARGO_PKG_VERSION").to_owned(),
            original: Self::CARRIED
                .iter()
                .filter_map(|&k| Some((k.to_owned(), metadata.get(k)?.clone())))
                .collect(),
        }
    }

    /// `toml` with this mark as its first line.
    pub fn mark(&self, toml: &str) -> String {
        let json = serde_json::to_string(self).unwrap_or_default();
        format!("{MARK}{json}\n{toml}")
    }

    /// The mark of an announced configuration's `text`, if it bears one
    /// that reads, and the configuration without it.
    pub fn split(text: &str) -> (Option<Self>, &str) {
        let Some(rest) = text.strip_prefix(MARK) else {
            return (None, text);
        };
        let (line, toml) = rest.split_once('\n').unwrap_or((rest, ""));
        match serde_json::from_str(line) {
            Ok(origin) => (Some(origin), toml),
            Err(_) => (None, text),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_marked_configuration_reads_back_and_stays_the_same_toml() {
        let metadata = BTreeMap::from([
            (
                "wall_clock_start".to_owned(),
                "2025-01-02T03:04:05.678Z".to_owned(),
            ),
            ("config".to_owned(), "not carried".to_owned()),
        ]);
        let origin = ReplayOrigin::of("run.mcap", &metadata);
        assert_eq!(origin.original.len(), 1);
        let toml = "[control]\nmode = \"joint\"\n";
        let marked = origin.mark(toml);
        assert_eq!(
            marked.parse::<toml::Table>().unwrap(),
            toml.parse::<toml::Table>().unwrap()
        );
        assert_eq!(ReplayOrigin::split(&marked), (Some(origin), toml));
        assert_eq!(ReplayOrigin::split(toml), (None, toml));
        let unreadable = format!("{MARK}{{\n{toml}");
        assert_eq!(
            ReplayOrigin::split(&unreadable),
            (None, unreadable.as_str())
        );
    }
}
