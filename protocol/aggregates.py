"""An evaluation's fitness from its trial fitnesses: the run's ``aggregate`` rule.

Written once here, below everything that scores an evaluation: the server when an
evaluation's last trial finishes, ``modgait simulate`` and every local re-evaluation
(``modgait.offline``). Part of the wire contract: a stored run's fitnesses are this rule
of its stored trials, so changing it changes the meaning of stored data.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence

AGGREGATES = ("min", "mean", "max", "median")  # what a run's ``aggregate`` may name (wire.Aggregate)
HELD_OUT_EVALUATIONS = 3  # held-out evaluations of a vector unless told otherwise (server and local alike)


def prunes(fitness: float, prune_below: float | None) -> bool:
    """Does a trial of this fitness prune its evaluation (a ``min`` run's batch posted with
    ``prune_below``)? Strictly below: a tie could still be the best. The server settles
    evaluations by it and a worker skips the held trials of one it prunes."""
    return prune_below is not None and fitness < prune_below


def aggregate(name: str, values: Sequence[float]) -> float:
    """The evaluation fitness from its trial fitnesses."""
    if not values:
        raise ValueError("aggregate of no values")
    if name == "min":
        return float(min(values))
    if name == "max":
        return float(max(values))
    if name == "mean":
        return safe_mean(values)
    if name == "median":
        return safe_median(values)
    raise ValueError(f"unknown aggregate {name!r}")


def aggregate_groups(name: str, values: Sequence[float], per_group: int) -> list[float]:
    """The aggregate of each run of `per_group` consecutive values: the fitnesses of the
    evaluations whose trials are `values`, in order."""
    if per_group < 1 or not values or len(values) % per_group:
        raise ValueError(f"{len(values)} trials do not make whole evaluations of {per_group}")
    return [aggregate(name, values[k : k + per_group]) for k in range(0, len(values), per_group)]


def aggregate_objectives(name: str, vectors: Sequence[Sequence[float]]) -> list[float]:
    """A multi-objective evaluation's values from its trials' values (one vector per trial,
    one value per objective): the run's aggregate of each objective on its own, so the
    minimum of 3 is each objective's worst trial (the trials need not be the same one)."""
    if not vectors:
        raise ValueError("aggregate of no values")
    width = len(vectors[0])
    if any(len(v) != width for v in vectors):
        raise ValueError("trials carry different numbers of objective values")
    return [aggregate(name, [v[k] for v in vectors]) for k in range(width)]


def held_out_score(name: str, values: Sequence[float], per_evaluation: int) -> float:
    """A vector's held-out score from its held-out trials: the mean of its held-out
    evaluations' fitnesses (each the run's aggregate of `per_evaluation` consecutive trials),
    so it is on the run's own scale. Server validations and local re-evaluations share it."""
    return safe_mean(aggregate_groups(name, values, per_evaluation))


# Every fitness is finite, but the sum (or the middle pair) of values near the float limit
# is not: fsum would raise (a 500) and an average come out infinite (invalid JSON). These
# give the usual result, and divide before adding only when the usual way overflows.


def safe_mean(values: Sequence[float]) -> float:
    n = len(values)
    try:
        mean = math.fsum(values) / n
    except OverflowError:
        mean = math.inf
    return float(mean if math.isfinite(mean) else math.fsum(v / n for v in values))


def safe_median(values: Sequence[float]) -> float:
    median = float(statistics.median(values))
    if math.isfinite(median):
        return median
    ordered = sorted(values)
    lo, hi = ordered[(len(ordered) - 1) // 2], ordered[len(ordered) // 2]
    return float(lo / 2 + hi / 2)
