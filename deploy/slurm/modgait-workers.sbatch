#!/bin/bash
# modgait workers on a Slurm cluster: one array task per node share, each running
# `modgait worker` with one simulator process per allocated CPU.
#
#   export MODGAIT_SERVER=https://modgait.lab.example.org   # the task server (reachable from the nodes)
#   export MODGAIT_TOKEN=...                                # its bearer token
#   sbatch --array=0-15 deploy/slurm/modgait-workers.sbatch # 16 tasks x 8 CPUs = 128 workers
#
# sbatch passes the submitting shell's environment to the job (--export=ALL is Slurm's
# default), so the token never appears on a command line or in this file. A site whose
# sbatch does not export the environment can put both variables in a file readable only
# by its owner and point MODGAIT_ENV_FILE at it.
#
# The workers are stateless. `scancel JOBID` (or the time limit) sends SIGTERM: they finish
# the trials they hold, post them and exit, within the site's KillWait before SIGKILL. A
# task killed outright (node failure, OOM killer) loses at most the trials it holds: their
# leases expire on the server and other workers redo them. Size the array to the queue you
# are allowed; add tasks at any time with another sbatch. The task manager can run as a
# job too: modgait-taskmanager.sbatch. (All of this is tested on a real single-node
# cluster: tests/deploy/test_slurm_cluster.py, docs/scale.md.)
#
#SBATCH --job-name=modgait-workers
#SBATCH --array=0-3
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=8
#SBATCH --mem-per-cpu=1G
#SBATCH --time=04:00:00
#SBATCH --output=modgait-workers-%A_%a.out
# SIGTERM to this script (which `exec`s the worker) 120 s before the time limit: the
# worker finishes the trials it has claimed, posts them and exits cleanly.
#SBATCH --signal=B:TERM@120
#SBATCH --requeue

set -euo pipefail

if [[ -n "${MODGAIT_ENV_FILE:-}" ]]; then
    set -a
    # shellcheck disable=SC1090
    source "$MODGAIT_ENV_FILE"
    set +a
fi

: "${MODGAIT_SERVER:?set MODGAIT_SERVER to the task server URL before sbatch}"
: "${MODGAIT_TOKEN:?set MODGAIT_TOKEN to the server token before sbatch}"
export MODGAIT_SERVER MODGAIT_TOKEN

# A virtualenv with modgait (the worker extra is enough: pip install 'modgait[worker]');
# MODGAIT_VENV overrides where it is, otherwise `modgait` must be on PATH.
if [[ -n "${MODGAIT_VENV:-}" ]]; then
    PATH="$MODGAIT_VENV/bin:$PATH"
fi

# One simulator process per CPU Slurm gave this task; pybullet is single-threaded.
export MODGAIT_WORKER_PROCS="${SLURM_CPUS_PER_TASK:-1}"
# Leave the cluster when the server has had no work for IDLE_EXIT_S seconds (default
# 10 min), so an idle array does not hold nodes; IDLE_EXIT_S=0 keeps the workers until the
# time limit. (Not a MODGAIT_* name: `modgait worker` would read MODGAIT_WORKER_IDLE_EXIT
# itself, and 0 there means "exit as soon as idle".)
idle="${IDLE_EXIT_S:-600}"
idle_args=()
if [[ "$idle" != "0" ]]; then
    idle_args=(--idle-exit "$idle")
fi

echo "modgait workers: job ${SLURM_ARRAY_JOB_ID:-?} task ${SLURM_ARRAY_TASK_ID:-?} on $(hostname)," \
     "${MODGAIT_WORKER_PROCS} processes, server ${MODGAIT_SERVER}"
# exec: the worker itself receives Slurm's signals (warm shutdown on the first SIGTERM).
# Exit status 2 means the server refused the token: nothing to retry.
exec modgait worker "${idle_args[@]}"
