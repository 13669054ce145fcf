//! `daq-foxglove`: the running daemon's services over the Foxglove
//! WebSocket protocol, for a live view in the Foxglove app.

use std::io::Write;
use std::net::IpAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use tools::bridge::{self, Options};
use tools::cli::{IpcFlags, ipc_config, stop_flag};

/// Serve daqd live to Foxglove.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Serves the running daemon live to Foxglove: its state, health, events and configuration over the Foxglove WebSocket protocol",
    long_about = "Serves the running daemon live to Foxglove: its state, health, events and configuration over the Foxglove WebSocket protocol.\n\nChannels rig/state, rig/health, rig/events and rig/config carry the MCAP recorder's JSON messages and schemas, logged at their ticks' times; rig/log has the supervisor's state changes and faults for the Log panel; daq-foxglove/stats what the bridge lost. Open ws://127.0.0.1:8765 in Foxglove (Open connection, Foxglove WebSocket).\n\nThe protocol has no authentication: the server listens on loopback only unless --bind says otherwise; from another machine, tunnel it (ssh -L 8765:127.0.0.1:8765 rig). Commands are off unless --allow-commands is given."
)]
struct Args {
    /// The daemon's configuration file (for its [ipc] settings).
    #[arg(long, short)]
    config: Option<PathBuf>,
    #[command(flatten)]
    ipc: IpcFlags,
    /// The address to listen on (loopback: the protocol has no authentication).
    #[arg(long, default_value = "127.0.0.1", value_name = "ADDRESS")]
    bind: IpAddr,
    /// The port to listen on (0: a free one, printed).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Ticks a second on rig/state, of the ticks' own clock (default: every tick).
    #[arg(long, value_name = "HZ")]
    state_rate: Option<f64>,
    /// Serve the command services (arm, disarm, clear-fault, zero-encoder, controller,
    /// compensation) and the gains as parameters; every request goes through the daemon's own
    /// checks.
    #[arg(long)]
    allow_commands: bool,
    /// Stop by itself after this many seconds.
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Messages each client's outbox holds before the oldest are dropped (16 to 65536): what a
    /// client that stops reading costs the bridge, about 0.6 kB each, until it is closed (10 s
    /// without acknowledging anything).
    #[arg(long, value_name = "N", default_value_t = bridge::CLIENT_BACKLOG)]
    client_backlog: usize,
}

fn options(args: Args) -> Result<Options, String> {
    if let Some(hz) = args.state_rate {
        daq::cli::number_in(
            "--state-rate",
            hz,
            0.01..=10_000.0,
            "ticks a second from 0.01 to 10000",
        )?;
    }
    let duration = args
        .duration
        .map(|s| daq::cli::seconds("--duration", s))
        .transpose()?;
    if !(16..=65_536).contains(&args.client_backlog) {
        return Err(format!(
            "--client-backlog: expected messages from 16 to 65536, got {}",
            args.client_backlog
        ));
    }
    Ok(Options {
        ipc: ipc_config(args.config.as_deref(), &args.ipc)?,
        bind: args.bind,
        port: args.port,
        state_rate_hz: args.state_rate,
        allow_commands: args.allow_commands,
        duration,
        client_backlog: args.client_backlog,
    })
}

fn main() -> ExitCode {
    tools::cli::end_quietly_on_a_closed_pipe();
    let options = match options(Args::parse()) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("daq-foxglove: {e}");
            return ExitCode::from(2);
        }
    };
    let stop = match stop_flag() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("daq-foxglove: {e}");
            return ExitCode::from(1);
        }
    };
    let bind = options.bind;
    let listening = |port: u16| {
        println!(
            "daq-foxglove: serving {} (commands {})",
            bridge::url(bind, port),
            if options.allow_commands {
                "allowed"
            } else {
                "off"
            }
        );
        let _ = std::io::stdout().flush();
    };
    match bridge::run(&options, &stop, listening) {
        Ok(s) => {
            eprintln!(
                "daq-foxglove: {} ticks received, {} missed by its subscriber, {} dropped by its ring, {} served, {} left out by --state-rate",
                s.received_ticks,
                s.missed_by_subscriber,
                s.dropped_by_ring,
                s.served_ticks,
                s.decimated_ticks
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("daq-foxglove: {e}");
            ExitCode::from(1)
        }
    }
}
