//! Asking Linux for real-time conditions, and saying which were granted.
//!
//! Each request (CPU affinity, SCHED_FIFO, mlockall, a pre-faulted stack,
//! the CPU latency QoS) is tried on the calling thread; a refusal is
//! reported with its reason, never hidden, so that the caller can go on
//! degraded or refuse to run.

use std::fmt;
use std::fs::File;
use std::io::Write;

use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    set_thread_priority_and_policy, thread_native_id,
};

/// What the loop's thread asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtRequest {
    /// Pin to this CPU.
    pub cpu: Option<usize>,
    /// SCHED_FIFO at this priority (1-99).
    pub fifo_priority: Option<u8>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE).
    pub lock_memory: bool,
    /// Bytes of stack to touch before the first tick.
    pub prefault_stack: usize,
    /// Hold the kernel's CPU latency QoS (`/dev/cpu_dma_latency`) at this
    /// many microseconds while the loop runs: no CPU enters an idle state
    /// that takes longer than this to leave (0: none but polling).
    pub cpu_dma_latency_us: Option<u32>,
}

impl Default for RtRequest {
    fn default() -> Self {
        Self {
            cpu: None,
            fifo_priority: Some(80),
            lock_memory: true,
            prefault_stack: 256 * 1024,
            cpu_dma_latency_us: Some(0),
        }
    }
}

/// The outcome of one request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Grant {
    /// Not asked for.
    NotRequested,
    /// Granted, with what was granted.
    Granted(String),
    /// Refused, with why.
    Refused(String),
}

impl Grant {
    /// Whether it was refused.
    pub fn is_refused(&self) -> bool {
        matches!(self, Grant::Refused(_))
    }

    /// Whether it was granted.
    pub fn is_granted(&self) -> bool {
        matches!(self, Grant::Granted(_))
    }
}

impl fmt::Display for Grant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Grant::NotRequested => f.write_str("not requested"),
            Grant::Granted(what) => write!(f, "granted ({what})"),
            Grant::Refused(why) => write!(f, "REFUSED: {why}"),
        }
    }
}

/// What the thread got.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtReport {
    /// CPU pinning.
    pub affinity: Grant,
    /// SCHED_FIFO.
    pub fifo: Grant,
    /// Memory locking.
    pub memory_lock: Grant,
    /// The CPU latency QoS (`/dev/cpu_dma_latency`).
    pub cpu_dma_latency: Grant,
    /// Bytes of stack pre-faulted.
    pub stack_prefaulted: usize,
    /// `kernel.sched_rt_runtime_us` and `sched_rt_period_us`: real-time
    /// throttling (runtime -1 means none).
    pub rt_throttling: Option<(i64, i64)>,
}

impl RtReport {
    /// Whether everything asked for was granted.
    pub fn fully_granted(&self) -> bool {
        !(self.affinity.is_refused()
            || self.fifo.is_refused()
            || self.memory_lock.is_refused()
            || self.cpu_dma_latency.is_refused())
    }

    /// The refusals, one line each.
    pub fn refusals(&self) -> Vec<String> {
        [
            ("CPU affinity", &self.affinity),
            ("SCHED_FIFO", &self.fifo),
            ("mlockall", &self.memory_lock),
            ("CPU latency QoS", &self.cpu_dma_latency),
        ]
        .into_iter()
        .filter_map(|(what, g)| match g {
            Grant::Refused(why) => Some(format!("{what}: {why}")),
            _ => None,
        })
        .collect()
    }
}

impl fmt::Display for RtReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "CPU affinity: {}", self.affinity)?;
        writeln!(f, "SCHED_FIFO:   {}", self.fifo)?;
        writeln!(f, "mlockall:     {}", self.memory_lock)?;
        writeln!(f, "CPU latency:  {}", self.cpu_dma_latency)?;
        writeln!(
            f,
            "stack:        {} KiB pre-faulted",
            self.stack_prefaulted / 1024
        )?;
        match self.rt_throttling {
            Some((-1, _)) => write!(f, "RT throttling: off (sched_rt_runtime_us = -1)"),
            Some((runtime, period)) => write!(
                f,
                "RT throttling: {runtime} us of every {period} us (real-time threads are stopped for the rest)"
            ),
            None => write!(
                f,
                "RT throttling: unknown (/proc/sys/kernel/sched_rt_* unreadable)"
            ),
        }
    }
}

fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

fn rlimit(resource: libc::__rlimit_resource_t) -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `r` is a valid, writable rlimit.
    (unsafe { libc::getrlimit(resource, &mut r) } == 0).then_some(r.rlim_cur)
}

fn describe_limit(v: Option<u64>) -> String {
    match v {
        Some(libc::RLIM_INFINITY) => "unlimited".into(),
        Some(v) => v.to_string(),
        None => "unknown".into(),
    }
}

