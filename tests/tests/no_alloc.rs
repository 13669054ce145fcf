//! The real-time path does not allocate: the daemon's full tick (mock read,
//! control, supervise, write, publish, commands, health, events) runs under
//! a counting global allocator, and after warm-up not one allocation is
//! made on the loop's thread (the identification excitation's too).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;

use daq::daemon::commands::{Outcome, Request};
use daq::daemon::task::{RigTask, Shared, TaskParts};
use daq::daemon::{build_rig, executor_config};
use daq_core::control::ControllerMode;
use daq_ipc as ipc;
use drivers::mock::DisturbanceConfig;
use rt_loop::{Flow, LoopStats, Periodic, TickInfo};

struct Counting;

thread_local! {
    // Per thread, flag and count alike: the tests run side by side, each
    // loop on its own test thread.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the thread-locals may be gone while a thread exits.
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
    }
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        count();
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Wraps the daemon's task: counts from the end of warm-up, and feeds it
/// commands along the way as the housekeeping thread would.
struct Measured {
    task: RigTask,
    shared: Arc<Shared>,
    warmup: u64,
    ticks: u64,
    /// The commands, by tick.
    schedule: fn(u64) -> Option<Request>,
    /// Excitation starts the loop accepted after the warm-up.
    excitations: u64,
}

/// Commands as they arrive (state changes, faults cleared, new gains, a
/// new scenario): each publishes events and answers on the queue.
fn storm(tick: u64) -> Option<Request> {
    match tick % 5000 {
        1000 => Some(Request::SetGains {
            mode: ControllerMode::Joint,
            kp: 0.05,
            kv: 0.003,
        }),
        2000 => Some(Request::Disarm),
        2100 => Some(Request::Arm),
        2500 => Some(Request::ClearFault),
        2600 => Some(Request::Arm),
        3000 => Some(Request::SetController(ControllerMode::Operational)),
        3500 => Some(Request::SetCompensation(false)),
        4000 => Some(Request::SetController(ControllerMode::Joint)),
        4500 => Some(Request::SetCompensation(true)),
        _ => None,
    }
}

/// The identification excitation started, ended, started again, ended by
/// a disarm, and asked for once more on the disarmed rig (refused).
fn identification(tick: u64) -> Option<Request> {
    match tick {
        2500 | 4500 | 6500 => Some(Request::Excite(true)),
        4000 => Some(Request::Excite(false)),
        6000 => Some(Request::Disarm),
        _ => None,
    }
}

impl Periodic for Measured {
    type Output = (u64, u64);

    fn tick(&mut self, info: &TickInfo, stats: &LoopStats) -> Flow {
        if self.ticks == self.warmup {
            COUNTING.set(true);
        }
        if let Some(c) = (self.schedule)(self.ticks) {
            let _ = self.shared.commands.push((self.ticks, c));
        }
        while let Some((token, outcome, _, _)) = self.shared.outcomes.pop() {
            let accepted = matches!(outcome, Outcome::Accepted(_));
            let start = matches!((self.schedule)(token), Some(Request::Excite(true)));
            if start && accepted && token >= self.warmup {
                self.excitations += 1;
            }
        }
        while self.shared.status.pop().is_some() {}
        self.ticks += 1;
        self.task.tick(info, stats)
    }

    fn wait_for_sample(&mut self, timeout_ns: u64) -> rt_loop::DeviceWait {
        self.task.wait_for_sample(timeout_ns)
    }

    fn finish(self, _: &LoopStats) -> (u64, u64) {
        COUNTING.set(false);
        (self.ticks, self.excitations)
    }
}

/// What one measured run saw.
struct Run {
    ticks: u64,
    allocations: u64,
    published: u64,
    failed: u64,
    received: usize,
    /// Excitation starts the loop accepted while it counted.
    excitations: u64,
    /// The latest health report.
    health: Option<ipc::Health>,
    events: bool,
}

/// Runs the daemon's task on `config`'s rig for `seconds` with live
/// subscribers on every service, counting allocations on the loop's thread
/// after `warmup` ticks.
fn measure(
    config: &daq::Config,
    seconds: f64,
    warmup: u64,
    schedule: fn(u64) -> Option<Request>,
) -> Run {
    let shared = Arc::new(Shared::new());
    // No subscriber waited for: the publisher drops for a full buffer
    // (these subscribers are read only at the end).
    let (relay, publisher) = daq::daemon::relay::start(&config.ipc, 0, None, false).unwrap();
    // A live subscriber on each service, connected before the count starts.
    let sub_node = ipc::node(&config.ipc, "noalloc_sub").unwrap();
    let state_sub = ipc::open_state_subscriber(&sub_node, &config.ipc, 64).unwrap();
    let health_sub = ipc::open_health_subscriber(&sub_node, &config.ipc).unwrap();
    let events_sub = ipc::open_events_subscriber(&sub_node, &config.ipc).unwrap();
    let task = RigTask::new(
        TaskParts {
            rig: build_rig(config).unwrap(),
            config: config.clone(),
            relay,
            shared: Arc::clone(&shared),
            duration_s: Some(seconds),
            calibration_hash: 0,
            recorder_failure: None,
        },
        0,
    );
    let measured = Measured {
        task,
        shared,
        warmup,
        ticks: 0,
        schedule,
        excitations: 0,
    };
    ALLOCATIONS.set(0);
    let done = rt_loop::run(&executor_config(config), measured);
    let allocations = ALLOCATIONS.get();
    let report = publisher.finish();
    let mut received = 0;
    while let Ok(Some(_)) = state_sub.receive() {
        received += 1;
    }
    Run {
        ticks: done.output.0,
        allocations,
        published: report.published,
        failed: report.failed,
        received,
        excitations: done.output.1,
        health: std::iter::from_fn(|| health_sub.receive().unwrap().map(|h| *h.payload())).last(),
        events: events_sub.receive().unwrap().is_some(),
    }
}

