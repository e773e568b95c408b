#!/bin/bash
# A modgait task manager as a Slurm job: `modgait optimise ...` (or `modgait resume RUN_ID`)
# on one CPU, next to the workers of modgait-workers.sbatch.
#
#   export MODGAIT_SERVER=https://modgait.lab.example.org MODGAIT_TOKEN=...
#   sbatch deploy/slurm/modgait-taskmanager.sbatch optimise --robot quadruped -a cma-es --budget 2000
#   sbatch deploy/slurm/modgait-taskmanager.sbatch resume RUN_ID     # if that job was stopped
#
# The arguments are those of `modgait`; the job's log (modgait-taskmanager-JOBID.out) starts
# with "created run RUN_ID". The task manager keeps nothing itself: the run lives on the
# server, so a job that is cancelled, preempted or hits its time limit loses nothing, and a
# `resume` job continues the run to the result it would have had. Not --requeue: a requeued
# `optimise` would create a second run, so a stopped run is continued with `resume`.
#
#SBATCH --job-name=modgait-taskmanager
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --mem=1G
#SBATCH --time=2-00:00:00
#SBATCH --output=modgait-taskmanager-%j.out
#SBATCH --no-requeue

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
(( $# > 0 )) || { echo "usage: sbatch $0 optimise ARGS... | resume RUN_ID" >&2; exit 64; }

if [[ -n "${MODGAIT_VENV:-}" ]]; then
    PATH="$MODGAIT_VENV/bin:$PATH"
fi

echo "modgait task manager: job ${SLURM_JOB_ID:-?} on $(hostname), server ${MODGAIT_SERVER}"
exec modgait "$@"
