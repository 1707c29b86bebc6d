#!/usr/bin/env bash
# Fuzzes the readers of user files (tests/fuzz/): builds the libFuzzer targets with clang,
# AddressSanitizer and UBSan in build-fuzz/, runs each for SECONDS (default 60) from its seed
# corpus tests/fuzz/corpus/<target>/, and prints per target the runs, the coverage (libFuzzer's
# cov: edges and ft: features) and the crashes found. Inputs that grow coverage are kept in
# build-fuzz/fuzz/corpus/<target>/ (the next run starts from them); a crashing input is written to
# build-fuzz/fuzz/artifacts/<target>/ -- copy it into tests/fuzz/corpus/<target>/ once fixed, so
# that tests/test_fuzz_replay.cpp replays it in every build. Exit status 1 when anything crashed.
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]   (targets: experiment waypoints weights flight_log)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then targets=(experiment waypoints weights flight_log); fi
case "$seconds" in ''|*[!0-9]*) echo "fuzz.sh: SECONDS must be a decimal integer, found '$seconds'" >&2; exit 2 ;; esac

bash scripts/install-deps.sh          # the build's own dependencies
bash scripts/install-deps.sh --fuzz   # clang's libFuzzer (only this script needs it)

dir=build-fuzz
mkdir -p "$dir"
CC=clang CXX=clang++ cmake -S . -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DQUADTUNE_FUZZ=ON -DQUADTUNE_SANITIZE=ON \
  -DQUADTUNE_BUILD_BENCHMARKS=OFF > "$dir/configure.log" 2>&1 || { cat "$dir/configure.log"; exit 1; }
cmake --build "$dir" -j"$(nproc)" --target "${targets[@]/#/fuzz_}"

export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
status=0
summary=()
for t in "${targets[@]}"; do
  work="$dir/fuzz/corpus/$t" art="$dir/fuzz/artifacts/$t" log="$dir/fuzz/$t.log"
  mkdir -p "$work" "$art"
  before=$(find "$art" -type f | wc -l)
  case "$t" in experiment) dict=experiment ;; weights) dict=weights ;; *) dict=csv ;; esac
  echo "fuzzing $t for ${seconds} s ..."
  # -timeout: an input running longer than 20 s is a hang (a finding); -rss_limit_mb: memory.
  "$dir/tests/fuzz/fuzz_$t" -max_total_time="$seconds" -timeout=20 -rss_limit_mb=4096 -print_final_stats=1 \
    -dict="tests/fuzz/$dict.dict" \
    -artifact_prefix="$art/" "$work" "tests/fuzz/corpus/$t" > "$log" 2>&1 || true
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  last=$(grep -E '^#[0-9]+.*cov: ' "$log" | tail -1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<< "$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<< "$last")
  crashes=$(( $(find "$art" -type f | wc -l) - before ))
  [ "$crashes" -gt 0 ] && status=1
  summary+=("$(printf '%-12s %6s s  %10s runs  cov %6s  ft %7s  crashes %s' "$t" "$seconds" "${runs:-?}" "${cov:-?}" "${ft:-?}" "$crashes")")
  if [ "$crashes" -gt 0 ]; then
    grep -E 'ERROR|SUMMARY|runtime error|Test unit written' "$log" | head -5 | sed 's/^/    /'
  fi
done
echo
printf '%s\n' "${summary[@]}"
echo "(logs: $dir/fuzz/<target>.log; crashing inputs: $dir/fuzz/artifacts/<target>/)"
exit $status
