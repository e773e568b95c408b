"""An evaluation's fitness from its trials, and the per-generation statistics of history."""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Iterable, Sequence
from typing import Any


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


def finite_stats(row: dict[str, Any], fitnesses: Callable[[], Sequence[float]]) -> dict[str, Any]:
    """A history row whose database-computed mean or median overflowed, recomputed from the
    generation's ``fitnesses()`` (only then: it costs a query)."""
    if all(math.isfinite(row[key]) for key in ("mean", "median")):
        return row
    values = fitnesses()
    return {**row, "mean": safe_mean(values), "median": safe_median(values)}


def cumulative_best(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Add ``best_so_far`` (running max of ``best``) to generation rows sorted by generation."""
    out = []
    best: float | None = None
    for row in rows:
        best = row["best"] if best is None else max(best, row["best"])
        out.append({**row, "best_so_far": best})
    return out
