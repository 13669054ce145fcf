#!/usr/bin/env bash
# Regenerates the golden records that tools/tests/resim_golden.rs
# re-simulates bit for bit (docs/resim.md). Each is short (2-4 s) and made
# by the daemon itself:
#
#   e1.mcap e2.mcap e3.mcap   daqd in lockstep, the paper's scenarios
#   timer-commands.mcap       daqd timer-paced on the mock, with commands:
#                             compensation off, controller operational,
#                             disarm, stand-up, arm, compensation on,
#                             place-mass, clear-masses
#   serial.mcap               daqd device-paced against daq-board-sim
#
#   tests/golden/make.sh      (from anywhere; builds what it runs, debug)
set -euo pipefail
cd "$(dirname "$0")/../.."
out=tests/golden
cargo build -q -p daq --bin daqd --bin daqctl -p tools --bin daq-board-sim
bin=target/debug
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
}
trap cleanup EXIT

for e in ${ONLY:-e1 e2 e3}; do
    rm -f "$out/$e.mcap"
    "$bin/daqd" --pacing lockstep --scenario "$e" --duration 2 --quiet \
        --ipc-prefix "golden_${e}_$$_" --record "$out/$e.mcap"
    echo "== $out/$e.mcap"
done

rm -f "$out/timer-commands.mcap"
prefix="golden_timer_$$_"
"$bin/daqd" --duration 4 --quiet --ipc-prefix "$prefix" --record "$out/timer-commands.mcap" &
daqd_pid=$!
pids+=("$daqd_pid")
# A refusal is part of the record too (it has no event): never fatal here.
ctl() { "$bin/daqctl" --ipc-prefix "$prefix" "$@" || true; sleep 0.2; }
sleep 0.8
ctl compensation off
ctl controller operational
ctl disarm
ctl stand-up
ctl arm
ctl compensation on
ctl place-mass 0.5 0.02 0
ctl clear-masses
wait "$daqd_pid"
echo "== $out/timer-commands.mcap"

rm -f "$out/serial.mcap"
link=$(mktemp -u /tmp/golden-board.XXXXXX)
"$bin/daq-board-sim" --link "$link" &
pids+=("$!")
for _ in $(seq 50); do [ -e "$link" ] && break; sleep 0.1; done
"$bin/daqd" --driver serial --port "$link" --duration 2 --quiet \
    --ipc-prefix "golden_serial_$$_" --record "$out/serial.mcap"
echo "== $out/serial.mcap"
ls -l "$out"/*.mcap
