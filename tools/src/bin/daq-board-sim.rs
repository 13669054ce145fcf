//! `daq-board-sim`: the USB DAQ board, emulated on a pseudo-terminal.
//!
//! Serves the protocol of `docs/protocol.md` with the simulated rig as the
//! plant, its own sample clock and the board-side watchdog, and injects
//! faults on the wire. Point the daemon at the path it prints:
//!
//! ```text
//! daq-board-sim --link /tmp/daq-board &
//! daqd --driver serial --port /tmp/daq-board
//! ```

use std::ops::Bound;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use clap::Parser;
use daq::cli::SECONDS_MAX;
use daq::{Config, experiment};
use drivers::board_sim::{BoardSim, BoardSimConfig, SimCounters, WireFaults};
use drivers::protocol::PROTOCOL_VERSION;

/// The USB DAQ board, emulated on a pseudo-terminal, with the simulated rig as its plant.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Emulates the USB DAQ board on a pseudo-terminal, with the simulated rig as its plant",
    long_about = None,
    allow_negative_numbers = true
)]
struct Args {
    /// A daqd configuration: its [mock] section is the plant, its loop.rate_hz the sample clock.
    /// Without it: daqd's embedded default (the E2 load).
    #[arg(long, short)]
    config: Option<PathBuf>,
    /// The plant's scenario: none, e1, e2 or e3 (the paper's disturbances).
    #[arg(long, value_name = "NAME")]
    scenario: Option<String>,
    /// Make PATH a link to the pty (replaced atomically, removed at exit), as udev makes
    /// /dev/serial/by-id links: a restarted emulator is found at the same path.
    #[arg(long, value_name = "PATH")]
    link: Option<PathBuf>,
    /// Flip one bit in each byte with this probability, both directions (e.g. 1e-4).
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    flip_rate: f64,
    /// Send this many bursts of random bytes per second between frames.
    #[arg(long, value_name = "PER_S", default_value_t = 0.0)]
    garbage_per_s: f64,
    /// Drop each sample frame with this probability.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    drop_rate: f64,
    /// Seed of the wire's faults.
    #[arg(long, value_name = "N", default_value_t = 7)]
    seed: u64,
    /// Stall the stream (send nothing, the sample counter running on) at this many seconds after
    /// the first session began.
    #[arg(long, value_name = "SECONDS", requires = "stall_ms")]
    stall_at: Option<f64>,
    /// Length of the stall.
    #[arg(long, value_name = "MS", requires = "stall_at")]
    stall_ms: Option<u64>,
    /// Hang up (close the pty, remove the link, exit) at this many seconds after the first session
    /// began, as a pulled cable.
    #[arg(long, value_name = "SECONDS")]
    hangup_at: Option<f64>,
    /// Announce this protocol version (another than the daemon's emulates an incompatible board).
    #[arg(long, value_name = "N", default_value_t = PROTOCOL_VERSION)]
    protocol_version: u16,
    /// The H-bridge's current limit: above it the board opens the bridge, latches OVERCURRENT and
    /// reports it.
    #[arg(long, value_name = "AMPS")]
    current_limit: Option<f64>,
    /// The board's crystal error in ppm (positive: a slow clock), to watch the daemon follow it.
    #[arg(long, value_name = "PPM", default_value_t = 0.0)]
    clock_ppm: f64,
    /// Full-scale PWM duty announced.
    #[arg(long, value_name = "N", default_value_t = 4095)]
    pwm_max: u16,
    /// Stop after this many seconds (from start).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Only the serving line, events and the summary: no once-a-second status.
    #[arg(long, short)]
    quiet: bool,
}

fn board_config(args: &Args) -> Result<BoardSimConfig, String> {
    let mut config = match &args.config {
        Some(path) => Config::load(path).map_err(|e| e.to_string())?,
        None => Config::embedded_default()?,
    };
    if let Some(name) = &args.scenario {
        config = experiment::scenario(&config, name).map_err(|e| format!("--scenario: {e}"))?;
    }
    for (name, value) in [
        ("--stall-at", args.stall_at),
        ("--hangup-at", args.hangup_at),
        ("--duration", args.duration),
    ] {
        if let Some(v) = value {
            daq::cli::number_in(
                name,
                v,
                0.0..=SECONDS_MAX,
                "a number of seconds from 0 to a year",
            )?;
        }
    }
    if let Some(ms) = args.stall_ms
        && !(1..=3_600_000).contains(&ms)
    {
        return Err(format!(
            "--stall-ms: expected 1 to 3600000 ms (an hour), got {ms}"
        ));
    }
    if let Some(a) = args.current_limit {
        daq::cli::number_in(
            "--current-limit",
            a,
            (Bound::Excluded(0.0), Bound::Unbounded),
            "a current > 0 A",
        )?;
    }
    if !(1..=32_767).contains(&args.pwm_max) {
        return Err(format!(
            "--pwm-max: expected 1 to 32767, got {}",
            args.pwm_max
        ));
    }
    daq::cli::number_in(
        "--clock-ppm",
        args.clock_ppm,
        -100_000.0..=100_000.0,
        "-100000 to 100000 ppm",
    )?;
    let rate = config.loop_.rate_hz.round();
    if !(10.0..=10_000.0).contains(&rate) {
        return Err(format!(
            "loop.rate_hz: the board's clock runs at 10 to 10000 Hz, got {rate}"
        ));
    }
    let wire = WireFaults {
        bit_flip_rate: args.flip_rate,
        garbage_per_s: args.garbage_per_s,
        drop_rate: args.drop_rate,
        seed: args.seed,
    };
    // The checks name the fields; say the options instead.
    wire.validate().map_err(|e| {
        e.replace("bit_flip_rate", "--flip-rate")
            .replace("drop_rate", "--drop-rate")
            .replace("garbage_per_s", "--garbage-per-s")
    })?;
    // More bursts than sample periods would be nothing but garbage.
    daq::cli::number_in(
        "--garbage-per-s",
        args.garbage_per_s,
        0.0..=10_000.0,
        "bursts a second from 0 to 10000",
    )?;
    Ok(BoardSimConfig {
        rate_hz: rate as u16,
        pwm_max: args.pwm_max,
        protocol_version: args.protocol_version,
        mock: config.mock,
        wire,
        link: args.link.clone(),
        current_limit_a: args.current_limit,
        clock_ppm: args.clock_ppm,
        ..BoardSimConfig::default()
    })
}

