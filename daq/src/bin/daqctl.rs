//! `daqctl`: sends one command to a running `daqd` and prints its answer,
//! or shows the daemon's latest state, or follows its services live as the
//! ROS 2 command line does its topics (`echo`, `hz`, `events`, `watch`).
//!
//! Exit code: 0 accepted, 1 refused, 2 bad usage or no daemon.

#[path = "daqctl/follow.rs"]
mod follow;
#[path = "daqctl/hz.rs"]
mod hz;
#[path = "daqctl/watch.rs"]
mod watch;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use daq::Config;
use daq_core::supervisor::TripCause;
use daq_core::supervisor::{State, fault};
use daq_ipc::TripCauseInHealth;
use daq_ipc::{self as ipc, Command, command_kind};

/// Send a command to the running daqd.
#[derive(Debug, Parser)]
#[command(version, about = "Sends one command to the running daqd and prints its answer, or shows its latest state and health (daqctl status), or follows it live (echo, hz, events, watch)", long_about = None, allow_negative_numbers = true)]
struct Args {
    /// The daemon's configuration file (for its `[ipc]` settings).
    #[arg(long, short)]
    config: Option<PathBuf>,
    #[command(flatten)]
    ipc: daq::cli::IpcFlags,
    /// How long to wait for the answer, s.
    #[arg(long, default_value_t = 2.0)]
    timeout: f64,
    #[command(subcommand)]
    what: What,
}

#[derive(Debug, Subcommand)]
enum What {
    /// Arm: the output drives the motor (the body must be near upright).
    Arm,
    /// Disarm: the output off. Goes through the daemon's stop socket, which no other client can
    /// hold (the command service admits only [ipc] max_clients).
    Disarm,
    /// Clear a latched fault (the daemon goes to disabled; arm again to drive).
    ClearFault,
    /// Make the current encoder position zero (only while disabled).
    ZeroEncoder,
    /// Choose the controller.
    Controller {
        /// joint or operational.
        #[arg(value_parser = ["joint", "operational"])]
        mode: String,
    },
    /// Disturbance compensation on or off.
    Compensation {
        /// on or off.
        #[arg(value_parser = ["on", "off"])]
        on: String,
    },
    /// Set a controller's gains (within the daemon's [control.bounds]).
    Gains {
        /// joint or operational.
        #[arg(value_parser = ["joint", "operational"])]
        mode: String,
        /// kp (joint: N m/rad; operational: 1/s^2).
        kp: f64,
        /// kv (joint: N m s/rad; operational: 1/s).
        kv: f64,
    },
    /// Mock only: start a scenario of the paper (none, e1, e2, e3).
    Scenario {
        /// The scenario.
        name: String,
    },
    /// Load a calibration file (written by daq-calib); a bad one is refused and the old one kept.
    LoadCalibration {
        /// The file (its absolute path is sent).
        file: std::path::PathBuf,
    },
    /// Mock only: put a test mass on the plate.
    #[command(allow_negative_numbers = true)]
    PlaceMass {
        /// Mass, kg.
        kg: f64,
        /// Position on the plate, m.
        x: f64,
        /// Position on the plate, m.
        y: f64,
    },
    /// Mock only: take every test mass off the plate.
    ClearMasses,
    /// Mock only: the rig off the plate (for a tare) or back on.
    RigOnPlate {
        /// on or off.
        #[arg(value_parser = ["on", "off"])]
        on: String,
    },
    /// Mock only, output off: stand the simulated body up after a fall.
    StandUp,
    /// The identification excitation ([excitation]): start it on the balancing rig, or stop it.
    Excite {
        /// start or stop.
        #[arg(value_parser = ["start", "stop"])]
        action: String,
    },
    /// Print the daemon's latest tick state and health.
    Status,
    /// Print a service's messages as JSON lines (the MCAP recorder's encoding).
    Echo {
        /// The service.
        #[arg(value_enum)]
        service: follow::Topic,
        /// Stop after this many messages.
        #[arg(long, value_name = "N")]
        count: Option<u64>,
        /// Stop after this many seconds.
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
    },
    /// Measure a service's rate and gaps, once a second (like ros2 topic hz).
    Hz {
        /// The service.
        #[arg(value_enum)]
        service: follow::Topic,
        /// Intervals the rate is taken over (the latest ones).
        #[arg(long, default_value_t = 1000, value_name = "N")]
        window: usize,
        /// Stop after this many seconds.
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
    },
    /// Follow the state changes, faults, commands and the stop, in words (first the ones the service keeps, oldest first).
    Events {
        /// Stop after this many events.
        #[arg(long, value_name = "N")]
        count: Option<u64>,
        /// Stop after this many seconds.
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
    },
    /// Show chosen fields of the tick state live, one line each (e.g. `watch q qd v_applied state`).
    Watch {
        /// The fields, as the state's JSON names them (q, qd, pxc, pxm, faults, ...).
        #[arg(required = true, value_name = "FIELD")]
        fields: Vec<String>,
        /// Refreshes a second.
        #[arg(long, default_value_t = 10.0, value_name = "HZ")]
        rate: f64,
        /// Stop after this many seconds.
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
    },
}

