//! What the machine can do for a periodic loop, beside what it permits: the
//! kernel's preemption model, CPU isolation, the frequency governor, the
//! SMT sibling and real-time throttling of the loop's CPU, read from
//! `/sys` and `/proc`; and a measured wake-up latency probe, run by the
//! loop's own executor so that it times exactly as the loop does.
//!
//! A file that is missing or unreadable makes its fact "unknown", never an
//! error: containers, VMs and kernels without a feature lack some of them.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::executor::{ExecutorConfig, Flow, LoopStats, Pacing, Periodic, StartError, TickInfo};
use crate::rt_setup::RtReport;

/// How one fact bears on real-time operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// As a real-time machine has it.
    Good,
    /// Costs latency: the text says what to change.
    Warn,
    /// Could not be read.
    Unknown,
}

impl Verdict {
    fn label(self) -> &'static str {
        match self {
            Verdict::Good => "ok  ",
            Verdict::Warn => "WARN",
            Verdict::Unknown => "??  ",
        }
    }
}

/// One fact about the machine and what it means.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fact {
    /// Its bearing.
    pub verdict: Verdict,
    /// What was found, and what to change where it costs latency.
    pub text: String,
}

impl Fact {
    fn new(verdict: Verdict, text: impl Into<String>) -> Self {
        Self {
            verdict,
            text: text.into(),
        }
    }
}

/// The machine's real-time capability, for the loop's CPU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Machine {
    /// The CPU the facts below are about.
    pub cpu: usize,
    /// Whether the loop is pinned to `cpu` (else `cpu` is CPU 0, as an example).
    pub pinned: bool,
    /// The kernel's preemption model.
    pub preemption: Fact,
    /// `isolcpus=` / `/sys/devices/system/cpu/isolated`.
    pub isolated: Fact,
    /// `nohz_full=` / `/sys/devices/system/cpu/nohz_full`.
    pub nohz_full: Fact,
    /// The CPU's frequency governor.
    pub governor: Fact,
    /// The CPU's SMT siblings.
    pub smt: Fact,
    /// `kernel.sched_rt_runtime_us`.
    pub rt_throttling: Fact,
}

impl Machine {
    /// Reads the facts of this machine for the loop's CPU (`None`: not
    /// pinned; CPU 0 stands for it).
    pub fn inspect(loop_cpu: Option<usize>) -> Self {
        Self::inspect_at(Path::new("/"), loop_cpu)
    }

    /// As [`Self::inspect`], with `/sys` and `/proc` under `root`.
    pub fn inspect_at(root: &Path, loop_cpu: Option<usize>) -> Self {
        let read = |path: &str| -> Option<String> {
            let full: PathBuf = root.join(path.trim_start_matches('/'));
            std::fs::read_to_string(full)
                .ok()
                .map(|s| s.trim().to_owned())
        };
        let cpu = loop_cpu.unwrap_or(0);
        let cpu_dir = format!("/sys/devices/system/cpu/cpu{cpu}");
        Self {
            cpu,
            pinned: loop_cpu.is_some(),
            preemption: preemption(
                read("/sys/kernel/realtime").as_deref(),
                read("/proc/sys/kernel/version").as_deref(),
                read("/sys/kernel/debug/sched/preempt").as_deref(),
                read("/proc/cmdline").as_deref(),
            ),
            isolated: isolation(
                "isolated",
                "isolcpus=",
                read("/sys/devices/system/cpu/isolated").as_deref(),
                loop_cpu,
            ),
            nohz_full: isolation(
                "nohz_full",
                "nohz_full=",
                read("/sys/devices/system/cpu/nohz_full").as_deref(),
                loop_cpu,
            ),
            governor: governor(read(&format!("{cpu_dir}/cpufreq/scaling_governor")).as_deref()),
            smt: smt(
                cpu,
                read(&format!("{cpu_dir}/topology/thread_siblings_list")).as_deref(),
            ),
            rt_throttling: throttling(
                read("/proc/sys/kernel/sched_rt_runtime_us").as_deref(),
                read("/proc/sys/kernel/sched_rt_period_us").as_deref(),
            ),
        }
    }

