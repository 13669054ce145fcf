//! A daemon on the mock rig, run in the test's process, for `daq-calib` to
//! calibrate through its services.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use daq::Config;
use daq::config::PacingConfig;
use daq::daemon::{RunOptions, RunSummary};
use daq_ipc::{self as ipc, TickState};

/// A daemon running on its own thread.
pub struct Daemon {
    handle: Option<JoinHandle<Result<RunSummary, daq::daemon::RunError>>>,
    stop: Arc<AtomicBool>,
    /// Its configuration.
    pub config: Config,
    dir: PathBuf,
}

/// The daemon's configuration: the mock, timer-paced at 1 kHz (the loop
/// without real-time priority, tolerating a loaded machine's stalls of up
/// to half a second, as the simulated rig may),
/// on a prefix of its own; `armed` arms it at start (it then balances).
pub fn config(test: &str, armed: bool) -> Config {
    let mut c = Config::default();
    c.loop_.pacing = PacingConfig::Timer;
    c.loop_.priority = 0;
    c.loop_.lock_memory = false;
    c.supervisor.timing_fault_ticks = 500;
    c.supervisor.arm_at_start = armed;
    c.supervisor.ramp_s = 0.0;
    c.ipc.prefix = format!("calib-{}-{test}/", std::process::id());
    c.ipc.state_buffer = 4096;
    c
}

impl Daemon {
    /// Starts `config` for at most two minutes.
    pub fn start(config: Config) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let options = RunOptions {
            duration_s: Some(120.0),
            status_lines: false,
            wait_for_subscribers: 0,
            stop: Some(Arc::clone(&stop)),
            record: None,
            calibration: None,
        };
        let dir = std::env::temp_dir().join(format!(
            "daq-calib-{}-{}",
            std::process::id(),
            config.ipc.prefix.replace('/', "")
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let run = config.clone();
        let handle = std::thread::spawn(move || daq::daemon::run(run, &options, |_| {}));
        std::thread::sleep(Duration::from_millis(500));
        wait_for_a_tick(&config, &handle);
        Self {
            handle: Some(handle),
            stop,
            config,
            dir,
        }
    }

    /// A path in the test's own folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Writes a plan: `head` then one `[[placement]]` per (g, mm, mm).
    pub fn plan(&self, head: &str, placements: &[(f64, f64, f64)]) -> PathBuf {
        let mut text = format!("{head}\n");
        for (m, x, y) in placements {
            text.push_str(&format!(
                "[[placement]]\nmass_g = {m}\nx_mm = {x}\ny_mm = {y}\n"
            ));
        }
        let path = self.path("plan.toml");
        std::fs::write(&path, text).unwrap();
        path
    }

    /// Runs `daq-calib --plan PLAN -o OUT` against it, with `extra`
    /// arguments.
    pub fn calib(&self, plan: &Path, out: &Path, extra: &[&str]) -> Output {
        Command::new(env!("CARGO_BIN_EXE_daq-calib"))
            .arg("--plan")
            .arg(plan)
            .arg("-o")
            .arg(out)
            .args(["--ipc-prefix", &self.config.ipc.prefix])
            .args(extra)
            .output()
            .unwrap()
    }

    /// The mean of the next `n` ticks' measured ZMP (x, y) and cell
    /// forces' total, and the last tick.
    pub fn ticks(&self, n: usize) -> (f64, f64, f64, TickState) {
        let node = ipc::node(&self.config.ipc, "calib_test_sub").unwrap();
        let sub = ipc::open_state_subscriber(&node, &self.config.ipc, 1024).unwrap();
        let (mut x, mut y, mut f, mut got) = (0.0, 0.0, 0.0, 0);
        let mut last = TickState::default();
        let deadline = Instant::now() + Duration::from_secs(20);
        while got < n && Instant::now() < deadline {
            while let Ok(Some(s)) = sub.receive() {
                let s = *s.payload();
                x += s.pxm;
                y += s.pym;
                f += s.cell_force.iter().sum::<f64>();
                got += 1;
                last = s;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        assert!(got >= n, "{got} ticks from the daemon");
        let n = got as f64;
        (x / n, y / n, f / n, last)
    }
}

/// Waits until the daemon on `config` publishes (however long a loaded
/// machine takes to start it): its services exist then.
fn wait_for_a_tick(
    config: &Config,
    daemon: &JoinHandle<Result<RunSummary, daq::daemon::RunError>>,
) {
    let node = ipc::node(&config.ipc, "calib_test_start").unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Ok(sub) = ipc::open_state_subscriber(&node, &config.ipc, 1024) {
            while Instant::now() < deadline {
                if let Ok(Some(_)) = sub.receive() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        assert!(!daemon.is_finished(), "the daemon ended at its start");
        assert!(
            Instant::now() < deadline,
            "no tick from the daemon within 30 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Its standard error as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// What `daq-replay` puts on a prefix in the daemon's place: ticks (here
/// in supervisor state `state`, the cells' readings moving), and no
/// command service's server.
pub struct Replay {
    handle: Option<JoinHandle<()>>,
    stop: Arc<AtomicBool>,
    /// Its configuration (the prefix).
    pub config: Config,
}

impl Replay {
    /// Publishes ticks on a prefix of its own until dropped.
    pub fn start(test: &str, state: u32) -> Self {
        let config = config(test, false);
        let stop = Arc::new(AtomicBool::new(false));
        let (ipc_config, flag) = (config.ipc.clone(), Arc::clone(&stop));
        let (ready_tx, ready) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let node = ipc::node(&ipc_config, "calib_test_replay").unwrap();
            let services =
                ipc::Services::create(&node, &ipc_config, ipc::Delivery::Discard).unwrap();
            ready_tx.send(()).unwrap();
            let mut seq = 0u64;
            while !flag.load(Ordering::Relaxed) {
                let noise = (seq % 7) as i32 * 10;
                let tick = TickState {
                    seq,
                    time_ns: seq * 1_000_000,
                    state,
                    cell_raw: [1000 + noise, 1100 - noise, 900 + noise, 1050 - noise],
                    ..TickState::default()
                };
                if let Ok(sample) = services.state.loan_uninit() {
                    let _ = sample.write_payload(tick).send();
                }
                seq += 1;
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        ready.recv().unwrap();
        Self {
            handle: Some(handle),
            stop,
            config,
        }
    }

    /// Runs `daq-calib ARGS --ipc-prefix P` against it, standard input
    /// empty.
    pub fn calib(&self, args: &[&std::ffi::OsStr]) -> Output {
        Command::new(env!("CARGO_BIN_EXE_daq-calib"))
            .args(args)
            .args(["--ipc-prefix", &self.config.ipc.prefix])
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap()
    }
}

impl Drop for Replay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
