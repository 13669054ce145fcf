#!/usr/bin/env python3
"""The balance_rig package's speed, measured and printed (not a test):

1. reading a 10-minute 1 kHz record (made here: daqd in lockstep with
   --record) into a pandas DataFrame with ``balance_rig.read_record``,
   against the official ``mcap`` Python reader plus ``json.loads`` of each
   message of the same file into the same DataFrame: ticks/s and peak
   memory (each in a process of its own, its peak resident set);
2. the live subscription from Python for 60 s, the daemon in timer pacing
   at 1 kHz: ticks received per second, lost (gaps), and the delay from a
   tick's time to its arrival in Python (both CLOCK_MONOTONIC), beside
   what the daemon itself ran in the same window (its ticks and the
   deadlines it skipped, from the ticks' own counters) and its own run
   summary (daqd --summary-json): what Python lost against what the loop
   lost.

It first prints the machine (CPUs, model), the load average (again after
each part: the machine may be shared), and which builds it measures (the
package optimised or not, the daqd binary).

    python3 tools/python/bench/speed.py [--minutes 10] [--live-seconds 60] [--record FILE] [--only read|live]

Needs the workspace's daqd ($DAQ_BIN_DIR, else target/debug) and
``pip install mcap``. Figures go to standard output.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
DAQD = Path(os.environ.get("DAQ_BIN_DIR", REPO / "target" / "debug")) / "daqd"
CONFIG = '[loop]\npacing = "{pacing}"\npriority = 0\nlock_memory = false\n[supervisor]\ntiming_fault_ticks = 1000\n'

READ_OURS = """
import resource, sys, time
import balance_rig as br
cpu = lambda: sum(resource.getrusage(resource.RUSAGE_SELF)[:2])
t, c = time.perf_counter(), cpu()
rec = br.read_record(sys.argv[1])
dt, dc = time.perf_counter() - t, cpu() - c
print(len(rec.ticks), dt, dc, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
      rec.ticks.memory_usage(deep=True).sum())
"""

READ_MCAP = """
import json, resource, sys, time
import numpy as np, pandas as pd
from mcap.reader import make_reader
import balance_rig as br
cpu = lambda: sum(resource.getrusage(resource.RUSAGE_SELF)[:2])
t, c = time.perf_counter(), cpu()
rows = []
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(topics=["rig/state"]):
        rows.append(json.loads(message.data))
# The same columns as the CSV export's, from the decoded messages.
t0 = rows[0]["time_ns"]
nan = float("nan")
col = lambda k: np.array([nan if r[k] is None else r[k] for r in rows], dtype=float)
cols = {"seq": np.array([r["seq"] for r in rows]), "t_s": (np.array([r["time_ns"] for r in rows]) - t0) * 1e-9,
        "state": np.array([r["state"] for r in rows]), "faults": np.array([r["faults"] for r in rows]),
        "counts": np.array([r["counts"] for r in rows]),
        "q_rad": col("q"), "qd_rad_s": col("qd"), "u_N_m": col("u"), "tau_hat_N_m": col("tau_hat"),
        "v_cmd_V": col("v_cmd"), "v_applied_V": col("v_applied"), "pxc_m": col("pxc"), "pxm_m": col("pxm"),
        "pym_m": col("pym")}
for i in range(4):
    cols[f"cell{i}_N"] = np.array([r["cell_force"][i] for r in rows], dtype=float)
for i in range(4):
    cols[f"cell{i}_raw"] = np.array([r["cell_raw"][i] for r in rows])
cols["flags"] = np.array([r["flags"] for r in rows])
cols["wake_latency_us"] = np.array([r["wake_latency_ns"] for r in rows]) * 1e-3
for ours, theirs in (("true_q_rad", "truth_q"), ("true_qd_rad_s", "truth_qd"), ("true_tau_p_N_m", "truth_tau_p"), ("true_zmp_m", "truth_zmp")):
    cols[ours] = col(theirs)