/// A `--duration` in seconds: above 0, at most a year.
fn duration(seconds: Option<f64>) -> Result<Option<Duration>, String> {
    seconds
        .map(|s| daq::cli::seconds("--duration", s))
        .transpose()
}

/// Runs `echo`, `hz`, `events` or `watch`; `None` for the other commands.
fn live(config: &Config, what: &What) -> Option<Result<(), String>> {
    let run = || -> Result<(), String> {
        match what {
            What::Echo {
                service,
                count,
                duration: s,
            } => follow::echo(
                &follow::Follow::open(config, *service, duration(*s)?)?,
                *count,
            ),
            What::Hz {
                service,
                window,
                duration: s,
            } => {
                if *window == 0 {
                    return Err("--window: expected at least 1 interval, got 0".into());
                }
                hz::hz(
                    &follow::Follow::open(config, *service, duration(*s)?)?,
                    *window,
                );
            }
            What::Events { count, duration: s } => follow::events(
                &follow::Follow::open(config, follow::Topic::Events, duration(*s)?)?,
                *count,
            ),
            What::Watch {
                fields,
                rate,
                duration: s,
            } => {
                watch::check_fields(fields)?;
                daq::cli::number_in(
                    "--rate",
                    *rate,
                    0.01..=1000.0,
                    "refreshes a second from 0.01 to 1000",
                )?;
                let follow = follow::Follow::open(config, follow::Topic::State, duration(*s)?)?;
                watch::watch(&follow, fields, *rate);
            }
            _ => unreachable!("only the live commands come here"),
        }
        Ok(())
    };
    matches!(
        what,
        What::Echo { .. } | What::Hz { .. } | What::Events { .. } | What::Watch { .. }
    )
    .then(run)
}

/// The command for `what` (`Ok(None)` for status, which sends none); a
/// text argument too long for the command's field is refused.
fn command(what: &What) -> Result<Option<Command>, String> {
    let mode = |m: &str| if m == "operational" { 1.0 } else { 0.0 };
    Ok(Some(match what {
        What::Arm => Command::new(command_kind::ARM, 0.0, 0.0, 0.0),
        What::Disarm => Command::new(command_kind::DISARM, 0.0, 0.0, 0.0),
        What::ClearFault => Command::new(command_kind::CLEAR_FAULT, 0.0, 0.0, 0.0),
        What::ZeroEncoder => Command::new(command_kind::ZERO_ENCODER, 0.0, 0.0, 0.0),
        What::Controller { mode: m } => {
            Command::new(command_kind::SET_CONTROLLER, mode(m), 0.0, 0.0)
        }
        What::Compensation { on } => Command::new(
            command_kind::SET_COMPENSATION,
            if on == "on" { 1.0 } else { 0.0 },
            0.0,
            0.0,
        ),
        What::Gains { mode: m, kp, kv } => Command::new(command_kind::SET_GAINS, mode(m), *kp, *kv),
        What::Scenario { name } => Command::with_text(command_kind::START_SCENARIO, name)
            .map_err(|e| format!("scenario name: {e}"))?,
        What::LoadCalibration { file } => {
            // Absolute (the daemon has its own working folder), with its
            // symbolic links kept: a short link to a long path must stay
            // short.
            let absolute =
                std::path::absolute(file).map_err(|e| format!("{}: {e}", file.display()))?;
            let path = absolute.to_str().ok_or_else(|| {
                format!(
                    "{}: the path is not UTF-8, and a command carries UTF-8 text (rename the file, or give a symbolic link with a UTF-8 name)",
                    absolute.display()
                )
            })?;
            Command::with_text(command_kind::LOAD_CALIBRATION, path)
                .map_err(|e| format!("{path}: {e}"))?
        }
        What::PlaceMass { kg, x, y } => Command::new(command_kind::PLACE_MASS, *kg, *x, *y),
        What::ClearMasses => Command::new(command_kind::CLEAR_MASSES, 0.0, 0.0, 0.0),
        What::RigOnPlate { on } => Command::new(
            command_kind::RIG_ON_PLATE,
            if on == "on" { 1.0 } else { 0.0 },
            0.0,
            0.0,
        ),
        What::StandUp => Command::new(command_kind::STAND_UP, 0.0, 0.0, 0.0),
        What::Excite { action } => Command::new(
            command_kind::EXCITE,
            if action == "start" { 1.0 } else { 0.0 },
            0.0,
            0.0,
        ),
        What::Status
        | What::Echo { .. }
        | What::Hz { .. }
        | What::Events { .. }
        | What::Watch { .. } => return Ok(None),
    }))
}

