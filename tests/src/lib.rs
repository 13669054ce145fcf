//! Workspace-level integration tests: the tests live in `tests/`; this
//! library holds what several of them share.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use daq::config::PacingConfig;
use daq::daemon::{RunOptions, RunSummary};
use daq::{Config, Lockstep, LockstepTick};
use daq_ipc::{self as ipc, TickState};

/// Runs `config` in lockstep for `seconds` and returns every tick.
pub fn run_lockstep(config: &Config, seconds: f64) -> Vec<LockstepTick> {
    let mut sim = Lockstep::new(config).expect("valid config");
    let mut ticks = Vec::with_capacity((seconds * config.loop_.rate_hz) as usize + 1);
    sim.run(seconds, |t| ticks.push(*t))
        .expect("the mock does not fail");
    ticks
}

/// Mean of `f` over the ticks at or after `from` seconds.
pub fn mean_after(ticks: &[LockstepTick], from: f64, f: impl Fn(&LockstepTick) -> f64) -> f64 {
    let tail: Vec<f64> = ticks.iter().filter(|t| t.time >= from).map(f).collect();
    tail.iter().sum::<f64>() / tail.len() as f64
}

/// An IPC prefix no other test (or daemon) uses.
pub fn unique_prefix(test: &str) -> String {
    format!("test-{}-{test}/", std::process::id())
}

/// The daemon's configuration for tests: the mock in lockstep, armed at
/// start without a ramp, no disturbance, a state buffer deep enough to hold
/// a whole run, on its own prefix.
pub fn daemon_config(test: &str) -> Config {
    let mut c = Config::default();
    c.loop_.pacing = PacingConfig::Lockstep;
    c.loop_.lock_memory = false;
    c.supervisor.arm_at_start = true;
    c.supervisor.ramp_s = 0.0;
    c.ipc.prefix = unique_prefix(test);
    c.ipc.state_buffer = 32_768;
    c
}

/// A daemon running in this process on its own thread.
pub struct Daemon {
    handle: JoinHandle<Result<RunSummary, daq::daemon::RunError>>,
    stop: Arc<AtomicBool>,
}

impl Daemon {
    /// Starts `config` for `duration_s`; in lockstep it waits for one
    /// subscriber on the state service first.
    pub fn start(config: Config, duration_s: f64) -> Self {
        let wait = usize::from(config.loop_.pacing == PacingConfig::Lockstep);
        let stop = Arc::new(AtomicBool::new(false));
        let options = RunOptions {
            duration_s: Some(duration_s),
            status_lines: false,
            wait_for_subscribers: wait,
            stop: Some(Arc::clone(&stop)),
            record: None,
            calibration: None,
        };
        let handle = std::thread::spawn(move || daq::daemon::run(config, &options, |_| {}));
        Self { handle, stop }
    }

    /// Asks it to stop as SIGTERM would.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }

    /// Whether it has stopped.
    pub fn is_finished(&self) -> bool {
        self.handle.is_finished()
    }

    /// Every sample on `subscriber` until the daemon stops (at most two
    /// minutes), and its summary.
    pub fn collect(self, subscriber: &ipc::StateSubscriber) -> (Vec<TickState>, RunSummary) {
        let mut states = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let finished = self.is_finished();
            while let Ok(Some(sample)) = subscriber.receive() {
                states.push(*sample.payload());
            }
            if finished || Instant::now() > deadline {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        (states, self.join())
    }

    /// Waits for it to stop.
    pub fn join(self) -> RunSummary {
        self.handle
            .join()
            .expect("daemon thread")
            .expect("daemon run")
    }
}

/// Subscribes to `config`'s state service, starts the daemon, and collects
/// every sample until it stops.
pub fn run_and_collect(config: Config, duration_s: f64) -> (Vec<TickState>, RunSummary) {
    let node = ipc::node(&config.ipc, "test_subscriber").expect("node");
    let subscriber = ipc::open_state_subscriber(&node, &config.ipc, config.ipc.state_buffer)
        .expect("subscriber");
    Daemon::start(config, duration_s).collect(&subscriber)
}

/// A binary of the workspace, built beside the running test by `cargo
/// test --workspace` (tests run from `target/<profile>/deps/`).
pub fn workspace_binary(name: &str) -> std::path::PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    let bin = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target/<profile>/deps")
        .join(name);
    assert!(
        bin.exists(),
        "{} is not built (cargo test --workspace builds it)",
        bin.display()
    );
    bin
}

/// Runs `command` to its end and requires that it succeeded, showing its
/// standard error if not.
pub fn run_ok(command: &mut std::process::Command) -> std::process::Output {
    let out = command.output().expect("the command starts");
    assert!(
        out.status.success(),
        "{:?}: {}",
        command,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Asserts that the sequence numbers run 1, 2, 3, ... without a gap.
pub fn assert_no_gap(states: &[TickState]) {
    assert!(!states.is_empty(), "no samples received");
    for (i, s) in states.iter().enumerate() {
        assert_eq!(s.seq, i as u64 + 1, "sequence gap before sample {i}");
    }
}

/// python3 must import `module` (the official package that a test reads
/// our output with): a test without it fails saying how to install it,
/// never passes unrun.
pub fn require_python_module(module: &str, pip: &str) {
    let have = std::process::Command::new("python3")
        .args(["-c", &format!("import {module}")])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        have,
        "python3 cannot import {module}: this test reads our output with it; install it with `pip install {pip}` (.ci/run does)"
    );
}

/// Ends a child a test started as an operator would: SIGTERM, so that a
/// daqd removes its stop socket from the iceoryx2 root (SIGKILL leaves it
/// behind), then SIGKILL if it has not ended within 10 s; and reaps it.
pub fn end_child(child: &mut std::process::Child) {
    // SAFETY: kill(2) on the pid of our own child, not yet reaped.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while matches!(child.try_wait(), Ok(None)) && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
}
