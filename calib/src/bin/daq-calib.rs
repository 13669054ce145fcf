//! `daq-calib`: calibrates the four load cells against the running daemon
//! (or a replayed record, read only: `daq-replay` serves no commands, so
//! only a `mock = false` plan without `--load` runs on it, its steps where
//! the record shows the rig disarmed) and writes a calibration file the
//! daemon loads.
//!
//!     daq-calib -o calibration.toml                 # interactive: prompts at every step
//!     daq-calib --plan plan.toml -o calibration.toml [--load]
//!
//! Steps: (1) tare with the plate empty; (2) known masses at known places;
//! (3) per-cell gains by least squares, with residuals; (4) optionally the
//! rig back on the plate: its weight against (m1+m2) g and its mount point.

use std::io::{BufRead, IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use calib::plan::{Plan, PlannedPlacement, check_output};
use calib::safety::{
    check_not_driven, check_verifiable, check_weight, drives, fault_names, state_name,
};
use calib::session::{Average, CommandError, INTERRUPTED, Session, check_interrupted};
use calib::solver::{Geometry, Placement, Prediction, Readings, Solution, Tare, check_plan, solve};
use clap::Parser;
use daq::Config;
use daq::calibration_file::{
    CalibrationFile, CellsRecord, MountRecord, PlacementRecord, TareRecord,
};
use daq::cli::IpcFlags;
use daq_ipc::{Command, IpcConfig, command_kind};
use indicatif::{ProgressBar, ProgressStyle};

/// The largest rate, rad/s, at which the simulated body counts as at rest
/// after its stand-up before the verification arms it (the rate limit is
/// 20 rad/s by default; the estimator's filtered rate spikes past it as
/// the body jumps upright).
const REST_QD: f64 = 0.5;

/// Calibrate the load cells.
#[derive(Debug, Parser)]
#[command(version, about = "Calibrates the four load cells against the running daqd (or a replayed record) and writes the calibration file the daemon loads", long_about = None)]
struct Args {
    /// Where to write the calibration (TOML).
    #[arg(long, short, default_value = "calibration.toml")]
    output: PathBuf,
    /// Run the steps of this plan without prompts.
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Afterwards, tell the daemon to load the new calibration.
    #[arg(long)]
    load: bool,
    /// Write (and with --load, load) the calibration even when the rig's
    /// weight with the new gains is outside the plan's
    /// weight_tolerance_pct: the gains may be wrong.
    #[arg(long)]
    accept_weight_error: bool,
    /// The daemon's configuration file (for its [ipc] settings).
    #[arg(long, short)]
    config: Option<PathBuf>,
    #[command(flatten)]
    ipc: IpcFlags,
}

struct Run {
    session: Session,
    plan: Plan,
    interactive: bool,
    /// The plate may hold masses and the rig may be off it: on the mock a
    /// plate command reached the daemon, on the real rig the operator
    /// answered step 1.
    touched: bool,
    /// The daemon drove the motor when the tool began.
    was_driving: bool,
    /// The tool disarmed the balancing simulated rig (before the tare).
    disarmed: bool,
    /// The tool armed the simulated rig (for the verification).
    armed: bool,
}

impl Run {
    /// After a refusal or an interrupt: on the mock, the masses cleared,
    /// the rig back on the plate and disarmed if the tool armed it; on the
    /// real rig, what the operator must undo.
    fn undo(&mut self) {
        if !self.touched {
            return;
        }
        if !self.plan.mock {
            eprintln!(
                "daq-calib: calibration abandoned: take every test mass off the plate and put the rig back on it"
            );
            return;
        }
        let mut done = vec![];
        let mut failed = vec![];
        let mut send = |kind, a, what: &'static str| match self
            .session
            .command(Command::new(kind, a, 0.0, 0.0))
        {
            Ok(_) => done.push(what.to_owned()),
            Err(e) => failed.push(format!("{what}: {e}")),
        };
        send(command_kind::CLEAR_MASSES, 0.0, "masses cleared");
        send(command_kind::RIG_ON_PLATE, 1.0, "rig back on the plate");
        if self.armed && !self.was_driving {
            send(command_kind::DISARM, 0.0, "disarmed as it was at the start");
        }
        if self.disarmed && !self.armed {
            done.push("left disarmed (stand it up and arm it to balance again)".to_owned());
        }
        if !done.is_empty() {
            eprintln!("daq-calib: undone on the mock: {}", done.join(", "));
        }
        if !failed.is_empty() {
            eprintln!(
                "daq-calib: NOT undone on the mock: {} (clear the masses and put the rig back with daqctl)",
                failed.join("; ")
            );
        }
    }

    /// Tells the operator `text` and, interactive, waits for Enter. `step`
    /// names the step in the refusal when standard input ends there
    /// (end of input is no answer, never an Enter).
    fn prompt(&self, step: &str, text: &str) -> Result<(), String> {
        check_interrupted()?;
        if !self.interactive {
            eprintln!("daq-calib: {text}");
            return Ok(());
        }
        eprint!("daq-calib: {text}, then press Enter ");
        let _ = std::io::stderr().flush();
        let mut line = String::new();
        let read = std::io::stdin().lock().read_line(&mut line);
        check_interrupted()?;
        match read {
            Ok(0) => {
                eprintln!();
                Err(format!(
                    "no answer: standard input ended at the prompt for {step} (run with --plan FILE to calibrate without prompts)"
                ))
            }
            Ok(_) => {
                // A terminal echoes the Enter; a pipe does not: end the
                // prompt's line so the next message starts its own.
                if !std::io::stdin().is_terminal() {
                    eprintln!();
                }
                Ok(())
            }
            Err(e) => {
                eprintln!();
                Err(format!(
                    "no answer: standard input cannot be read at the prompt for {step}: {e}"
                ))
            }
        }
    }

    /// On the mock, sends `command`; a refusal says the daemon's reason,
    /// a command that got no answer says so (and counts as touching the
    /// plate if a daemon is connected: it may have been carried out).
    fn mock(&mut self, command: Command) -> Result<(), String> {
        check_interrupted()?;
        if !self.plan.mock {
            return Ok(());
        }
        match self.session.command(command) {
            Ok(_) => {
                self.touched = true;
                Ok(())
            }
            Err(e @ CommandError::Refused(_)) => Err(e.to_string()),
            Err(e @ CommandError::Unanswered(_)) => {
                if self.session.commands_served() {
                    self.touched = true;
                }
                Err(e.to_string())
            }
        }
    }

    fn average(&mut self, what: &str) -> Result<Average, String> {
        let n = self.plan.samples;
        let bar = ProgressBar::new(n as u64);
        bar.set_style(
            ProgressStyle::with_template("  {msg:24} [{bar:40}] {pos}/{len} samples")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_message(what.to_owned());
        let avg = self.session.average(n, |k| bar.set_position(k as u64));
        bar.finish_and_clear();
        avg
    }
}

/// Whether anything serves commands on the prefix, when the steps need
/// commands: the mock's plate actions (`mock = true`) or `--load`. A
/// `daq-replay` publishes a record's ticks and configuration but serves no
/// commands; a daemon that has ended serves none either.
fn check_commands(
    session: &Session,
    plan: &Plan,
    load: bool,
    ipc: &IpcConfig,
) -> Result<(), String> {
    if session.commands_served() {
        return Ok(());
    }
    let nothing = format!(
        "nothing serves commands on prefix {} (a daq-replay, or no daqd running)",
        ipc.prefix_dir()
    );
    if plan.mock {
        return Err(format!(
            "{nothing}: the plan's mock = true lifts the rig and places the masses by command; nothing touched (a replayed record is read with mock = false)"
        ));
    }
    if load {
        return Err(format!(
            "{nothing}: --load needs the daemon to load the file; nothing touched (run without --load and load it later with daqctl load-calibration FILE)"
        ));
    }
    eprintln!("daq-calib: {nothing}: the steps need none, the cells are read as published");
    Ok(())
}

fn calibrate(args: &Args, ipc: &IpcConfig) -> Result<CalibrationFile, String> {
    let (plan, interactive) = match &args.plan {
        Some(path) => (Plan::load(path).map_err(|e| e.to_string())?, false),
        None => (
            Plan {
                samples: 500,
                mock: false,
                verify: true,
                weight_tolerance_pct: 1.0,
                max_noise_counts: 400.0,
                adc_bits: 16,
                placements: Plan::default_placements(),
            },
            true,
        ),
    };
    check_output(&args.output)?;
    if plan.mock {
        catch_interrupts();
    }
    let mut session = Session::connect(ipc)?;
    check_commands(&session, &plan, args.load, ipc)?;
    let daemon = session
        .daemon_config(Duration::from_secs(3))
        .cloned()
        .unwrap_or_else(|| {
            eprintln!(
                "daq-calib: no configuration from the daemon: using the default geometry and model"
            );
            Config::default()
        });
    let geometry = Geometry {
        x: daemon.calibration.x,
        y: daemon.calibration.y,
        g: daemon.model.g,
    };
    // The plan checked before anything is touched or measured.
    let prediction = Prediction {
        geometry,
        gain: daemon.calibration.gain,
        offset: daemon.calibration.offset,
        adc_bits: plan.adc_bits,
    };
    let planned_kg_m: Vec<Placement> = plan
        .placements
        .iter()
        .map(|p| Placement {
            mass_kg: p.mass_g * 1e-3,
            x: p.x_mm * 1e-3,
            y: p.y_mm * 1e-3,
            mean_raw: [0.0; 4],
            std_raw: [0.0; 4],
            samples: 0,
        })
        .collect();
    check_plan(&prediction, &planned_kg_m).map_err(|e| format!("plan refused: {e}"))?;
    let mut run = Run {
        session,
        plan,
        interactive,
        touched: false,
        was_driving: false,
        disarmed: false,
        armed: false,
    };
    let result = steps(&mut run, args, &daemon, geometry);
    if result.is_err() {
        run.undo();
    }
    result
}

/// The four steps; on a refusal or an interrupt [`Run::undo`] puts the
/// plate back as it was.
fn steps(
    run: &mut Run,
    args: &Args,
    daemon: &Config,
    geometry: Geometry,
) -> Result<CalibrationFile, String> {
    // A replayed record's state is the recorded daemon's: nothing can
    // disarm it, and a refusal says so.
    let served = run.session.commands_served();
    let (tare, was_driving) = tare_step(run, served)?;
    let placements = placement_steps(run, served)?;
    // (3) Solve.
    let solution = solve(&geometry, &tare, &placements).map_err(|e| e.to_string())?;
    report_solution(&solution, &placements);
    let mount = verify_step(run, args, daemon, &geometry, &solution, was_driving)?;
    Ok(calibration_file(
        &geometry,
        &solution,
        &tare,
        &placements,
        mount,
    ))
}

/// [`check_not_driven`], saying when nothing serves commands (a replayed
/// record shows the recorded rig driven).
fn not_driven(served: bool, tick: &daq_ipc::TickState, what: &str) -> Result<(), String> {
    check_not_driven(tick, what).map_err(|e| {
        if served {
            e
        } else {
            format!(
                "{e} (nothing serves commands on this prefix: a replayed record shows the recorded rig driven here)"
            )
        }
    })
}

/// Step 1: the tare, the motor not driven; with whether the daemon was
/// driving the motor at the start.
fn tare_step(run: &mut Run, served: bool) -> Result<(Tare, bool), String> {
    // (1) Tare, the motor not driven.
    let start = run.session.latest()?;
    let was_driving = drives(&start);
    run.was_driving = was_driving;
    if was_driving && run.plan.mock {
        run.mock(Command::new(command_kind::DISARM, 0.0, 0.0, 0.0))?;
        run.disarmed = true;
        run.session.wait_for_state(0, Duration::from_secs(3))?;
        eprintln!(
            "daq-calib: the daemon was driving the motor ({}): disarmed it before lifting the rig (the mock)",
            state_name(start.state)
        );
    }
    run.mock(Command::new(command_kind::CLEAR_MASSES, 0.0, 0.0, 0.0))?;
    run.mock(Command::new(command_kind::RIG_ON_PLATE, 0.0, 0.0, 0.0))?;
    run.prompt(
        "step 1, the tare",
        "step 1, tare: disarm (daqctl disarm), take the rig and every mass off the plate",
    )?;
    // The operator has answered: the rig may be off the plate.
    run.touched = true;
    not_driven(served, &run.session.latest()?, "tare")?;
    let tare_avg = run.average("tare (plate empty)")?;
    not_driven(served, &tare_avg.last, "tare")?;
    tare_avg.check("tare", run.plan.adc_bits, run.plan.max_noise_counts)?;
    eprintln!(
        "daq-calib: tare: mean {:?} counts, spread {:.1?} counts",
        tare_avg.mean.map(|m| m.round()),
        tare_avg.std
    );
    Ok((
        Tare {
            mean: tare_avg.mean,
            std: tare_avg.std,
            samples: tare_avg.samples,
        },
        was_driving,
    ))
}

/// Step 2: the plan's placements, each averaged.
fn placement_steps(run: &mut Run, served: bool) -> Result<Vec<Placement>, String> {
    // (2) Placements.
    let planned: Vec<PlannedPlacement> = run.plan.placements.clone();
    let mut placements = Vec::new();
    for (k, p) in planned.iter().enumerate() {
        run.mock(Command::new(
            command_kind::PLACE_MASS,
            p.mass_g * 1e-3,
            p.x_mm * 1e-3,
            p.y_mm * 1e-3,
        ))?;
        run.prompt(
            &format!("step 2, placement {} of {}", k + 1, planned.len()),
            &format!(
                "step 2, placement {} of {}: place {} g at x = {:+} mm, y = {:+} mm",
                k + 1,
                planned.len(),
                p.mass_g,
                p.x_mm,
                p.y_mm
            ),
        )?;
        let what = format!("{} g at ({:+}, {:+}) mm", p.mass_g, p.x_mm, p.y_mm);
        let step = format!("placement {} ({what})", k + 1);
        not_driven(served, &run.session.latest()?, &step)?;
        let avg = run.average(&what)?;
        not_driven(served, &avg.last, &step)?;
        avg.check(&step, run.plan.adc_bits, run.plan.max_noise_counts)?;
        placements.push(Placement {
            mass_kg: p.mass_g * 1e-3,
            x: p.x_mm * 1e-3,
            y: p.y_mm * 1e-3,
            mean_raw: avg.mean,
            std_raw: avg.std,
            samples: avg.samples,
        });
        run.mock(Command::new(command_kind::CLEAR_MASSES, 0.0, 0.0, 0.0))?;
        if run.interactive {
            run.prompt(
                &format!("taking placement {}'s mass off", k + 1),
                "take the mass off",
            )?;
        }
    }
    Ok(placements)
}

/// Step 3's figures: the gains and the residuals per placement.
fn report_solution(solution: &Solution, placements: &[Placement]) {
    eprintln!("daq-calib: gains (N per count):");
    for i in 0..4 {
        eprintln!(
            "  cell {i}: {:.6e} +- {:.1e} ({:.3} % of nominal {:.1e}), offset {:.1} counts",
            solution.gain[i],
            solution.gain_std[i],
            100.0 * solution.gain[i] / drivers_nominal(),
            drivers_nominal(),
            solution.offset[i]
        );
    }
    eprintln!("daq-calib: residuals per placement:");
    for (p, r) in placements.iter().zip(&solution.residuals) {
        eprintln!(
            "  {:6.1} g at ({:+6.1}, {:+6.1}) mm: force {:+.4} N, centre of pressure off by {:.2} mm",
            p.mass_kg * 1e3,
            p.x * 1e3,
            p.y * 1e3,
            r.force_n,
            r.cop_error_mm
        );
    }
}

/// On the mock, before the verification: a latched fault cleared, the
/// body stood up and, once at rest, armed.
fn stand_up_and_arm(run: &mut Run, daemon: &Config) -> Result<(), String> {
    // A fault the simulated rig latched (a loaded host's stall
    // trips the timing check) is cleared and said; one during the
    // verification refuses it below.
    let now = run.session.latest()?;
    if now.faults != 0 {
        run.mock(Command::new(command_kind::CLEAR_FAULT, 0.0, 0.0, 0.0))?;
        eprintln!(
            "daq-calib: cleared the simulated rig's latched fault ({}) before the verification (the mock)",
            fault_names(now.faults)
        );
    }
    run.mock(Command::new(command_kind::STAND_UP, 0.0, 0.0, 0.0))?;
    // The body jumps from lying to upright: the estimator's
    // filtered rate spikes, and an arm before it settles latches
    // the rate limit. Arm once the published state shows it at
    // rest upright for 100 ms of the ticks' own clock.
    let rest = calib::session::Rest::new(
        daemon.supervisor.arm_window_deg.to_radians(),
        REST_QD,
        100_000_000,
    );
    run.session
        .wait_at_rest(rest, Duration::from_secs(3))
        .map_err(|e| {
            format!("verification refused after the stand-up: {e}; not armed (the mock)")
        })?;
    run.mock(Command::new(command_kind::ARM, 0.0, 0.0, 0.0))?;
    run.armed = true;
    eprintln!(
        "daq-calib: stood the simulated body up and armed it to balance for the verification"
    );
    Ok(())
}

/// Step 4: the rig on the plate, its weight checked and its mount point
/// measured (or, without the verification, the rig put back).
fn verify_step(
    run: &mut Run,
    args: &Args,
    daemon: &Config,
    geometry: &Geometry,
    solution: &Solution,
    was_driving: bool,
) -> Result<MountRecord, String> {
    // (4) Verify with the rig on the plate.
    let mut mount = MountRecord::default();
    if run.plan.verify {
        run.mock(Command::new(command_kind::RIG_ON_PLATE, 1.0, 0.0, 0.0))?;
        if run.plan.mock {
            stand_up_and_arm(run, daemon)?;
        }
        run.prompt(
            "step 4, the verification",
            "step 4, verify: put the rig on the plate, stand it upright and arm it so that it balances (daqctl arm)",
        )?;
        let window = daemon.supervisor.arm_window_deg;
        // An armed rig ramps its output in before it balances: up to 5 s.
        let now = match run.session.wait_for_state(2, Duration::from_secs(5)) {
            Ok(tick) => tick,
            Err(_) => run.session.latest()?,
        };
        check_verifiable(&now, window)?;
        let avg = run.average("rig on the plate")?;
        check_verifiable(&avg.last, window)?;
        // A balancing rig's readings move with it: rails and stuck cells
        // only.
        avg.check(
            "verification (rig on the plate)",
            run.plan.adc_bits,
            f64::INFINITY,
        )?;
        let on_plate = calib::solver::mount(
            geometry,
            solution,
            // A balancing rig's readings move together: the batches'
            // uncertainty of each mean, as a spread over the samples.
            &Readings {
                mean: avg.mean,
                std: avg.mean_std.map(|u| u * (avg.samples as f64).sqrt()),
                samples: avg.samples,
            },
        );
        let total = on_plate.force_n;
        let expected = (daemon.model.m1 + daemon.model.m2) * daemon.model.g;
        mount = MountRecord {
            x: on_plate.x,
            y: on_plate.y,
            x_std: on_plate.x_std,
            y_std: on_plate.y_std,
        };
        eprintln!(
            "daq-calib: rig weight {total:.4} +- {:.4} N, expected (m1+m2) g = {expected:.4} N ({:+.2} %, tolerance {} %); mount point ({:+.2} +- {:.2}, {:+.2} +- {:.2}) mm",
            on_plate.force_std_n,
            100.0 * (total - expected) / expected,
            run.plan.weight_tolerance_pct,
            mount.x * 1e3,
            mount.x_std * 1e3,
            mount.y * 1e3,
            mount.y_std * 1e3
        );
        if run.plan.mock && !was_driving {
            run.mock(Command::new(command_kind::DISARM, 0.0, 0.0, 0.0))?;
            run.armed = false;
            eprintln!("daq-calib: disarmed the daemon again, as it was at the start");
        }
        if let Err(e) = check_weight(total, expected, run.plan.weight_tolerance_pct) {
            if !args.accept_weight_error {
                return Err(format!(
                    "{e}: the gains may be wrong; nothing written or loaded (--accept-weight-error writes and loads it anyway)"
                ));
            }
            eprintln!("daq-calib: WARNING: {e}: written anyway (--accept-weight-error)");
        }
    } else if run.plan.mock {
        run.mock(Command::new(command_kind::RIG_ON_PLATE, 1.0, 0.0, 0.0))?;
        eprintln!(
            "daq-calib: put the rig back on the plate, {} (no verification)",
            if was_driving {
                "disarmed: stand it up and arm it to balance"
            } else {
                "disarmed as it was"
            }
        );
    } else {
        run.prompt(
            "putting the rig back on the plate",
            "put the rig back on the plate",
        )?;
    }
    Ok(mount)
}

/// The calibration file of the steps' results.
fn calibration_file(
    geometry: &Geometry,
    solution: &Solution,
    tare: &Tare,
    placements: &[Placement],
    mount: MountRecord,
) -> CalibrationFile {
    CalibrationFile {
        version: 1,
        date: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
        cells: CellsRecord {
            x: geometry.x,
            y: geometry.y,
            gain: solution.gain,
            gain_std: solution.gain_std,
            offset: solution.offset,
            offset_std: solution.offset_std,
        },
        mount,
        tare: Some(TareRecord {
            samples: tare.samples,
            std: tare.std,
        }),
        placements: placements
            .iter()
            .zip(&solution.residuals)
            .map(|(p, r)| PlacementRecord {
                mass_kg: p.mass_kg,
                x: p.x,
                y: p.y,
                force_residual_n: r.force_n,
                cop_error_mm: r.cop_error_mm,
            })
            .collect(),
    }
}

extern "C" fn on_interrupt(_: libc::c_int) {
    INTERRUPTED.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// On the mock, SIGINT and SIGTERM end the step in progress with a
/// refusal, which undoes what the tool did (the masses cleared, the rig
/// back on the plate). On the real rig they end the tool as before: the
/// operator's hands are on the plate.
fn catch_interrupts() {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction with a handler that only stores to an
        // atomic, which is async-signal-safe.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_interrupt as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, std::ptr::null_mut());
        }
    }
}

fn drivers_nominal() -> f64 {
    daq_core::calibration::CellCalibration::default().gain[0]
}

fn run(args: Args) -> Result<(), String> {
    let mut ipc = match &args.config {
        Some(path) => Config::load(path).map_err(|e| e.to_string())?.ipc,
        None => IpcConfig::default(),
    };
    args.ipc.apply(&mut ipc)?;
    let file = calibrate(&args, &ipc)?;
    std::fs::write(&args.output, file.to_toml())
        .map_err(|e| format!("{}: cannot write: {e}", args.output.display()))?;
    eprintln!("daq-calib: wrote {}", args.output.display());
    if args.load {
        let path = std::fs::canonicalize(&args.output).unwrap_or_else(|_| args.output.clone());
        let session = Session::connect(&ipc)?;
        let reply = session
            .command(
                Command::with_text(command_kind::LOAD_CALIBRATION, &path.display().to_string())
                    .map_err(|e| format!("{}: {e}", path.display()))?,
            )
            .map_err(|e| format!("the daemon refused the calibration: {e}"))?;
        eprintln!("daq-calib: daemon: {reply}");
    }
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    daq::cli::end_quietly_on_a_closed_pipe();
    if let Err(e) = args.ipc.check() {
        eprintln!("daq-calib: {e}");
        return ExitCode::from(2);
    }
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("daq-calib: {e}");
            ExitCode::from(1)
        }
    }
}