/// How long daqctl waits for the daemon before it says it is waiting.
const WAIT_NOTICE_AFTER: Duration = Duration::from_millis(500);

/// Says on standard error that daqctl waits for the daemon
/// ([`daq::cli::waiting_on`]) once [`WAIT_NOTICE_AFTER`] has passed without
/// an answer; dropping what it returns (the answer came) says nothing.
fn say_if_waiting(config: &Config) -> std::sync::mpsc::Sender<()> {
    let line = daq::cli::waiting_on("daqctl", &config.ipc);
    let (answered, wait) = std::sync::mpsc::channel::<()>();
    std::thread::spawn(move || {
        if wait.recv_timeout(WAIT_NOTICE_AFTER) == Err(std::sync::mpsc::RecvTimeoutError::Timeout) {
            eprintln!("{line}");
        }
    });
    answered
}

/// Disarms through the stop socket. Exit 0 when the loop applied it.
fn disarm(config: &Config, timeout: Duration) -> ExitCode {
    match ipc::stop::disarm(&config.ipc, timeout) {
        Ok(ipc::stop::StopAnswer::Accepted { state, faults }) => {
            println!(
                "accepted: disarmed: output off (state {state}, faults: {})",
                fault::describe(faults)
            );
            ExitCode::SUCCESS
        }
        Ok(ipc::stop::StopAnswer::Refused(reason)) => {
            println!("refused: {reason}");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("daqctl: {e}");
            ExitCode::from(2)
        }
    }
}

/// How long without a tick the stop socket's status counts as a stall, ms.
const STALLED_AFTER_MS: u64 = 100;

/// What the stop socket says of the loop when a service does not answer:
/// `Err` names a loop that has not started or stalls; `Ok` is a loop that
/// ticked `ms` ago (its state and faults), `None` no answer there.
fn loop_by_stop_socket(
    config: &Config,
    timeout: Duration,
) -> Option<Result<(String, String, u64), String>> {
    let s = ipc::stop::status(&config.ipc, timeout).ok()?;
    let faults = fault::describe(s.faults);
    Some(match s.silent_ms {
        None => Err(format!(
            "daqd answers on its stop socket, but its loop has not started yet (state {}, faults: {faults})",
            s.state
        )),
        Some(ms) if ms >= STALLED_AFTER_MS => Err(format!(
            "the loop stalls: daqd answers on its stop socket, but its loop has not ticked for {:.1} s (state {}, faults: {faults}; a disarm reaches its stop socket, but is applied only when the loop ticks again; a board's watchdog opens its bridge meanwhile)",
            ms as f64 * 1e-3,
            s.state
        )),
        Some(ms) => Ok((s.state, faults, ms)),
    })
}

