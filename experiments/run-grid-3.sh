#!/bin/sh
# Phase 3 of the grid behind docs/results.md: the report's GA vs a CMA-ES variant on the CPG
# at 720 evaluations (what the report's GA needed to converge there). Waits for phases 1-2.
set -e
cd "$(dirname "$0")/.."
while kill -0 "$1" 2>/dev/null; do sleep 5; done
/work/venv/bin/modgait experiment --seeds 3 --budget 250 --duration 10 --push \
  --long-push 720 --long-push-methods ga-report,cma-es-tuned --long-push-seeds 2 \
  -j 4 --port 8650 --no-report
