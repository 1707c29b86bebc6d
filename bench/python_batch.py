#!/usr/bin/env python3
"""The Python module's overhead: 1,000 seeds of the conical PID flight through
quadtune.simulate_batch on 2 threads, against the same batch in C++ (BM_SimulateBatch1000Pid of
build/bench/quadtune_bench). Prints both times (the best of --repeat) and their ratio.

    PYTHONPATH=build/python python3 bench/python_batch.py --bench build/bench/quadtune_bench
"""
import argparse
import json
import pathlib
import subprocess
import time

import quadtune

ROOT = pathlib.Path(__file__).resolve().parent.parent


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bench", help="quadtune_bench to run for the C++ time (omit: Python only)")
    ap.add_argument("--repeat", type=int, default=3, help="timed batches; the best counts (default 3)")
    a = ap.parse_args()
    exp = quadtune.load(ROOT / "experiments" / "conical.toml")
    seeds = list(range(1, 1001))
    best = float("inf")
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        quadtune.simulate_batch(exp, seeds, controller="pid", threads=2)
        best = min(best, time.perf_counter() - t0)
    print(f"python simulate_batch, 1000 seeds, 2 threads: {best:.3f} s")
    if a.bench:
        out = subprocess.run([a.bench, "--benchmark_filter=BM_SimulateBatch1000Pid", "--benchmark_format=json"],
                             check=True, capture_output=True, text=True).stdout
        runs = [b for b in json.loads(out)["benchmarks"] if b.get("run_type") == "iteration"]
        cxx = min(b["real_time"] for b in runs) / 1e3  # ms -> s
        print(f"C++ simulate_batch, 1000 seeds, 2 threads:    {cxx:.3f} s")
        print(f"ratio python / C++: {best / cxx:.3f}")


if __name__ == "__main__":
    main()
