#!/usr/bin/env bash
# Fuzzes, with cargo fuzz (libFuzzer, AddressSanitizer), each for a set
# time: the DAQ board protocol's frame decoder (a crash, a panic or a broken
# round trip fails; drivers/fuzz/fuzz_targets/decoder.rs) and the board
# logic's input path, any host bytes between sample periods (a panic, a
# drive outside a session, with a trip latched or without a fresh COMMAND,
# a bad frame sent or a broken sample schedule fails;
# drivers/fuzz/fuzz_targets/board.rs).
#
#   bench/fuzz.sh [SECONDS]     default 60, per target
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
for target in decoder board; do
  log="$(mktemp)"
  status=0
  RUSTC_BOOTSTRAP=1 cargo fuzz run "$target" -- -max_total_time="$seconds" -print_final_stats=1 >"$log" 2>&1 || status=$?
  grep -E '^(Done|stat::number_of_executed_units|stat::peak_rss_mb)' "$log" || true
  if [ "$status" -ne 0 ]; then
    tail -40 "$log" >&2
    echo "bench/fuzz.sh: cargo fuzz failed on $target (exit $status); inputs that failed are in drivers/fuzz/artifacts/$target/" >&2
    exit 1
  fi
  rm -f "$log"
  echo "bench/fuzz.sh: $target fuzzed for ${seconds} s, clean"
done
