//! `daq-experiment`: plays the paper's experiments E1-E3 on the mock rig in
//! lockstep and writes, per scenario, the per-tick trace as CSV and as an
//! MCAP record, a figure like the paper's (PNG), and a summary beside the
//! paper's figures (`summary.json`, `summary.md`).

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::Parser;
use daq::Config;
use daq::experiment::{Experiment, Summary, experiments, find};
use daq_ipc::TickState;
use daq_record::{Recorder, Split};
use tools::csv;
use tools::plot::{Figure, draw_file};
use tools::report::{ScenarioReport, to_json, to_markdown};
use tools::whole::{self, Interrupt, partial_name};

/// Play the paper's experiments on the simulated rig.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Plays the paper's experiments E1-E3 on the simulated rig in lockstep and writes, per scenario, a CSV trace, an MCAP record, a figure and a summary beside the paper's figures",
    long_about = "Plays the paper's experiments E1-E3 on the simulated rig in lockstep and writes, per scenario, a CSV trace, an MCAP record, a figure and a summary beside the paper's figures.\n\nEach scenario's CSV has the columns of docs/recording.md's \"CSV columns\"; summary.json and summary.md set the simulation beside the paper, with why they differ. Every file is written under a temporary name (.NAME.part) and renamed when whole. Exit 0 when every check passes, 1 when one fails, 2 when a run cannot be made; on SIGINT (130) or SIGTERM (143) it finishes the file it is writing (a figure, a summary) or removes the scenario it is running, and says which files it kept."
)]
struct Args {
    /// Which experiment: e1, e2, e3 or all.
    #[arg(default_value = "all")]
    scenario: String,
    /// Output folder (created if missing).
    #[arg(long, default_value = "out/experiments")]
    out: PathBuf,
    /// Base configuration (defaults: the paper's values).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Replace the scenarios' records (e1.mcap, ...) left in the folder by
    /// an earlier run; without it an existing record is refused.
    #[arg(long)]
    overwrite: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    // A closed standard output (`| head`) ends it as it ends any Unix tool;
    // the partial files it leaves are named, and kept, by the next run.
    tools::cli::end_quietly_on_a_closed_pipe();
    let interrupt = match Interrupt::install() {
        Ok(i) => i,
        Err(e) => {
            eprintln!("daq-experiment: {e}");
            return ExitCode::from(2);
        }
    };
    let mut kept = Vec::new();
    match run(&args, &interrupt, &mut kept) {
        Ok(Ended::Done { all_pass: true }) => ExitCode::SUCCESS,
        Ok(Ended::Done { all_pass: false }) => ExitCode::from(1),
        Ok(Ended::Interrupted { during }) => {
            let (signal, code) = interrupt.signal().unwrap_or(("a signal", 130));
            let kept = if kept.is_empty() {
                "nothing".to_owned()
            } else {
                kept.iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            eprintln!("daq-experiment: {signal} while {during}; kept {kept}");
            ExitCode::from(code)
        }
        Err(e) => {
            eprintln!("daq-experiment: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// How a run ended, when no error stopped it.
enum Ended {
    /// Every chosen scenario ran; whether every check passed.
    Done { all_pass: bool },
    /// SIGINT or SIGTERM came; what was being done then, and what became
    /// of its file ("running e2: its partial CSV and record removed").
    Interrupted { during: String },
}

/// Runs the chosen scenarios, adding each file to `kept` once it is whole
/// under its name; an interrupt ends the run at the next file boundary.
fn run(args: &Args, interrupt: &Interrupt, kept: &mut Vec<PathBuf>) -> anyhow::Result<Ended> {
    let base = match &args.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    let chosen = chosen(&args.scenario)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the folder", args.out.display()))?;
    refuse_existing(args, &chosen)?;
    let mut runs = Vec::new();
    for e in chosen {
        let Some((states, summary)) = record_scenario(&e, &base, &args.out, interrupt, kept)?
        else {
            return Ok(Ended::Interrupted {
                during: format!("running {}: its partial CSV and record removed", e.name),
            });
        };
        if interrupt.signal().is_some() {
            return Ok(Ended::Interrupted {
                during: format!("writing {}'s CSV and record: finished them", e.name),
            });
        }
        let report = report_scenario(&e, &e.configure(&base), &states, summary, &args.out, kept)?;
        runs.push((e, report));
        if interrupt.signal().is_some() {
            return Ok(Ended::Interrupted {
                during: format!(
                    "drawing {}: finished it",
                    kept.last()
                        .map_or(String::new(), |p| p.display().to_string())
                ),
            });
        }
    }
    write_summaries(&args.out, &runs, kept)?;
    if interrupt.signal().is_some() {
        return Ok(Ended::Interrupted {
            during: "writing the summaries: finished them".to_owned(),
        });
    }
    Ok(Ended::Done {
        all_pass: runs.iter().all(|(_, r)| r.checks.iter().all(|c| c.pass)),
    })
}

/// The experiments `scenario` names (e1, e2, e3 or all).
fn chosen(scenario: &str) -> anyhow::Result<Vec<Experiment>> {
    Ok(match scenario {
        "all" => experiments().into_iter().collect(),
        name => match find(name) {
            Some(e) => vec![e],
            None => bail!("unknown scenario `{name}`: expected e1, e2, e3 or all"),
        },
    })
}

/// A record is never replaced unasked, not even a simulation's: the file
/// could be anything (the CSV, figure and summaries are derived, made
/// again on every run).
fn refuse_existing(args: &Args, chosen: &[Experiment]) -> anyhow::Result<()> {
    for e in chosen {
        let mcap_path = args.out.join(format!("{}.mcap", e.name));
        if mcap_path.exists() && !args.overwrite {
            bail!(
                "{}: exists: a record is never overwritten (--overwrite replaces it, or name another --out)",
                mcap_path.display()
            );
        }
    }
    Ok(())
}

/// Runs `e` on `base` in lockstep, writing its CSV and its MCAP record
/// into `out` under their partial names, then renamed (and added to
/// `kept`); returns its ticks and figures, or `None` when an interrupt
/// came during the run (its partial files removed).
fn record_scenario(
    e: &Experiment,
    base: &Config,
    out: &Path,
    interrupt: &Interrupt,
    kept: &mut Vec<PathBuf>,
) -> anyhow::Result<Option<(Vec<TickState>, Summary)>> {
    let csv_path = out.join(format!("{}.csv", e.name));
    let mcap_path = out.join(format!("{}.mcap", e.name));
    // Both partial files new (a file or a link at either name is kept, and
    // named): only what this run created is removed when it fails.
    let csv_out = BufWriter::new(whole::create_part(&csv_path).map_err(anyhow::Error::msg)?);
    let recorder = match Recorder::create(&partial_name(&mcap_path), Split::default()) {
        Ok(r) => r,
        Err(err) => {
            whole::discard(&csv_path);
            return Err(
                anyhow::Error::new(err).context(format!("{}: cannot create", mcap_path.display()))
            );
        }
    };
    let written = write_scenario(e, base, csv_out, recorder, &csv_path, interrupt);
    let done = matches!(written, Ok(Some(_)));
    if !done {
        whole::discard(&csv_path);
        whole::discard(&mcap_path);
        return written;
    }
    // The record replaces an earlier one (asked for with --overwrite,
    // checked before) only now that it is whole.
    for path in [&csv_path, &mcap_path] {
        whole::commit(path).with_context(|| format!("{}: cannot write", path.display()))?;
        kept.push(path.clone());
    }
    written
}

/// [`record_scenario`]'s run, into the partial files of its CSV
/// (`csv_path`'s) and its record; `None` when interrupted (the run then
/// writes no more).
fn write_scenario(
    e: &Experiment,
    base: &Config,
    mut csv_out: BufWriter<std::fs::File>,
    mut recorder: Recorder,
    csv_path: &Path,
    interrupt: &Interrupt,
) -> anyhow::Result<Option<(Vec<TickState>, Summary)>> {
    csv::write_header(&mut csv_out)?;
    let config = e.configure(base);
    recorder.set_metadata(metadata(e, &config))?;
    let mut states = Vec::new();
    let mut failure: Option<anyhow::Error> = None;
    let mut stopped = false;
    let summary = e.run(base, |t| {
        // An interrupt: the rest of the run is not written (it is
        // removed), and runs out quickly.
        stopped = stopped || interrupt.signal().is_some();
        if stopped {
            return;
        }
        let s = t.state;
        if failure.is_none() {
            failure = csv::write_row(&mut csv_out, &s, 0)
                .map_err(|err| {
                    anyhow::Error::new(err).context(format!("{}: cannot write", csv_path.display()))
                })
                .and_then(|()| recorder.state(&s).map_err(anyhow::Error::new))
                .err();
        }
        states.push(s);
    })?;
    if let Some(err) = failure {
        return Err(err);
    }
    if stopped {
        return Ok(None);
    }
    csv_out
        .flush()
        .with_context(|| format!("{}: cannot write", csv_path.display()))?;
    // The run ended at its duration, as a daemon's `--duration` says it
    // (docs/ipc.md, E4): readers then know the record is whole to its end.
    if let Some(last) = states.last() {
        recorder.event(&daq::lockstep::duration_stop(last))?;
    }
    recorder.finish()?;
    Ok(Some((states, summary)))
}

/// The record's metadata: the configuration run, its calibration, the
/// experiment, the version.
fn metadata(e: &Experiment, config: &Config) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("config".to_owned(), config.to_toml()),
        (
            "calibration".to_owned(),
            toml::to_string_pretty(&config.calibration).unwrap_or_default(),
        ),
        ("experiment".to_owned(), format!("{}: {}", e.name, e.title)),
        (
            "daemon_version".to_owned(),
            env!("CARGO_PKG_VERSION").to_owned(),
        ),
    ])
}

/// Draws `e`'s figure into `out`, checks its figures against the paper's
/// and prints the verdict line.
fn report_scenario(
    e: &Experiment,
    config: &Config,
    states: &[TickState],
    summary: Summary,
    out: &Path,
    kept: &mut Vec<PathBuf>,
) -> anyhow::Result<ScenarioReport> {
    let png_path = out.join(format!("{}.png", e.name));
    let title = format!(
        "{}: {} (simulated, lockstep)",
        e.name.to_uppercase(),
        e.title
    );
    draw_file(
        &png_path,
        &Figure {
            states,
            half_base: config.model.half_base(),
            title: &title,
            notes: &[tools::annotate::setup(config)],
            marks: &[],
        },
    )
    .map_err(anyhow::Error::msg)?;
    kept.push(png_path);
    let checks = e.checks(&summary);
    let verdict = if checks.iter().all(|c| c.pass) {
        "reproduced"
    } else {
        "NOT reproduced"
    };
    println!(
        "{}: |q|max {:6.2} deg, q_ss {:5.2} deg, |p_xc|max {:5.2} mm, |p_xm|max {:5.2} mm, |v|max {:5.2} V  -> {verdict}",
        e.name,
        summary.q_max_deg,
        summary.q_ss_deg,
        summary.pxc_max_m * 1e3,
        summary.pxm_max_m * 1e3,
        summary.v_max
    );
    Ok(ScenarioReport { summary, checks })
}

/// summary.json and summary.md beside the paper's figures.
fn write_summaries(
    out: &Path,
    runs: &[(Experiment, ScenarioReport)],
    kept: &mut Vec<PathBuf>,
) -> anyhow::Result<()> {
    let by_name: BTreeMap<String, ScenarioReport> = runs
        .iter()
        .map(|(e, r)| (e.name.to_owned(), r.clone()))
        .collect();
    let json_path = out.join("summary.json");
    whole::write(&json_path, to_json(&by_name)).map_err(anyhow::Error::msg)?;
    kept.push(json_path.clone());
    let md_path = out.join("summary.md");
    whole::write(&md_path, to_markdown(runs)).map_err(anyhow::Error::msg)?;
    kept.push(md_path.clone());
    println!("wrote {} and {}", json_path.display(), md_path.display());
    Ok(())
}
