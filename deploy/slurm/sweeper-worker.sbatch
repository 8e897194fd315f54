#!/bin/bash
# One `sweeper worker` per Slurm array task, all joining one sweep in PostgreSQL.
#
#   sweeper create random_dqn --storage postgresql://me@db.example/sweeps   # once, first
#   export SWEEP=random_dqn SWEEPER_STORAGE=postgresql://me@db.example/sweeps
#   sbatch --array=0-12 deploy/slurm/sweeper-worker.sbatch                  # 13 workers
#
# sbatch passes the environment it is started from to every task (its default,
# --export=ALL), so SWEEP and SWEEPER_STORAGE come from there and this file holds no
# secret. Keep the password out of the URL: libpq reads it from ~/.pgpass (mode 600)
# or from PGPASSWORD.
#
# Sizing (docs/CLUSTER.md): a worker is one process on one core, training up to
# --side-by-side trials (32 for random and grid sampling, 16 for TPE).
# For a search of N trials, about N / side-by-side workers keep every worker busy
# (400 / 32 -> 13); more finish the search no sooner, since a trial trains at one
# core's speed. Its agents take at most 4 GiB (the worker's memory cap), so ask
# for 5 GiB a core. Put as many array tasks on a node as it has cores.
#
# Optional: SWEEPER (the command, e.g. an absolute path into a venv),
# SWEEPER_RESULTS (where trial files go: a folder every node shares keeps them in
# one place; default ./results), SWEEPER_SIDE_BY_SIDE (or its old name,
# SWEEPER_POPULATION).
#SBATCH --job-name=sweeper-worker
#SBATCH --cpus-per-task=1
#SBATCH --mem-per-cpu=5G
#SBATCH --time=24:00:00
#SBATCH --output=sweeper-worker-%A_%a.out
# Two minutes before the time limit the worker gets SIGTERM: it stops at its
# agents' next episode end and queues their trials again for the other workers
# (or for the next array), losing nothing.
#SBATCH --signal=B:TERM@120
set -euo pipefail
: "${SWEEP:?set SWEEP to the sweep's name (as sweeper create printed it)}"
: "${SWEEPER_STORAGE:?set SWEEPER_STORAGE to the sweep's storage URL}"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
side_by_side=()
if [ -n "${SWEEPER_SIDE_BY_SIDE:-${SWEEPER_POPULATION:-}}" ]; then
  side_by_side=(--side-by-side "${SWEEPER_SIDE_BY_SIDE:-${SWEEPER_POPULATION:-}}")
fi
echo "array task ${SLURM_ARRAY_TASK_ID:-none} of job ${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID:-none}} on $(hostname)"
exec "${SWEEPER:-sweeper}" worker "$SWEEP" --results "${SWEEPER_RESULTS:-results}" "${side_by_side[@]}"