fn pin(cpu: usize) -> Grant {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET and
    // sched_setaffinity only read and write it.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        if cpu >= libc::CPU_SETSIZE as usize {
            return Grant::Refused(format!("CPU {cpu} is beyond CPU_SETSIZE"));
        }
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
            Grant::Granted(format!("CPU {cpu}"))
        } else {
            let online = std::thread::available_parallelism().map_or(0, |n| n.get());
            Grant::Refused(format!(
                "sched_setaffinity(CPU {cpu}) failed: {} ({online} CPUs available to this process)",
                std::io::Error::from_raw_os_error(errno())
            ))
        }
    }
}

pub(crate) fn thread_affinity() -> Option<libc::cpu_set_t> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set for the kernel to fill.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        (libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set) == 0)
            .then_some(set)
    }
}

fn set_thread_affinity(set: &libc::cpu_set_t) -> bool {
    // SAFETY: `set` is a valid cpu_set_t of the size passed.
    unsafe { libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), set) == 0 }
}

/// A CPU set as Linux writes one (`0,2-3`).
pub(crate) fn cpu_list(set: &libc::cpu_set_t) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut cpu = 0;
    let size = libc::CPU_SETSIZE as usize;
    while cpu < size {
        // SAFETY: CPU_ISSET only reads the set, `cpu` is below CPU_SETSIZE.
        if unsafe { libc::CPU_ISSET(cpu, set) } {
            let first = cpu;
            // SAFETY: as above.
            while cpu + 1 < size && unsafe { libc::CPU_ISSET(cpu + 1, set) } {
                cpu += 1;
            }
            parts.push(if first == cpu {
                first.to_string()
            } else {
                format!("{first}-{cpu}")
            });
        }
        cpu += 1;
    }
    parts.join(",")
}

/// The calling thread kept off one CPU (the loop's): every thread it starts
/// from now on inherits the narrower affinity, so none of them is
/// scheduled beside the loop. Dropping it gives the calling thread back
/// the affinity it had.
#[derive(Debug)]
pub struct OffCpu {
    saved: Option<libc::cpu_set_t>,
    /// What the calling thread now runs on, or why it still shares the CPU.
    pub outcome: Grant,
}

impl Drop for OffCpu {
    fn drop(&mut self) {
        if let Some(saved) = &self.saved {
            set_thread_affinity(saved);
        }
    }
}

/// Takes `cpu` out of the calling thread's affinity (see [`OffCpu`]).
/// Where `cpu` is the only CPU it may use, it stays as it was and the
/// outcome says so.
pub fn keep_off_cpu(cpu: usize) -> OffCpu {
    let refused = |why: String| OffCpu {
        saved: None,
        outcome: Grant::Refused(why),
    };
    if cpu >= libc::CPU_SETSIZE as usize {
        return refused(format!("CPU {cpu} is beyond CPU_SETSIZE"));
    }
    let Some(saved) = thread_affinity() else {
        return refused(format!(
            "sched_getaffinity failed: {}",
            std::io::Error::last_os_error()
        ));
    };
    let mut narrower = saved;
    // SAFETY: CPU_CLR and CPU_COUNT only touch the set; `cpu` is below CPU_SETSIZE.
    let left = unsafe {
        libc::CPU_CLR(cpu, &mut narrower);
        libc::CPU_COUNT(&narrower)
    };
    if left == 0 {
        return refused(format!(
            "CPU {cpu} is the only one this process may use ({}): the other threads share it",
            cpu_list(&saved)
        ));
    }
    if !set_thread_affinity(&narrower) {
        return refused(format!(
            "sched_setaffinity(CPUs {}) failed: {}",
            cpu_list(&narrower),
            std::io::Error::last_os_error()
        ));
    }
    OffCpu {
        saved: Some(saved),
        outcome: Grant::Granted(format!("CPUs {}", cpu_list(&narrower))),
    }
}

fn fifo(priority: u8) -> Grant {
    let Ok(value) = ThreadPriorityValue::try_from(priority) else {
        return Grant::Refused(format!("priority {priority} is outside 1-99"));
    };
    match set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    ) {
        Ok(()) => Grant::Granted(format!("priority {priority}")),
        Err(thread_priority::Error::OS(code)) if code == libc::EPERM => Grant::Refused(format!(
            "not permitted (EPERM): no CAP_SYS_NICE and RLIMIT_RTPRIO is {} (needs >= {priority}; \
             systemd: LimitRTPRIO={priority}, or /etc/security/limits.conf rtprio)",
            describe_limit(rlimit(libc::RLIMIT_RTPRIO))
        )),
        Err(e) => Grant::Refused(format!("{e:?}")),
    }
}

