"""Evaluations as flat table rows: the one definition of the columns of a run's results,
used by `modgait runs export`, `ApiClient.dataframe` and the server's CSV export.

Two shapes:

- **per trial** (`trial_rows`): one row per trial, with its evaluation's fields, the
  trial's own fields, every scalar the worker recorded in its metrics (`m_<key>`; short
  lists such as the displacement become `m_<key>_0`, `m_<key>_1`, ...; long series such
  as the ground track are left out: they are not table data) and the parameter vector.
- **per evaluation** (`evaluation_columns` / `evaluation_row`): one row per evaluation with
  each trial's fitness and seed, then the parameters and, last, a pruned evaluation's
  `upper_bound` (empty for the others), as the server's `export?format=csv` writes.

Both start with `run_id`. A multi-objective run's tables add each objective's value after
the fitness (which is the first objective's): `fitness.<objective>` per evaluation, and per
trial `evaluation_fitness.<objective>` and `fitness.<objective>`. The parameter columns are the run's parameter names (the API's
`run.parameters`: `frequency`, `amplitude.core/left/right#0`, ...) or, without them,
`p0`, `p1`, ...; a name that would clash with another column gets the prefix `param.`.

Pure Python (no pandas), so the server and a worker host can use it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

from modgait.protocol.status import SPENT_EVAL_STATUSES, EvalStatus

__all__ = [
    "EVALUATION_FIELDS",
    "EVALUATION_TABLE_FIELDS",
    "EVALUATION_TABLE_TAIL",
    "MAX_LIST_METRIC",
    "TRIAL_FIELDS",
    "HELD_OUT_COLUMNS",
    "evaluation_columns",
    "evaluation_row",
    "held_out_columns",
    "held_out_rows",
    "flatten_metrics",
    "learning_curve",
    "parameter_columns",
    "run_objective_names",
    "run_parameter_names",
    "run_table",
    "trial_columns",
    "trial_rows",
]

# The evaluation's and the trial's own fields, in column order.
EVALUATION_FIELDS = ("run_id", "evaluation_id", "generation", "index", "evaluation_status",
                     "evaluation_fitness")
# The per-evaluation table's own fields (then each trial's fitness and seed, the parameters
# and the tail).
EVALUATION_TABLE_FIELDS = ("run_id", "evaluation_id", "generation", "index", "status", "fitness")
# Its last columns, added after the parameters so that every earlier column keeps its place:
# a pruned evaluation's upper bound (its only score: its fitness is empty), empty for others.
EVALUATION_TABLE_TAIL = ("upper_bound",)
TRIAL_FIELDS = ("trial", "job_id", "seed", "status", "fitness", "worker_id", "attempts",
                "error", "started_at", "finished_at")

# A held-out trial of a validation (docs/api.md, "Validations"), in column order.
HELD_OUT_COLUMNS = ("run_id", "validation_id", "rank", "evaluation_id", "index", "training_fitness", "held_out_score",
                    "held_out_evaluation_id", "held_out_evaluation_fitness", "trial", "seed", "fitness",
                    "problem_patch")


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


def parameter_columns(names: Sequence[str] | int) -> list[str]:
    """Column names of a parameter vector: its names (``run.parameters``' ``name``s), or
    ``p0..`` for a count. A name equal to another column of the tables, or starting with
    the metrics' ``m_``, becomes ``param.<name>`` so no column is overwritten (and should
    that make two alike, every column is positional)."""
    if isinstance(names, int):
        return [f"p{i}" for i in range(names)]
    taken = {*EVALUATION_FIELDS, *TRIAL_FIELDS, *EVALUATION_TABLE_FIELDS, *EVALUATION_TABLE_TAIL}
    columns = [
        f"param.{name}" if name in taken or name.startswith(METRIC_PREFIX) or _is_trial_column(name) else name
        for name in names
    ]
    # "fitness" and "param.fitness" both named: positions are the only unambiguous columns
    return columns if len(set(columns)) == len(columns) else parameter_columns(len(columns))


def _is_trial_column(name: str) -> bool:
    # trial_<t>_fitness / trial_<t>_seed of the per-evaluation table
    head, _, tail = name.partition("_")
    t, _, kind = tail.partition("_")
    return head == "trial" and t.isdigit() and kind in ("fitness", "seed")


def run_parameter_names(run: dict[str, Any]) -> list[str] | int:
    """A run document's parameter names (``run.parameters``), or its dimension when the
    server sent none (an older server)."""
    names = [p.get("name") for p in run.get("parameters") or [] if isinstance(p, dict)]
    dimension = int(run.get("dimension") or 0)
    if len(names) == dimension and all(isinstance(n, str) for n in names):
        return names
    return dimension


def run_objective_names(run: dict[str, Any]) -> list[str]:
    """A multi-objective run's objective names, in the order of its ``fitnesses`` lists;
    empty for a single-objective run."""
    return [o["name"] for o in run.get("objectives") or [] if isinstance(o, dict) and isinstance(o.get("name"), str)]


def _per_objective(prefix: str, objectives: Sequence[str], values: Any) -> dict[str, Scalar]:
    """``{prefix.<objective>: value}`` (None where the record has no values)."""
    known = values if isinstance(values, list) and len(values) == len(objectives) else [None] * len(objectives)
    return {f"{prefix}.{name}": value for name, value in zip(objectives, known, strict=True)}


def trial_rows(
    evaluations: Iterable[dict[str, Any]], names: Sequence[str] | None = None, objectives: Sequence[str] = ()
) -> Iterator[dict[str, Scalar]]:
    """One flat row per trial of each evaluation (API Evaluation objects), in the order
    given; the parameters under ``parameter_columns(names)`` (``p0..`` without names); a
    multi-objective run's values under ``evaluation_fitness.<objective>`` and
    ``fitness.<objective>``. An evaluation without trials (never the case on a server)
    gives no row."""
    columns: list[str] | None = parameter_columns(list(names)) if names is not None else None
    for ev in evaluations:
        head: dict[str, Scalar] = {
            "run_id": ev.get("run_id"),
            "evaluation_id": ev.get("id"),
            "generation": ev.get("generation"),
            "index": ev.get("index"),
            "evaluation_status": ev.get("status"),
            "evaluation_fitness": ev.get("fitness"),
        }
        vector = ev.get("params") or []
        keys = columns if columns is not None and len(columns) == len(vector) else parameter_columns(len(vector))
        params = {key: float(x) for key, x in zip(keys, vector, strict=True)}
        for trial in sorted(ev.get("trials") or [], key=lambda t: t.get("trial", 0)):
            row = dict(head)
            row.update(_per_objective("evaluation_fitness", objectives, ev.get("fitnesses")))
            row.update({name: trial.get(name) for name in TRIAL_FIELDS})
            row.update(_per_objective("fitness", objectives, trial.get("fitnesses")))
            row.update(flatten_metrics(trial.get("metrics")))
            row.update(params)
            yield row


def trial_columns(rows: Sequence[dict[str, Any]], names: Sequence[str] | None = None,
                  objectives: Sequence[str] = ()) -> list[str]:
    """Column order of a table of trial rows: the fixed fields (with a multi-objective run's
    per-objective values after each fitness), the metric columns (sorted by name; the union
    over all rows, since trials may record different metrics), then the parameters in
    vector order (``names``, as given to ``trial_rows``; else ``p0..``)."""
    fixed = [*EVALUATION_FIELDS, *(f"evaluation_fitness.{o}" for o in objectives), *TRIAL_FIELDS[:5],
             *(f"fitness.{o}" for o in objectives), *TRIAL_FIELDS[5:]]
    if names is not None:
        named = parameter_columns(list(names))
        metric_names = {k for row in rows for k in row if k.startswith(METRIC_PREFIX)} - set(named)
        return [*fixed, *sorted(metric_names), *named]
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


def evaluation_columns(trials: int, names: Sequence[str] | int, objectives: Sequence[str] = ()) -> list[str]:
    """Columns of the per-evaluation table of a run with `trials` trials per evaluation and
    these parameter names (or this dimension: `p0..`); a multi-objective run's
    ``fitness.<objective>`` after the fitness; last ``EVALUATION_TABLE_TAIL`` (added after
    the others, so their order is as it always was)."""
    return [
        *EVALUATION_TABLE_FIELDS,
        *(f"fitness.{name}" for name in objectives),
        *(f"trial_{t}_fitness" for t in range(trials)),
        *(f"trial_{t}_seed" for t in range(trials)),
        *parameter_columns(names if isinstance(names, int) else list(names)),
        *EVALUATION_TABLE_TAIL,
    ]


def evaluation_row(ev: dict[str, Any], trials: int, objectives: Sequence[str] = ()) -> list[Scalar]:
    """An evaluation as the values of `evaluation_columns` (None where a trial is missing,
    and for the upper bound of an evaluation that was not pruned)."""
    by_trial = {t["trial"]: t for t in ev.get("trials") or []}
    row: list[Scalar] = [ev.get("run_id"), ev["id"], ev["generation"], ev["index"], ev["status"], ev["fitness"]]
    row += list(_per_objective("fitness", objectives, ev.get("fitnesses")).values())
    row += [by_trial.get(t, {}).get("fitness") for t in range(trials)]
    row += [by_trial[t]["seed"] if t in by_trial else None for t in range(trials)]
    row += [float(x) for x in ev["params"]]
    row += [ev.get("upper_bound")]
    return row


def run_table(
    run: dict[str, Any], evaluations: Iterable[dict[str, Any]], per: str
) -> tuple[list[str], list[dict[str, Scalar]]]:
    """(columns, rows) of a run's table, one row per ``"trial"`` (the evaluations with their
    trials' metrics, as the JSON-lines export has them) or per ``"evaluation"`` (summaries
    will do), the parameters named as in the run document (``run_parameter_names``)."""
    names, objectives = run_parameter_names(run), run_objective_names(run)
    if per == "trial":
        rows = list(trial_rows(evaluations, None if isinstance(names, int) else names, objectives))
        return trial_columns(rows, None if isinstance(names, int) else names, objectives), rows
    if per == "evaluation":
        trials = int(run["trials"])
        columns = evaluation_columns(trials, names, objectives)
        return columns, [dict(zip(columns, evaluation_row(ev, trials, objectives), strict=True)) for ev in evaluations]
    raise ValueError(f"per must be 'evaluation' or 'trial', not {per!r}")


def learning_curve(evaluations: Iterable[dict[str, Any]]) -> list[tuple[int, float]]:
    """Best fitness so far against evaluations done, in index order (the order the
    optimiser asked for them): ``[(evaluations, best_so_far), ...]``, one point per done
    evaluation with a finite fitness, counting failed and pruned ones as spent budget (a
    pruned one's upper bound is no fitness)."""
    points: list[tuple[int, float]] = []
    best = -math.inf
    spent = 0
    for ev in sorted(evaluations, key=lambda e: e.get("index", 0)):
        if ev.get("status") not in SPENT_EVAL_STATUSES:
            continue
        spent += 1
        fitness = ev.get("fitness")
        if ev.get("status") == EvalStatus.DONE and fitness is not None and math.isfinite(fitness):
            best = max(best, float(fitness))
        if best > -math.inf:
            points.append((spent, best))
    return points


def held_out_columns(objectives: Sequence[str] = ()) -> list[str]:
    """``HELD_OUT_COLUMNS``, and for a multi-objective run each objective's training value and
    held-out score of the trial's vector (``training_fitness.<objective>``,
    ``held_out_score.<objective>``)."""
    per = [f"{what}.{name}" for name in objectives for what in ("training_fitness", "held_out_score")]
    return [*HELD_OUT_COLUMNS, *per]


def held_out_rows(validations: Iterable[dict[str, Any]], objectives: Sequence[str] = ()) -> Iterator[dict[str, Any]]:
    """One row per held-out trial of a run's validations (``held_out_columns``): which of the
    run's vectors, its training fitness and held-out score (and each objective's, for a
    multi-objective run), the trial's evaluation, seed and fitness, and the validation's
    problem patch as JSON text ("{}": the run's own problem)."""
    for v in validations:
        patch = json.dumps(v.get("problem_patch") or {}, sort_keys=True)
        for vector in v["vectors"]:
            extra = {**_per_objective("training_fitness", objectives, vector.get("fitnesses")),
                     **_per_objective("held_out_score", objectives, vector.get("objective_scores"))}
            per = int(v["trials_per_evaluation"])
            for k, (seed, fitness) in enumerate(zip(vector["trial_seeds"], vector["trials"], strict=True)):
                e = k // per
                yield {"run_id": v["run_id"], "validation_id": v["id"], "rank": vector["rank"],
                       "evaluation_id": vector["evaluation_id"], "index": vector["index"],
                       "training_fitness": vector["fitness"], "held_out_score": vector["score"],
                       "held_out_evaluation_id": vector["evaluations"][e] if e < len(vector["evaluations"]) else None,
                       "held_out_evaluation_fitness": vector["scores"][e] if e < len(vector["scores"]) else None,
                       "trial": k % per, "seed": seed, "fitness": fitness, "problem_patch": patch, **extra}
