//! `daq-export`: a recording's ticks as CSV, one row per tick, a header
//! with units.
//!
//!     daq-export run.mcap -o run.csv [--from 2.5] [--to 10]

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use daq_record::read_recording;
use tools::csv;

/// Export a recording's ticks as CSV.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Exports a recording's ticks as CSV: one row per tick, every column's unit in its name",
    long_about = "Exports a recording's ticks as CSV: one row per tick, every column's unit in its name.\n\n    daq-export run.mcap -o run.csv [--from 2.5] [--to 10]\n\nThe columns and their units are docs/recording.md's \"CSV columns\" (`_N_m` newton metres, `_V` volts, `_rad_s` rad/s, ...)."
)]
struct Args {
    /// The recording (MCAP).
    file: PathBuf,
    /// Output file (default, or `-`: standard output).
    #[arg(long, short)]
    output: Option<PathBuf>,
    /// First second to export, from the recording's first tick.
    #[arg(long, value_name = "SECONDS")]
    from: Option<f64>,
    /// Last second to export, from the recording's first tick.
    #[arg(long, value_name = "SECONDS")]
    to: Option<f64>,
}

/// The flags' own checks, before the recording is read: a refusal is a
/// usage error (exit 2).
fn check_flags(args: &Args) -> Result<(), String> {
    for (name, v) in [("--from", args.from), ("--to", args.to)] {
        if let Some(v) = v {
            daq::cli::number_in(name, v, 0.0.., "seconds >= 0")?;
        }
    }
    if let (Some(a), Some(b)) = (args.from, args.to)
        && b < a
    {
        return Err(format!("--to {b} is before --from {a}"));
    }
    if let Some(p) = args.output.as_ref().filter(|p| p.as_os_str() != "-") {
        daq::cli::check_output_kind(p).map_err(|e| format!("-o {}: {e}", p.display()))?;
    }
    Ok(())
}

fn run(args: Args) -> Result<usize, String> {
    let rec = read_recording(&args.file, false).map_err(|e| e.to_string())?;
    let Some(first) = rec.states.first() else {
        return Err(format!(
            "{}: no tick state in the recording",
            args.file.display()
        ));
    };
    let t0 = first.time_ns;
    let from = args.from.unwrap_or(0.0);
    let to = args.to.unwrap_or(f64::INFINITY);
    // `-o -` is standard output, as without -o.
    let output = args.output.as_ref().filter(|p| p.as_os_str() != "-");
    let (mut out, name): (Box<dyn Write>, String) = match output {
        Some(p) => (
            Box::new(BufWriter::new(
                File::create(p).map_err(|e| format!("{}: cannot create: {e}", p.display()))?,
            )),
            p.display().to_string(),
        ),
        None => (
            Box::new(BufWriter::new(std::io::stdout().lock())),
            "standard output".into(),
        ),
    };
    let mut write = || -> std::io::Result<usize> {
        csv::write_header(&mut out)?;
        let mut rows = 0;
        for s in &rec.states {
            let t = s.time_ns.saturating_sub(t0) as f64 * 1e-9;
            if t >= from && t <= to {
                csv::write_row(&mut out, s, t0)?;
                rows += 1;
            }
        }
        out.flush()?;
        Ok(rows)
    };
    write().map_err(|e| {
        // A CSV cut short (a full disk) is removed, not left to be taken
        // for the record's.
        if let Some(p) = output {
            let _ = std::fs::remove_file(p);
        }
        format!("{name}: cannot write: {e}")
    })
}

fn main() -> ExitCode {
    tools::cli::end_quietly_on_a_closed_pipe();
    let args = Args::parse();
    if let Err(e) = check_flags(&args) {
        eprintln!("daq-export: {e}");
        return ExitCode::from(2);
    }
    match run(args) {
        Ok(rows) => {
            eprintln!("daq-export: {rows} rows");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("daq-export: {e}");
            ExitCode::from(1)
        }
    }
}