    /// The facts, each with its name.
    pub fn facts(&self) -> [(&'static str, &Fact); 6] {
        [
            ("preemption", &self.preemption),
            ("isolated CPU", &self.isolated),
            ("nohz_full", &self.nohz_full),
            ("governor", &self.governor),
            ("SMT sibling", &self.smt),
            ("RT throttling", &self.rt_throttling),
        ]
    }
}

impl fmt::Display for Machine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.pinned {
            write!(f, "machine, for the loop's CPU {}:", self.cpu)?;
        } else {
            write!(
                f,
                "machine (the loop is not pinned, [loop] cpu; CPU {} shown):",
                self.cpu
            )?;
        }
        for (name, fact) in self.facts() {
            write!(f, "\n  {name:<14} {} {}", fact.verdict.label(), fact.text)?;
        }
        Ok(())
    }
}

/// Refuses a loop CPU that is not online on this machine, in one line
/// naming the CPUs that are: from `/sys/devices/system/cpu/online`, or where
/// that is unreadable from the calling thread's affinity
/// (`sched_getaffinity`). Where neither can be read it is not refused (the
/// pinning reports what the kernel says).
///
/// A configuration may be checked on another machine: this is the start's
/// check (and `--check`'s), not the configuration's.
pub fn cpu_online(cpu: usize) -> Result<(), String> {
    cpu_online_at(Path::new("/"), cpu)
}

/// As [`cpu_online`], with `/sys` under `root`.
pub fn cpu_online_at(root: &Path, cpu: usize) -> Result<(), String> {
    let online = std::fs::read_to_string(root.join("sys/devices/system/cpu/online"))
        .ok()
        .and_then(|text| Some((parse_cpu_list(&text)?, text.trim().to_owned())))
        .filter(|(cpus, _)| !cpus.is_empty());
    if let Some((cpus, text)) = online {
        return if cpus.contains(&cpu) {
            Ok(())
        } else {
            Err(format!(
                "CPU {cpu} is not online on this machine (online: {text})"
            ))
        };
    }
    let Some(set) = crate::rt_setup::thread_affinity() else {
        return Ok(());
    };
    // SAFETY: CPU_ISSET only reads the set; `cpu` is checked below CPU_SETSIZE.
    if cpu < libc::CPU_SETSIZE as usize && unsafe { libc::CPU_ISSET(cpu, &set) } {
        Ok(())
    } else {
        Err(format!(
            "CPU {cpu} is not online on this machine (online, as far as this process may run: {}; /sys/devices/system/cpu/online unreadable)",
            crate::rt_setup::cpu_list(&set)
        ))
    }
}

/// Parses a Linux CPU list (`0-2,5`); `None` where it is not one.
pub fn parse_cpu_list(text: &str) -> Option<Vec<usize>> {
    let text = text.trim();
    if text.is_empty() || text == "(null)" {
        return Some(Vec::new());
    }
    let mut cpus = Vec::new();
    for part in text.split(',') {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (usize, usize) = (a.trim().parse().ok()?, b.trim().parse().ok()?);
                if b < a || b - a > 4096 {
                    return None;
                }
                cpus.extend(a..=b);
            }
            None => cpus.push(part.trim().parse().ok()?),
        }
    }
    Some(cpus)
}

fn preemption(
    realtime: Option<&str>,
    version: Option<&str>,
    dynamic_mode: Option<&str>,
    cmdline: Option<&str>,
) -> Fact {
    if realtime == Some("1") {
        return Fact::new(Verdict::Good, "PREEMPT_RT (/sys/kernel/realtime is 1)");
    }
    let Some(version) = version else {
        return Fact::new(
            Verdict::Unknown,
            "unknown (/proc/sys/kernel/version, uname -v, unreadable)",
        );
    };
    let words: Vec<&str> = version.split_whitespace().collect();
    if words.contains(&"PREEMPT_RT") {
        return Fact::new(Verdict::Good, format!("PREEMPT_RT (uname -v: {version})"));
    }
    let advice = "not PREEMPT_RT: stalls of milliseconds are to be expected (a PREEMPT_RT kernel, e.g. Debian's linux-image-rt-amd64)";
    if words.contains(&"PREEMPT_DYNAMIC") {
        // debugfs shows the modes with the current one in parentheses.
        let mode = dynamic_mode
            .and_then(|m| {
                m.split_whitespace()
                    .find(|w| w.starts_with('(') && w.ends_with(')'))
                    .map(|w| w.trim_matches(|c| c == '(' || c == ')').to_owned())
            })
            .or_else(|| {
                cmdline?
                    .split_whitespace()
                    .find_map(|w| w.strip_prefix("preempt="))
                    .map(|m| format!("{m}, from preempt= on the command line"))
            })
            .unwrap_or_else(|| {
                "unknown: /sys/kernel/debug/sched/preempt unreadable, no preempt= on the command line"
                    .to_owned()
            });
        return Fact::new(
            Verdict::Warn,
            format!("PREEMPT_DYNAMIC (mode {mode}); {advice}"),
        );
    }
    if words.contains(&"PREEMPT") {
        return Fact::new(Verdict::Warn, format!("PREEMPT (full); {advice}"));
    }
    Fact::new(
        Verdict::Warn,
        format!("no forced preemption (voluntary or none); {advice}"),
    )
}