/// The status the stop socket gives when the state service does not: its
/// subscriber slots all held (`why`), or no tick within the timeout. A
/// loop that stalls or has not started says so; no answer at all is `why`.
fn status_from_stop_socket(config: &Config, timeout: Duration, why: String) -> Result<(), String> {
    match loop_by_stop_socket(config, timeout) {
        None => Err(why),
        Some(Err(silent)) => Err(silent),
        Some(Ok((state, faults, ms))) => {
            println!(
                "state {state} faults {faults} (from the stop socket, the loop ticked {ms} ms ago: {why})"
            );
            Ok(())
        }
    }
}

fn status(config: &Config, timeout: Duration) -> Result<(), String> {
    let node = ipc::node(&config.ipc, "daqctl").map_err(|e| e.to_string())?;
    let state = match ipc::open_state_subscriber(&node, &config.ipc, 1) {
        Ok(state) => state,
        Err(e) => return status_from_stop_socket(config, timeout, e.to_string()),
    };
    let health = ipc::open_health_subscriber(&node, &config.ipc).map_err(|e| e.to_string())?;
    let waiting = say_if_waiting(config);
    let deadline = std::time::Instant::now() + timeout;
    let mut last = None;
    while last.is_none() {
        while let Ok(Some(sample)) = state.receive() {
            last = Some(*sample.payload());
        }
        if std::time::Instant::now() > deadline {
            drop(waiting);
            let why = format!(
                "no tick state on {} within {:.1} s: is daqd running?",
                ipc::service_name(&config.ipc, "state"),
                timeout.as_secs_f64()
            );
            return status_from_stop_socket(config, timeout, why);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(waiting);
    let t = last.unwrap_or_default();
    println!(
        "seq {} state {} faults {} q {:+.3} deg qd {:+.3} rad/s v {:+.3} V pxc {:+.2} mm pxm {:+.2} mm pym {:+.2} mm force {:.2} N calibration {:016x}{}",
        t.seq,
        State::from_code(t.state).map_or("?", State::as_str),
        fault::describe(t.faults),
        t.q.to_degrees(),
        t.qd,
        t.v_applied,
        t.pxc * 1e3,
        t.pxm * 1e3,
        t.pym * 1e3,
        t.cell_force.iter().sum::<f64>(),
        t.calibration_hash,
        if t.flags & ipc::flags::RECORDER_FAILED != 0 {
            " RECORDING FAILED"
        } else {
            ""
        }
    );
    // Health comes once a second (a new subscriber gets the latest within
    // a tenth of one): wait for it as long as for the state.
    let health_deadline = std::time::Instant::now() + timeout.max(Duration::from_millis(2500));
    // With a fault latched, a report from before the trip does not say
    // why: wait for one that does (the next comes within a second).
    let mut report: Option<ipc::Health> = None;
    loop {
        while let Ok(Some(h)) = health.receive() {
            report = Some(*h.payload());
        }
        let explained = report.is_some_and(|h| t.faults == 0 || h.trip_bits != 0);
        if explained || std::time::Instant::now() > health_deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    match report {
        Some(h) => {
            println!(
                "ticks {} overruns {} wake us p50 {:.0} p99 {:.0} p99.9 {:.0} max {:.0}",
                h.ticks, h.overruns, h.wake_us[0], h.wake_us[1], h.wake_us[2], h.wake_us[3]
            );
            if let Some(link) = h.link_text() {
                println!("{link}");
            }
            if t.faults != 0 {
                // The limits are the daemon's own, from its announced
                // configuration (this command's file when there is none).
                let announced = announced_config(&node, config);
                if announced.is_none() {
                    println!(
                        "(the daemon announced no configuration on {}: the limits below are this command's own, which may not be the daemon's)",
                        ipc::service_name(&config.ipc, "config")
                    );
                }
                let daemon = announced.unwrap_or_else(|| config.clone());
                let cause = TripCause::from_health(&h);
                if cause.bits != 0 {
                    println!(
                        "fault at seq {}: {}",
                        cause.tick_seq,
                        cause.explain(&daemon.supervisor)
                    );
                }
                let simulated = matches!(daemon.driver, daq::config::DriverConfig::Mock);
                println!("{}", TripCause::way_out(t.q, &daemon.supervisor, simulated));
            }
        }
        None => println!("no health report yet (the daemon sends one a second)"),
    }
    Ok(())
}

/// The daemon's configuration as it announced it; `None` if it does not
/// come within half a second.
fn announced_config(
    node: &iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
    config: &Config,
) -> Option<Config> {
    let subscriber = ipc::open_config_subscriber(node, &config.ipc).ok()?;
    daq::receive_config(&subscriber, Duration::from_millis(500))
}

/// The refusal's reason in full: a reply holds 96 bytes of it, and a
/// calibration file's reason (its path, the key, what was expected) is
/// often longer. When the daemon's is cut, the file is checked here the
/// same way, and its whole reason given if it fails alike (daqd logs it
/// in full too).
fn whole_reason(what: &What, reason: String) -> String {
    let What::LoadCalibration { file } = what else {
        return reason;
    };
    if !reason.ends_with(daq_ipc::CUT_MARK) {
        return reason;
    }
    let cut = &reason[..reason.len() - daq_ipc::CUT_MARK.len()];
    match std::path::absolute(file).map(|p| daq::calibration_file::CalibrationFile::load(&p)) {
        Ok(Err(e)) if e.to_string().starts_with(cut) => e.to_string(),
        _ => format!("{reason} (cut: the whole reason is in daqd's log)"),
    }
}

fn main() -> ExitCode {
    daq::cli::end_quietly_on_a_closed_pipe();
    let args = Args::parse();
    let mut config = match &args.config {
        Some(path) => match Config::load(path) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("daqctl: {e}");
                return ExitCode::from(2);
            }
        },
        None => Config::default(),
    };
    // The roots and prefixes daqd takes, and no other: one it refuses
    // names no daemon (the wait for its reply would say only "is daqd
    // running?").
    if let Err(e) = args.ipc.apply(&mut config.ipc) {
        eprintln!("daqctl: {e}");
        return ExitCode::from(2);
    }
    let timeout = match daq::cli::number_in(
        "--timeout",
        args.timeout,
        daq::cli::above_zero(3600.0),
        "seconds above 0 and at most 3600",
    ) {
        Ok(s) => Duration::from_secs_f64(s),
        Err(e) => {
            eprintln!("daqctl: {e}");
            return ExitCode::from(2);
        }
    };
    if matches!(args.what, What::Disarm) {
        return disarm(&config, timeout);
    }
    if let Some(result) = live(&config, &args.what) {
        return match result {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("daqctl: {e}");
                ExitCode::from(2)
            }
        };
    }
    let cmd = match command(&args.what) {
        Ok(cmd) => cmd,
        Err(e) => {
            eprintln!("daqctl: {e}");
            return ExitCode::from(2);
        }
    };
    let Some(cmd) = cmd else {
        return match status(&config, timeout) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("daqctl: {e}");
                ExitCode::from(2)
            }
        };
    };
    let waiting = say_if_waiting(&config);
    let reply = ipc::node(&config.ipc, "daqctl")
        .and_then(|node| ipc::command_client(&node, &config.ipc).map(|c| (node, c)))
        .map_err(|e| e.to_string())
        .and_then(|(_node, client)| ipc::request(&client, cmd, timeout));
    drop(waiting);
    match reply {
        Ok(r) => {
            let state = State::from_code(r.state).map_or("?", State::as_str);
            if r.accepted == 1 {
                println!("accepted: {} (state {state})", r.reason());
                ExitCode::SUCCESS
            } else {
                println!(
                    "refused: {} (state {state}, faults: {})",
                    whole_reason(&args.what, r.reason()),
                    fault::describe(r.faults)
                );
                ExitCode::from(1)
            }
        }
        Err(e) => {
            // A loop that stalls (or has not started) cannot answer: the
            // stop socket, served off the loop, says which.
            match loop_by_stop_socket(&config, Duration::from_millis(500)) {
                Some(Err(silent)) => eprintln!("daqctl: {e}: {silent}"),
                _ => eprintln!(
                    "daqctl: {e} (prefix {}, iceoryx2 root {})",
                    config.ipc.prefix_dir(),
                    daq_ipc::root::root_dir(&config.ipc).display()
                ),
            }
            ExitCode::from(2)
        }
    }
}
