//! `daq-replay`: republishes a recording on the daemon's IPC services, at
//! the recorded pace or faster, so that the calibration tool, the monitor
//! and the logger run against it as against a live daemon.
//!
//!     daq-replay run.mcap [--speed 2] [--ipc-prefix rig/] [--ipc-root DIR]
//!
//! It takes the daemon's place: with a daemon running on the same prefix it
//! is refused (each service admits one publisher).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use clap::Parser;
use daq_ipc::replay::ReplayOrigin;
use daq_ipc::{self as ipc, CONFIG_TEXT_MAX, ConfigText};
use daq_record::read_recording;
use tools::cli::{IpcFlags, ipc_config, stop_flag};

/// Replay a recording on the IPC services.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Republishes a recording on the daemon's IPC services, in the daemon's place, at the recorded pace or faster",
    long_about = "Republishes a recording on the daemon's IPC services, in the daemon's place, at the recorded pace or faster.\n\n    daq-replay run.mcap [--speed 2] [--ipc-prefix rig/] [--ipc-root DIR]\n\nThe calibration tool, the monitor and the logger run against it as against a live daemon; its configuration is announced marked as a replay, so that a record of it keeps the original run's start and daemon version (docs/recording.md). With a daemon running on the same prefix it is refused (each service admits one publisher)."
)]
struct Args {
    /// The recording (MCAP).
    file: PathBuf,
    /// Pace: 1 as recorded, 2 twice as fast, 0 as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Wait for this many subscribers on the state service before starting.
    #[arg(long, default_value_t = 0)]
    wait_for_subscribers: usize,
    /// The daemon's configuration file (for its [ipc] settings).
    #[arg(long, short)]
    config: Option<PathBuf>,
    #[command(flatten)]
    ipc: IpcFlags,
}

/// How often the publishers look for new subscribers.
const CONNECTION_UPDATE: Duration = Duration::from_millis(10);

/// The fastest and the slowest pace `--speed` takes besides 0: a tick's
/// wait at a slower one would outlast any run (and, far slower, not fit a
/// `Duration`).
const SPEED_RANGE: std::ops::RangeInclusive<f64> = 1e-3..=1e6;

/// `--speed`: 0 (as fast as possible) or within [`SPEED_RANGE`]; a
/// refusal is a usage error (exit 2).
fn check_speed(speed: f64) -> Result<f64, String> {
    if speed == 0.0 {
        return Ok(speed);
    }
    daq::cli::number_in(
        "--speed",
        speed,
        SPEED_RANGE,
        "0 (as fast as possible) or a factor from 0.001 to 1000000",
    )
}

/// Announces the record's configuration as its daemon did: with its
/// calibration hash and its daemon's version, marked as a replay of `file`
/// with the record's start (`daq_ipc::replay`), so that a recorder of the
/// replay says whose run it holds (docs/recording.md).
fn announce(
    services: &ipc::Services,
    file: &std::path::Path,
    metadata: &std::collections::BTreeMap<String, String>,
    text: &str,
) -> Result<(), String> {
    // The calibration hash the record was taken with, as the daemon
    // announced it (hex in the metadata; 0, the defaults', if absent).
    let hash = metadata
        .get("calibration_hash")
        .and_then(|h| u64::from_str_radix(h, 16).ok())
        .unwrap_or(0);
    // A record of a replay is replayed as its original: its mark goes,
    // the original's start (in its metadata) stays.
    let (_, toml) = ReplayOrigin::split(text);
    let marked = ReplayOrigin::of(&file.display().to_string(), metadata).mark(toml);
    if marked.len() > CONFIG_TEXT_MAX {
        return Err(format!(
            "{}: its configuration with the replay's mark is {} bytes, more than an announcement holds ({CONFIG_TEXT_MAX})",
            file.display(),
            marked.len()
        ));
    }
    let mut announce = Box::new(ConfigText::new(&marked, hash));
    if let Some(v) = metadata.get("daemon_version") {
        announce.daemon_version = ipc::to_fixed(v);
    }
    if let Ok(sample) = services.config.loan_uninit() {
        let _ = sample.write_payload(*announce).send();
    }
    Ok(())
}

