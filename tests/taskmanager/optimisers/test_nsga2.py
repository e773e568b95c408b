"""optuna-nsga2, the multi-objective optimiser: the ask/tell contract with one vector of
objective values per asked vector (seeded, replayable, failures as the worst), and a front
that moves towards the true one on a two-objective problem."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
from modgait.protocol.pareto import non_dominated
from modgait.sim.plugins import optimisers
from modgait.taskmanager.optimisers import TellMismatchError, make_optimiser, replay

if importlib.util.find_spec("optuna") is None:  # the test extra installs it
    pytest.skip("optuna is not installed (pip install 'modgait[optuna]')", allow_module_level=True)


def two(x: np.ndarray) -> list[float]:
    """Two maximised objectives whose optima differ: the front is the segment between (0.5, ..) and (-0.5, ..)."""
    return [-float(np.sum((x - 0.5) ** 2)), -float(np.sum((x + 0.5) ** 2))]


def drive(opt, generations: int, fn=two) -> list[np.ndarray]:
    batches = []
    for _ in range(generations):
        batch = opt.ask()
        batches.append(np.array(batch))
        opt.tell(batch, [fn(x) for x in batch])
    return batches


def test_registered_as_multi_objective() -> None:
    assert optimisers.load("optuna-nsga2").multi_objective
    assert make_optimiser("optuna-nsga2", 3, 0, {"objectives": 3}).objectives == 3


def test_same_seed_same_vectors_and_asks_stay_in_the_box() -> None:
    np.random.seed(0)
    a = np.concatenate(drive(make_optimiser("optuna-nsga2", 3, 7, {"population_size": 6}), 5))
    np.random.seed(99)  # the global numpy state must not matter
    b = np.concatenate(drive(make_optimiser("optuna-nsga2", 3, 7, {"population_size": 6}), 5))
    assert np.array_equal(a, b) and a.shape == (30, 3)
    assert a.min() >= -1.0 and a.max() <= 1.0
    other = np.concatenate(drive(make_optimiser("optuna-nsga2", 3, 8, {"population_size": 6}), 5))
    assert not np.array_equal(a, other)


def test_tell_takes_one_value_per_objective_and_refuses_anything_else() -> None:
    opt = make_optimiser("optuna-nsga2", 2, 1, {"population_size": 4})
    batch = opt.ask()
    good = [two(x) for x in batch]
    for bad, match in (([v[0] for v in good], "objective values"), ([v + [0.0] for v in good], "objective values"),
                       ([[math.inf, 0.0]] + good[1:], r"\+inf"), (good[:-1], "objective vectors")):
        with pytest.raises(TellMismatchError, match=match):
            opt.tell(batch, bad)
    assert opt.generation == 0  # nothing above changed it
    opt.tell(batch, [None, [math.nan, 0.0]] + good[2:])  # failed evaluations: the worst
    assert opt.generation == 1 and opt.best is not None
    assert opt.best[1] == max(v[0] for v in good[2:])  # the best follows the first objective


def test_replay_rebuilds_the_same_asks() -> None:
    original = make_optimiser("optuna-nsga2", 3, 11, {"population_size": 5})
    history = drive(original, 4)
    stored = {tuple(np.round(b, 15).ravel()): [two(x) for x in b] for b in history}
    rebuilt = make_optimiser("optuna-nsga2", 3, 11, {"population_size": 5})
    assert replay(rebuilt, lambda batch: stored.get(tuple(np.round(np.array(batch), 15).ravel()))) == 4
    assert np.array_equal(np.array(rebuilt.ask()), np.array(original.ask()))


def test_the_front_moves_towards_the_true_front() -> None:
    def spread(points: np.ndarray) -> float:
        """Mean distance of the front's vectors from the segment x_i in [-0.5, 0.5], all equal."""
        return float(np.mean(np.abs(points - points.mean(axis=1, keepdims=True)).sum(axis=1)))

    opt = make_optimiser("optuna-nsga2", 3, 2, {"population_size": 12})
    batches = drive(opt, 15)
    first, everything = batches[0], np.concatenate(batches)
    front = everything[non_dominated([two(x) for x in everything])]
    assert len(front) >= 5 and spread(front) < 0.5 * spread(first)
