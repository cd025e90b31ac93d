#!/usr/bin/env bash
# libFuzzer run of every parser (fuzz/): builds the targets with clang into build-fuzz/ and runs
# each for SECONDS_PER_TARGET seconds (default 600), one after another on one core. Seeds come
# from fuzz/corpus/<target>/ (never written); the inputs the fuzzer adds go to
# build-fuzz/corpus/<target>/, crashing inputs to build-fuzz/crashes/<target>/, logs to
# build-fuzz/logs/. NSL_FUZZ_TARGETS="fuzz_ply fuzz_pfm" runs a subset. Exits non-zero when any
# target crashed (or leaked, hung, allocated too much).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-600}
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
  -DNSL_BUILD_FUZZERS=ON -DNSL_BUILD_TESTS=OFF >/dev/null
cmake --build build-fuzz --parallel "$(nproc)" --target fuzzers
targets=${NSL_FUZZ_TARGETS:-$(cd fuzz && ls fuzz_*.cc | sed 's/\.cc$//')}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1}
failed=()
for t in $targets; do
  mkdir -p "build-fuzz/corpus/$t" "build-fuzz/crashes/$t" build-fuzz/logs
  log="build-fuzz/logs/$t.log"
  echo "== $t: ${seconds} s (log: $log)"
  rc=0
  # A unit slower than NSL_FUZZ_TIMEOUT s (default 10; wall clock, so raise it on a loaded
  # machine) counts as a hang, an allocation over 2 GB as a bug (a header's size must be checked
  # before it is allocated).
  "build-fuzz/bin/$t" -max_total_time="$seconds" -timeout="${NSL_FUZZ_TIMEOUT:-10}" -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="build-fuzz/crashes/$t/" \
    "build-fuzz/corpus/$t" "fuzz/corpus/$t" >"$log" 2>&1 || rc=$?
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  secs=$(sed -n 's/^Done [0-9]* runs in \([0-9]*\) second.*/\1/p' "$log" | tail -1)
  if [[ $rc -eq 0 ]]; then
    echo "   ok: ${runs:-?} runs in ${secs:-?} s, corpus $(ls "build-fuzz/corpus/$t" | wc -l) inputs"
  else
    echo "   FAILED (exit $rc) after ${runs:-?} runs; crashing input in build-fuzz/crashes/$t/:"
    grep -m3 -E '^==[0-9]+==ERROR|runtime error|^SUMMARY|terminate called|out-of-memory|timeout' \
      "$log" | sed 's/^/   /' || true
    failed+=("$t")
  fi
done
if [[ ${#failed[@]} -gt 0 ]]; then
  echo "fuzzing found bugs in: ${failed[*]}" >&2
  exit 1
fi
