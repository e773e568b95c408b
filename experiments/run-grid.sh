#!/bin/sh
# The grid behind docs/results.md, in one resumable command (rerun it after an interrupt:
# finished runs are reused by name, interrupted ones resumed; a run made with other
# settings, e.g. before the CPG default changed, is stale and made again), then the report.
# History: the first session ran it in four steps (grid*.log) with the CPG at 0.2-2 Hz;
# after the tuning pass (bench/tune_push.py, tuning.log, docs/tuning.md) the CPG default
# became 1-2.5 Hz, so the CPG cells were run again and the 720-evaluation comparison
# extended to 4 seeds (grid-5.log). ga-report and cma-es-tuned pin the old CPG range.
set -e
cd "$(dirname "$0")/.."
GRID="--seeds 4 --budget 250 --duration 10 --push --long-push 720 --long-push-methods ga-report,cma-es --long-push-seeds 4"
modgait experiment $GRID -j 4 --no-report
modgait experiment $GRID --report-only
