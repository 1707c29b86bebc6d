#!/usr/bin/env bash
# The main job: installs what is missing, builds (Release) and runs the paper's study in quick mode
# (`quadtune reproduce --quick`: every step with tiny budgets, under a minute on 2 cores), then says
# where the tables are and names the full study's command.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh build
./build/experiments/quadtune reproduce --quick
cat <<'MSG'

Tables (quick mode: a pipeline check, not the study): results/paper-quick/table1.md, table2.md,
conditions.md; figures in results/paper-quick/figures/; what was run: results/paper-quick/README.md.
The full study (committed in results/paper/; 5-10 minutes on 2 cores):
  ./build/experiments/quadtune reproduce
MSG
