//! `daq-log`: records the daemon's services to MCAP, recovers a recording a
//! crash cut short, and tells what a recording holds.
//!
//!     daq-log record run.mcap [--split-size 500M] [--split-time 10m]
//!     daq-log recover crashed.mcap saved.mcap
//!     daq-log info run.mcap

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;

use clap::{Parser, Subcommand};
use daq_ipc::IpcConfig;
use daq_record::{LogOptions, Part, Split, read_recording, record, recover};
use tools::cli::{IpcFlags, ipc_config, parse_duration, parse_size, stop_flag};

/// Record daqd to MCAP.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Records the daemon's services to MCAP, recovers a record a crash cut short, and tells what a record holds",
    long_about = "Records the daemon's services to MCAP, recovers a record a crash cut short, and tells what a record holds.\n\n    daq-log record run.mcap [--split-size 500M] [--split-time 10m]\n    daq-log recover crashed.mcap saved.mcap\n    daq-log info run.mcap"
)]
struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(Debug, Subcommand)]
enum What {
    /// Subscribe to daqd and record until Ctrl-C / SIGTERM (or --duration).
    ///
    /// One file never mixes two runs of the daemon: when the daemon on the prefix restarts
    /// (its tick seq goes back, a tick comes after its stop, or its health or event seq goes
    /// back), the current file ends there, stderr says so, and the new run goes on in a new
    /// file with its own configuration as metadata. With splitting that is the next split
    /// file; without, FILE holds the first run and the next runs go on in the split naming,
    /// FILE's stem + -0001.mcap, -0002.mcap, ... (never over an existing file). The exit
    /// report and --report-json count the runs and list the restarts.
    Record {
        /// Output file (with splitting or --keep-total: stem-0000.mcap, stem-0001.mcap, ...), or a
        /// folder: files named after the start time, rig-20261213T045200Z-0000.mcap, ...
        file: PathBuf,
        /// Start a new file at this size (e.g. 500M, 2G). Checked as each chunk reaches the
        /// file, at any rate: a file exceeds it by at most one chunk (an eighth of this size,
        /// between 64 KiB and 4 MiB of messages before compression) and its summary.
        #[arg(long, value_parser = parse_size)]
        split_size: Option<u64>,
        /// Start a new file after this long by the ticks' time (e.g. 10m, 1h): no file spans more.
        #[arg(long, value_parser = parse_duration)]
        split_time: Option<std::time::Duration>,
        /// Delete the oldest .mcap files of the folder once they exceed this total (e.g. 20G).
        #[arg(long, value_parser = parse_size)]
        keep_total: Option<u64>,
        /// Stop by itself after this long (e.g. 30s).
        #[arg(long, value_parser = parse_duration)]
        duration: Option<std::time::Duration>,
        /// The daemon's configuration file (for its [ipc] settings).
        #[arg(long, short)]
        config: Option<PathBuf>,
        #[command(flatten)]
        ipc: IpcFlags,
        /// Write what was recorded as JSON to this file at exit.
        #[arg(long, value_name = "FILE")]
        report_json: Option<PathBuf>,
    },
    /// Save every intact chunk of a cut-short or damaged recording into a whole file.
    Recover {
        /// The damaged recording.
        input: PathBuf,
        /// The new file.
        output: PathBuf,
    },
    /// Print what a recording holds.
    Info {
        /// The recording.
        file: PathBuf,
    },
}

fn run(args: Args) -> Result<(), String> {
    match args.what {
        What::Record {
            file,
            split_size,
            split_time,
            keep_total,
            duration,
            config,
            ipc,
            report_json,
        } => {
            let ipc = ipc_config(config.as_deref(), &ipc)?;
            // A report that could not be written is known now, not after
            // the recording.
            if let Some(path) = &report_json {
                daq::cli::check_writable(path)
                    .map_err(|e| format!("--report-json {}: cannot write: {e}", path.display()))?;
            }
            let options = LogOptions {
                path: file,
                split: Split {
                    size: split_size,
                    time: split_time,
                    keep_total,
                },
                buffer: ipc.state_buffer,
                duration,
            };
            record_and_report(&ipc, &options, report_json.as_deref())
        }
        What::Recover { input, output } => recover_and_report(&input, &output),
        What::Info { file } => info(&file),
    }
}

