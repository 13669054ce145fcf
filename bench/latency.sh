#!/usr/bin/env bash
# Wake-up latency of daqd's loop beside cyclictest's, measured in one go on
# the same CPU at the same SCHED_FIFO priority, alternating twice:
#   cyclictest, daqd, cyclictest, daqd   (each for SECONDS, 1 ms period)
# and printed as p50 / p99 / p99.9 / max with the daqd/cyclictest ratios, and
# the daemon's own tick cost against its 1 ms budget.
#
#   bench/latency.sh [SECONDS=30] [CPU=1]
#
# Needs root (or CAP_SYS_NICE and an RLIMIT_RTPRIO) for SCHED_FIFO; installs
# cyclictest (Debian's rt-tests) when it is missing.
set -euo pipefail
seconds=${1:-30}
cpu=${2:-1}
prio=80
cd "$(dirname "$0")/.."

source bench/need.sh
need cyclictest rt-tests
echo "== building daqd (release)"
cargo build --release -q -p daq --bins
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for round in 1 2; do
    echo "== round $round: cyclictest ${seconds} s on CPU $cpu at FIFO $prio"
    cyclictest -m -p"$prio" -i1000 -a"$cpu" -t1 -D"$seconds" -q -h10000 >"$out/cyclictest$round.txt"
    echo "== round $round: daqd ${seconds} s on CPU $cpu at FIFO $prio (timer pacing, mock rig, E2 load)"
    target/release/daqd --quiet --duration "$seconds" --cpu "$cpu" --ipc-prefix "bench-$$/" \
        --summary-json "$out/daqd$round.json" 2>"$out/daqd$round.log" || { cat "$out/daqd$round.log" >&2; exit 1; }
done

for r in 1 2; do python3 bench/cyclictest_hist.py "$out/cyclictest$r.txt" >"$out/cyclictest$r.json"; done
python3 - "$out" "$(uname -r)" "$(nproc)" <<'PY'
import json, sys
out, kernel, cpus = sys.argv[1], sys.argv[2], sys.argv[3]

def quad(p):
    return [p["p50"], p["p99"], p["p999"], p["max"]]

print(f"\nwake-up latency, us (kernel {kernel}, {cpus} CPUs)")
print(f"{'run':<16}{'p50':>8}{'p99':>8}{'p99.9':>8}{'max':>9}")
for r in (1, 2):
    c = quad(json.load(open(f"{out}/cyclictest{r}.json")))
    s = json.load(open(f"{out}/daqd{r}.json"))
    d, work = quad(s["wake_latency_us"]), quad(s["work_us"])
    print(f"{'cyclictest ' + str(r):<16}" + "".join(f"{v:>8.0f}" for v in c[:3]) + f"{c[3]:>9.0f}")
    print(f"{'daqd ' + str(r):<16}" + "".join(f"{v:>8.0f}" for v in d[:3]) + f"{d[3]:>9.0f}")
    ratio = [dv / cv if cv else float("nan") for dv, cv in zip(d, c)]
    print(f"{'  ratio':<16}" + "".join(f"{v:>8.2f}" for v in ratio[:3]) + f"{ratio[3]:>9.2f}")
    print(f"  daqd tick work us: p50 {work[0]:.1f}, p99 {work[1]:.1f}, p99.9 {work[2]:.1f}, max {work[3]:.1f} "
          f"({100 * work[1] / 1000:.2f} % of the 1 ms budget at p99); overruns {s['overruns']}, faults {s['faults'] or 'none'}, "
          f"SCHED_FIFO {s['rt']['fifo']}, mlockall {s['rt']['memory_locked']}, pinned {s['rt']['pinned']}")
PY
