#!/usr/bin/env bash
# Runs every fuzz target for SECONDS (default 600) each, JOBS at a time (default 2), each from a scratch
# copy of its committed corpus; then replaces tests/fuzz/corpus/TARGET (what CI replays) with an
# edge-coverage set cover of the old corpus and the new finds, and prints each target's executions.
# Needs nightly and cargo-fuzz: `cargo install cargo-fuzz`. Logs: tests/fuzz/logs/TARGET.log.
# Usage: tests/fuzz/run-all.sh [SECONDS] [JOBS] [TARGET...]
set -euo pipefail
seconds=${1:-600}
jobs=${2:-2}
shift $(( $# > 2 ? 2 : $# ))
fuzz=$(cd "$(dirname "$0")" && pwd)
cd "$fuzz"
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=($(sed -n 's/^name = "\(.*\)"$/\1/p' Cargo.toml | grep -v coldforge-fuzz))
cargo +nightly fuzz build --fuzz-dir . -O
mkdir -p logs work
run_one() {
  local t=$1 seconds=$2
  rm -rf "work/$t" && mkdir -p "work/$t" && cp corpus/"$t"/* "work/$t/"
  # -rss_limit_mb: an input that makes a parser allocate without bound fails the run;
  # -timeout: one that makes it loop for 10 s is a hang.
  if cargo +nightly fuzz run --fuzz-dir . -O "$t" "work/$t" -- \
      -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
      > "logs/$t.log" 2>&1; then
    echo "$t: ok"
  else
    echo "$t: FAILED (logs/$t.log; the input is under artifacts/$t/)"
  fi
}
export -f run_one
printf '%s\n' "${targets[@]}" | xargs -P "$jobs" -I{} bash -c "run_one {} $seconds"
for t in "${targets[@]}"; do
  bin=target/x86_64-unknown-linux-gnu/release/$t
  # The committed corpus: an edge-coverage set cover of what it held and what the run kept, plus the
  # seeds (seed-*) and the regressions (regress-*), which stay whatever the cover picks.
  rm -rf "work/$t.cover" && mkdir -p "work/$t.cover"
  "$bin" -set_cover_merge=1 -use_counters=0 "work/$t.cover" "corpus/$t" "work/$t" \
    > "logs/$t.merge.log" 2>&1 || true
  find "corpus/$t" -type f ! -name 'seed-*' ! -name 'regress-*' -delete
  cp -n "work/$t.cover"/* "corpus/$t/" 2>/dev/null || true
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "logs/$t.log" | tail -1)
  echo "$t: ${execs:-?} inputs in ${seconds} s; corpus now $(ls "corpus/$t" | wc -l) files"
done