/// Records until the run ends and reports what the files hold (and what
/// they lack) on standard error, and to `report_json` if given.
fn record_and_report(
    ipc: &IpcConfig,
    options: &LogOptions,
    report_json: Option<&Path>,
) -> Result<(), String> {
    let stop = stop_flag()?;
    let report = record(ipc, options, &stop, |first| {
        if let Some(line) = daq::cli::waiting_unless_served("daq-log", ipc) {
            eprintln!("{line}");
        }
        // The file written: with splitting (or --keep-total) the
        // first split file, not the name given.
        eprintln!("daq-log: recording {} to {}", ipc.prefix, first.display());
    })?;
    eprintln!(
        "daq-log: {} ticks, {} health, {} events; {} gaps ({} ticks missing); {} bytes{} in {} file(s){}{}",
        report.states,
        report.health,
        report.events,
        report.gaps,
        report.missing,
        report.bytes,
        if report.states > 0 {
            format!(
                " ({:.0} per tick)",
                report.bytes as f64 / report.states as f64
            )
        } else {
            String::new()
        },
        report.files.len(),
        if report.runs > 1 {
            format!(
                "; {} daemon runs ({} restart(s)), each in files of its own",
                report.runs,
                report.restarts.len()
            )
        } else {
            String::new()
        },
        if stop.load(Ordering::Relaxed) {
            "; stopped by signal"
        } else {
            ""
        }
    );
    if report.states > 0 || report.failed.is_some() {
        if report.failed.is_some() && report.after_leave().is_none() {
            // How many came after the failure nobody counted: the
            // known part, and that the rest is gone.
            eprintln!(
                "daq-log: record lacks {} ticks it received, and every tick after it failed: {}",
                report.lost(),
                report.coverage_text()
            );
        } else {
            eprintln!(
                "daq-log: record lacks {} ticks: {}",
                report.lost(),
                report.coverage_text()
            );
        }
    }
    if report.gaps > 0 {
        eprintln!("daq-log: WARNING: samples were lost: the gaps are in the file on daq-log/gaps");
    }
    if let Some(path) = report_json {
        let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        std::fs::write(path, json).map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    }
    if let Some(why) = &report.failed {
        return Err(format!(
            "RECORDING FAILED: {why}; the counts above are of what the file held at its last sync; `daq-log recover` saves it into a whole file"
        ));
    }
    if report.states == 0 {
        // Not what was asked for; an empty file would only block
        // the name (records are never overwritten).
        let empty = report.health + report.events == 0;
        if empty {
            for file in &report.files {
                let _ = std::fs::remove_file(file);
            }
        }
        let why = format!(
            "no tick recorded: no daemon published on `{}` while daq-log ran; {}",
            ipc.prefix,
            if empty {
                "the empty record was removed".to_owned()
            } else {
                format!(
                    "{} kept for its {} health and {} events",
                    report
                        .files
                        .iter()
                        .map(|p| p.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", "),
                    report.health,
                    report.events
                )
            }
        );
        // Stopped (SIGTERM, Ctrl-C) before any tick: the stop it was asked
        // for, not a failure (systemd's stop of a daq-log.service whose
        // daemon never ticked ends it "inactive", not "failed").
        if stop.load(Ordering::Relaxed) {
            eprintln!("daq-log: {why} (stopped by signal)");
            return Ok(());
        }
        return Err(why);
    }
    Ok(())
}

/// Copies the intact part of `input` into `output` and says what was
/// left out.
fn recover_and_report(input: &Path, output: &Path) -> Result<(), String> {
    let r = recover(input, output).map_err(|e| e.to_string())?;
    println!(
        "{}: {} messages of {} intact chunks saved to {}",
        input.display(),
        r.messages,
        r.chunks,
        output.display(),
    );
    // A failed data-section CRC or summary is a check that failed,
    // not data left behind: only the parts really dropped count as
    // skipped.
    let (checks, parts): (Vec<_>, Vec<_>) = r
        .skipped
        .iter()
        .partition(|d| matches!(d.part, Part::DataSection | Part::Summary));
    for d in &checks {
        match d.part {
            Part::Summary => println!(
                "  failed its check: {d} (not copied: the copy's summary is made anew from what was copied)"
            ),
            _ => println!(
                "  failed its check: {d} (the chunks, each verified by its own CRC, were copied)"
            ),
        }
    }
    for d in &parts {
        println!("  skipped {d}");
    }
    if let Some(what) = &r.left_out {
        println!("  not copied: {what}");
    }
    match &r.truncated {
        Some(why) => println!("  the input was cut short: {why}"),
        None if r.skipped.is_empty() => println!("  the input was whole"),
        None => {}
    }
    if !parts.is_empty() {
        let known: u64 = parts.iter().filter_map(|d| d.messages).sum();
        println!(
            "  {} damaged part(s) skipped ({known} messages by the indexes, {} bytes); the damaged data was not copied",
            parts.len(),
            parts.iter().map(|d| d.bytes).sum::<u64>(),
        );
    } else if !checks.is_empty() {
        println!(
            "  {}every chunk verified and all {} messages in them were copied{}{}",
            if r.loose_dropped == 0 {
                "no data was skipped: "
            } else {
                ""
            },
            r.messages,
            if r.loose_dropped > 0 {
                format!(
                    "; {} message(s) outside the chunks were left out, unverifiable",
                    r.loose_dropped
                )
            } else {
                String::new()
            },
            if r.left_out.is_some() {
                "; what was left out is named under `not copied` above"
            } else {
                ""
            }
        );
    }
    Ok(())
}