fn run(args: Args) -> Result<(usize, f64), String> {
    let rec = read_recording(&args.file, false).map_err(|e| e.to_string())?;
    if rec.states.is_empty() {
        return Err(format!(
            "{}: no tick state in the recording",
            args.file.display()
        ));
    }
    let ipc_config = ipc_config(args.config.as_deref(), &args.ipc)?;
    if args.wait_for_subscribers > ipc_config.max_subscribers {
        return Err(format!(
            "--wait-for-subscribers: {} can never come: [ipc] max_subscribers is {}",
            args.wait_for_subscribers, ipc_config.max_subscribers
        ));
    }
    let stop = stop_flag()?;
    let node = ipc::node(&ipc_config, "daq_replay").map_err(|e| e.to_string())?;
    // As fast as it goes, to subscribers it waited for: each gets every
    // tick (as from a lockstep daemon); in real time nothing waits.
    let delivery = if args.speed == 0.0 && args.wait_for_subscribers > 0 {
        ipc::Delivery::Wait(std::sync::Arc::clone(&stop))
    } else {
        ipc::Delivery::Discard
    };
    let services =
        ipc::Services::create(&node, &ipc_config, delivery).map_err(|e| e.to_string())?;
    if let Some(text) = rec.metadata.get("config") {
        announce(&services, &args.file, &rec.metadata, text)?;
    }
    // A subscriber that comes later gets the configuration (history 1)
    // only once the publisher looks for it, as the daemon's relay does.
    let mut next_update = Instant::now();
    let mut update_connections = || {
        if Instant::now() >= next_update {
            next_update = Instant::now() + CONNECTION_UPDATE;
            services.update_connections();
        }
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    while services.state_subscribers() < args.wait_for_subscribers {
        if Instant::now() > deadline {
            return Err(format!(
                "no {} subscriber(s) within 30 s",
                args.wait_for_subscribers
            ));
        }
        update_connections();
        std::thread::sleep(Duration::from_millis(2));
    }
    // Health and events interleaved with the ticks by their time stamps.
    let (mut h, mut e) = (0, 0);
    let t0 = rec.states[0].time_ns;
    let start = Instant::now();
    let mut sent = 0;
    for s in &rec.states {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        update_connections();
        if args.speed > 0.0 {
            let due =
                Duration::from_secs_f64(s.time_ns.saturating_sub(t0) as f64 * 1e-9 / args.speed);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        while h < rec.health.len() && rec.health[h].time_ns <= s.time_ns {
            if let Ok(sample) = services.health.loan_uninit() {
                let _ = sample.write_payload(rec.health[h]).send();
            }
            h += 1;
        }
        while e < rec.events.len() && rec.events[e].time_ns <= s.time_ns {
            if let Ok(sample) = services.events.loan_uninit() {
                let _ = sample.write_payload(rec.events[e]).send();
            }
            e += 1;
        }
        let sample = services
            .state
            .loan_uninit()
            .map_err(|err| format!("cannot publish: {err:?}"))?;
        sample
            .write_payload(*s)
            .send()
            .map_err(|err| format!("cannot publish: {err:?}"))?;
        sent += 1;
    }
    Ok((sent, start.elapsed().as_secs_f64()))
}

fn main() -> ExitCode {
    let args = Args::parse();
    tools::cli::end_quietly_on_a_closed_pipe();
    if let Err(e) = check_speed(args.speed).and(args.ipc.check()) {
        eprintln!("daq-replay: {e}");
        return ExitCode::from(2);
    }
    if args.speed == 0.0 && args.wait_for_subscribers == 0 {
        eprintln!(
            "daq-replay: --speed 0 without --wait-for-subscribers: nothing waits for a subscriber, so one that reads slower than the replay (a recorder) loses ticks; add --wait-for-subscribers N for every tick"
        );
    }
    match run(args) {
        Ok((sent, secs)) => {
            eprintln!("daq-replay: {sent} ticks in {secs:.2} s");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("daq-replay: {e}");
            ExitCode::from(1)
        }
    }
}