fn lock_memory() -> Grant {
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Grant::Granted("current and future pages".into())
    } else {
        let e = errno();
        Grant::Refused(format!(
            "mlockall failed: {} (RLIMIT_MEMLOCK is {} bytes; systemd: LimitMEMLOCK=infinity, or CAP_IPC_LOCK)",
            std::io::Error::from_raw_os_error(e),
            describe_limit(rlimit(libc::RLIMIT_MEMLOCK))
        ))
    }
}

#[inline(never)]
fn prefault_stack(bytes: usize) -> usize {
    const CHUNK: usize = 16 * 1024;
    fn touch(remaining: usize) -> usize {
        let mut page = [0u8; CHUNK];
        // Keep the write: the compiler must not elide the page.
        std::hint::black_box(&mut page);
        if remaining > CHUNK {
            CHUNK + touch(remaining - CHUNK)
        } else {
            CHUNK
        }
    }
    if bytes == 0 { 0 } else { touch(bytes) }
}

/// The kernel's CPU latency QoS request: `/dev/cpu_dma_latency`.
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// A CPU latency QoS request in force: the kernel keeps it while the file
/// is open and drops it when this is dropped (the file closed).
#[derive(Debug)]
pub struct LatencyHold {
    _file: File,
}

fn hold_cpu_latency(us: u32) -> (Grant, Option<LatencyHold>) {
    hold_cpu_latency_at(CPU_DMA_LATENCY, us)
}

fn hold_cpu_latency_at(device: &str, us: u32) -> (Grant, Option<LatencyHold>) {
    // The kernel takes a binary s32; above i32::MAX it is not a request.
    let Ok(value) = i32::try_from(us) else {
        return (
            Grant::Refused(format!("{us} us is beyond the kernel's s32")),
            None,
        );
    };
    let mut file = match std::fs::OpenOptions::new().write(true).open(device) {
        Ok(file) => file,
        Err(e) => {
            let hint = match e.kind() {
                std::io::ErrorKind::NotFound => {
                    "this kernel (or container) has no PM QoS device; deep idle states stay allowed"
                }
                std::io::ErrorKind::PermissionDenied => {
                    "it is root's, mode 0600: a udev rule giving the daemon's group rw \
                     (systemd/99-daq-board.rules), and under systemd DeviceAllow=/dev/cpu_dma_latency rw"
                }
                _ => "deep idle states stay allowed",
            };
            return (
                Grant::Refused(format!("cannot open {device}: {e} ({hint})")),
                None,
            );
        }
    };
    match file.write_all(&value.to_ne_bytes()) {
        Ok(()) => (
            Grant::Granted(format!("held at {us} us through {device}")),
            Some(LatencyHold { _file: file }),
        ),
        Err(e) => (
            Grant::Refused(format!("writing {us} to {device} failed: {e}")),
            None,
        ),
    }
}

fn read_proc(path: &str) -> Option<i64> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

/// The kernel's real-time throttling settings.
pub fn rt_throttling() -> Option<(i64, i64)> {
    Some((
        read_proc("/proc/sys/kernel/sched_rt_runtime_us")?,
        read_proc("/proc/sys/kernel/sched_rt_period_us")?,
    ))
}

/// Applies `request` to the calling thread and reports each outcome. The
/// CPU latency QoS lasts as long as the returned hold: keep it for the
/// loop's lifetime.
pub fn apply(request: &RtRequest) -> (RtReport, Option<LatencyHold>) {
    let (cpu_dma_latency, hold) = request
        .cpu_dma_latency_us
        .map_or((Grant::NotRequested, None), hold_cpu_latency);
    let report = RtReport {
        affinity: request.cpu.map_or(Grant::NotRequested, pin),
        memory_lock: if request.lock_memory {
            lock_memory()
        } else {
            Grant::NotRequested
        },
        fifo: request.fifo_priority.map_or(Grant::NotRequested, fifo),
        cpu_dma_latency,
        stack_prefaulted: prefault_stack(request.prefault_stack),
        rt_throttling: rt_throttling(),
    };
    (report, hold)
}

