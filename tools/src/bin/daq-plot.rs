//! `daq-plot`: figures like the paper's Figures 5-7 from a recording, as
//! PNG or SVG (by the output's extension), titled from the record's
//! metadata, its events marked on the time axis and the causes of its
//! faults under the title (see `tools::annotate`).
//!
//!     daq-plot run.mcap -o run.png

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use daq_record::read_recording;
use tools::annotate;
use tools::cli::half_base;
use tools::plot::{Figure, draw_file};

/// At most this many faults' causes are written under the title.
const MAX_CAUSES: usize = 3;

/// Draw a recording like the paper's figures.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Draws a recording like the paper's Figures 5-7 (PNG or SVG), titled from its metadata, with its state changes and faults marked on the time axis",
    long_about = "Draws a recording like the paper's Figures 5-7 (PNG or SVG), titled from its metadata, with its state changes and faults marked on the time axis.\n\n    daq-plot run.mcap -o run.png\n\nThe title names the controller, the compensation, the disturbance and the start time recorded in the file's metadata (the file name without it); every state change, fault, stop and command that changed the run is a vertical line with a label, and a fault's cause is written under the title."
)]
struct Args {
    /// The recording (MCAP).
    file: PathBuf,
    /// Output: .png or .svg (default: the recording's name with .png).
    #[arg(long, short)]
    output: Option<PathBuf>,
    /// Title (default: the experiment's name from the metadata, or the
    /// file name); the lines of how the run was set up stay under it.
    #[arg(long)]
    title: Option<String>,
}

fn run(args: Args) -> Result<PathBuf, String> {
    let output = args
        .output
        .clone()
        .unwrap_or_else(|| args.file.with_extension("png"));
    tools::plot::format_of(&output).map_err(|e| format!("-o {e}"))?;
    let rec = read_recording(&args.file, false).map_err(|e| e.to_string())?;
    if rec.states.is_empty() {
        return Err(format!(
            "{}: no tick state in the recording",
            args.file.display()
        ));
    }
    let title = annotate::title(&rec.metadata, &args.file);
    let mut notes: Vec<String> = title.detail.into_iter().collect();
    let causes = annotate::fault_causes(&rec.states, &rec.events, &rec.health, &rec.metadata);
    notes.extend(causes.iter().take(MAX_CAUSES).cloned());
    if causes.len() > MAX_CAUSES {
        notes.push(format!(
            "and {} more faults (marked on the time axis)",
            causes.len() - MAX_CAUSES
        ));
    }
    let marks = annotate::marks(&rec.states, &rec.events);
    // Drawn under a temporary name and renamed when whole: a failure (a
    // full disk) leaves no half figure, and an earlier figure of that name
    // as it was.
    draw_file(
        &output,
        &Figure {
            states: &rec.states,
            half_base: half_base(&rec.metadata),
            title: args.title.as_deref().unwrap_or(&title.main),
            notes: &notes,
            marks: &marks,
        },
    )?;
    Ok(output)
}

fn main() -> ExitCode {
    tools::cli::end_quietly_on_a_closed_pipe();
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
