#!/bin/sh
# Phase 4 of the grid behind docs/results.md: a fourth seed of every cell. Waits for phase 3.
set -e
cd "$(dirname "$0")/.."
while kill -0 "$1" 2>/dev/null; do sleep 5; done
/work/venv/bin/modgait experiment --seeds 4 --budget 250 --duration 10 --push \
  --long-push 720 --long-push-methods ga-report,cma-es-tuned --long-push-seeds 2 \
  -j 4 --port 8650 --no-report
