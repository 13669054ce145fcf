//! `daq-ident`: identifies the rig's own model (Eq. 12) from a record of an
//! excitation run and writes the `[model]` the controllers use.
//!
//!     daq-ident run.mcap                 # prints the fit, writes model.toml
//!     daq-ident run.mcap -o rig-model.toml
//!     daq-ident --compare                # Table 1 against the identified model on an off-nominal mock
//!
//! docs/identification.md: the experiments, what each determines, the
//! method and its uncertainties.

use std::path::PathBuf;
use std::process::ExitCode;

use calib::ident::fit::KEEP_NAMES;
use calib::ident::lumped::NAMES;
use calib::ident::{TorqueScale, compare, fragment, identify, identify_recording};
use clap::Parser;
use daq_record::{Recording, read_recording};

/// Identify the rig's model.
#[derive(Debug, Parser)]
#[command(version, about = "Identifies the rig's own model (Eq. 12: motor, friction and body) from a record of an excitation run and writes the [model] daqd loads", long_about = None)]
struct Args {
    /// The record (MCAP from daqd --record or daq-log) of an excitation run.
    #[arg(required_unless_present = "compare")]
    record: Option<PathBuf>,
    /// Where to write the [model] fragment (never over an existing file).
    #[arg(long, short, default_value = "model.toml")]
    output: PathBuf,
    /// Hold this combination at the configured model's value instead of
    /// fitting it (inertia, gravity, coulomb or damping; repeatable): for
    /// one the excitation does not determine, as the back EMF's damping on
    /// this rig (docs/identification.md).
    #[arg(long, value_name = "COMBINATION", value_parser = clap::builder::PossibleValuesParser::new(KEEP_NAMES))]
    keep: Vec<String>,
    /// Where the torque scale ka/Ra comes from, which v and q do not
    /// determine: the load cells' moment (m1, m2, izz, ka identified), or
    /// the configured m2 and l (kept).
    #[arg(long, value_enum, default_value = "cells")]
    scale: TorqueScale,
    /// The configuration the record was taken with (daqd's TOML, as
    /// `daqd --print-config` writes it), for a record without its `daqd`
    /// metadata: a copy `daq-log recover` saved from a damaged record.
    #[arg(long, value_name = "FILE", conflicts_with = "compare")]
    config: Option<PathBuf>,
    /// Instead: record an excitation run of a mock whose truth is off Table
    /// 1, identify it, and print E1-E3 with Table 1's, the identified and
    /// the true model as markdown tables.
    #[arg(long, conflicts_with = "record")]
    compare: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    daq::cli::end_quietly_on_a_closed_pipe();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("daq-ident: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The configuration in `path`, for `recording` (read from `record`),
/// which must have none of its own: a record's own configuration is the
/// one it was taken with, and none other is put in its place.
fn configuration(
    path: &std::path::Path,
    recording: &Recording,
    record: &std::path::Path,
) -> Result<String, String> {
    if recording
        .metadata
        .get("config")
        .is_some_and(|t| !t.trim().is_empty())
    {
        return Err(format!(
            "{}: carries the configuration it was taken with: --config is only for a record without one (a recovered copy)",
            record.display()
        ));
    }
    Ok(daq::Config::load(path)
        .map_err(|e| e.to_string())?
        .to_toml())
}

fn run(args: &Args) -> Result<(), String> {
    if args.compare {
        print!("{}", compare::compare(&std::env::temp_dir())?);
        return Ok(());
    }
    let Some(record) = &args.record else {
        return Err("no record named".into());
    };
    if args.output.exists() {
        return Err(format!(
            "{}: exists: the model is never written over a file (name another)",
            args.output.display()
        ));
    }
    let kept = std::array::from_fn(|i| args.keep.iter().any(|k| k == KEEP_NAMES[i]));
    let id = match &args.config {
        None => identify(record, kept, args.scale),
        Some(config) => {
            let mut recording = read_recording(record, false).map_err(|e| e.to_string())?;
            recording.metadata.insert(
                "config".to_owned(),
                configuration(config, &recording, record)?,
            );
            identify_recording(&recording, record, kept, args.scale)
        }
    }
    .map_err(|e| e.to_string())?;
    if let Some(kind) = calib::ident::mock_disturbance(&id.data.config) {
        eprintln!(
            "daq-ident: warning: {}",
            calib::ident::disturbed_hint(&kind)
        );
    }
    let fit = &id.fit;
    println!(
        "{}: {} excited ticks in {} stretches, {} segments of {} s; {} iterations",
        record.display(),
        id.data.ticks(),
        id.data.stretches.len(),
        fit.segments.len(),
        calib::ident::fit::SEGMENT_S,
        fit.iterations
    );
    if let Some(left_out) = id.data.left_out() {
        println!("{left_out}");
    }
    if let Some(e) = &id.data.early_end {
        println!(
            "the excitation ended after {:.2} s of its {} s (last excited tick seq {}) by {}",
            e.ran_s, e.duration_s, e.last_seq, e.cause
        );
    }
    println!(
        "residual: RMS {:.3e} rad ({:.2} encoder counts)",
        fit.rms_rad,
        fit.rms_rad / id.data.count_rad
    );
    println!("identified (standard uncertainty, and where the fit started):");
    for (i, (name, unit)) in NAMES.iter().enumerate() {
        let value = fit.lumped.to_array()[i];
        if fit.kept[i] {
            println!(
                "  {name:<14} {value:>12.6e} +- {:.2e} {unit:<10} kept as configured (--keep), taken as known to {:.0} %",
                fit.sigma_with_kept[i],
                100.0 * calib::ident::fit::KEPT_RELATIVE_SIGMA
            );
        } else {
            println!(
                "  {name:<14} {value:>12.6e} +- {:.2e} {unit:<10} ({:.3} % from the data, {:.3} % with what is kept; start {:.6e})",
                fit.sigma[i],
                100.0 * fit.sigma[i] / value.abs(),
                100.0 * fit.sigma_with_kept[i] / value.abs(),
                fit.start.to_array()[i]
            );
        }
    }
    match &id.identified.scale {
        Some(s) => println!(
            "torque scale ka/Ra = {:.6e} +- {:.2e} N m/V from the load cells' moment over {} ticks (residual {:.2e} N m RMS); [model] from it, l, height, a, b, c, g and ra kept as configured:",
            s.gain, s.sigma, s.ticks, s.rms
        ),
        None => println!(
            "[model] with the torque scale from the configured m2 and l; m1, m2, l, height, a, b, c, g and ra kept as configured:"
        ),
    }
    for d in &id.identified.derived {
        println!(
            "  {:<4} {:>12.6e} +- {:.2e} {}",
            d.key, d.value, d.sigma, d.unit
        );
    }
    let text = fragment::fragment(&record.display().to_string(), fit, &id.identified);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&args.output)
        .and_then(|mut f| std::io::Write::write_all(&mut f, text.as_bytes()))
        .map_err(|e| format!("{}: cannot write: {e}", args.output.display()))?;
    println!("wrote {}", args.output.display());
    Ok(())
}
