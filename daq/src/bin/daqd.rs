//! `daqd`: the balance rig's data-acquisition and control daemon.
//!
//! Runs the 1 kHz control loop on a real-time thread against the configured
//! rig (the simulated rig by default), publishes every tick on iceoryx2, and
//! takes commands. `daqd --help` lists the options.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use daq::config::{DriverConfig, PacingConfig, SerialDriverConfig};
use daq::daemon::console::Console;
use daq::daemon::{RunOptions, run};
use daq::{Config, experiment};
use daq_core::calibration::CellCalibration;
use daq_core::control::ControllerMode;

/// The balance rig's data-acquisition and control daemon.
#[derive(Debug, Parser)]
#[command(version, about = "The balance rig's 1 kHz data-acquisition and control daemon: runs the control loop on a real-time thread against the simulated or the real rig, publishes every tick and takes commands", long_about = None, allow_negative_numbers = true)]
struct Args {
    /// Configuration file (TOML). Without it: the embedded default (mock rig, timer pacing,
    /// joint controller with the observer, the E2 load, armed at start).
    #[arg(long, short)]
    config: Option<PathBuf>,
    /// Loop pacing.
    #[arg(long, value_enum)]
    pacing: Option<PacingConfig>,
    /// Which rig: the simulated one (`mock`) or the DAQ board on a serial port (`serial`, which
    /// sets device pacing: the board's clock paces the loop).
    #[arg(long, value_parser = ["mock", "serial"])]
    driver: Option<String>,
    /// The DAQ board's serial port (`[driver] port`), e.g. /dev/serial/by-id/usb-... or the path
    /// daq-board-sim prints.
    #[arg(long, value_name = "PATH")]
    port: Option<PathBuf>,
    /// Stop by itself after this many seconds of ticks (seconds x rate_hz ticks: a skipped deadline is
    /// not a tick, so a run that stalled ends later than the wall clock by the stall).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// A scenario of the paper on the mock rig: none, e1, e2 or e3 (sets the disturbance, the controller and
    /// the compensation).
    #[arg(long, value_name = "NAME")]
    scenario: Option<String>,
    /// Controller.
    #[arg(long, value_parser = ["joint", "operational"])]
    controller: Option<String>,
    /// Run without the disturbance compensation.
    #[arg(long)]
    no_observer: bool,
    /// Pin the loop's thread to this CPU (`[loop] cpu`); one that is not online here is refused.
    #[arg(long, value_name = "N")]
    cpu: Option<usize>,
    /// Exit with an error if anything the loop asks for is refused: SCHED_FIFO, mlockall, the
    /// CPU latency QoS, and the pinning only when a CPU is set (--cpu, `[loop] cpu`; without one
    /// the loop runs unpinned and that is no refusal).
    #[arg(long)]
    require_rt: bool,
    /// Print the effective configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
    /// Validate the configuration and the environment, report what is and is not real-time capable
    /// (permissions, the kernel and CPU, and a measured latency probe), exit.
    #[arg(long)]
    check: bool,
    /// `--check`: run the latency probe this long on the loop's CPU: 0 (skip it), or 1 s to a
    /// day. An hour of it is what the lab chooses `timing_fault_ticks` and `watchdog_ms` from.
    #[arg(long, value_name = "SECONDS", default_value_t = 3.0)]
    probe_seconds: f64,
    /// Write the run's summary as JSON to this file at exit.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
    #[command(flatten)]
    ipc: daq::cli::IpcFlags,
    /// Do not print the once-a-second status line.
    #[arg(long, short)]
    quiet: bool,
    /// Record every sample to this MCAP file (on a non-real-time thread, as `daq-log` would).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Lockstep: wait before the first tick until N subscribers are on the state service.
    #[arg(long, value_name = "N", default_value_t = 0)]
    wait_for_subscribers: usize,
}

