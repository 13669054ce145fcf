//! `daq-resim`: steps a record's per-tick inputs through the daemon's own
//! tick and says whether every tick's outputs come out bit for bit (the
//! record's own configuration), or writes what another configuration
//! would have computed on the same sensors (docs/resim.md).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::Parser;
use daq::Config;
use daq_ipc::TickState;
use daq_record::{Recorder, Split, read_recording};
use tools::csv;
use tools::resim::{Difference, first_difference, gather, resimulate};

/// Re-simulate a record through the daemon's tick.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Steps a record's per-tick inputs (encoder counts, raw cells, the commands applied, its configuration) through the daemon's own tick: with the record's configuration every tick's outputs must come out bit for bit; with --config, what that configuration would have computed on the same sensors (open loop)",
    long_about = "Steps a record's per-tick inputs (encoder counts, raw cells, the commands applied, its configuration) through the daemon's own tick.\n\nWithout --config: every tick's q, qd, u, tau_hat, v_cmd, v_applied, pxc, pxm, pym, cell forces, counts, state, faults, warnings and flags must come out bit for bit; exit 0 when they do, 1 naming the first tick and field that differs. With --config FILE: what that configuration would have computed on the same recorded sensors (open loop), written with --csv or -o (a record daq-plot draws); exit 0. Exit 2 when the record or the configuration cannot be used (docs/resim.md)."
)]
struct Args {
    /// The record (an MCAP file written by daq-log, daqd --record or
    /// daq-experiment), from its first tick.
    record: PathBuf,
    /// Another configuration to compute with, instead of the record's own.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Write the re-simulated ticks as CSV (docs/recording.md's CSV columns).
    #[arg(long, conflicts_with = "output")]
    csv: Option<PathBuf>,
    /// Write the re-simulated ticks as an MCAP record (never over a file).
    #[arg(short = 'o', long = "output")]
    output: Option<PathBuf>,
}

fn main() -> ExitCode {
    tools::cli::end_quietly_on_a_closed_pipe();
    match run(&Args::parse()) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("daq-resim: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// Re-simulates, writes what was asked, and says what came out. True: as
/// expected (bit for bit with the record's configuration).
fn run(args: &Args) -> anyhow::Result<bool> {
    for out in [&args.csv, &args.output].into_iter().flatten() {
        if out.exists() {
            bail!(
                "{}: exists: daq-resim never writes over a file (name another)",
                out.display()
            );
        }
    }
    let other = match &args.config {
        Some(path) => Some(Config::load(path)?),
        None => None,
    };
    let rec = read_recording(&args.record, false)?;
    let inputs = gather(&args.record, &rec, other)?;
    let replayed = resimulate(&inputs, args.config.is_none());
    if let Some(path) = &args.csv {
        write_csv(path, &replayed)?;
    }
    if let Some(path) = &args.output {
        write_record(path, &inputs.config, &args.record, &replayed)?;
    }
    let n = replayed.len();
    let difference = first_difference(&inputs.ticks, &replayed);
    match (&args.config, difference) {
        (None, None) => {
            println!("{n} ticks re-simulated, all identical");
            Ok(true)
        }
        (None, Some(d)) => {
            println!(
                "{n} ticks re-simulated: the first that differs is {}",
                describe(&d)
            );
            Ok(false)
        }
        (Some(path), None) => {
            println!(
                "{n} ticks re-simulated with {}: every tick as recorded",
                path.display()
            );
            Ok(true)
        }
        (Some(path), Some(d)) => {
            println!(
                "{n} ticks re-simulated with {}; the first difference from the record: {}",
                path.display(),
                describe(&d)
            );
            Ok(true)
        }
    }
}

/// The first difference in words.
fn describe(d: &Difference) -> String {
    format!(
        "tick seq {} in {}: recorded {}, re-simulated {}",
        d.seq, d.field, d.recorded, d.replayed
    )
}

fn write_csv(path: &Path, ticks: &[TickState]) -> anyhow::Result<()> {
    let cannot = || format!("{}: cannot write", path.display());
    let mut out = BufWriter::new(File::create(path).with_context(cannot)?);
    csv::write_header(&mut out).with_context(cannot)?;
    let t0 = ticks.first().map_or(0, |t| t.time_ns);
    for t in ticks {
        csv::write_row(&mut out, t, t0).with_context(cannot)?;
    }
    out.flush().with_context(cannot)
}

fn write_record(
    path: &Path,
    config: &Config,
    source: &Path,
    ticks: &[TickState],
) -> anyhow::Result<()> {
    let mut recorder = Recorder::create(path, Split::default())?;
    recorder.set_metadata(BTreeMap::from([
        ("config".to_owned(), config.to_toml()),
        (
            "calibration".to_owned(),
            toml::to_string_pretty(&config.calibration).unwrap_or_default(),
        ),
        ("resimulated_from".to_owned(), source.display().to_string()),
        (
            "daemon_version".to_owned(),
            env!("CARGO_PKG_VERSION").to_owned(),
        ),
    ]))?;
    for t in ticks {
        recorder.state(t)?;
    }
    recorder.finish()?;
    Ok(())
}
