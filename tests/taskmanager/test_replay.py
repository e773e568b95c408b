"""taskmanager.replay: a stored history told to a rebuilt optimiser, each ask checked once."""

from __future__ import annotations

import numpy as np
from modgait.taskmanager.asktell import BudgetLoop
from modgait.taskmanager.optimisers import make_optimiser
from modgait.taskmanager.optimisers.base import SAME_VECTOR_ATOL
from modgait.taskmanager.replay import StoredHistory, check_asks, replay_history


def test_check_asks_stops_at_the_first_vector_past_the_tolerance() -> None:
    near = [[0.5, 0.5], [0.1, 0.2 + 1e-12], [0.3, 0.3]]
    assert check_asks(near, [[0.5, 0.5], [0.1, 0.2], [0.3, 0.3]]).mismatch is None
    check = check_asks(near, [[0.5, 0.5], [0.1, 0.2], [0.3, 0.4]])
    assert check.mismatch == 2 and 0.0 < check.max_abs_diff < SAME_VECTOR_ATOL
    assert check_asks(near, [[0.5, 0.5], [0.1, 0.2]], exact=True).mismatch == 1
    assert check_asks([[0.1, np.nan]], [[0.1, np.nan]]).mismatch == 0  # a NaN is never the same ask
    assert check_asks([[0.1]], [[0.1, 0.2]]).mismatch == 0


def _history(evaluations: int) -> tuple[list[list[float]], list[float], list[int]]:
    """What a driver stores for a GA on a sphere: each ask, its fitness and its generation."""
    loop = BudgetLoop(make_optimiser("ga", 3, 7, {}), max_evaluations=evaluations)
    params: list[list[float]] = []
    generations: list[int] = []
    while (batch := loop.ask()) is not None:
        params += [v.tolist() for v in batch.vectors]
        generations += [batch.generation] * len(batch.vectors)
        loop.tell([-float(np.sum(v**2)) for v in batch.vectors])
    return params, [-float(np.sum(np.square(p))) for p in params], generations


def _replay(params, fitness, generations=(), statuses=(), budget=60):  # noqa: ANN001, ANN202
    loop = BudgetLoop(make_optimiser("ga", 3, 7, {}), max_evaluations=budget)
    return replay_history(loop, StoredHistory(params, fitness, statuses, generations))


def test_a_stored_history_replays_and_a_changed_fitness_or_generation_is_found() -> None:
    params, fitness, generations = _history(60)
    told: list[int] = []
    loop = BudgetLoop(make_optimiser("ga", 3, 7, {}), max_evaluations=60)
    done = replay_history(loop, StoredHistory(params, fitness, (), generations), lambda b, f: told.append(len(f)))
    assert done.ok and done.checked == 60 and done.max_abs_diff == 0.0 and sum(told) == 60
    size = told[0]
    worse = list(fitness)
    worse[int(np.argmax(fitness[:size]))] = -1e9  # the first generation's best becomes its worst
    changed = _replay(params, worse)
    assert not changed.ok and changed.mismatch is not None and changed.mismatch >= size
    moved = _replay(params, fitness, [0] * 60)
    assert moved.mismatch == size and "stored in generation 0" in moved.why


def test_a_history_ending_mid_generation_or_still_open_hands_its_batch_back_untold() -> None:
    params, fitness, _ = _history(60)
    part = _replay(params[:5], fitness[:5])
    assert part.ok and part.checked == 5 and part.open_batch is not None and part.last == range(0, 5)
    statuses = ["done"] * 59 + ["running"]
    still_open = _replay(params, fitness, statuses=statuses)
    assert still_open.ok and still_open.open_batch is not None
    early = _replay(params, fitness, statuses=["running"] + ["done"] * 59)
    assert early.mismatch is not None and "still open" in early.why
    beyond = _replay(params, fitness, budget=30)
    assert beyond.mismatch == 30 and "budget of 30" in beyond.why


def test_a_pruned_evaluation_is_told_its_stored_bound_again() -> None:
    params, fitness, generations = _history(12)
    statuses = ["done"] * 12
    statuses[3], bounds = "pruned", [None] * 12
    bounds[3] = fitness[3]  # what the run was told for it (its fitness is not stored)
    told: list[list[float]] = []
    loop = BudgetLoop(make_optimiser("ga", 3, 7, {}), max_evaluations=12)
    stored = StoredHistory(params, [None if k == 3 else f for k, f in enumerate(fitness)], statuses, generations,
                           bounds)
    assert replay_history(loop, stored, lambda b, f: told.append(list(f))).ok  # the GA asks as the run did
    assert told[0][3] == fitness[3]


def test_a_multi_objective_history_is_told_each_objective_again() -> None:
    import pytest

    pytest.importorskip("optuna", reason="optuna-nsga2 needs optuna (the test extra installs it)")

    def values(v: np.ndarray) -> list[float]:
        return [-float(np.sum((v - 0.5) ** 2)), -float(np.sum((v + 0.5) ** 2))]

    def nsga2() -> BudgetLoop:
        return BudgetLoop(make_optimiser("optuna-nsga2", 2, 5, {"population_size": 4}), max_evaluations=16)

    loop, params, generations, stored = nsga2(), [], [], []
    while (batch := loop.ask()) is not None:
        params += [v.tolist() for v in batch.vectors]
        generations += [batch.generation] * len(batch.vectors)
        told = [values(v) for v in batch.vectors]
        stored += told
        loop.tell(told)
    first = [f[0] for f in stored]  # the evaluations' fitness: the first objective
    replayed = replay_history(nsga2(), StoredHistory(params, first, (), generations, (), stored))
    assert replayed.ok and replayed.checked == 16 and replayed.max_abs_diff == 0.0
    # without the objectives' values every evaluation is told as failed: the second generation
    # is asked differently (an export written before evaluation lines carried the values)
    alone = replay_history(nsga2(), StoredHistory(params, first, (), generations))
    assert not alone.ok and alone.mismatch == 4 and "different vector" in alone.why
