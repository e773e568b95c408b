"""Held-out re-evaluation of each run's best vector.

A run's final best is the maximum over hundreds of noisy min-of-three evaluations, so it
is biased upwards (the luckiest vector wins), and more for methods that evaluate many
near-identical vectors. Re-evaluating the best vector on trial seeds no run ever used
gives an unbiased figure of what the learned gait does; the report shows both. The
held-out score is on the runs' own scale: the mean of ``HELD_OUT_EVALUATIONS`` fresh
evaluations, each the minimum of the run's trials per evaluation.

Results are cached in a JSON file keyed by run id and params, so rewriting the report
does not simulate again; the trials run in a local process pool (sim is pure and
deterministic, so the cache can never go stale for the same key).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import statistics
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from protocol.seeds import derive_seed

log = logging.getLogger(__name__)

# Held-out trial seeds are the server's derivation for a run seed offset by this root:
# grid and tuning runs use seeds below it, so their trials never see these seeds.
HELD_OUT_ROOT = 9_000_000
HELD_OUT_EVALUATIONS = 3


def held_out_seeds(run_seed: int, trials: int) -> list[int]:
    return [derive_seed(HELD_OUT_ROOT + int(run_seed), 0, t) for t in range(trials)]


def held_out_score(fitness: Sequence[float], trials_per_evaluation: int) -> float:
    """Mean over consecutive groups of `trials_per_evaluation` trials of each group's
    minimum: the held-out evaluations scored like the run's own (min of N)."""
    n = trials_per_evaluation
    if n < 1 or not fitness or len(fitness) % n:
        raise ValueError(f"{len(fitness)} trials do not make whole evaluations of {n}")
    return statistics.fmean(min(fitness[k : k + n]) for k in range(0, len(fitness), n))


def _key(run_id: str, params: Sequence[float], problem: dict[str, Any], trials: int, evaluations: int) -> str:
    blob = json.dumps([list(map(float, params)), problem, trials, evaluations], sort_keys=True)
    return f"{run_id}:{hashlib.sha256(blob.encode()).hexdigest()[:16]}"


def trial_fitness(args: tuple[dict[str, Any], list[float], int]) -> float:
    """One trial's fitness from (problem, params, seed): a picklable pool task."""
    from sim import evaluate

    problem, params, seed = args
    return float(evaluate(problem, params, seed).fitness)


def held_out_means(
    items: Sequence[tuple[str, int, dict[str, Any], Sequence[float]]],
    cache_path: Path | None = None,
    *,
    trials: int = 3,
    evaluations: int = HELD_OUT_EVALUATIONS,
    procs: int | None = None,
) -> dict[str, float]:
    """Held-out score per run (see `held_out_score`): items are (run id, run seed, problem,
    best params); `trials` is the runs' trials per evaluation."""
    cache: dict[str, float] = {}
    if cache_path is not None and cache_path.exists():
        cache = {k: float(v) for k, v in json.loads(cache_path.read_text()).items()}
    out: dict[str, float] = {}
    todo: list[tuple[str, str, list[tuple[dict[str, Any], list[float], int]]]] = []
    for run_id, seed, problem, params in items:
        key = _key(run_id, params, problem, trials, evaluations)
        if key in cache:
            out[run_id] = cache[key]
        else:
            seeds = held_out_seeds(seed, trials * evaluations)
            jobs = [(problem, [float(x) for x in params], s) for s in seeds]
            todo.append((run_id, key, jobs))
    if todo:
        per_run = trials * evaluations
        log.info("held-out re-evaluation of %d runs x %d trials", len(todo), per_run)
        flat = [job for _, _, jobs in todo for job in jobs]
        with ProcessPoolExecutor(max_workers=procs or os.cpu_count() or 1) as pool:
            fits = list(pool.map(trial_fitness, flat, chunksize=trials))
        for k, (run_id, key, _) in enumerate(todo):
            out[run_id] = cache[key] = held_out_score(fits[k * per_run : (k + 1) * per_run], trials)
        if cache_path is not None:
            cache_path.parent.mkdir(parents=True, exist_ok=True)
            cache_path.write_text(json.dumps(cache, indent=0, sort_keys=True) + "\n")
    return out