fn effective_config(args: &Args) -> Result<Config, String> {
    // The rig and the pacing the command line chooses win over the file's,
    // and the defaults follow that rig, as they would if the file said it:
    // with a file and without one alike (docs/configuration.md).
    let rig_flags = |config: &mut Config| rig_from_flags(args, config);
    let mut config = match &args.config {
        Some(path) => Config::load_with(path, rig_flags).map_err(|e| e.to_string())?,
        None => Config::embedded_default_with(rig_flags)?,
    };
    if let Some(name) = &args.scenario {
        config = experiment::scenario(&config, name).map_err(|e| format!("--scenario: {e}"))?;
    }
    if let Some(port) = &args.port {
        let DriverConfig::Serial(serial) = &mut config.driver else {
            return Err(
                "--port: the rig is the mock; add --driver serial (or [driver] kind = \"serial\")"
                    .to_owned(),
            );
        };
        serial.port = port.clone();
    }
    if let Some(controller) = &args.controller {
        config.control.mode = if controller == "operational" {
            ControllerMode::Operational
        } else {
            ControllerMode::Joint
        };
    }
    if args.no_observer {
        config.control.compensation = false;
    }
    if let Some(cpu) = args.cpu {
        config.loop_.cpu = Some(cpu);
    }
    if args.require_rt {
        config.loop_.require_rt = true;
    }
    args.ipc.apply(&mut config.ipc)?;
    // A year of ticks at most: beyond it the tick count is not exact.
    const DURATION_MAX_S: f64 = 366.0 * 86_400.0;
    if let Some(d) = args.duration {
        daq::cli::number_in(
            "--duration",
            d,
            daq::cli::above_zero(DURATION_MAX_S),
            &format!(
                "a number of seconds above 0 and at most {DURATION_MAX_S} (a year; without --duration it runs until stopped)"
            ),
        )?;
    }
    if args.wait_for_subscribers > config.ipc.max_subscribers {
        return Err(format!(
            "--wait-for-subscribers: {} can never come: [ipc] max_subscribers is {}",
            args.wait_for_subscribers, config.ipc.max_subscribers
        ));
    }
    config.validate().map_err(|e| match &args.config {
        Some(path) => format!("{}: {e}", path.display()),
        None => e.to_string(),
    })?;
    Ok(config)
}

/// `--driver` and `--pacing` over a configuration's text, before its
/// defaults follow the rig. `--driver serial` paces by the board's clock
/// (`--pacing` still wins). Without a file it is the demo against
/// daq-board-sim on an ordinary kernel: the supervisor's read and deadline
/// limits and the board's watchdog are the most a real rig may be set to
/// (50 ms), not the lab's 5 ms (docs/configuration.md, the one exception).
fn rig_from_flags(args: &Args, config: &mut Config) {
    match args.driver.as_deref() {
        Some("serial") => {
            if !matches!(config.driver, DriverConfig::Serial(_)) {
                config.driver = DriverConfig::Serial(SerialDriverConfig::default());
            }
            config.loop_.pacing = PacingConfig::Device;
            if args.config.is_none() {
                demo_board_limits(config);
            }
        }
        Some(_) => config.driver = DriverConfig::Mock,
        None => {}
    }
    if let Some(pacing) = args.pacing {
        config.loop_.pacing = pacing;
    }
}

/// The demo's limits against daq-board-sim: 50 ms of failed reads and of
/// missed deadlines, and a 50 ms board watchdog.
fn demo_board_limits(config: &mut Config) {
    let blind = daq_core::plant::BLIND_DRIVE_MAX_S;
    let ticks = daq_core::plant::ticks_within(blind, config.loop_.rate_hz);
    config.supervisor.timing_fault_ticks = ticks;
    config.supervisor.sensor_fail_ticks = ticks;
    if let DriverConfig::Serial(serial) = &mut config.driver {
        serial.watchdog_ms = (blind * 1e3) as u16;
    }
}

/// The calibration the start takes, by the function the daemon's start
/// runs ([`Config::load_calibration`]); a refusal names the configuration
/// file, the key and the calibration file.
fn start_calibration(args: &Args, config: &Config) -> Result<(CellCalibration, u64), String> {
    config.load_calibration().map_err(|e| match &args.config {
        Some(path) => format!("{}: calibration_file: {e}", path.display()),
        None => format!("calibration_file: {e}"),
    })
}

/// The longest latency probe `--probe-seconds` takes: a day.
const PROBE_SECONDS_MAX: f64 = 86_400.0;

/// The shortest: a second (a thousand ticks at 1 kHz); less is too few
/// ticks to judge the machine or recommend a limit from.
const PROBE_SECONDS_MIN: f64 = 1.0;

