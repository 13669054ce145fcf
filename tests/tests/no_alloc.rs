//! The real-time path does not allocate: the daemon's full tick (mock read,
//! control, supervise, write, publish, commands, health, events) runs under
//! a counting global allocator, and after warm-up not one allocation is
//! made on the loop's thread.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use daq::control::ControllerMode;
use daq::daemon::commands::Request;
use daq::daemon::task::{RigTask, Shared, TaskParts};
use daq::daemon::{build_rig, executor_config};
use daq::ipc;
use drivers::mock::DisturbanceConfig;
use rt_loop::{Flow, LoopStats, Periodic, TickInfo};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    // `try_with`: the thread-local may be gone while a thread exits.
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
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
}

impl Periodic for Measured {
    type Output = u64;

    fn tick(&mut self, info: &TickInfo, stats: &LoopStats) -> Flow {
        if self.ticks == self.warmup {
            COUNTING.set(true);
        }
        // Commands arrive (state changes, faults cleared, new gains, a new
        // scenario): each publishes events and answers on the queue.
        let command = match self.ticks % 5000 {
            1000 => Some(Request::SetGains {
                mode: ControllerMode::Joint,
                kp: 0.05,
                kv: 0.003,
            }),
            2000 => Some(Request::Disarm),
            2100 => Some(Request::Arm),
            3000 => Some(Request::SetController(ControllerMode::Operational)),
            3500 => Some(Request::SetCompensation(false)),
            4000 => Some(Request::SetController(ControllerMode::Joint)),
            4500 => Some(Request::SetCompensation(true)),
            _ => None,
        };
        if let Some(c) = command {
            let _ = self.shared.commands.push((self.ticks, c));
        }
        while self.shared.outcomes.pop().is_some() {}
        while self.shared.status.pop().is_some() {}
        self.ticks += 1;
        self.task.tick(info, stats)
    }

    fn finish(self, _: &LoopStats) -> u64 {
        COUNTING.set(false);
        self.ticks
    }
}

#[test]
fn the_daemon_tick_does_not_allocate_after_warm_up() {
    let mut config = tests::daemon_config("noalloc");
    config.mock.disturbance = DisturbanceConfig::E2;
    let shared = Arc::new(Shared::new());
    let (relay, publisher) = daq::daemon::relay::start(&config.ipc, 0, None).unwrap();
    // A live subscriber on each service, connected before the count starts.
    let sub_node = ipc::node(&config.ipc, "noalloc_sub").unwrap();
    let state_sub = ipc::open_state_subscriber(&sub_node, &config.ipc, 64).unwrap();
    let health_sub = ipc::open_health_subscriber(&sub_node, &config.ipc).unwrap();
    let events_sub = ipc::open_events_subscriber(&sub_node, &config.ipc).unwrap();
    let task = RigTask::new(TaskParts {
        rig: build_rig(&config).unwrap(),
        config: config.clone(),
        relay,
        shared: Arc::clone(&shared),
        duration_s: Some(30.0),
        rt_granted: 0,
        calibration_hash: 0,
    });
    let measured = Measured {
        task,
        shared,
        warmup: 2000,
        ticks: 0,
    };
    ALLOCATIONS.store(0, Ordering::Relaxed);
    let done = rt_loop::run(&executor_config(&config), measured);
    let allocations = ALLOCATIONS.load(Ordering::Relaxed);
    let report = publisher.finish();
    assert_eq!(done.output, 30_000);
    assert_eq!(report.failed, 0);
    assert!(report.published >= 30_000, "{report:?}");
    assert_eq!(
        allocations,
        0,
        "{allocations} allocations in {} measured ticks",
        30_000 - 2000
    );
    // The instrument works: an allocation on this thread while counting is
    // seen.
    COUNTING.set(true);
    let boxed = std::hint::black_box(Box::new(7u64));
    COUNTING.set(false);
    drop(boxed);
    assert!(ALLOCATIONS.load(Ordering::Relaxed) >= 1);
    // The subscribers did receive: the publishing was real.
    let mut received = 0;
    while let Ok(Some(_)) = state_sub.receive() {
        received += 1;
    }
    assert!(received > 0);
    assert!(health_sub.receive().unwrap().is_some());
    assert!(events_sub.receive().unwrap().is_some());
}
