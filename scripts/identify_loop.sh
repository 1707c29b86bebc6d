#!/usr/bin/env bash
# The identify loop of the README ("Tuning for your own drone"): a "different drone" (heavier,
# with a larger roll inertia) flies an identification flight; `identify` fits its plant from the
# noisy measured log; `tune` tunes k1..k6 and the PID for the identified plant and, for comparison,
# for the nominal AR.Drone plant (and, as the best one can hope for, for the true plant itself);
# `verify` flies each set of gains on the true drone (100 held-out runs, common random numbers)
# and the script prints one table. Usage: scripts/identify_loop.sh [OUT_DIR] (default
# results/identify-loop). Needs build/ (scripts/build.sh); about 2 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
Q=./build/experiments/quadtune
E=experiments/conical.toml
out="${1:-results/identify-loop}"
# The "different drone": heavier and with a larger roll inertia (Iy, Iz as the nominal AR.Drone),
# and motors scaled with the mass (the AR.Drone's thrust-to-weight ratio, 6.733 N / 0.429 kg): at
# 0.5 kg with the nominal 6.733 N, the weight change (x1.1) with eq. 44's -0.45 g would need more
# thrust than the motors give and every controller would fall. The thrust limit is the user's
# known motor data; mass and inertias are what identify has to find.
true_mass=0.5 true_ix=2.5e-3 thrust_max=7.847
nominal_mass=$(sed -n 's/^mass *= *\([0-9.eE+-]*\).*/\1/p' experiments/conical.toml | head -1)
nominal_iy=$(sed -n 's/^Iy *= *\([0-9.eE+-]*\).*/\1/p' experiments/conical.toml | head -1)
nominal_iz=$(sed -n 's/^Iz *= *\([0-9.eE+-]*\).*/\1/p' experiments/conical.toml | head -1)
drone=(--set "plant.mass=$true_mass" --set "plant.Ix=$true_ix")
motors=(--set "limits.thrust_max=$thrust_max")
tune_flags=(--controller pid --space position --space pid --budget 200 --quiet "${motors[@]}")
runs=100

# 1. The identification flight: the conical trajectory with the paper's measurement noise, no
#    injected disturbance and no weight change (identify fits constant plant parameters).
$Q simulate $E "${drone[@]}" "${motors[@]}" --set weight_change.enabled=false --set disturbances.enabled=false --seed 1 --quiet \
  --out "$out/flight"
# 2. Fit mass and inertias to the measured positions and angles.
t0=$(date +%s.%N)
$Q identify "$out/flight/timeseries.csv" --experiment $E "${motors[@]}" --set weight_change.enabled=false --set disturbances.enabled=false \
  --columns measured --threads 2 --quiet --out "$out/identified"
t1=$(date +%s.%N)
mass_hat=$(sed -n 's/^plant.mass *= *\([0-9.eE+-]*\).*/\1/p' "$out/identified/identified.toml")
# 3. Tune for the nominal plant, the identified plant and (reference) the true plant.
$Q tune $E "${tune_flags[@]}" --out "$out/tune-nominal"
$Q tune $E "${tune_flags[@]}" --params "$out/identified/identified.toml" --out "$out/tune-identified"
$Q tune $E "${tune_flags[@]}" "${drone[@]}" --out "$out/tune-true"
# 4. Each set of gains on the true drone. The controller keeps the plant it was tuned for (its mass
#    enters the backstepping thrust, eq. 22); the true mass is set as plant.true_mass_factor through
#    the campaign's mass list, the true inertias directly.
factor() { awk -v t="$true_mass" -v m="$1" 'BEGIN { printf "%.17g", t / m }'; }
verify_on_true_drone() {  # NAME MODEL_MASS PARAMS...
  local name=$1 model_mass=$2
  shift 2
  $Q verify $E --controllers pid "$@" "${motors[@]}" --set "plant.Ix=$true_ix" --set "plant.Iy=$nominal_iy" --set "plant.Iz=$nominal_iz" \
    --set "verify.mass=\"list\"" --set "verify.mass_factors=[$(factor "$model_mass")]" --runs $runs --ci t --quiet \
    --out "$out/verify-$name"
}
verify_on_true_drone nominal "$nominal_mass" --params "$out/tune-nominal/best.toml"
verify_on_true_drone identified "$mass_hat" --params "$out/identified/identified.toml" --params "$out/tune-identified/best.toml"
verify_on_true_drone true "$true_mass" --set "plant.mass=$true_mass" --params "$out/tune-true/best.toml"

printf '\nidentify: %.1f s wall (60 s log, measured columns, 2 threads); estimates:\n' "$(awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }')"
grep -E '^# +plant\.|^plant\.' "$out/identified/identified.toml" | sed 's/^/  /'
printf '\nk1..k6 and PID gains on the true drone (mass %s kg, Ix %s kg m^2, thrust <= %s N), the paper'"'"'s noise, disturbances and\nweight change: %d held-out runs, mean [95 %% t interval] over the completed ones\n\n' "$true_mass" "$true_ix" "$thrust_max" "$runs"
printf '| gains tuned for | x RMSE (m) | y RMSE (m) | z RMSE (m) | roll RMSE (rad) | pitch RMSE (rad) | yaw RMSE (rad) | diverged |\n'
printf '|---|---|---|---|---|---|---|---|\n'
for name in nominal identified true; do
  awk -F, -v name="$name" '
    $9 == "t" && $3 == "RMSE" { cell[$2] = sprintf("%.4f [%.4f, %.4f]", $5, $7, $8) }
    $2 == "all" && $3 == "failure_rate" { fail = sprintf("%.0f / %d", $5 * $4, $4) }
    END {
      label = name == "nominal" ? "the nominal AR.Drone plant" : name == "identified" ? "the identified plant" : "the true plant (reference)"
      printf "| %s | %s | %s | %s | %s | %s | %s | %s |\n", label, cell["x"], cell["y"], cell["z"], cell["phi"], cell["theta"], cell["psi"], fail
    }' "$out/verify-$name/summary.csv"
done