fn status(t: f64, c: &SimCounters) -> String {
    format!(
        "daq-board-sim: t={t:6.1}s q={:+6.2}deg output {} peak current={:.2}A sessions={} sent={} lost={} commands={} flipped up/down={}/{} trips watchdog/overcurrent={}/{}",
        c.q_rad.to_degrees(),
        if c.latched {
            "OFF (trip latched)"
        } else if c.output_enabled {
            "on"
        } else {
            "off"
        },
        c.peak_current_a,
        c.sessions,
        c.samples_sent,
        c.samples_lost,
        c.commands,
        c.bytes_flipped_up,
        c.bytes_flipped_down,
        c.watchdog_trips,
        c.overcurrent_trips,
    )
}

fn main() -> ExitCode {
    let args = Args::parse();
    tools::cli::end_quietly_on_a_closed_pipe();
    // A path that is not the emulator's own link is the user's: refused
    // before anything is opened, the file kept (a usage error).
    if let Some(link) = &args.link
        && let Err(reason) = drivers::board_sim::check_link(link)
    {
        eprintln!("daq-board-sim: --link {}: {reason}", link.display());
        return ExitCode::from(2);
    }
    let config = match board_config(&args) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("daq-board-sim: {e}");
            return ExitCode::from(2);
        }
    };
    let stop = match tools::cli::stop_flag() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("daq-board-sim: {e}");
            return ExitCode::FAILURE;
        }
    };
    let rate = u64::from(config.rate_hz);
    let (tx, events) = mpsc::channel();
    let board = match BoardSim::start(config, move |e| {
        let _ = tx.send(e);
    }) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("daq-board-sim: {e}");
            return ExitCode::FAILURE;
        }
    };
    let link = args
        .link
        .as_ref()
        .map_or(String::new(), |l| format!(" (link {})", l.display()));
    println!(
        "daq-board-sim: serving the DAQ board on {}{link}: run daqd --driver serial --port {}",
        board.pty_path().display(),
        board.path().display()
    );
    println!(
        "daq-board-sim: sample clock {rate} Hz on {}",
        if board.realtime() {
            "a SCHED_FIFO 70 thread"
        } else {
            "a normal thread (SCHED_FIFO refused: expect the host's jitter in it)"
        }
    );
    let start = Instant::now();
    let mut session_start: Option<Instant> = None;
    let mut stalled = false;
    let mut last_status = Instant::now();
    let why = loop {
        std::thread::sleep(Duration::from_millis(20));
        let t = start.elapsed().as_secs_f64();
        while let Ok(event) = events.try_recv() {
            println!("daq-board-sim: t={t:6.1}s {event}");
        }
        let c = board.counters();
        if c.sessions > 0 && session_start.is_none() {
            session_start = Some(Instant::now());
        }
        let since_session = session_start.map(|s| s.elapsed().as_secs_f64());
        if let (Some(at), Some(ms), Some(s)) = (args.stall_at, args.stall_ms, since_session)
            && !stalled
            && s >= at
        {
            board.stall(ms * rate / 1000);
            stalled = true;
        }
        if args
            .hangup_at
            .zip(since_session)
            .is_some_and(|(at, s)| s >= at)
        {
            break "hung up (--hangup-at)";
        }
        if args.duration.is_some_and(|d| t >= d) {
            break "duration reached";
        }
        if stop.load(Ordering::Relaxed) {
            break "signal";
        }
        if !args.quiet && last_status.elapsed() >= Duration::from_secs(1) {
            println!("{}", status(t, &c));
            last_status = Instant::now();
        }
    };
    let t = start.elapsed().as_secs_f64();
    let last = board.hang_up();
    while let Ok(event) = events.try_recv() {
        println!("daq-board-sim: t={t:6.1}s {event}");
    }
    println!("{}", status(t, &last));
    if last.answered > 0 {
        println!(
            "daq-board-sim: {} samples answered; sample out to its command in: p50 {:.0} us, p99 {:.0} us, max {:.0} us",
            last.answered, last.answer_p50_us, last.answer_p99_us, last.answer_max_us
        );
    }
    println!("daq-board-sim: {why}; the pty is closed and the output off");
    ExitCode::SUCCESS
}
