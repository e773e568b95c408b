"""Parameter importance of a run: how much of its score each named parameter explains.

Optuna's fANOVA (``optuna.importance.FanovaImportanceEvaluator``: a random forest fitted to
the scores, whose variance is split among the parameters) on the run's done evaluations,
each an Optuna trial whose parameters are the vector's coordinates (all in [-1, 1], the
wire's range) and whose value is the evaluation's score (the run's aggregate of its trials).
The forest is seeded with the run's seed, so the same evaluations always give the same
importances. Pure computation: no HTTP, no store, no pybullet.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

from modgait.protocol.wire import MIN_IMPORTANCE_EVALUATIONS

METHOD = "fanova"
N_TREES = 32
MAX_DEPTH = 6
_CACHE_SIZE = 64


class TooFewEvaluations(ValueError):
    """The evaluations cannot rank the parameters (too few, or every score the same)."""


def importances(
    parameters: Sequence[dict[str, Any]], rows: Sequence[tuple[Sequence[float], float]], seed: int
) -> list[dict[str, Any]]:
    """``{"name", "unit", "index", "importance"}`` per parameter, most important first (ties
    by index), the importances summing to 1. ``rows`` are ``(params, score)`` of done
    evaluations. Raises ``TooFewEvaluations`` with fewer than
    ``MIN_IMPORTANCE_EVALUATIONS`` rows or when every score is the same."""
    if len(rows) < MIN_IMPORTANCE_EVALUATIONS:
        raise TooFewEvaluations(
            f"{len(rows)} done evaluation(s); parameter importance needs at least {MIN_IMPORTANCE_EVALUATIONS}"
        )
    scores = [score for _, score in rows]
    if max(scores) == min(scores):
        raise TooFewEvaluations(f"all {len(rows)} done evaluations have the same score: no parameter explains it")
    key = (seed, tuple((tuple(p), s) for p, s in rows))
    with _lock:
        if key in _cache:
            _cache.move_to_end(key)
            return [dict(item) for item in _cache[key]]
    shares = _fanova([list(p) for p, _ in rows], scores, seed)
    total = sum(shares) or 1.0
    out = [
        {"name": p["name"], "unit": p.get("unit"), "index": i, "importance": shares[i] / total}
        for i, p in enumerate(parameters)
    ]
    out.sort(key=lambda item: (-item["importance"], item["index"]))
    with _lock:
        _cache[key] = out
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return [dict(item) for item in out]


# (seed, rows) -> importances: the dashboard asks again on every new generation of a live run
# and on every visit of a finished one; a forest of thousands of rows takes a second or more
_cache: OrderedDict[tuple[Any, ...], list[dict[str, Any]]] = OrderedDict()
_lock = threading.Lock()


def _fanova(params: list[list[float]], scores: list[float], seed: int) -> list[float]:
    """fANOVA's importance of each coordinate (Optuna's evaluator on an in-memory study)."""
    import optuna
    from optuna.distributions import FloatDistribution
    from optuna.importance import FanovaImportanceEvaluator
    from optuna.trial import create_trial

    optuna.logging.set_verbosity(optuna.logging.WARNING)  # no line per trial added
    names = [f"x{i}" for i in range(len(params[0]))]  # Optuna's keys; the run's names go on the answer
    distributions = {name: FloatDistribution(-1.0, 1.0) for name in names}
    study = optuna.create_study(direction="maximize", storage=optuna.storages.InMemoryStorage())
    study.add_trials(
        create_trial(params=dict(zip(names, vector, strict=True)), distributions=distributions, value=score)
        for vector, score in zip(params, scores, strict=True)
    )
    # 32 trees of depth 6 rather than Optuna's 64 of depth 64: the variance decomposition walks
    # every leaf, so the default took 74 s for 1000 evaluations of 12 parameters here, these
    # 1.8 s with the same ranking (bench/importance.py)
    found = FanovaImportanceEvaluator(n_trees=N_TREES, max_depth=MAX_DEPTH, seed=seed).evaluate(study)
    return [max(0.0, float(found.get(name, 0.0))) if math.isfinite(found.get(name, 0.0)) else 0.0 for name in names]