fn isolation(file: &str, param: &str, text: Option<&str>, loop_cpu: Option<usize>) -> Fact {
    let Some(text) = text else {
        return Fact::new(
            Verdict::Unknown,
            format!("unknown (/sys/devices/system/cpu/{file} unreadable; a kernel without it)"),
        );
    };
    let Some(cpus) = parse_cpu_list(text) else {
        return Fact::new(
            Verdict::Unknown,
            format!("unknown (/sys/devices/system/cpu/{file} reads {text:?})"),
        );
    };
    match loop_cpu {
        None => Fact::new(
            Verdict::Warn,
            format!(
                "{} ({file}); the loop is not pinned, so none of it is the loop's ([loop] cpu)",
                describe_cpus(&cpus)
            ),
        ),
        Some(cpu) if cpus.contains(&cpu) => {
            Fact::new(Verdict::Good, format!("CPU {cpu} is one ({file}: {text})"))
        }
        Some(cpu) if cpus.is_empty() => Fact::new(
            Verdict::Warn,
            format!(
                "no CPU is; CPU {cpu} is shared with everything else (kernel command line: {param}{cpu})"
            ),
        ),
        Some(cpu) => Fact::new(
            Verdict::Warn,
            format!("CPUs {text} are, but not the loop's CPU {cpu} ([loop] cpu, or {param}{cpu})"),
        ),
    }
}

fn describe_cpus(cpus: &[usize]) -> String {
    if cpus.is_empty() {
        "no CPU".to_owned()
    } else {
        let list: Vec<String> = cpus.iter().map(usize::to_string).collect();
        format!("CPUs {}", list.join(","))
    }
}

fn governor(text: Option<&str>) -> Fact {
    match text {
        None => Fact::new(
            Verdict::Unknown,
            "unknown (no cpufreq: a VM, or the firmware sets the frequency)",
        ),
        Some("performance") => Fact::new(Verdict::Good, "performance"),
        Some(other) => Fact::new(
            Verdict::Warn,
            format!(
                "{other}: frequency changes add latency (cpupower frequency-set -g performance)"
            ),
        ),
    }
}

fn smt(cpu: usize, text: Option<&str>) -> Fact {
    let Some(cpus) = text.and_then(parse_cpu_list) else {
        return Fact::new(
            Verdict::Unknown,
            format!("unknown (cpu{cpu}/topology/thread_siblings_list unreadable)"),
        );
    };
    let others: Vec<usize> = cpus.into_iter().filter(|c| *c != cpu).collect();
    if others.is_empty() {
        Fact::new(Verdict::Good, format!("none: CPU {cpu} has its core alone"))
    } else {
        Fact::new(
            Verdict::Warn,
            format!(
                "CPU {cpu} shares its core with {}: work there slows the loop (keep it idle, isolate both, or SMT off)",
                describe_cpus(&others)
            ),
        )
    }
}

fn throttling(runtime: Option<&str>, period: Option<&str>) -> Fact {
    let parse = |t: Option<&str>| t.and_then(|t| t.parse::<i64>().ok());
    match (parse(runtime), parse(period)) {
        (Some(-1), _) => Fact::new(
            Verdict::Good,
            "off (sched_rt_runtime_us = -1): nothing stops a runaway real-time thread",
        ),
        (Some(runtime), Some(period)) => Fact::new(
            Verdict::Good,
            format!(
                "{runtime} us of every {period} us: real-time threads are stopped for the rest (the loop needs about 1 %)"
            ),
        ),
        _ => Fact::new(
            Verdict::Unknown,
            "unknown (/proc/sys/kernel/sched_rt_* unreadable)",
        ),
    }
}

/// A measured wake-up latency probe: a loop of empty ticks, timed as the
/// loop is (absolute deadlines, the same CPU, priority and latency QoS).
#[derive(Debug)]
pub struct LatencyProbe {
    /// What the probe's thread was granted.
    pub rt: RtReport,
    /// The period it ran at, ns.
    pub period_ns: u64,
    /// Its figures: `wake` is the wake-up latency of every tick.
    pub stats: LoopStats,
    /// The most deadlines missed in a row, counted as the loop counts them
    /// for its timing fault (overruns in a row, or the deadlines one late
    /// wake-up skipped).
    pub missed_in_a_row: u64,
}

