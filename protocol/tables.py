"""Evaluations as flat table rows: the one definition of the columns of a run's results,
used by `modgait runs export`, `ApiClient.dataframe` and the server's CSV export.

Two shapes:

- **per trial** (`trial_rows`): one row per trial, with its evaluation's fields, the
  trial's own fields, every scalar the worker recorded in its metrics (`m_<key>`; short
  lists such as the displacement become `m_<key>_0`, `m_<key>_1`, ...; long series such
  as the ground track are left out: they are not table data) and the parameter vector
  (`p0`, `p1`, ...).
- **per evaluation** (`evaluation_columns` / `evaluation_row`): one row per evaluation with
  each trial's fitness and seed, as the server's `export?format=csv` has always written.

Pure Python (no pandas), so the server and a worker host can use it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

from modgait.protocol.status import EvalStatus

__all__ = [
    "EVALUATION_FIELDS",
    "MAX_LIST_METRIC",
    "TRIAL_FIELDS",
    "HELD_OUT_COLUMNS",
    "evaluation_columns",
    "evaluation_row",
    "held_out_rows",
    "flatten_metrics",
    "learning_curve",
    "trial_columns",
    "trial_rows",
]

# The evaluation's and the trial's own fields, in column order.
EVALUATION_FIELDS = ("run_id", "evaluation_id", "generation", "index", "evaluation_status",
                     "evaluation_fitness")
TRIAL_FIELDS = ("trial", "job_id", "seed", "status", "fitness", "worker_id", "attempts",
                "error", "started_at", "finished_at")

# A held-out trial of a validation (docs/api.md, "Validations"), in column order.
HELD_OUT_COLUMNS = ("run_id", "validation_id", "rank", "evaluation_id", "index", "training_fitness", "held_out_score",
                    "held_out_evaluation_id", "held_out_evaluation_fitness", "trial", "seed", "fitness")


# A metric list up to this long (a displacement, a heading vector) is spread over columns;
# longer ones (the ground track, joint series) are not table data and are left out.
MAX_LIST_METRIC = 8

METRIC_PREFIX = "m_"

Scalar = float | int | str | bool | None


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, bool | int | float | str)


def flatten_metrics(metrics: dict[str, Any] | None, prefix: str = METRIC_PREFIX) -> dict[str, Scalar]:
    """A trial's metrics as flat scalar columns: nested dicts join their keys with `_`,
    lists of at most MAX_LIST_METRIC scalars get one column per item, anything longer or
    deeper is dropped."""
    out: dict[str, Scalar] = {}
    for key, value in (metrics or {}).items():
        name = f"{prefix}{key}"
        if _is_scalar(value):
            out[name] = value
        elif isinstance(value, dict):
            out.update(flatten_metrics(value, prefix=f"{name}_"))
        elif (
            isinstance(value, list | tuple)
            and len(value) <= MAX_LIST_METRIC
            and all(_is_scalar(v) for v in value)
        ):
            for i, item in enumerate(value):
                out[f"{name}_{i}"] = item
    return out


def trial_rows(evaluations: Iterable[dict[str, Any]]) -> Iterator[dict[str, Scalar]]:
    """One flat row per trial of each evaluation (API Evaluation objects), in the order
    given. An evaluation without trials (never the case on a server) gives no row."""
    for ev in evaluations:
        head: dict[str, Scalar] = {
            "run_id": ev.get("run_id"),
            "evaluation_id": ev.get("id"),
            "generation": ev.get("generation"),
            "index": ev.get("index"),
            "evaluation_status": ev.get("status"),
            "evaluation_fitness": ev.get("fitness"),
        }
        params = {f"p{i}": float(x) for i, x in enumerate(ev.get("params") or [])}
        for trial in sorted(ev.get("trials") or [], key=lambda t: t.get("trial", 0)):
            row = dict(head)
            row.update({name: trial.get(name) for name in TRIAL_FIELDS})
            row.update(flatten_metrics(trial.get("metrics")))
            row.update(params)
            yield row


def trial_columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Column order of a table of trial rows: the fixed fields, the metric columns (sorted
    by name; the union over all rows, since trials may record different metrics), then the
    parameters in vector order."""
    fixed = [*EVALUATION_FIELDS, *TRIAL_FIELDS]
    seen_fixed = set(fixed)
    metrics: set[str] = set()
    params = 0
    for row in rows:
        for key in row:
            if key in seen_fixed:
                continue
            if key.startswith(METRIC_PREFIX):
                metrics.add(key)
            elif key[:1] == "p" and key[1:].isdigit():
                params = max(params, int(key[1:]) + 1)
    return [*fixed, *sorted(metrics), *(f"p{i}" for i in range(params))]


def evaluation_columns(trials: int, dimension: int) -> list[str]:
    """Columns of the per-evaluation table of a run with `trials` trials per evaluation."""
    return [
        "evaluation_id", "generation", "index", "status", "fitness",
        *(f"trial_{t}_fitness" for t in range(trials)),
        *(f"trial_{t}_seed" for t in range(trials)),
        *(f"p{i}" for i in range(dimension)),
    ]


def evaluation_row(ev: dict[str, Any], trials: int) -> list[Scalar]:
    """An evaluation as the values of `evaluation_columns` (None where a trial is missing)."""
    by_trial = {t["trial"]: t for t in ev.get("trials") or []}
    row: list[Scalar] = [ev["id"], ev["generation"], ev["index"], ev["status"], ev["fitness"]]
    row += [by_trial.get(t, {}).get("fitness") for t in range(trials)]
    row += [by_trial[t]["seed"] if t in by_trial else None for t in range(trials)]
    row += [float(x) for x in ev["params"]]
    return row


def learning_curve(evaluations: Iterable[dict[str, Any]]) -> list[tuple[int, float]]:
    """Best fitness so far against evaluations done, in index order (the order the
    optimiser asked for them): ``[(evaluations, best_so_far), ...]``, one point per done
    evaluation with a finite fitness, counting failed ones as spent budget."""
    points: list[tuple[int, float]] = []
    best = -math.inf
    spent = 0
    for ev in sorted(evaluations, key=lambda e: e.get("index", 0)):
        if ev.get("status") not in (EvalStatus.DONE, EvalStatus.FAILED):
            continue
        spent += 1
        fitness = ev.get("fitness")
        if ev.get("status") == EvalStatus.DONE and fitness is not None and math.isfinite(fitness):
            best = max(best, float(fitness))
        if best > -math.inf:
            points.append((spent, best))
    return points


def held_out_rows(validations: Iterable[dict[str, Any]]) -> Iterator[dict[str, Any]]:
    """One row per held-out trial of a run's validations (``HELD_OUT_COLUMNS``): which of the
    run's vectors, its training fitness and held-out score, and the trial's evaluation, seed
    and fitness."""
    for v in validations:
        for vector in v["vectors"]:
            per = int(v["trials_per_evaluation"])
            for k, (seed, fitness) in enumerate(zip(vector["trial_seeds"], vector["trials"], strict=True)):
                e = k // per
                yield {"run_id": v["run_id"], "validation_id": v["id"], "rank": vector["rank"],
                       "evaluation_id": vector["evaluation_id"], "index": vector["index"],
                       "training_fitness": vector["fitness"], "held_out_score": vector["score"],
                       "held_out_evaluation_id": vector["evaluations"][e] if e < len(vector["evaluations"]) else None,
                       "held_out_evaluation_fitness": vector["scores"][e] if e < len(vector["scores"]) else None,
                       "trial": k % per, "seed": seed, "fitness": fitness}
