#!/bin/sh
# The grid behind docs/results.md, in one resumable command (rerun it after an interrupt:
# finished runs are reused by name, interrupted ones resumed), then the report.
# It was launched in four steps (seeds 0-1 + push; seed 2; the 720-evaluation comparison;
# seed 3), which is the same set of runs as this one command; logs: experiments/grid*.log.
set -e
cd "$(dirname "$0")/.."
GRID="--seeds 4 --budget 250 --duration 10 --push --long-push 720 --long-push-methods ga-report,cma-es-tuned --long-push-seeds 2"
modgait experiment $GRID -j 4 --no-report
modgait experiment $GRID --report-only
