#!/bin/bash
# A Slurm batch job for quadtune's three MPI commands (README, "MPI" under tune, verify and
# reproduce): a tune whose candidates are flown by every rank, a verify campaign of the tuned gains
# against the shipped ones, shared by the same ranks, then the paper's study on a few of them.
# Rank 0 writes every file; the results are the bytes of one process. Submit from a clone built
# with MPI (scripts/build.sh; CMake finds libopenmpi-dev):
#   sbatch docs/examples/slurm.sh
#SBATCH --job-name=quadtune
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=4          # MPI ranks per machine
#SBATCH --cpus-per-task=8            # OpenMP threads per rank (--threads)
#SBATCH --time=01:00:00
#SBATCH --output=quadtune-%j.log
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-.}"
q=./build/experiments/quadtune
threads="${SLURM_CPUS_PER_TASK:-1}"
# A tune with enough training flights for every rank: 4 mass factors x 32 seeds = 128 per candidate.
srun "$q" tune experiments/conical.toml --controller pid --budget 400 --threads "$threads" --quiet \
  --set 'tune.train_seed_count=32' --set 'tune.mass_factors=[0.9, 1.0, 1.1, 1.2]' \
  --out results/slurm/tune-pid
# 100,000 runs: the shipped PID against the tuned one, every run's batch shared by the ranks.
srun "$q" verify experiments/conical.toml --runs 100000 --batch 512 --threads "$threads" --quiet \
  --variant shipped=pid --variant tuned=pid:results/slurm/tune-pid/best.toml \
  --out results/slurm/verify-pid
# The paper's study: every tuning stage and campaign in turn over the ranks. Its shares are small
# (24 training flights per evaluation, 25 runs per batch: README, reproduce's "MPI"), so it takes 3
# ranks of the allocation, 24 threads in all; more would mostly wait.
srun --ntasks=3 --nodes=1 "$q" reproduce --threads "$threads" --quiet --out results/slurm/paper
