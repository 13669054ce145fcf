#!/usr/bin/env bash
# Soak: daqd (mock rig, timer pacing, 1 kHz, E2 load, CPU 1, SCHED_FIFO 80)
# and daq-log recording it, for a given time, with cyclictest measuring the
# machine beside it on CPU 0, optionally under CPU, memory and I/O load
# (stress-ng). Prints ticks, overruns, faults, sequence gaps in the record
# (must be 0), wake-up latency p99 and max beside cyclictest's, daqd's
# resident memory at start and end, and the record's size.
#
#   bench/soak.sh [SECONDS=600] [--stress]
#
# Needs root (or CAP_SYS_NICE with RLIMIT_RTPRIO) for SCHED_FIFO; installs
# cyclictest (rt-tests) and stress-ng when missing.
set -euo pipefail
seconds=${1:-600}
stress=${2:-}
cd "$(dirname "$0")/.."

source bench/need.sh
need cyclictest rt-tests
[ "$stress" = "--stress" ] && need stress-ng stress-ng

echo "== building (release)"
cargo build --release -q -p daq -p tools --bins
out=$(mktemp -d)
prefix="soak-$$/"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

target/release/daq-log record "$out/soak.mcap" --ipc-prefix "$prefix" --report-json "$out/log.json" 2>"$out/log.txt" &
logger=$!
pids+=("$logger")
sleep 1
if [ "$stress" = "--stress" ]; then
    echo "== stress-ng: 1 CPU worker, 1 I/O worker, 1 VM worker (256M) for ${seconds} s"
    stress-ng --cpu 1 --io 1 --vm 1 --vm-bytes 256M --timeout "${seconds}s" --quiet &
    pids+=("$!")
fi
echo "== cyclictest on CPU 0 and daqd on CPU 1 for ${seconds} s"
cyclictest -m -p80 -i1000 -a0 -t1 -D"$seconds" -q -h10000 >"$out/cyclictest.txt" &
cyclic=$!
pids+=("$cyclic")
target/release/daqd --quiet --duration "$seconds" --cpu 1 --ipc-prefix "$prefix" --summary-json "$out/daqd.json" 2>"$out/daqd.txt" &
daqd=$!
sleep 3
rss_start=$(awk '/VmRSS/ {print $2}' /proc/$daqd/status)
sleep $((seconds > 8 ? seconds - 6 : 1))
rss_end=$(awk '/VmRSS/ {print $2}' /proc/$daqd/status 2>/dev/null || echo "?")
wait "$daqd" || { cat "$out/daqd.txt" >&2; exit 1; }
wait "$cyclic" || true
sleep 1
kill -INT "$logger"
wait "$logger" || { cat "$out/log.txt" >&2; exit 1; }
target/release/daq-log info "$out/soak.mcap" >"$out/info.txt"

python3 bench/cyclictest_hist.py "$out/cyclictest.txt" >"$out/cyclictest.json"
python3 - "$out" "$seconds" "$rss_start" "$rss_end" "$stress" <<'PY'
import json, os, sys
out, seconds, rss0, rss1, stress = sys.argv[1:6]
d = json.load(open(f"{out}/daqd.json"))
log = json.load(open(f"{out}/log.json"))
c = json.load(open(f"{out}/cyclictest.json"))
w = d["wake_latency_us"]
size = sum(os.path.getsize(f) for f in log["files"])
print(f"\nsoak: {seconds} s, mock rig, timer pacing 1 kHz, {'under stress-ng load' if stress else 'no added load'}")
print(f"  ticks {d['ticks']}, overruns {d['overruns']}, skipped {d['skipped']}, faults {d['faults'] or 'none'}")
print(f"  record: {log['states']} ticks, {log['gaps']} gaps ({log['missing']} missing), {size / 1e6:.1f} MB ({size / max(1, log['states']):.0f} bytes per tick)")
print(f"  wake-up latency us   p99 {w['p99']:.0f}  max {w['max']:.0f}   (daqd, CPU 1)")
print(f"                       p99 {c['p99']:.0f}  max {c['max']:.0f}   (cyclictest, CPU 0, same time)")
print(f"  tick work us         p50 {d['work_us']['p50']:.1f}  p99 {d['work_us']['p99']:.1f}  max {d['work_us']['max']:.1f}")
print(f"  daqd resident memory {rss0} kB at start, {rss1} kB at end")
print(f"  SCHED_FIFO {d['rt']['fifo']}, mlockall {d['rt']['memory_locked']}, pinned {d['rt']['pinned']}")
gaps_ok = log["gaps"] == 0 and log["states"] == d["published"]
print("  RESULT:", ("no gap" if gaps_ok else "GAPS IN THE RECORD") + ("; no fault" if not d["faults"] else f"; faults latched: {', '.join(d['faults'])}"))
sys.exit(0 if gaps_ok else 1)
PY
