#!/usr/bin/env bash
# The serial path under time: daqd (serial driver, device pacing, CPU 1,
# SCHED_FIFO 80) against daq-board-sim (its clock at SCHED_FIFO 70) over a
# pseudo-terminal, E2 on the emulator's plant, with cyclictest on CPU 0 at
# the same time as the machine's baseline. Prints the daemon's ticks,
# faults and link figures, the board's answer time (a sample out to the
# command that answers it in) and both wake-up latencies.
#
#   bench/serial.sh [SECONDS=30] [FLIP_RATE=0]
#
# Needs root (or CAP_SYS_NICE with RLIMIT_RTPRIO) for SCHED_FIFO; installs
# cyclictest (rt-tests) when missing.
set -euo pipefail
seconds=${1:-30}
flips=${2:-0}
cd "$(dirname "$0")/.."
case "$seconds" in
  ''|*[!0-9]*) echo "bench/serial.sh: SECONDS must be a whole number, got '$seconds'" >&2; exit 2 ;;
esac
source bench/need.sh
need cyclictest rt-tests

echo "== building (release)"
cargo build --release -q -p daq --bin daqd -p tools --bin daq-board-sim
out=$(mktemp -d)
link="$out/daq-board"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

target/release/daq-board-sim --link "$link" --quiet --flip-rate "$flips" --duration $((seconds + 3)) >"$out/sim.txt" 2>&1 &
sim=$!
pids+=("$sim")
for _ in $(seq 50); do [ -e "$link" ] && break; sleep 0.1; done
echo "== cyclictest on CPU 0, daqd on CPU 1 against the emulator for ${seconds} s (bit flips ${flips} per byte)"
cyclictest -m -p80 -i1000 -a0 -t1 -D"$seconds" -q -h10000 >"$out/cyclictest.txt" &
pids+=("$!")
target/release/daqd --driver serial --port "$link" --quiet --duration "$seconds" --cpu 1 \
    --ipc-prefix "serial-$$/" --summary-json "$out/daqd.json" 2>"$out/daqd.txt" \
    || { cat "$out/daqd.txt" >&2; exit 1; }
wait "$sim" || true
python3 bench/cyclictest_hist.py "$out/cyclictest.txt" >"$out/cyclictest.json"
answer=$(grep "samples answered" "$out/sim.txt" || echo "daq-board-sim: no answer figures")
python3 - "$out" "$seconds" "$flips" "$answer" <<'PY'
import json, sys
out, seconds, flips, answer = sys.argv[1:5]
d = json.load(open(f"{out}/daqd.json"))
c = json.load(open(f"{out}/cyclictest.json"))
l, w, k = d["link"], d["wake_latency_us"], d["work_us"]
print(f"\nserial path: {seconds} s, E2, bit flips {flips} per byte")
print(f"  ticks {d['ticks']}, faults {', '.join(d['faults']) or 'none'}, final state {d['final_state']}")
print(f"  link: {l['frames']} frames, {l['crc_errors']} CRC errors, {l['framing_errors']} framing errors, "
      f"{l['lost_samples']} samples lost, {l['late_samples']} late, {l['board_faults']} board faults")
print(f"  {answer.removeprefix('daq-board-sim: ')}")
print(f"  tick work us            p50 {k['p50']:.0f}  p99 {k['p99']:.0f}  max {k['max']:.0f}")
print(f"  wake-up us, daqd        p99 {w['p99']:.0f}  max {w['max']:.0f}   (jitter against the board's clock, CPU 1)")
print(f"  wake-up us, cyclictest  p99 {c['p99']:.0f}  max {c['max']:.0f}   (CPU 0, same time)")
PY