/// `--probe-seconds`: 0 (no probe) or [`PROBE_SECONDS_MIN`] to
/// [`PROBE_SECONDS_MAX`].
fn check_probe_seconds(seconds: f64) -> Result<(), String> {
    if seconds == 0.0 || (PROBE_SECONDS_MIN..=PROBE_SECONDS_MAX).contains(&seconds) {
        return Ok(());
    }
    // `{:?}`: 1e-300 as 1e-300, not its 300 digits.
    Err(format!(
        "--probe-seconds: expected 0 (no probe) or {PROBE_SECONDS_MIN} to {PROBE_SECONDS_MAX} s (a second at least: fewer ticks say nothing of the machine; a day at most), got {seconds:?}"
    ))
}

/// The loop's CPU must be online here (the configuration may have been
/// written for, or checked on, another machine: this is the start's check,
/// and `--check`'s, not [`Config::validate`]'s).
fn check_loop_cpu(args: &Args, config: &Config) -> Result<(), String> {
    let Some(cpu) = config.loop_.cpu else {
        return Ok(());
    };
    rt_loop::cpu_online(cpu).map_err(|e| match (&args.config, args.cpu) {
        (Some(path), None) => format!("{}: loop.cpu: {e}", path.display()),
        _ => format!("loop.cpu: {e}"),
    })
}

/// What the machine can do for the loop: its kernel and CPU, then the
/// latency probe and the limits it recommends.
fn check_capability(config: &Config, probe_seconds: f64) {
    println!("{}", rt_loop::Machine::inspect(config.loop_.cpu));
    if probe_seconds == 0.0 {
        println!("latency probe: skipped (--probe-seconds 0)");
        return;
    }
    let mut executor = daq::daemon::executor_config(config);
    // The probe is the loop's timing, whatever the pacing: a deadline each
    // tick, at the priority the loop would get (lockstep asks for none).
    if executor.rt.fifo_priority.is_none() && config.loop_.priority > 0 {
        executor.rt.fifo_priority = Some(config.loop_.priority);
    }
    if executor.rt.cpu_dma_latency_us.is_none() {
        executor.rt.cpu_dma_latency_us = config.loop_.cpu_dma_latency();
    }
    println!(
        "latency probe: {probe_seconds} s of empty ticks at {} Hz, {}, {}, CPU latency QoS {} (as the loop runs)",
        config.loop_.rate_hz,
        config
            .loop_
            .cpu
            .map_or("not pinned".to_owned(), |cpu| format!("on CPU {cpu}")),
        executor
            .rt
            .fifo_priority
            .map_or("SCHED_OTHER".to_owned(), |p| format!(
                "SCHED_FIFO {p} if granted"
            )),
        executor
            .rt
            .cpu_dma_latency_us
            .map_or("not asked for".to_owned(), |us| format!(
                "{us} us if granted"
            )),
    );
    match rt_loop::measure_latency(&executor, probe_seconds) {
        Ok(probe) => {
            if !probe.rt.fully_granted() {
                println!("  measured degraded: {}", probe.rt.refusals().join("; "));
            }
            println!("  {probe}");
            let advice = daq::daemon::advice::Advice::from_probe(&probe, config);
            for line in advice.to_string().lines() {
                println!("  {line}");
            }
        }
        Err(e) => println!("latency probe: could not run: {e}"),
    }
}

/// Whether this user could create the iceoryx2 root `root` (which does not
/// exist): its nearest existing ancestor must be a folder this user may
/// write. That ancestor, or why not.
fn root_creatable(root: &std::path::Path) -> Result<PathBuf, String> {
    use std::os::unix::fs::MetadataExt;
    let mut parent = root;
    let meta = loop {
        parent = match parent.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => std::path::Path::new("."),
        };
        match std::fs::metadata(parent) {
            Ok(meta) => break meta,
            Err(e)
                if e.kind() == std::io::ErrorKind::NotFound
                    && parent != std::path::Path::new(".") => {}
            Err(e) => return Err(format!("cannot read {}: {e}", parent.display())),
        }
    };
    if !meta.is_dir() {
        return Err(format!(
            "cannot be created: {} is not a folder",
            parent.display()
        ));
    }
    let c_parent = std::ffi::CString::new(parent.as_os_str().as_encoded_bytes())
        .map_err(|_| format!("{} holds a NUL byte", parent.display()))?;
    // SAFETY: access(2) on a NUL-terminated path.
    if unsafe { libc::access(c_parent.as_ptr(), libc::W_OK | libc::X_OK) } != 0 {
        return Err(format!(
            "does not exist and cannot be created by this user: {} (owner uid {}, mode {:o}) is not writable by it ([ipc] root)",
            parent.display(),
            meta.uid(),
            meta.mode() & 0o7777
        ));
    }
    Ok(parent.to_path_buf())
}

