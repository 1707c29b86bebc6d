#!/usr/bin/env bash
# Configures and builds quadtune. Usage: scripts/build.sh [BUILD_DIR] [extra cmake args...]
# Default: build/ in Release, with Ninja when it is installed (scripts/install-deps.sh installs it).
set -euo pipefail
cd "$(dirname "$0")/.."
dir="${1:-build}"
shift || true
mkdir -p "$dir"
generator=()
# A folder configured before keeps its generator (CMake refuses to switch one).
if [ ! -f "$dir/CMakeCache.txt" ] && command -v ninja > /dev/null; then generator=(-G Ninja); fi
cmake -S . -B "$dir" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release "$@" > "$dir/configure.log" 2>&1 || { cat "$dir/configure.log"; exit 1; }
cmake --build "$dir" -j"$(nproc)"