df = pd.DataFrame(cols)
dt, dc = time.perf_counter() - t, cpu() - c
assert list(df.columns) == list(br.CSV_COLUMNS)
print(len(df), dt, dc, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, df.memory_usage(deep=True).sum())
"""


def measure(program: str, path: Path) -> tuple[int, float, float, float, float]:
    out = subprocess.run([sys.executable, "-c", program, str(path)], capture_output=True, text=True, cwd="/")
    if out.returncode != 0:
        sys.exit(f"speed.py: reading {path} failed: {out.stderr}")
    ticks, seconds, cpu, rss_kib, frame_bytes = out.stdout.split()
    return int(ticks), float(seconds), float(cpu), int(rss_kib) / 1024, int(frame_bytes) / 1e6


def load() -> str:
    """The load average over 1, 5 and 15 minutes."""
    return "load average {:.2f}, {:.2f}, {:.2f}".format(*os.getloadavg())


def machine() -> None:
    """What is measured on what: the CPUs, the load, the builds."""
    import balance_rig as br

    model = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo")
                  if line.startswith("model name")), "unknown CPU")
    print(f"machine: {os.cpu_count()} CPUs ({model}), {load()}")
    build = ("optimised" if br._native.OPTIMISED
             else "UNOPTIMISED (a dev build: pip install ./tools/python builds the optimised one)")
    print(f"builds: balance_rig {build} from {Path(br.__file__).parent}; daqd {DAQD}")


def record(minutes: float, folder: Path) -> Path:
    path = folder / "ten-minutes.mcap"
    (folder / "lockstep.toml").write_text(CONFIG.format(pacing="lockstep"))
    t = time.perf_counter()
    subprocess.run([DAQD, "--config", folder / "lockstep.toml", "--ipc-prefix", f"speed-rec-{os.getpid()}/",
                    "--duration", str(minutes * 60), "--record", path], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    print(f"record: {minutes:g} min at 1 kHz in lockstep, {path.stat().st_size / 1e6:.1f} MB, made in {time.perf_counter() - t:.1f} s")
    return path


def live(seconds: float, folder: Path) -> None:
    import numpy as np

    import balance_rig as br

    (folder / "timer.toml").write_text(CONFIG.format(pacing="timer"))
    prefix = f"speed-live-{os.getpid()}/"
    summary = folder / "daqd-summary.json"
    daqd = subprocess.Popen([DAQD, "--config", folder / "timer.toml", "--ipc-prefix", prefix,
                             "--duration", str(seconds + 30), "--summary-json", summary],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        rig = br.Rig(prefix)
        for _ in range(200):
            try:
                rig.status(timeout=1.0)
                break
            except br.NoDaemonError:
                time.sleep(0.1)
        sub = rig.subscribe()
        sub.receive(timeout=1.0)  # what was queued before the window
        first_seq = last_seq = None
        skipped, delays, end = 0, [], time.monotonic() + seconds
        started = time.monotonic()
        while time.monotonic() < end:
            batch = sub.receive(timeout=1.0)
            now = time.monotonic_ns()
            if len(batch):
                delays.append(now - batch["time_ns"].astype(np.int64))
                skipped += int(batch["skipped"].sum())
                first_seq = int(batch["seq"][0]) if first_seq is None else first_seq
                last_seq = int(batch["seq"][-1])
        window = time.monotonic() - started
        all_delays = np.concatenate(delays) / 1e6
        ran = last_seq - first_seq + 1
        received = sum(len(d) for d in delays)
        print(f"live: daqd in the {window:.1f} s window: ran {ran} ticks (seq {first_seq}..{last_seq}), "
              f"skipped {skipped} deadlines ({ran + skipped} of {window * 1000:.0f} at 1 kHz)")
        print(f"live: Python in the same window: received {received} of the daemon's {ran} ticks "
              f"({received / window:,.0f} ticks/s), lost {ran - received} ({sub.lost} counted by the "
              f"subscription, in {sub.gaps} gaps)")
        print(f"live: tick-to-Python delay p50 {np.percentile(all_delays, 50):.3f} ms, "
              f"p99 {np.percentile(all_delays, 99):.3f} ms, p99.9 {np.percentile(all_delays, 99.9):.3f} ms, "
              f"worst {all_delays.max():.3f} ms")
        print(f"load: {load()} after the live window")
    finally:
        daqd.send_signal(2)
        daqd.wait(timeout=60)
    s = json.loads(summary.read_text())
    print(f"live: daqd's own summary of its whole run ({s['wall_s']:.1f} s, start and stop included): "
          f"{s['ticks']} ticks, {s['skipped']} deadlines skipped, {s['overruns']} overruns, wake latency "
          f"p99 {s['wake_latency_us']['p99']:.0f} us, max {s['wake_latency_us']['max']:.0f} us; "
          f"real time: {'SCHED_FIFO' if s['rt']['fifo'] else 'not SCHED_FIFO'}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="the record's length (default 10)")
    parser.add_argument("--live-seconds", type=float, default=60.0, help="the live measurement's (default 60)")
    parser.add_argument("--record", type=Path, help="read this record instead of making one")
    parser.add_argument("--only", choices=("read", "live"), help="measure only this")
    args = parser.parse_args()
    if not args.minutes > 0:
        parser.error(f"--minutes: expected minutes above 0, got {args.minutes}")
    if not args.live_seconds > 0:
        parser.error(f"--live-seconds: expected seconds above 0, got {args.live_seconds}")
    if args.record and not args.record.is_file():
        parser.error(f"--record: expected a record file, got {args.record} (no such file)")
    if not DAQD.is_file():
        sys.exit(f"speed.py: {DAQD} is not built (cargo build --workspace, or set DAQ_BIN_DIR)")
    machine()
    with tempfile.TemporaryDirectory(prefix="balance-rig-speed-") as tmp:
        if args.only != "live":
            read(args, Path(tmp))
        if args.only != "read":
            live(args.live_seconds, Path(tmp))
    return 0


def read(args: argparse.Namespace, tmp: Path) -> None:
    """The record, read both ways."""
    path = args.record if args.record else record(args.minutes, tmp)
    if args.record:
        print(f"record: {path}, {path.stat().st_size / 1e6:.1f} MB")
    size_mb = path.stat().st_size / 1e6
    for name, program in (("balance_rig.read_record", READ_OURS), ("mcap + json.loads", READ_MCAP)):
        ticks, seconds, cpu, rss, frame_mb = measure(program, path)
        print(f"read: {name}: {ticks} ticks into a DataFrame in {seconds:.2f} s ({cpu:.2f} s of CPU), "
              f"{ticks / seconds:,.0f} ticks/s ({ticks / cpu:,.0f} per CPU second), peak RSS {rss:.0f} MB "
              f"({rss / size_mb:.1f} times the {size_mb:.1f} MB file; the DataFrame {frame_mb:.0f} MB)")
        print(f"load: {load()} after {name}")


if __name__ == "__main__":
    sys.exit(main())
