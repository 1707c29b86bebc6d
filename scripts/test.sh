#!/usr/bin/env bash
# Installs what is missing, builds (Release, GCC) and runs the whole test suite with ctest; then
# the same suite in an AddressSanitizer + UndefinedBehaviorSanitizer build (build-asan/) made by
# clang: at -O1 with line tables only (-g1), ASan's recommended level, with the libraries of the
# inner loops at -O2 and the test files at -O0 (CMakeLists.txt, tests/CMakeLists.txt); its reports
# still name file and line. clang compiles the instrumented build in about half GCC's time (the
# README, "Time" in tests/README.md), and a second compiler checks the code too. Prints the wall
# time of each phase at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
phases=()
phase() {  # phase NAME COMMAND...: runs it and records its wall time
  local name="$1" t0=$SECONDS
  shift
  "$@"
  phases+=("$name: $((SECONDS - t0)) s")
}
bash scripts/install-deps.sh
phase "Release build" bash scripts/build.sh build
phase "Release tests" ctest --test-dir build --output-on-failure -j"$(nproc)"
if [ "${QUADTUNE_SKIP_SANITIZERS:-0}" != "1" ]; then
  phase "ASan build" bash scripts/build.sh build-asan -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG" -DQUADTUNE_SANITIZE=ON -DQUADTUNE_BUILD_BENCHMARKS=OFF
  export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  phase "ASan tests" ctest --test-dir build-asan --output-on-failure -j"$(nproc)"
fi
printf 'test.sh: %s\n' "${phases[@]}"
echo "test.sh: total $SECONDS s"
