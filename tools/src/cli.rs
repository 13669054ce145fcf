//! What the tools' command lines share.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use daq::Config;
use daq_ipc::IpcConfig;

pub use daq::cli::IpcFlags;

/// Where the daemon's services are: `[ipc]` of its configuration file (or
/// the defaults), with the root and prefix the flags give.
pub fn ipc_config(config: Option<&Path>, flags: &IpcFlags) -> Result<IpcConfig, String> {
    let mut ipc = match config {
        Some(path) => Config::load(path).map_err(|e| e.to_string())?.ipc,
        None => IpcConfig::default(),
    };
    flags.apply(&mut ipc)?;
    Ok(ipc)
}

/// A flag set by SIGINT or SIGTERM.
pub fn stop_flag() -> Result<Arc<AtomicBool>, String> {
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&flag))
            .map_err(|e| format!("cannot handle signals: {e}"))?;
    }
    Ok(flag)
}

/// Splits `12.5M` into (12.5, "M"); `what` says what was expected.
fn number_and_unit<'a>(text: &'a str, what: &str) -> Result<(f64, &'a str), String> {
    let t = text.trim();
    let (digits, unit) = t.split_at(
        t.find(|c: char| !c.is_ascii_digit() && c != '.')
            .unwrap_or(t.len()),
    );
    let value = digits
        .parse()
        .map_err(|_| format!("`{text}`: expected {what}"))?;
    Ok((value, unit))
}

/// The largest size a flag takes, 1 PiB.
const SIZE_MAX: f64 = (1u64 << 50) as f64;

/// Parses a size like `500M`, `2G`, `64k` or a plain number of bytes,
/// from 1M to 1 PiB.
pub fn parse_size(text: &str) -> Result<u64, String> {
    let (value, unit) = number_and_unit(text, "a size like 500M, 2G or 1048576")?;
    let scale = match unit.to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => 1024.0 * 1024.0,
        "g" | "gb" | "gib" => 1024.0 * 1024.0 * 1024.0,
        other => return Err(format!("`{text}`: unknown unit `{other}` (k, M, G)")),
    };
    let bytes = value * scale;
    if bytes < 1024.0 * 1024.0 {
        return Err(format!("`{text}`: at least 1M"));
    }
    // Beyond any disk (and, far beyond, beyond u64).
    if bytes > SIZE_MAX {
        return Err(format!("`{text}`: at most 1048576G (1 PiB)"));
    }
    Ok(bytes as u64)
}

/// Parses a duration like `10m`, `1h`, `90s` or a plain number of seconds.
pub fn parse_duration(text: &str) -> Result<std::time::Duration, String> {
    let (value, unit) = number_and_unit(text, "a duration like 90s, 10m or 1h")?;
    let scale = match unit {
        "" | "s" => 1.0,
        "m" | "min" => 60.0,
        "h" => 3600.0,
        other => return Err(format!("`{text}`: unknown unit `{other}` (s, m, h)")),
    };
    if value * scale < 1.0 || value.is_nan() {
        return Err(format!("`{text}`: at least 1 s"));
    }
    daq::cli::number_in(
        &format!("`{text}`"),
        value * scale,
        1.0..=daq::cli::SECONDS_MAX,
        "1 s to a year (366 days)",
    )
    .map(std::time::Duration::from_secs_f64)
}

/// The support polygon's half width recorded in a file's metadata (its
/// config's `[model] c`), or the paper's.
pub fn half_base(metadata: &std::collections::BTreeMap<String, String>) -> f64 {
    metadata
        .get("config")
        .and_then(|t| Config::from_toml_str(t).ok())
        .map_or(Config::default().model.half_base(), |c| c.model.half_base())
}

pub use daq::cli::end_quietly_on_a_closed_pipe;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_durations_parse_with_units_and_refuse_nonsense() {
        assert_eq!(parse_size("2M").unwrap(), 2 << 20);
        assert_eq!(parse_size("1G").unwrap(), 1 << 30);
        assert!(parse_size("12").unwrap_err().contains("at least 1M"));
        assert!(parse_size("5X").unwrap_err().contains("unknown unit"));
        assert!(
            parse_size("100000000000000000000")
                .unwrap_err()
                .contains("at most")
        );
        assert_eq!(parse_duration("10m").unwrap().as_secs(), 600);
        assert_eq!(parse_duration("90").unwrap().as_secs(), 90);
        assert!(parse_duration("abc").is_err());
        for huge in [
            "100000000000000000000",
            "99999999999999999999h",
            "367d",
            "8785h",
        ] {
            let e = parse_duration(huge).unwrap_err();
            assert!(
                e.contains("1 s to a year") || e.contains("unknown unit"),
                "{e}"
            );
        }
    }
}
