//! `daq-monitor`: a live terminal dashboard of the running daemon: q, v,
//! both ZMPs inside the support polygon, supervisor state, wake-up latency
//! histogram, overruns, sequence gaps. `q`, Esc or Ctrl-C quit.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use crossterm::event::{self, Event, KeyCode, KeyModifiers};
use daq::Config;
use daq_ipc as ipc;
use tools::cli::{IpcFlags, ipc_config};
use tools::monitor::{MonitorState, draw};

/// Watch daqd live.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Watches the running daemon live: a terminal dashboard of q, v, both ZMPs in the support polygon, the supervisor state, wake-up latency, overruns and gaps",
    long_about = "Watches the running daemon live: a terminal dashboard of q, v, both ZMPs in the support polygon, the supervisor state, wake-up latency, overruns and gaps.\n\nq, Esc or Ctrl-C quit."
)]
struct Args {
    /// The daemon's configuration file (for its [ipc] settings).
    #[arg(long, short)]
    config: Option<PathBuf>,
    #[command(flatten)]
    ipc: IpcFlags,
    /// Quit by itself after this many seconds.
    #[arg(long)]
    duration: Option<f64>,
}

fn run(args: Args) -> Result<(), String> {
    let ipc_config = ipc_config(args.config.as_deref(), &args.ipc)?;
    if !std::io::stdout().is_terminal() {
        return Err("standard output is not a terminal: run daq-monitor in a terminal".into());
    }
    let node = ipc::node(&ipc_config, "daq_monitor").map_err(|e| e.to_string())?;
    let state = ipc::open_state_subscriber(&node, &ipc_config, ipc_config.state_buffer)
        .map_err(|e| e.to_string())?;
    let health = ipc::open_health_subscriber(&node, &ipc_config).map_err(|e| e.to_string())?;
    let config = ipc::open_config_subscriber(&node, &ipc_config).map_err(|e| e.to_string())?;
    // Above the dashboard, on the terminal's main screen: seen after it.
    if let Some(line) = daq::cli::waiting_unless_served("daq-monitor", &ipc_config) {
        eprintln!("{line}");
    }
    let mut model = MonitorState::new(Config::default().model.half_base());
    let mut terminal = ratatui::init();
    let started = Instant::now();
    let result = loop {
        if let Ok(Some(c)) = config.receive()
            && let Ok(cfg) = Config::from_toml_str(&c.payload().toml())
        {
            model.half_base = cfg.model.half_base();
            model.daemon = Some(cfg);
        }
        while let Ok(Some(s)) = state.receive() {
            model.tick(s.payload());
        }
        while let Ok(Some(h)) = health.receive() {
            model.health(h.payload());
        }
        if let Err(e) = terminal.draw(|f| draw(f, &model)) {
            break Err(format!("cannot draw: {e}"));
        }
        if args
            .duration
            .is_some_and(|d| started.elapsed().as_secs_f64() >= d)
        {
            break Ok(());
        }
        match event::poll(Duration::from_millis(50)) {
            Ok(true) => match event::read() {
                Ok(Event::Key(k))
                    if k.code == KeyCode::Char('q')
                        || k.code == KeyCode::Esc
                        || (k.code == KeyCode::Char('c')
                            && k.modifiers.contains(KeyModifiers::CONTROL)) =>
                {
                    break Ok(());
                }
                Ok(_) => {}
                Err(e) => break Err(format!("terminal: {e}")),
            },
            Ok(false) => {}
            Err(e) => break Err(format!("terminal: {e}")),
        }
    };
    ratatui::restore();
    result
}

fn main() -> ExitCode {
    let args = Args::parse();
    tools::cli::end_quietly_on_a_closed_pipe();
    if let Err(e) = args.ipc.check().and(
        args.duration
            .map_or(Ok(()), |s| daq::cli::seconds("--duration", s).map(drop)),
    ) {
        eprintln!("daq-monitor: {e}");
        return ExitCode::from(2);
    }
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("daq-monitor: {e}");
            ExitCode::from(1)
        }
    }
}