fn check(config: &Config, (_, hash): &(CellCalibration, u64), probe_seconds: f64) -> ExitCode {
    println!("configuration: valid");
    match &config.calibration_file {
        Some(path) => println!("calibration: {} (valid, hash {hash:016x})", path.display()),
        None => println!("calibration: [calibration] of the configuration"),
    }
    println!(
        "shared memory: {:.1} MB for the IPC services{}",
        config.ipc.shared_memory_bytes() as f64 / 1e6,
        if config.loop_.lock_memory {
            ", locked in RAM with the loop (mlockall)"
        } else {
            ""
        }
    );
    let executor = daq::daemon::executor_config(config);
    let report = rt_loop::probe(&executor.rt);
    println!("{report}");
    let rt_ok = report.fully_granted();
    // The start's own check of the root, before anything is created in it.
    if let Err(e) = daq_ipc::root::trust(&config.ipc) {
        println!("iceoryx2: {e}");
        return ExitCode::from(1);
    }
    // Another daemon on this prefix (or on one that shares its stop
    // socket's path) answers on the stop socket: the start would be
    // refused.
    let socket = daq_ipc::stop::socket_path(&config.ipc);
    if std::os::unix::net::UnixStream::connect(&socket).is_ok() {
        println!(
            "iceoryx2: another daqd serves {} ([ipc] prefix {}): the start would be refused; stop it, or choose another prefix",
            socket.display(),
            config.ipc.prefix
        );
        return ExitCode::from(1);
    }
    // A root that is not there yet is the start's to create, as the
    // daemon's user (under systemd in its RuntimeDirectory): made by a
    // check run as root it would be root's, and the daemon would refuse it.
    let root = daq_ipc::root::root_dir(&config.ipc);
    if std::fs::symlink_metadata(&root).is_err_and(|e| e.kind() == std::io::ErrorKind::NotFound) {
        match root_creatable(&root) {
            Ok(parent) => println!(
                "iceoryx2: root {} does not exist yet: daqd creates it at start ({} exists and this user may write it); --check creates nothing",
                root.display(),
                parent.display()
            ),
            Err(e) => {
                println!("iceoryx2: root {}: {e}", root.display());
                return ExitCode::from(1);
            }
        }
    } else {
        match daq_ipc::node(&config.ipc, "daqd_check") {
            Ok(_) => println!("iceoryx2: node created (root {})", root.display()),
            Err(e) => {
                println!("iceoryx2: {e}");
                return ExitCode::from(1);
            }
        }
    }
    match daq::daemon::build_rig(config) {
        Ok(rig) => println!("rig: {}", rig.describe()),
        Err(e) => {
            println!("rig: {e}");
            return ExitCode::from(1);
        }
    }
    check_capability(config, probe_seconds);
    if rt_ok {
        println!("real time: every request can be granted (what the machine makes of it: above)");
        ExitCode::SUCCESS
    } else if config.loop_.require_rt {
        println!("real time: REFUSED and required: daqd would not start");
        ExitCode::from(1)
    } else {
        println!("real time: degraded (daqd runs, with the refusals above in its figures)");
        ExitCode::SUCCESS
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    // `daqd --check | head -1` and `--print-config | head` end quietly, as
    // any Unix tool does. Only these, which drive nothing: a running daemon
    // must never die of SIGPIPE (a closed pipe on its status lines), which
    // would end it without switching the output off; it ignores it, and
    // its console drops what it cannot write.
    if args.check || args.print_config {
        daq::cli::end_quietly_on_a_closed_pipe();
    }
    init_logging();
    let config = match effective_config(&args) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("daqd: {e}");
            return ExitCode::from(2);
        }
    };
    if args.print_config {
        print!("{}", config.to_toml());
        return ExitCode::SUCCESS;
    }
    // A CPU that is not there: refused, by check and start alike, not
    // started unpinned.
    if let Err(e) = check_loop_cpu(&args, &config) {
        eprintln!("daqd: {e}");
        return ExitCode::from(2);
    }
    // The calibration file is configuration too: a bad one is refused
    // here, by check and start alike, with exit code 2 and one line.
    let calibration = match start_calibration(&args, &config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("daqd: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = check_probe_seconds(args.probe_seconds) {
        eprintln!("daqd: {e}");
        return ExitCode::from(2);
    }
    if let Some(path) = &args.record
        && let Err(e) = check_record_path(path)
    {
        eprintln!("daqd: {e}");
        return ExitCode::from(2);
    }
    if args.check {
        return check(&config, &calibration, args.probe_seconds);
    }
    // A summary that could not be written is known now, not after the run.
    if let Some(path) = &args.summary_json
        && let Err(e) = daq::cli::check_writable(path)
    {
        eprintln!("daqd: --summary-json {}: cannot write: {e}", path.display());
        return ExitCode::from(2);
    }
    let options = run_options(&args, &config, calibration);
    run_and_report(config, &options, args.summary_json.as_deref())
}

