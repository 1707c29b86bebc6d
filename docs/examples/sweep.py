#!/usr/bin/env python3
"""Sweep one gain and plot the tracking error: the roll PID's kp (attitude.pid.phi.kp) over its
tuning range, each value flown on many noise seeds with quadtune.simulate_batch, the mean roll
RMSE with +-1.96 standard errors over the seeds (a normal-approximation 95 % interval). The figure is docs/figures/sweep.png.

    PYTHONPATH=build/python python3 docs/examples/sweep.py            # 16 gains x 32 seeds, ~10 s
    PYTHONPATH=build/python python3 docs/examples/sweep.py --points 4 --seeds 3 --out /tmp/s.png
"""
import argparse
import math
import pathlib

import matplotlib

matplotlib.use("Agg")  # headless: no display needed
import matplotlib.pyplot as plt
import numpy as np

import quadtune

ROOT = pathlib.Path(__file__).resolve().parents[2]
KEY = "attitude.pid.phi.kp"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--experiment", default=str(ROOT / "experiments" / "conical.toml"))
    ap.add_argument("--points", type=int, default=16, help="gain values, log-spaced over the range (default 16)")
    ap.add_argument("--seeds", type=int, default=32, help="noise seeds per value (default 32)")
    ap.add_argument("--low", type=float, default=0.005, help="smallest kp (N m/rad; the tuning range's)")
    ap.add_argument("--high", type=float, default=0.4, help="largest kp (N m/rad)")
    ap.add_argument("--threads", type=int, default=0, help="0: all cores")
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures" / "sweep.png"))
    a = ap.parse_args()

    base = quadtune.load(a.experiment)
    gains = np.geomspace(a.low, a.high, a.points)
    seeds = list(range(1, a.seeds + 1))
    mean, half, failed = [], [], []
    for kp in gains:
        exp = quadtune.load(a.experiment, set={KEY: float(kp)})
        b = quadtune.simulate_batch(exp, seeds, controller="pid", threads=a.threads)
        ok = np.array([s == "ok" for s in b["status"]])
        rmse = b["RMSE:phi"][ok]
        failed.append(int((~ok).sum()))
        mean.append(rmse.mean() if ok.any() else math.nan)
        n = len(rmse)
        half.append(1.96 * rmse.std(ddof=1) / math.sqrt(n) if n > 1 else math.nan)
        print(f"{KEY} = {kp:.4g}: RMSE phi {mean[-1]:.5g} +- {half[-1]:.2g} rad ({failed[-1]} of {n + failed[-1]} diverged)")

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.errorbar(gains, mean, yerr=half, fmt="o-", capsize=3, label=f"mean over {a.seeds} seeds, +-1.96 standard errors")
    ax.axvline(base[KEY], color="grey", linestyle="--", label=f"the experiment's kp = {base[KEY]:.3g}")
    for kp, m, f in zip(gains, mean, failed):
        if f:
            ax.annotate(f"{f} diverged", (kp, m), textcoords="offset points", xytext=(0, 8), fontsize=7)
    lost = [kp for kp, m in zip(gains, mean) if math.isnan(m)]
    if lost:  # a value where every seed diverged has no mean: marked on the top edge, not hidden
        top = np.nanmax(mean) if not all(math.isnan(m) for m in mean) else 1.0
        ax.plot(lost, [top] * len(lost), "rx", label="every seed diverged")
    ax.set_xscale("log")
    ax.set_xlabel(f"{KEY} (N m/rad)")
    ax.set_ylabel("roll RMSE (rad)")
    ax.set_title(f"{base.name}: roll tracking error against the roll PID's kp")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
