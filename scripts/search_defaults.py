#!/usr/bin/env python3
"""How the attitude-controller defaults in experiments/conical.toml were chosen.

A seeded log-uniform random search that flies `quadtune simulate` on the tuning seeds 101-106
(disjoint from the test seeds 1-20) and scores a candidate by the mean over seeds of the summed
RMSE of x, y, z, phi, theta, psi, counting a diverged flight as disqualifying. It prints one line
per candidate: `<diverged runs> <mean objective> <parameters>`; the shipped values are the best
line with 0 diverged runs. Stages as they were run:

  pid       stage 1 (seed 1, 80 broad candidates), stage 2 (seed 7, 70 around the stage-1 best)
  fuzzy_pid stage 1 (seed 11, 150 broad candidates: none flew all six seeds), stage 2 (seed 12, 150)
  fel       one stage (seed 13, 150 candidates)

The simulator's last bits changed after the search (a faster sin/cos in the plant), so re-running
it reproduces the ranking closely but not every digit. The `tune` command (NLopt, Ceres) replaces
this script. Usage: scripts/search_defaults.py CONTROLLER STAGE [--bin build/experiments/quadtune]
"""
import argparse
import csv
import math
import os
import random
import subprocess
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEEDS = [101, 102, 103, 104, 105, 106]
ZHAO_RATIO = 0.6 / 0.32  # Zhao et al.: Kp in [0.32, 0.6] Ku, Kd in [0.08, 0.15] Ku Tu


def log_uniform(rng, lo, hi):
    return math.exp(rng.uniform(math.log(lo), math.log(hi)))


def pid_sets(p):
    kp, kd, ki, ykp, ykd, yki = p
    s = []
    for a in ("phi", "theta"):
        s += [f"attitude.pid.{a}.kp={kp}", f"attitude.pid.{a}.kd={kd}", f"attitude.pid.{a}.ki={ki}"]
    return s + [f"attitude.pid.psi.kp={ykp}", f"attitude.pid.psi.kd={ykd}", f"attitude.pid.psi.ki={yki}"]


def fuzzy_sets(p):
    rkp, rkd, ykp, ykd, emax, demax = p
    s = []
    for a, kp, kd in (("phi", rkp, rkd), ("theta", rkp, rkd), ("psi", ykp, ykd)):
        s += [f"attitude.fuzzy_pid.{a}.kp_min={kp}", f"attitude.fuzzy_pid.{a}.kp_max={kp * ZHAO_RATIO}",
              f"attitude.fuzzy_pid.{a}.kd_min={kd}", f"attitude.fuzzy_pid.{a}.kd_max={kd * ZHAO_RATIO}",
              f"attitude.fuzzy_pid.{a}.e_max={emax}", f"attitude.fuzzy_pid.{a}.de_max={demax}"]
    return s


def fel_sets(p):
    scale, eta_rp, eta_y, out_range = p
    return [f"attitude.fel.output_scale={scale}", f"attitude.fel.learning_rate=[{eta_rp},{eta_rp},{eta_y}]",
            f"attitude.fel.init_output_range={out_range}"]


def candidates(controller, stage):
    if controller == "pid" and stage == 1:
        rng = random.Random(1)
        return [(round(log_uniform(rng, 0.01, 0.4), 4), round(log_uniform(rng, 0.0005, 0.03), 5),
                 round(log_uniform(rng, 0.001, 0.2), 4), round(log_uniform(rng, 0.005, 0.4), 4),
                 round(log_uniform(rng, 0.0005, 0.03), 5), round(log_uniform(rng, 0.001, 0.2), 4)) for _ in range(80)]
    if controller == "pid" and stage == 2:
        rng = random.Random(7)
        return [(0.025, 0.01076, 0.001, 0.0115, 0.00301, 0.0011)] + [
            (round(log_uniform(rng, 0.015, 0.08), 4), round(log_uniform(rng, 0.006, 0.02), 5),
             round(log_uniform(rng, 0.0005, 0.02), 4), round(log_uniform(rng, 0.005, 0.1), 4),
             round(log_uniform(rng, 0.001, 0.015), 5), round(log_uniform(rng, 0.0005, 0.01), 4)) for _ in range(70)]
    if controller == "fuzzy_pid" and stage == 1:
        rng = random.Random(11)
        return [(round(log_uniform(rng, 0.005, 0.2), 5), round(log_uniform(rng, 0.002, 0.03), 5),
                 round(log_uniform(rng, 0.005, 0.2), 5), round(log_uniform(rng, 0.0005, 0.02), 5),
                 round(log_uniform(rng, 0.05, 1.0), 4), round(log_uniform(rng, 0.02, 0.5), 4)) for _ in range(150)]
    if controller == "fuzzy_pid" and stage == 2:
        rng = random.Random(12)
        return [(round(log_uniform(rng, 0.005, 0.04), 5), round(log_uniform(rng, 0.004, 0.015), 5),
                 round(log_uniform(rng, 0.002, 0.02), 5), round(log_uniform(rng, 0.001, 0.008), 5),
                 round(log_uniform(rng, 0.1, 1.0), 4), round(log_uniform(rng, 0.05, 0.5), 4)) for _ in range(150)]
    if controller == "fel" and stage == 1:
        rng = random.Random(13)
        out = []
        for _ in range(150):
            out_range = 0.0 if rng.random() < 0.5 else round(log_uniform(rng, 1e-3, 1.0), 4)
            out.append((round(log_uniform(rng, 1e-3, 1.0), 5), round(log_uniform(rng, 1e-3, 1.0), 5),
                        round(log_uniform(rng, 1e-3, 1.0), 5), out_range))
        return out
    raise SystemExit(f"no stage {stage} for {controller}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("controller", choices=["pid", "fuzzy_pid", "fel"])
    ap.add_argument("stage", type=int)
    ap.add_argument("--bin", default=os.path.join(ROOT, "build", "experiments", "quadtune"))
    args = ap.parse_args()
    to_sets = {"pid": pid_sets, "fuzzy_pid": fuzzy_sets, "fel": fel_sets}[args.controller]
    work = tempfile.mkdtemp(prefix="quadtune-search-")

    def evaluate(p):
        out = os.path.join(work, f"run-{threading.get_ident()}")
        diverged, total = 0, 0.0
        for seed in SEEDS:
            cmd = [args.bin, "simulate", os.path.join(ROOT, "experiments", "conical.toml"), "--quiet",
                   "--controller", args.controller, "--seed", str(seed), "--out", out]
            for s in to_sets(p):
                cmd += ["--set", s]
            rc = subprocess.run(cmd, capture_output=True).returncode
            if rc == 3:
                diverged += 1
                continue
            if rc != 0:
                raise SystemExit(f"quadtune exited {rc} for {p}")
            m = {(r["channel"], r["metric"]): float(r["value"]) for r in csv.DictReader(open(os.path.join(out, "metrics.csv")))}
            total += sum(m[(c, "RMSE")] for c in ("phi", "theta", "psi", "x", "y", "z"))
        return diverged, total / max(1, len(SEEDS) - diverged)

    cands = candidates(args.controller, args.stage)
    with ThreadPoolExecutor(os.cpu_count() or 1) as ex:
        for p, (d, t) in zip(cands, ex.map(evaluate, cands)):
            print(d, round(t, 4), p, flush=True)


if __name__ == "__main__":
    main()