#[test]
fn the_daemon_tick_does_not_allocate_after_warm_up() {
    let mut config = tests::daemon_config("noalloc");
    config.mock.disturbance = DisturbanceConfig::E2;
    let run = measure(&config, 30.0, 2000, storm);
    assert_eq!(run.ticks, 30_000);
    assert_eq!(run.failed, 0);
    assert!(run.published >= 30_000, "{}", run.published);
    assert_eq!(
        run.allocations,
        0,
        "{} allocations in {} measured ticks",
        run.allocations,
        30_000 - 2000
    );
    // The instrument works: an allocation on this thread while counting is
    // seen.
    COUNTING.set(true);
    let boxed = std::hint::black_box(Box::new(7u64));
    COUNTING.set(false);
    drop(boxed);
    assert!(ALLOCATIONS.get() >= 1);
    // The subscribers did receive: the publishing was real.
    assert!(run.received > 0 && run.health.is_some() && run.events);
}

#[test]
fn the_identification_excitation_does_not_allocate() {
    let config = tests::daemon_config("noalloc-excite");
    let run = measure(&config, 8.0, 2000, identification);
    assert_eq!(run.ticks, 8000);
    assert_eq!(run.allocations, 0, "{} allocations", run.allocations);
    // The two starts on the balancing rig ran while counted; the one on the
    // disarmed rig was refused.
    assert_eq!(run.excitations, 2);
}

#[test]
fn the_serial_drivers_tick_does_not_allocate_on_a_bad_wire_nor_across_a_reconnect() {
    use daq::config::{DriverConfig, PacingConfig, SerialDriverConfig};
    use drivers::board_sim::{BoardSim, BoardSimConfig, WireFaults};
    let port = std::env::temp_dir().join(format!("daq-noalloc-{}", std::process::id()));
    let mut config = tests::daemon_config("noalloc-serial");
    config.loop_.pacing = PacingConfig::Device;
    config.driver = DriverConfig::Serial(SerialDriverConfig {
        port: port.clone(),
        watchdog_ms: 20,
        reconnect_interval_ms: 50,
        ..SerialDriverConfig::default()
    });
    config.supervisor.timing_fault_ticks = 50;
    config.supervisor.sensor_fail_ticks = 50;
    let board = |port: &std::path::Path| {
        BoardSim::start(
            BoardSimConfig {
                link: Some(port.to_path_buf()),
                // Every error path of the decoder, every tick.
                wire: WireFaults {
                    bit_flip_rate: 1e-3,
                    garbage_per_s: 50.0,
                    drop_rate: 1e-3,
                    seed: 5,
                },
                ..BoardSimConfig::default()
            },
            |_| {},
        )
        .unwrap()
    };
    let first = board(&port);
    // While the loop counts: a stall (timeouts), a hang-up (the session
    // handed back), a new board (a session taken over), and the commands
    // of `Measured` (clear-fault reaches the board).
    let script = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_secs(2));
        first.stall(300);
        std::thread::sleep(std::time::Duration::from_secs(2));
        first.hang_up();
        std::thread::sleep(std::time::Duration::from_millis(500));
        let second = board(&port);
        std::thread::sleep(std::time::Duration::from_secs(6));
        second
    });
    let run = measure(&config, 9.0, 1000, storm);
    let second = script.join().unwrap();
    assert!(
        second.counters().sessions >= 1,
        "no reconnection: {:?}",
        second.counters()
    );
    assert!(run.ticks >= 8000, "{}", run.ticks);
    assert_eq!(
        run.allocations,
        0,
        "{} allocations in {} measured ticks",
        run.allocations,
        run.ticks - 1000
    );
    assert!(run.received > 0 && run.events);
    // The paths were taken: errors decoded, samples missed, a session
    // handed back and another taken over.
    let h = run.health.expect("health");
    assert!(h.link_crc_errors + h.link_framing_errors > 0, "{h:?}");
    assert!(h.link_lost_samples >= 300, "{h:?}");
    assert!(h.link_reconnects == 1 && h.link_state == 1, "{h:?}");
}
