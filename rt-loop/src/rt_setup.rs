//! Asking Linux for real-time conditions, and saying which were granted.
//!
//! Each request (CPU affinity, SCHED_FIFO, mlockall, a pre-faulted stack) is
//! tried on the calling thread; a refusal is reported with its reason, never
//! hidden, so that the caller can go on degraded or refuse to run.

use std::fmt;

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
}

impl Default for RtRequest {
    fn default() -> Self {
        Self {
            cpu: None,
            fifo_priority: Some(80),
            lock_memory: true,
            prefault_stack: 256 * 1024,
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
    /// Bytes of stack pre-faulted.
    pub stack_prefaulted: usize,
    /// `kernel.sched_rt_runtime_us` and `sched_rt_period_us`: real-time
    /// throttling (runtime -1 means none).
    pub rt_throttling: Option<(i64, i64)>,
}

impl RtReport {
    /// Whether everything asked for was granted.
    pub fn fully_granted(&self) -> bool {
        !(self.affinity.is_refused() || self.fifo.is_refused() || self.memory_lock.is_refused())
    }

    /// The refusals, one line each.
    pub fn refusals(&self) -> Vec<String> {
        [
            ("CPU affinity", &self.affinity),
            ("SCHED_FIFO", &self.fifo),
            ("mlockall", &self.memory_lock),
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

/// Applies `request` to the calling thread and reports each outcome.
pub fn apply(request: &RtRequest) -> RtReport {
    RtReport {
        affinity: request.cpu.map_or(Grant::NotRequested, pin),
        memory_lock: if request.lock_memory {
            lock_memory()
        } else {
            Grant::NotRequested
        },
        fifo: request.fifo_priority.map_or(Grant::NotRequested, fifo),
        stack_prefaulted: prefault_stack(request.prefault_stack),
        rt_throttling: rt_throttling(),
    }
}

/// What the calling process could get, without changing the calling thread:
/// tried on a short-lived thread (for `--check`).
pub fn probe(request: &RtRequest) -> RtReport {
    let request = request.clone();
    std::thread::spawn(move || {
        let report = apply(&RtRequest {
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
        stack_prefaulted: 0,
        rt_throttling: rt_throttling(),
    })
}
