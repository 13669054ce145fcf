#!/usr/bin/env bash
# The figure of docs/live-view.md: daq-foxglove serving daqd running E3 on
# the mock rig (timer pacing), the official Foxglove client
# (tests/foxglove/client.mjs) reading it for 10 s and then disarming it
# through the bridge's service, and what the client received drawn as the
# layout (docs/foxglove-layout.json) lays it out.
#
#   bench/live_view.sh [OUT=docs/live-view.png] [--debug]
#
# Needs node (`npm ci --prefix tests/foxglove`) and python3 with matplotlib.
set -euo pipefail
out_png=${1:-docs/live-view.png}
profile=release
[ "${2:-}" = "--debug" ] && profile=debug
cd "$(dirname "$0")/.."
python3 -c "import matplotlib" 2>/dev/null || { echo "python3 needs matplotlib: pip install matplotlib" >&2; exit 1; }
[ -f tests/foxglove/node_modules/@foxglove/ws-protocol/package.json ] ||
    npm ci --prefix tests/foxglove --no-audit --no-fund --silent
if [ "$profile" = release ]; then cargo build --release -q -p daq -p tools --bins; else cargo build -q -p daq -p tools --bins; fi
bin=target/$profile
work=$(mktemp -d)
prefix="liveview-$$/"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

"$bin/daq-foxglove" --ipc-prefix "$prefix" --port 0 --allow-commands --duration 40 >"$work/bridge.out" 2>"$work/bridge.txt" &
pids+=("$!")
until port=$(grep -o 'ws://127.0.0.1:[0-9]*' "$work/bridge.out" 2>/dev/null | cut -d: -f3) && [ -n "$port" ]; do sleep 0.1; done
# The client first, so that it sees the daemon from its first tick.
(cd tests/foxglove && node client.mjs --url "ws://127.0.0.1:$port" --seconds 10 --call disarm \
    --dump "$work/dump.json") >"$work/summary.json" &
client=$!
sleep 1
"$bin/daqd" --ipc-prefix "$prefix" --scenario e3 --duration 20 --quiet >"$work/daqd.txt" 2>&1 &
pids+=("$!")
wait "$client"
python3 bench/live_view_plot.py "$work/dump.json" "$work/summary.json" "$out_png"