/// What the calling process could get, without changing the calling thread:
/// tried on a short-lived thread (for `--check`).
pub fn probe(request: &RtRequest) -> RtReport {
    let request = request.clone();
    std::thread::spawn(move || {
        // The QoS is asked for and let go at once: the check holds nothing.
        let (report, _released) = apply(&RtRequest {
            lock_memory: false,
            ..request.clone()
        });
        RtReport {
            memory_lock: if request.lock_memory {
                match rlimit(libc::RLIMIT_MEMLOCK) {
                    Some(libc::RLIM_INFINITY) => Grant::Granted("RLIMIT_MEMLOCK unlimited".into()),
                    // SAFETY: geteuid has no preconditions.
                    _ if unsafe { libc::geteuid() } == 0 => Grant::Granted("running as root".into()),
                    other => Grant::Refused(format!(
                        "RLIMIT_MEMLOCK is {} bytes; mlockall of the whole process will likely fail \
                         (systemd: LimitMEMLOCK=infinity)",
                        describe_limit(other)
                    )),
                }
            } else {
                Grant::NotRequested
            },
            ..report
        }
    })
    .join()
    .unwrap_or_else(|_| RtReport {
        affinity: Grant::Refused("probe thread failed".into()),
        fifo: Grant::Refused("probe thread failed".into()),
        memory_lock: Grant::Refused("probe thread failed".into()),
        cpu_dma_latency: Grant::Refused("probe thread failed".into()),
        stack_prefaulted: 0,
        rt_throttling: rt_throttling(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn allowed_list_of_this_thread() -> String {
        // SAFETY: gettid has no preconditions.
        let tid = unsafe { libc::gettid() };
        let status = std::fs::read_to_string(format!("/proc/self/task/{tid}/status")).unwrap();
        status
            .lines()
            .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
            .unwrap()
            .trim()
            .to_owned()
    }

    #[test]
    fn threads_started_off_a_cpu_inherit_it_and_the_starter_gets_its_mask_back() {
        std::thread::spawn(|| {
            let before = allowed_list_of_this_thread();
            let allowed = crate::parse_cpu_list(&before).unwrap();
            let loop_cpu = *allowed.last().unwrap();
            let off = keep_off_cpu(loop_cpu);
            let child = std::thread::spawn(allowed_list_of_this_thread)
                .join()
                .unwrap();
            println!(
                "allowed {before}; off CPU {loop_cpu}: {}; a new thread: {child}",
                off.outcome
            );
            if allowed.len() > 1 {
                assert!(off.outcome.is_granted(), "{}", off.outcome);
                let child_cpus = crate::parse_cpu_list(&child).unwrap();
                assert!(!child_cpus.contains(&loop_cpu), "{child}");
                assert_eq!(child_cpus.len(), allowed.len() - 1, "{child}");
            } else {
                assert!(
                    off.outcome.to_string().contains("the only one"),
                    "{}",
                    off.outcome
                );
                assert_eq!(child, before);
            }
            drop(off);
            assert_eq!(allowed_list_of_this_thread(), before);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_missing_qos_device_is_a_refusal_that_says_why_and_spoils_full_grant() {
        let (grant, hold) = hold_cpu_latency_at("/nonexistent/cpu_dma_latency", 0);
        println!("{grant}");
        assert!(hold.is_none());
        let Grant::Refused(why) = &grant else {
            panic!("{grant}")
        };
        assert!(
            why.starts_with("cannot open /nonexistent/cpu_dma_latency: No such file"),
            "{why}"
        );
        assert!(why.contains("no PM QoS device"), "{why}");
        let report = RtReport {
            affinity: Grant::Granted("CPU 1".into()),
            fifo: Grant::Granted("priority 80".into()),
            memory_lock: Grant::Granted("current and future pages".into()),
            cpu_dma_latency: grant,
            stack_prefaulted: 0,
            rt_throttling: None,
        };
        // What --require-rt judges.
        assert!(!report.fully_granted());
        assert_eq!(report.refusals().len(), 1);
        assert!(report.refusals()[0].starts_with("CPU latency QoS: cannot open"));
        assert!(
            report
                .to_string()
                .contains("CPU latency:  REFUSED: cannot open"),
            "{report}"
        );
    }

    #[test]
    fn the_latency_qos_is_held_while_its_hold_lives_or_its_refusal_named() {
        let (report, hold) = apply(&RtRequest {
            cpu: None,
            fifo_priority: None,
            lock_memory: false,
            prefault_stack: 0,
            cpu_dma_latency_us: Some(0),
        });
        println!("{}", report.cpu_dma_latency);
        match &report.cpu_dma_latency {
            Grant::Granted(what) => {
                assert!(hold.is_some());
                assert!(what.contains("held at 0 us"), "{what}");
                // The device reads back the QoS in force: ours, the strictest.
                let mut now = [0u8; 4];
                std::io::Read::read_exact(&mut File::open(CPU_DMA_LATENCY).unwrap(), &mut now)
                    .unwrap();
                assert_eq!(i32::from_ne_bytes(now), 0);
                assert!(report.fully_granted());
            }
            Grant::Refused(why) => {
                assert!(hold.is_none());
                assert!(why.contains(CPU_DMA_LATENCY), "{why}");
                assert!(!report.fully_granted());
                assert!(report.refusals()[0].starts_with("CPU latency QoS: "));
            }
            Grant::NotRequested => panic!("it was requested"),
        }
    }
}
