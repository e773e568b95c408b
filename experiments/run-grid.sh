#!/bin/sh
# The grid behind docs/results.md, as it was launched (resumable: rerun to complete it).
# Phase 1: every cell with seeds 0,1 plus the push variants; phase 2 adds seed 2.
set -e
cd "$(dirname "$0")/.."
M=/work/venv/bin/modgait
COMMON="--budget 250 --duration 10 --push -j 4 --port 8650 --no-report"
$M experiment --seeds 2 $COMMON
$M experiment --seeds 3 $COMMON
