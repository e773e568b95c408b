"""Optimiser.prune_below is exact where it is on: told any value below the threshold in place
of a fitness below it, an optimiser asks the same vectors and keeps the same best."""

from __future__ import annotations

import math

import numpy as np
import pytest
from modgait.taskmanager.optimisers import make_optimiser

EXACT = [
    ("random", {"batch_size": 6}),
    ("nelder-mead", {"speculative": True}),
    ("nelder-mead", {"speculative": False}),
    ("screened-cma-es", {"descent": 12, "screen": 10, "popsize": 6}),
]


def fitness(x: np.ndarray, k: int) -> float:
    return -float(np.sum((x - 0.3) ** 2)) + 0.05 * math.sin(7.0 * k)


@pytest.mark.parametrize(("name", "options"), EXACT)
def test_a_value_below_the_threshold_changes_nothing(name, options):
    full = make_optimiser(name, 4, 5, options)
    pruned = make_optimiser(name, 4, 5, options)
    rng = np.random.default_rng(0)
    told_below = 0
    for _ in range(60):
        asked, again = full.ask(), pruned.ask()
        assert all(np.array_equal(a, b) for a, b in zip(asked, again, strict=True))
        threshold = pruned.prune_below()
        values = [fitness(x, full.evaluations + i) for i, x in enumerate(asked)]
        # a pruned evaluation's bound: any number below the threshold (not its fitness)
        bounds = [threshold - float(rng.uniform(1e-9, 5.0)) if threshold is not None and v < threshold else v
                  for v in values]
        told_below += sum(b != v for b, v in zip(bounds, values, strict=True))
        full.tell(asked, values)
        pruned.tell(again, bounds)
    assert told_below > 0
    (x_full, f_full), (x_pruned, f_pruned) = full.best, pruned.best
    assert f_full == f_pruned and np.array_equal(x_full, x_pruned)


@pytest.mark.parametrize(("name", "options"), EXACT)
def test_prune_false_sends_no_threshold(name, options):
    opt = make_optimiser(name, 4, 5, {**options, "prune": False})
    for _ in range(20):
        batch = opt.ask()
        assert opt.prune_below() is None
        opt.tell(batch, [fitness(x, 0) for x in batch])


@pytest.mark.parametrize("name", ["ga", "cma-es"])
def test_optimisers_that_rank_every_point_send_none_by_default(name):
    opt = make_optimiser(name, 4, 5, {})
    for _ in range(3):
        batch = opt.ask()
        assert opt.prune_below() is None
        opt.tell(batch, [fitness(x, 0) for x in batch])
