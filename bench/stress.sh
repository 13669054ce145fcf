#!/usr/bin/env bash
# The whole test suite on a busy machine: `cargo test --workspace` RUNS
# times in a row (3 by default) while stress-ng keeps both CPUs, the disk
# and 256 MiB of memory busy. Builds the tests first (not under load: the
# build is not what is judged). Prints each run's result, its wall time and
# the tests it ran, and exits non-zero if any run failed; each run's output
# is kept in the directory it names.
#
#   bench/stress.sh [RUNS=3]
#
# Installs stress-ng when missing.
set -euo pipefail
runs=${1:-3}
cd "$(dirname "$0")/.."

source bench/need.sh
need stress-ng stress-ng

echo "== building the tests (no load yet)"
cargo test --workspace --no-run -q 2>&1 | tail -n 3
out=$(mktemp -d)
load="stress-ng --cpu 2 --io 1 --vm 1 --vm-bytes 256M"
echo "== $load, beside $runs runs of cargo test --workspace (output in $out)"
$load --timeout 0 --quiet &
stress=$!
trap 'kill $stress 2>/dev/null || true' EXIT
failed=0
for run in $(seq 1 "$runs"); do
    start=$(date +%s)
    if cargo test --workspace >"$out/run$run.txt" 2>&1; then
        verdict=passed
    else
        verdict=FAILED
        failed=$((failed + 1))
    fi
    wall=$(($(date +%s) - start))
    tests=$(grep -E '^test result:' "$out/run$run.txt" |
        awk '{p += $4; f += $6} END {printf "%d passed, %d failed", p, f}')
    echo "run $run: $verdict in ${wall} s ($tests)"
    grep -E '^test .* FAILED$|^---- ' "$out/run$run.txt" | sed 's/^/    /' || true
done
echo "== $((runs - failed)) of $runs runs passed under load"
[ "$failed" -eq 0 ]
