#!/usr/bin/env bash
# The main job: installs what is missing, builds (Release) and flies the paper's conical
# experiment with each attitude controller (pid, fuzzy_pid, fel), writing results/simulate/*.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh build
status=0
for c in pid fuzzy_pid fel; do
  ./build/experiments/quadtune simulate experiments/conical.toml --controller "$c" || status=$?
  echo
done
exit $status
