#!/usr/bin/env bash
# daq-foxglove's sustained rate and tick-to-client latency, and daqd's
# wake-up latency with and without a Foxglove client: two runs of daqd
# (mock rig, timer pacing, 1 kHz, loop on CPU 1) with daq-foxglove serving
# it at full rate, the second with the official JavaScript client
# (tests/foxglove/client.mjs, @foxglove/ws-protocol) subscribed to every
# channel. The bridge and the client run on CPU 0. A third run feeds the
# bridge as fast as daqd runs in lockstep, for its capacity.
#
#   bench/foxglove.sh [SECONDS=30] [--debug]
#
# Latency is the client's receive time (CLOCK_MONOTONIC, node's hrtime)
# minus the tick's own time_ns (CLOCK_MONOTONIC: the readings' time), so it
# spans the daemon's publisher, iceoryx2, the bridge, the SDK's server, TCP
# and the client. --debug runs the debug build (target/debug) instead of
# the release build. Needs node and `npm ci --prefix tests/foxglove`.
set -euo pipefail
seconds=${1:-30}
profile=release
[ "${2:-}" = "--debug" ] && profile=debug
cd "$(dirname "$0")/.."

[ -f tests/foxglove/node_modules/@foxglove/ws-protocol/package.json ] ||
    { echo "== npm ci --prefix tests/foxglove"; npm ci --prefix tests/foxglove --no-audit --no-fund --silent; }
echo "== building ($profile)"
if [ "$profile" = release ]; then
    cargo build --release -q -p daq -p tools --bins
else
    cargo build -q -p daq -p tools --bins
fi
bin=target/$profile
out=$(mktemp -d)
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

# One run: daqd for $seconds with the bridge; with a client when $1 is "client".
run() {
    local name=$1 prefix="fgbench-$$-$1/" port
    "$bin/daqd" --quiet --duration "$seconds" --cpu 1 --ipc-prefix "$prefix" \
        --summary-json "$out/daqd-$name.json" 2>"$out/daqd-$name.txt" &
    local daqd=$!
    pids+=("$daqd")
    taskset -c 0 "$bin/daq-foxglove" --ipc-prefix "$prefix" --port 0 --duration "$((seconds + 2))" \
        >"$out/bridge-$name.out" 2>"$out/bridge-$name.txt" &
    local bridge=$!
    pids+=("$bridge")
    until port=$(grep -o 'ws://127.0.0.1:[0-9]*' "$out/bridge-$name.out" 2>/dev/null | cut -d: -f3) && [ -n "$port" ]; do
        sleep 0.1
    done
    if [ "$name" = client ]; then
        (cd tests/foxglove && taskset -c 0 node client.mjs --url "ws://127.0.0.1:$port" \
            --seconds "$((seconds - 6))") >"$out/client.json"
    fi
    wait "$daqd" || { cat "$out/daqd-$name.txt" >&2; exit 1; }
    wait "$bridge" || { cat "$out/bridge-$name.txt" >&2; exit 1; }
}

echo "== daqd ${seconds} s with daq-foxglove, no client"
run alone
echo "== daqd ${seconds} s with daq-foxglove and a client on every channel"
run client

# Capacity: daqd in lockstep, as fast as it runs (no subscriber waited for,
# docs/ipc.md D4), the client reading 10 s of it.
echo "== capacity: daqd in lockstep (flat out), a client for 10 s"
prefix="fgbench-$$-capacity/"
taskset -c 0 "$bin/daq-foxglove" --ipc-prefix "$prefix" --port 0 --duration 60 \
    >"$out/bridge-capacity.out" 2>"$out/bridge-capacity.txt" &
bridge=$!
pids+=("$bridge")
until port=$(grep -o 'ws://127.0.0.1:[0-9]*' "$out/bridge-capacity.out" 2>/dev/null | cut -d: -f3) && [ -n "$port" ]; do
    sleep 0.1
done
(cd tests/foxglove && taskset -c 0 node client.mjs --url "ws://127.0.0.1:$port" --seconds 10) >"$out/capacity.json" &
client=$!
sleep 1
"$bin/daqd" --quiet --pacing lockstep --duration 36000 --cpu 1 --ipc-prefix "$prefix" 2>"$out/daqd-capacity.txt" &
daqd=$!
pids+=("$daqd")
wait "$client"
kill -INT "$daqd" "$bridge" 2>/dev/null || true

python3 - "$out" "$seconds" "$profile" <<'PY'
import json, sys
out, seconds, profile = sys.argv[1:4]
c = json.load(open(f"{out}/client.json"))
s = c["state"]
span_s = (int(s["lastTimeNs"]) - int(s["firstTimeNs"])) * 1e-9
expected = s["lastSeq"] - s["firstSeq"] + 1
lat = s["latencyUs"]
print(f"\ndaq-foxglove ({profile} build), full rate, {span_s:.1f} s of ticks to the client:")
print(f"  sustained rate      {(s['count'] - 1) / span_s:.1f} ticks/s received ({s['count']} of {expected}, {100 * s['count'] / expected:.2f} %; {s['missing']} missing, {s['outOfOrder']} out of order)")
print(f"  tick-to-client      p50 {lat['p50'] / 1e3:.2f} ms  p99 {lat['p99'] / 1e3:.2f} ms  max {lat['max'] / 1e3:.2f} ms")
print(f"  bridge's own counts {c['lastStats']}")
print(f"  errors              {c['errors'] or 'none'}")
k = json.load(open(f"{out}/capacity.json"))
ks = k["state"]
wall_s = (int(ks["wallLastNs"]) - int(ks["wallFirstNs"])) * 1e-9
published = ks["lastSeq"] - ks["firstSeq"] + 1
print(f"\ncapacity (daqd in lockstep, flat out, {wall_s:.1f} s):")
print(f"  daqd published      {published / wall_s:.0f} ticks/s")
print(f"  client received     {ks['count'] / wall_s:.0f} ticks/s in order ({ks['outOfOrder']} out of order); the rest counted: {k['lastStats']}")
print("\ndaqd wake-up latency, us (loop on CPU 1, the bridge and the client on CPU 0):")
for name, what in [("alone", "bridge, no client"), ("client", "bridge and a client")]:
    d = json.load(open(f"{out}/daqd-{name}.json"))
    w = d["wake_latency_us"]
    print(f"  {what:22} p50 {w['p50']:6.1f}  p99 {w['p99']:6.1f}  p99.9 {w['p999']:6.1f}  max {w['max']:7.1f}"
          f"   overruns {d['overruns']}  publish failures {d['publish_failures']}")
PY
