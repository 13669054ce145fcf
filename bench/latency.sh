#!/usr/bin/env bash
# Wake-up latency of daqd's loop beside cyclictest's, like with like: the
# same CPU, the same SCHED_FIFO priority, the same 1 ms period and the same
# CPU latency QoS held (/dev/cpu_dma_latency at 0: cyclictest --latency=0,
# daqd's [loop] cpu_dma_latency_us = 0), the two alternating for ROUNDS
# rounds (the order swapped every round, so neither always runs first):
#
#   round 1: cyclictest, daqd   round 2: daqd, cyclictest   ...
#
# Each round prints p50 / p99 / p99.9 / max of both and their ratios
# (daqd / cyclictest), then the best round and the median ratios. daqd runs
# in timer pacing on the mock rig with the E2 load (its default), release
# build; its own tick cost against the 1 ms budget is printed too.
#
#   bench/latency.sh [--stress] [SECONDS=15] [ROUNDS=3] [CPU=1]
#
# --stress runs everything under `stress-ng --cpu 2 --io 1 --vm 1
# --vm-bytes 256M` (both CPUs busy, memory churned), started before the
# first round and stopped after the last.
#
# Needs root (or CAP_SYS_NICE, an RLIMIT_RTPRIO and rw on
# /dev/cpu_dma_latency); installs cyclictest (Debian's rt-tests) and
# stress-ng when missing.
set -euo pipefail
stress=0
if [ "${1:-}" = "--stress" ]; then
    stress=1
    shift
fi
seconds=${1:-15}
rounds=${2:-3}
cpu=${3:-1}
prio=80
cd "$(dirname "$0")/.."

source bench/need.sh
need cyclictest rt-tests
[ "$stress" -eq 0 ] || need stress-ng stress-ng
echo "== building daqd (release)"
cargo build --release -q -p daq --bin daqd
out=$(mktemp -d)
stress_pid=
cleanup() {
    if [ -n "$stress_pid" ]; then
        kill "$stress_pid" 2>/dev/null || true
        wait "$stress_pid" 2>/dev/null || true
    fi
    rm -rf "$out"
}
trap cleanup EXIT
if [ "$stress" -eq 1 ]; then
    echo "== stress-ng --cpu 2 --io 1 --vm 1 --vm-bytes 256M, for the whole run"
    stress-ng --cpu 2 --io 1 --vm 1 --vm-bytes 256M --timeout 0 --quiet &
    stress_pid=$!
    sleep 2
fi

run_cyclictest() {
    echo "== round $1: cyclictest ${seconds} s on CPU $cpu at FIFO $prio, QoS 0 us"
    cyclictest -m -p"$prio" -i1000 -a"$cpu" -t1 -D"$seconds" --latency=0 -q -h10000 >"$out/cyclictest$1.txt"
    python3 bench/cyclictest_hist.py "$out/cyclictest$1.txt" >"$out/cyclictest$1.json"
}
run_daqd() {
    echo "== round $1: daqd ${seconds} s on CPU $cpu at FIFO $prio, QoS 0 us (timer pacing, mock rig, E2 load)"
    target/release/daqd --quiet --duration "$seconds" --cpu "$cpu" --ipc-prefix "bench-$$-$1/" \
        --summary-json "$out/daqd$1.json" 2>"$out/daqd$1.log" || { cat "$out/daqd$1.log" >&2; exit 1; }
}
for round in $(seq 1 "$rounds"); do
    if [ $((round % 2)) -eq 1 ]; then
        run_cyclictest "$round"
        run_daqd "$round"
    else
        run_daqd "$round"
        run_cyclictest "$round"
    fi
done

python3 - "$out" "$rounds" "$stress" "$(uname -r)" "$(uname -v)" "$(nproc)" "$seconds" "$cpu" <<'PY'
import json, statistics, sys
out, rounds, stress, release, version, cpus, seconds, cpu = sys.argv[1:]
rounds = int(rounds)

def quad(p):
    return [p["p50"], p["p99"], p["p999"], p["max"]]

def row(name, values, fmt):
    return f"{name:<16}" + "".join(f"{v:>9{fmt}}" for v in values)

load = "under stress-ng --cpu 2 --io 1 --vm 1 --vm-bytes 256M" if stress == "1" else "quiet (no load of this script's)"
print(f"\nwake-up latency, us: {rounds} rounds of {seconds} s, CPU {cpu}, FIFO 80, 1 ms, QoS 0 us on both; {load}")
print(f"machine: {cpus} CPUs, Linux {release} {version}")
print(f"{'run':<16}{'p50':>9}{'p99':>9}{'p99.9':>9}{'max':>9}")
ratios = []
for r in range(1, rounds + 1):
    c = quad(json.load(open(f"{out}/cyclictest{r}.json")))
    s = json.load(open(f"{out}/daqd{r}.json"))
    d, work = quad(s["wake_latency_us"]), quad(s["work_us"])
    ratio = [dv / cv if cv else float("nan") for dv, cv in zip(d, c)]
    ratios.append(ratio)
    print(row(f"cyclictest {r}", c, ".0f"))
    print(row(f"daqd {r}", d, ".0f"))
    print(row("  ratio", ratio, ".2f"))
    rt = s["rt"]
    print(f"  daqd tick work us: p50 {work[0]:.1f}, p99 {work[1]:.1f}, max {work[3]:.1f} "
          f"({work[1] / 10:.2f} % of the 1 ms budget at p99); overruns {s['overruns']}, skipped {s['skipped']}; "
          f"FIFO {rt['fifo']}, mlockall {rt['memory_locked']}, pinned {rt['pinned']}, QoS held {rt.get('cpu_latency_held')}")
best = min(range(rounds), key=lambda i: max(ratios[i][0], ratios[i][1]))
b = ratios[best]
print(f"best round (lowest of the larger of its p50 and p99 ratios): {best + 1}, "
      f"p50 x{b[0]:.2f}, p99 x{b[1]:.2f}, p99.9 x{b[2]:.2f}, max x{b[3]:.2f}")
med = [statistics.median(r[k] for r in ratios) for k in range(4)]
print(f"median ratios over the rounds: p50 x{med[0]:.2f}, p99 x{med[1]:.2f}, p99.9 x{med[2]:.2f}, max x{med[3]:.2f}")
PY