/// Prints what a record holds, and refuses a damaged or truncated one.
fn info(file: &Path) -> Result<(), String> {
    let rec = read_recording(file, true).map_err(|e| e.to_string())?;
    let first = rec.states.first().map_or(0, |s| s.seq);
    let last = rec.states.last().map_or(0, |s| s.seq);
    let span = match (rec.states.first(), rec.states.last()) {
        (Some(a), Some(b)) => b.time_ns.saturating_sub(a.time_ns) as f64 * 1e-9,
        _ => 0.0,
    };
    println!("{}", file.display());
    println!(
        "  ticks:   {} (seq {first}..{last}, {span:.3} s)",
        rec.states.len()
    );
    // A record made before daq-log split at restarts can hold
    // several runs: the tick seq goes back where one began.
    let backs: Vec<(u64, u64)> = rec
        .states
        .windows(2)
        .filter(|w| w[1].seq <= w[0].seq)
        .map(|w| (w[0].seq, w[1].seq))
        .collect();
    if let Some((from, to)) = backs.first() {
        println!(
            "  RUNS:    {} (the tick seq went back {} time(s), first from {from} to {to}: the daemon restarted within this record, and its metadata is of one run only)",
            backs.len() + 1,
            backs.len()
        );
    }
    println!("  health:  {}", rec.health.len());
    println!("  events:  {}", rec.events.len());
    println!("  gaps:    {} reported by the logger", rec.gap_reports);
    // A split file that continues a run: the ticks before its first
    // are in the earlier files, not lacking.
    let mut coverage = daq_record::RecordReport {
        continues: daq_record::split_continues(&rec.metadata),
        ..daq_record::RecordReport::default()
    };
    for tick in &rec.states {
        coverage.count_tick(tick.seq);
    }
    for event in &rec.events {
        coverage.count_event(event);
    }
    println!(
        "  lacks:   {} ticks: {}",
        coverage.lost(),
        coverage.coverage_text()
    );
    let damaged_chunks = rec
        .damage
        .iter()
        .filter(|d| matches!(d.part, Part::Chunk(_)))
        .count();
    println!(
        "  chunks:  {} verified{}{}",
        rec.chunks - rec.unverified_chunks,
        if rec.unverified_chunks > 0 {
            format!(", {} without a CRC (not verifiable)", rec.unverified_chunks)
        } else {
            String::new()
        },
        if damaged_chunks > 0 {
            format!(", {damaged_chunks} damaged")
        } else {
            String::new()
        }
    );
    // What `recover` would save: nothing, without an intact chunk
    // or a message (a file cut before its first chunk).
    let nothing = rec.chunks == 0
        && rec.states.is_empty()
        && rec.health.is_empty()
        && rec.events.is_empty()
        && rec.gap_reports == 0;
    let saves = if nothing {
        "nothing to recover: no intact chunk"
    } else {
        "`daq-log recover` makes a whole copy"
    };
    if let Some(why) = &rec.truncated {
        println!("  TRUNCATED: {why} ({saves})");
    }
    for d in &rec.damage {
        println!("  DAMAGED: {d}");
    }
    if let Some(what) = &rec.left_out {
        println!("  NOT READ: {what}");
    }
    for key in [
        "daemon_version",
        "logger_version",
        "wall_clock_start",
        "calibration_hash",
        "replay",
    ] {
        if let Some(v) = rec.metadata.get(key) {
            println!("  {key}: {v}");
        }
    }
    if !rec.damage.is_empty() {
        return Err(format!(
            "{}: damaged: {} part(s) fail their checks ({damaged_chunks} chunk(s)); the counts above are of the intact part; {}",
            file.display(),
            rec.damage.len(),
            if nothing {
                "nothing to recover: no intact chunk"
            } else {
                "`daq-log recover` saves it"
            }
        ));
    }
    if let Some(why) = &rec.truncated {
        return Err(format!(
            "{}: truncated: {why}; the counts above are of its complete chunks; {saves}",
            file.display()
        ));
    }
    Ok(())
}

fn main() -> ExitCode {
    tools::cli::end_quietly_on_a_closed_pipe();
    let args = Args::parse();
    if let What::Record { ipc, .. } = &args.what
        && let Err(e) = ipc.check()
    {
        eprintln!("daq-log: {e}");
        return ExitCode::from(2);
    }
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("daq-log: {e}");
            ExitCode::from(1)
        }
    }
}
