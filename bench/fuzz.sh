#!/usr/bin/env bash
# Fuzzes the DAQ board protocol's frame decoder with cargo fuzz (libFuzzer,
# AddressSanitizer) for a set time; fails on any crash, panic or broken
# round trip (drivers/fuzz/fuzz_targets/decoder.rs).
#
#   bench/fuzz.sh [SECONDS]     default 60
#
# cargo fuzz needs nightly compiler flags (-Z sanitizer); this machine has
# only the stable toolchain, so the script sets RUSTC_BOOTSTRAP=1 for the
# fuzz build alone (its own workspace and target directory under
# drivers/fuzz): the project itself is never built that way.
set -euo pipefail
seconds="${1:-60}"
case "$seconds" in
  ''|*[!0-9]*) echo "bench/fuzz.sh: SECONDS must be a whole number, got '$seconds'" >&2; exit 2 ;;
esac
cd "$(dirname "$0")/../drivers"
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "bench/fuzz.sh: installing cargo-fuzz" >&2
  cargo install --locked cargo-fuzz --version 0.13.2
fi
log="$(mktemp)"
status=0
RUSTC_BOOTSTRAP=1 cargo fuzz run decoder -- -max_total_time="$seconds" -print_final_stats=1 >"$log" 2>&1 || status=$?
grep -E '^(Done|stat::number_of_executed_units|stat::peak_rss_mb)' "$log" || true
if [ "$status" -ne 0 ]; then
  tail -40 "$log" >&2
  echo "bench/fuzz.sh: cargo fuzz failed (exit $status); inputs that failed are in drivers/fuzz/artifacts/decoder/" >&2
  exit 1
fi
rm -f "$log"
echo "bench/fuzz.sh: decoder fuzzed for ${seconds} s, clean"
