"""The per-generation statistics of history (an evaluation's fitness from its trials is
``modgait.protocol.aggregates``, shared with everything that scores trials)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from modgait.protocol.aggregates import safe_mean, safe_median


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
