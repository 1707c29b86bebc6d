#!/usr/bin/env bash
# Makes the export-shaped test log of tests/data/export/ (README "Logs from other tools"): a
# simulated identification flight of a "different drone" written as a logger would export it,
# one CSV per topic, time in microseconds, two rates, clock jitter, rotor speeds.
#
#   position.csv  timestamp, x_meas, y_meas, z_meas                       50 Hz (every 2nd period)
#   attitude.csv  timestamp, phi_meas, theta_meas, psi_meas               100 Hz
#   inputs.csv    timestamp, T, tau_phi, tau_theta, tau_psi,              100 Hz
#                 rotor_1..rotor_4 (rad/s, the mixer's order and x layout of sim/mixer.h)
# Each timestamp is 1 s of "boot time" + the simulation's t + a jitter drawn uniformly in
# [-JITTER, JITTER] (a logger that stamps on receipt: the values are those at the nominal t). The
# rotor speeds are the mixer inverted for the simulated T and tau with the drone's true thrust
# coefficient; identify mixes them back with the experiment's (nominal) one and fits k_T.
#
# The drone: mass 0.5 kg, Ix 2.5e-3 kg m^2 (Iy, Iz nominal), k_T 9.0e-6 N/(rad/s)^2 (k_D, l
# nominal); flown on tests/data/export/flight.toml (conical, 10 s, pose noise 0.01 m / 0.01 rad,
# no disturbances, no weight change), seed 1. The jitter comes from a MINSTD generator (seed 1):
# the same bytes from any awk.
#
# Usage: tests/data/make_export_log.sh [QUADTUNE] [OUT_DIR] [JITTER_US] [POSITION_EVERY]
#   defaults: build/experiments/quadtune, tests/data/export, 200 (us), 2 (position at 50 Hz).
#   JITTER_US 0 and POSITION_EVERY 1 give the regular single-rate variant.
set -euo pipefail
cd "$(dirname "$0")/../.."
Q="${1:-build/experiments/quadtune}"
out="${2:-tests/data/export}"
jitter_us="${3:-200}"
position_every="${4:-2}"
true_mass=0.5 true_ix=2.5e-3 true_kt=9.0e-6
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$Q" simulate tests/data/export/flight.toml --set "plant.mass=$true_mass" --set "plant.Ix=$true_ix" \
  --seed 1 --quiet --out "$tmp/sim"
# The mixer's constants from the experiment (plant.arm_length, plant.drag_coefficient; x layout).
"$Q" keys > "$tmp/keys.md"
arm=$(awk -F'|' '$2 ~ /`plant.arm_length`/ { gsub(/ /, "", $4); print $4 }' "$tmp/keys.md")
kd=$(awk -F'|' '$2 ~ /`plant.drag_coefficient`/ { gsub(/ /, "", $4); print $4 }' "$tmp/keys.md")
mkdir -p "$out"
awk -F, -v out="$out" -v jit="$jitter_us" -v every="$position_every" -v kt="$true_kt" -v kd="$kd" -v arm="$arm" '
  function next_jitter() {  # MINSTD (Park-Miller 1993): exact in doubles
    seed = (48271 * seed) % 2147483647
    return jit * (2 * seed / 2147483647 - 1)
  }
  function stamp(t) { return sprintf("%.0f", 1e6 + t * 1e6 + next_jitter()) }
  NR == 1 {
    for (i = 1; i <= NF; ++i) col[$i] = i
    seed = 1
    print "timestamp,x_meas,y_meas,z_meas" > (out "/position.csv")
    print "timestamp,phi_meas,theta_meas,psi_meas" > (out "/attitude.csv")
    print "timestamp,T,tau_phi,tau_theta,tau_psi,rotor_1,rotor_2,rotor_3,rotor_4" > (out "/inputs.csv")
    d = arm / sqrt(2)
    next
  }
  {
    t = $col["t"]; k = NR - 2
    if (k % every == 0)
      printf "%s,%.9g,%.9g,%.9g\n", stamp(t), $col["x_meas"], $col["y_meas"], $col["z_meas"] > (out "/position.csv")
    printf "%s,%.9g,%.9g,%.9g\n", stamp(t), $col["phi_meas"], $col["theta_meas"], $col["psi_meas"] > (out "/attitude.csv")
    T = $col["T"]; A = $col["tau_phi"] / d; B = $col["tau_theta"] / d; C = $col["tau_psi"] * kt / kd
    f[1] = (T + A - B + C) / 4; f[2] = (T + A + B - C) / 4; f[3] = (T - A + B + C) / 4; f[4] = (T - A - B - C) / 4
    line = sprintf("%s,%.9g,%.9g,%.9g,%.9g", stamp(t), T, $col["tau_phi"], $col["tau_theta"], $col["tau_psi"])
    for (i = 1; i <= 4; ++i) {
      if (f[i] < 0) { printf "row %d: rotor %d would need negative thrust %g\n", k, i, f[i] > "/dev/stderr"; exit 1 }
      line = line sprintf(",%.12g", sqrt(f[i] / kt))
    }
    print line > (out "/inputs.csv")
  }' "$tmp/sim/timeseries.csv"
echo "wrote $out/position.csv, attitude.csv, inputs.csv ($(cat "$out"/*.csv | wc -c) bytes)"