struct EmptyTicks {
    left: u64,
    missed_in_a_row: u64,
}

impl Periodic for EmptyTicks {
    type Output = u64;

    fn tick(&mut self, info: &TickInfo, _: &LoopStats) -> Flow {
        self.missed_in_a_row = self
            .missed_in_a_row
            .max(u64::from(info.consecutive_overruns))
            .max(info.skipped);
        self.left = self.left.saturating_sub(1 + info.skipped);
        if self.left == 0 {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }

    fn finish(self, _: &LoopStats) -> u64 {
        self.missed_in_a_row
    }
}

/// Runs empty ticks for `seconds` at `config`'s period, in timer pacing, on
/// a thread set up as `config` asks (CPU, SCHED_FIFO, latency QoS; memory
/// is not locked, an empty tick touches none), and measures them.
pub fn measure_latency(config: &ExecutorConfig, seconds: f64) -> Result<LatencyProbe, StartError> {
    let period_ns = config.period_ns.max(1);
    let ticks = ((seconds.max(0.0) * 1e9) / period_ns as f64)
        .ceil()
        .max(1.0) as u64;
    let mut probe = config.clone();
    probe.pacing = Pacing::Timer;
    probe.require_rt = false;
    probe.rt.lock_memory = false;
    probe.rt.prefault_stack = 0;
    probe.thread_name = format!("{}-probe", config.thread_name);
    let running = crate::executor::spawn(probe, move |_| {
        Ok(EmptyTicks {
            left: ticks,
            missed_in_a_row: 0,
        })
    })?;
    let rt = running.rt().clone();
    let done = running.join().map_err(StartError::Setup)?;
    Ok(LatencyProbe {
        rt,
        period_ns,
        stats: done.stats,
        missed_in_a_row: done.output,
    })
}

impl fmt::Display for LatencyProbe {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [p50, p99, p999] = self.stats.wake.quantiles_us([0.5, 0.99, 0.999]);
        write!(
            f,
            "wake-up latency over {} ticks of {} us: p50 {p50:.0} us, p99 {p99:.0} us, p99.9 {p999:.0} us, max {:.0} us; \
             {} deadlines missed ({} late wake-ups), at most {} in a row",
            self.stats.ticks,
            self.period_ns / 1000,
            self.stats.wake.max_ns() as f64 / 1000.0,
            self.stats.skipped,
            self.stats.overruns,
            self.missed_in_a_row
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt_setup::RtRequest;

    #[test]
    fn cpu_lists_parse_as_linux_writes_them() {
        assert_eq!(parse_cpu_list("0-2,5\n"), Some(vec![0, 1, 2, 5]));
        assert_eq!(parse_cpu_list(""), Some(vec![]));
        assert_eq!(parse_cpu_list("(null)"), Some(vec![]));
        assert_eq!(parse_cpu_list("3"), Some(vec![3]));
        assert_eq!(parse_cpu_list("2-1"), None);
        assert_eq!(parse_cpu_list("x"), None);
    }

    #[test]
    fn a_cpu_that_is_not_online_is_refused_naming_the_online_ones() {
        let root = std::env::temp_dir().join(format!("rt-loop-online-{}", std::process::id()));
        let online = root.join("sys/devices/system/cpu/online");
        std::fs::create_dir_all(online.parent().unwrap()).unwrap();
        std::fs::write(&online, "0-1\n").unwrap();
        assert_eq!(cpu_online_at(&root, 0), Ok(()));
        assert_eq!(cpu_online_at(&root, 1), Ok(()));
        assert_eq!(
            cpu_online_at(&root, 5),
            Err("CPU 5 is not online on this machine (online: 0-1)".to_owned())
        );
        std::fs::write(&online, "0,2-3\n").unwrap();
        assert!(
            cpu_online_at(&root, 1)
                .unwrap_err()
                .contains("(online: 0,2-3)")
        );
        assert_eq!(cpu_online_at(&root, 3), Ok(()));
        // Without the file: this process's affinity, which has at least
        // the CPU it runs on and never CPU_SETSIZE.
        std::fs::remove_file(&online).unwrap();
        let beyond = libc::CPU_SETSIZE as usize;
        let e = cpu_online_at(&root, beyond).unwrap_err();
        assert!(
            e.starts_with(&format!(
                "CPU {beyond} is not online on this machine (online, as far as this process may run: "
            )),
            "{e}"
        );
        // SAFETY: sched_getcpu has no preconditions.
        let here = unsafe { libc::sched_getcpu() };
        assert!(here >= 0);
        assert_eq!(cpu_online_at(&root, here as usize), Ok(()));
        // And this machine's own file, whatever it holds, has CPU_SETSIZE out.
        assert!(cpu_online(beyond).is_err());
        let _ = std::fs::remove_dir_all(root);
    }

    #[test]
    fn missing_files_are_unknown_not_an_error() {
        let empty = std::env::temp_dir().join(format!("rt-loop-nosys-{}", std::process::id()));
        std::fs::create_dir_all(&empty).unwrap();
        let machine = Machine::inspect_at(&empty, Some(1));
        for (name, fact) in machine.facts() {
            assert_eq!(fact.verdict, Verdict::Unknown, "{name}: {}", fact.text);
            assert!(fact.text.starts_with("unknown"), "{name}: {}", fact.text);
        }
        println!("{machine}");
        let _ = std::fs::remove_dir_all(empty);
    }

    #[test]
    fn a_tuned_machine_reads_as_good_and_an_untuned_one_says_what_to_change() {
        let root = std::env::temp_dir().join(format!("rt-loop-sys-{}", std::process::id()));
        let put = |path: &str, text: &str| {
            let full = root.join(path);
            std::fs::create_dir_all(full.parent().unwrap()).unwrap();
            std::fs::write(full, text).unwrap();
        };
        put("sys/kernel/realtime", "1\n");
        put("sys/devices/system/cpu/isolated", "1\n");
        put("sys/devices/system/cpu/nohz_full", "1-3\n");
        put(
            "sys/devices/system/cpu/cpu1/cpufreq/scaling_governor",
            "performance\n",
        );
        put(
            "sys/devices/system/cpu/cpu1/topology/thread_siblings_list",
            "1\n",
        );
        put("proc/sys/kernel/sched_rt_runtime_us", "950000\n");
        put("proc/sys/kernel/sched_rt_period_us", "1000000\n");
        let tuned = Machine::inspect_at(&root, Some(1));
        for (name, fact) in tuned.facts() {
            assert_eq!(fact.verdict, Verdict::Good, "{name}: {}", fact.text);
        }
        std::fs::remove_file(root.join("sys/kernel/realtime")).unwrap();
        put(
            "proc/sys/kernel/version",
            "#1 SMP PREEMPT_DYNAMIC Debian 6.1\n",
        );
        put(
            "sys/kernel/debug/sched/preempt",
            "none voluntary (full) lazy\n",
        );
        put("sys/devices/system/cpu/isolated", "\n");
        put(
            "sys/devices/system/cpu/cpu1/cpufreq/scaling_governor",
            "schedutil\n",
        );
        put(
            "sys/devices/system/cpu/cpu1/topology/thread_siblings_list",
            "1,5\n",
        );
        let untuned = Machine::inspect_at(&root, Some(1));
        println!("{untuned}");
        assert_eq!(untuned.preemption.verdict, Verdict::Warn);
        assert!(
            untuned
                .preemption
                .text
                .starts_with("PREEMPT_DYNAMIC (mode full)"),
            "{}",
            untuned.preemption.text
        );
        assert!(
            untuned.isolated.text.contains("isolcpus=1"),
            "{}",
            untuned.isolated.text
        );
        assert!(
            untuned.governor.text.starts_with("schedutil"),
            "{}",
            untuned.governor.text
        );
        assert!(
            untuned.smt.text.contains("with CPUs 5"),
            "{}",
            untuned.smt.text
        );
        let _ = std::fs::remove_dir_all(root);
    }

    #[test]
    fn the_probe_counts_every_deadline_of_its_time() {
        let config = ExecutorConfig {
            period_ns: 1_000_000,
            pacing: Pacing::Device,
            spin_ns: 0,
            rt: RtRequest {
                cpu: None,
                fifo_priority: None,
                lock_memory: false,
                prefault_stack: 0,
                cpu_dma_latency_us: None,
            },
            require_rt: false,
            thread_name: "test".into(),
        };
        let probe = measure_latency(&config, 0.2).unwrap();
        println!("{probe}");
        // Ticks run and deadlines skipped cover the 200 deadlines (the
        // last late wake-up may skip past them).
        assert!(probe.stats.ticks + probe.stats.skipped >= 200, "{probe}");
        assert_eq!(probe.stats.wake.count(), probe.stats.ticks);
        assert!(probe.missed_in_a_row <= probe.stats.skipped);
    }
}
