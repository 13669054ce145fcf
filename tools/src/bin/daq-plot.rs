//! `daq-plot`: figures like the paper's Figures 5-7 from a recording, as
//! PNG or SVG (by the output's extension).
//!
//!     daq-plot run.mcap -o run.png

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use daq::record::read_recording;
use tools::cli::half_base;
use tools::plot::{Figure, draw_file};

/// Draw a recording like the paper's figures.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Draws a recording like the paper's Figures 5-7, as PNG or SVG (by the output's extension)",
    long_about = None
)]
struct Args {
    /// The recording (MCAP).
    file: PathBuf,
    /// Output: .png or .svg (default: the recording's name with .png).
    #[arg(long, short)]
    output: Option<PathBuf>,
    /// Title (default: the file name).
    #[arg(long)]
    title: Option<String>,
}

fn run(args: Args) -> Result<PathBuf, String> {
    let rec = read_recording(&args.file, false).map_err(|e| e.to_string())?;
    if rec.states.is_empty() {
        return Err(format!(
            "{}: no tick state in the recording",
            args.file.display()
        ));
    }
    let output = args
        .output
        .unwrap_or_else(|| args.file.with_extension("png"));
    let title = args.title.unwrap_or_else(|| {
        rec.metadata
            .get("experiment")
            .cloned()
            .unwrap_or_else(|| args.file.display().to_string())
    });
    draw_file(
        &output,
        &Figure {
            states: &rec.states,
            half_base: half_base(&rec.metadata),
            title: &title,
        },
    )?;
    Ok(output)
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(out) => {
            eprintln!("daq-plot: wrote {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("daq-plot: {e}");
            ExitCode::from(1)
        }
    }
}