/// What the helper threads report (the serial link's reconnections, and
/// why one failed) goes to stderr, the journal under systemd. The loop's
/// thread never logs.
fn init_logging() {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}

/// `--record`'s file, refused here by check and start alike: a record is
/// evidence, so an existing file is refused (the recorder refuses it again
/// when it creates the file), and so is a path in no folder.
fn check_record_path(path: &std::path::Path) -> Result<(), String> {
    match std::fs::symlink_metadata(path) {
        Ok(found) if found.is_file() => {
            return Err(format!(
                "--record {}: exists: a record is never overwritten (remove it yourself, or name another file)",
                path.display()
            ));
        }
        // A device, a folder, a link: never advise removing it.
        Ok(_) => {
            return Err(format!(
                "--record {}: exists and is not a regular file: expected a new file (name another)",
                path.display()
            ));
        }
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(format!("--record {}: cannot be used: {e}", path.display()));
        }
        Err(_) => {}
    }
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => std::path::Path::new("."),
    };
    if !folder.is_dir() {
        return Err(format!(
            "--record {}: no folder {}: expected a new file in an existing folder",
            path.display(),
            folder.display()
        ));
    }
    Ok(())
}

/// The run the command line asks for.
fn run_options(args: &Args, config: &Config, calibration: (CellCalibration, u64)) -> RunOptions {
    RunOptions {
        duration_s: args.duration,
        status_lines: !args.quiet,
        wait_for_subscribers: args.wait_for_subscribers,
        stop: None,
        record: args.record.as_ref().map(|path| daq_record::LogOptions {
            path: path.clone(),
            split: daq_record::Split::default(),
            buffer: config.ipc.state_buffer,
            duration: None,
        }),
        calibration: Some(calibration),
    }
}

/// Runs the daemon with its lines through the console thread, then prints
/// its summary (and writes it to `summary_json`): exit 0, or 1 for a run
/// that failed, a record that failed or a summary that could not be
/// written.
fn run_and_report(
    config: Config,
    options: &RunOptions,
    summary_json: Option<&std::path::Path>,
) -> ExitCode {
    // The console thread runs off the loop's CPU too (the run keeps the
    // threads it starts off it as well).
    let _off_loop_cpu = config.loop_.cpu.map(rt_loop::keep_off_cpu);
    // From here every line goes through the console thread: a terminal
    // that stops reading must not hold the daemon (nor its exit).
    let console = match Console::stderr() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("daqd: {e}");
            return ExitCode::from(1);
        }
    };
    let result = run(config, options, |line| console.line(line));
    let code = match &result {
        // A failed record is a failed run, once the summary is out.
        Ok(summary) if summary.record_error.is_some() => {
            console.line(&summary.to_text());
            ExitCode::from(1)
        }
        Ok(summary) => {
            console.line(&summary.to_text());
            ExitCode::SUCCESS
        }
        Err(e) => {
            console.line(&format!("daqd: {e}"));
            ExitCode::from(1)
        }
    };
    let summary_written = match (&result, summary_json) {
        (Ok(summary), Some(path)) => std::fs::write(path, summary.to_json())
            .map_err(|e| {
                format!(
                    "daqd: {}: cannot write the summary: {e}; the file is left empty or cut short: it holds no summary",
                    path.display()
                )
            }),
        _ => Ok(()),
    };
    if let Err(e) = &summary_written {
        console.line(e);
    }
    // A terminal that takes nothing for 2 s is not waited for longer.
    console.finish(std::time::Duration::from_secs(2));
    if summary_written.is_err() {
        return ExitCode::from(1);
    }
    code
}
