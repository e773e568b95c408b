"""modgait.taskmanager.asktell: the budget loop every driver of an optimiser shares (the task
manager's driver, the audit's replay, the bench's runs), without a server."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from modgait.taskmanager.asktell import (
    Batch,
    BudgetLoop,
    prune_threshold,
    told_fitness,
    within_budget,
)
from modgait.taskmanager.optimisers import TellMismatchError, make_optimiser


def sphere(x: np.ndarray) -> float:
    return -float(np.asarray(x) @ np.asarray(x))


def run(loop: BudgetLoop) -> list[Batch]:
    """Drive `loop` to its stop, telling the sphere's values; every batch it gave."""
    batches = []
    while (batch := loop.ask()) is not None:
        batches.append(batch)
        loop.tell([sphere(x) for x in batch.vectors])
    return batches


class Fake:
    """An optimiser of `popsize` vectors a generation that stops by itself after `stop_after`
    told generations, recording what it is asked and told."""

    def __init__(self, popsize: int, stop_after: int | None = None) -> None:
        self.popsize = popsize
        self.stop_after = stop_after
        self.asks = 0
        self.told: list[tuple[list[list[float]], list[float]]] = []
        self._pending: list[list[float]] | None = None

    @property
    def done(self) -> bool:
        return self.stop_after is not None and len(self.told) >= self.stop_after

    def ask(self) -> list[list[float]]:
        # lists, not arrays: the loop hands its callers float64 arrays whatever an optimiser returns
        if self._pending is None:
            self.asks += 1
            g = len(self.told)
            self._pending = [[float(g), float(i)] for i in range(self.popsize)]
        return self._pending

    def tell(self, vectors: Any, fitnesses: Any) -> None:
        assert self._pending is not None
        self.told.append(([list(map(float, v)) for v in vectors], list(fitnesses)))
        self._pending = None


def test_a_budget_cut_generation_is_evaluated_in_part_never_told_and_ends_the_loop() -> None:
    opt = make_optimiser("random", 3, 7, {"batch_size": 5})
    loop = BudgetLoop(opt, max_evaluations=12)
    batches = run(loop)
    assert [(b.generation, b.start, len(b.asked), len(b.vectors), b.cut) for b in batches] == [
        (0, 0, 5, 5, False),
        (1, 5, 5, 5, False),
        (2, 10, 5, 2, True),
    ]
    assert loop.evaluations == 12 and loop.generation == 3
    # the budget is reached too, but the cut is what stopped it (checked first)
    assert loop.stop == "cut"
    assert opt.generation == 2 and opt.evaluations == 10  # the cut generation was not told
    assert opt.pending  # it is still the optimiser's open ask
    assert all(v.dtype == np.float64 for v in batches[2].vectors)
    assert [v.tolist() for v in batches[2].vectors] == [v.tolist() for v in batches[2].asked[:2]]
    assert loop.ask() is None and loop.stop == "cut"  # stopped stays stopped


def test_a_budget_reached_at_a_generation_boundary_tells_every_generation() -> None:
    opt = Fake(popsize=5)
    loop = BudgetLoop(opt, max_evaluations=10)
    batches = run(loop)
    assert [b.cut for b in batches] == [False, False]
    assert (loop.stop, loop.evaluations, loop.generation) == ("evaluations", 10, 2)
    assert len(opt.told) == 2 and opt.asks == 2  # no third ask once the budget is spent
    vectors, fitnesses = opt.told[1]
    assert vectors == [[1.0, float(i)] for i in range(5)]  # the whole asked population
    assert fitnesses == [-(1.0 + i * i) for i in range(5)]


def test_the_generation_budget() -> None:
    opt = make_optimiser("random", 2, 1, {"batch_size": 5})
    loop = BudgetLoop(opt, max_evaluations=None, max_generations=3)
    assert len(run(loop)) == 3
    assert (loop.stop, loop.evaluations, loop.generation) == ("generations", 15, 3)
    assert opt.generation == 3 and not opt.pending


def test_whichever_budget_comes_first_stops_it() -> None:
    loop = BudgetLoop(Fake(popsize=5), max_evaluations=12, max_generations=2)
    run(loop)
    assert (loop.stop, loop.evaluations) == ("generations", 10)
    loop = BudgetLoop(Fake(popsize=5), max_evaluations=8, max_generations=2)
    run(loop)
    assert (loop.stop, loop.evaluations, loop.generation) == ("cut", 8, 2)


def test_an_optimiser_stopping_by_itself() -> None:
    opt = Fake(popsize=4, stop_after=3)
    loop = BudgetLoop(opt, max_evaluations=100)
    run(loop)
    assert (loop.stop, loop.evaluations, loop.generation) == ("optimiser", 12, 3)
    assert opt.asks == 3


def test_a_spent_budget_asks_nothing() -> None:
    opt = Fake(popsize=4)
    loop = BudgetLoop(opt, max_evaluations=0)
    assert loop.ask() is None
    assert (loop.stop, opt.asks) == ("evaluations", 0)


def test_it_asks_and_tells_what_the_plain_ask_tell_loop_does() -> None:
    """The loop adds nothing to the optimiser contract's own loop but the budget: CMA-ES
    driven by it asks, batch for batch, what the plain loop asks."""
    plain = make_optimiser("cma-es", 4, 3, {})
    expected: list[list[list[float]]] = []
    while len(expected) < 5:
        asked = plain.ask()
        expected.append([v.tolist() for v in asked])
        plain.tell(asked, [sphere(x) for x in asked])
    loop = BudgetLoop(make_optimiser("cma-es", 4, 3, {}), max_evaluations=None, max_generations=5)
    assert [[v.tolist() for v in b.asked] for b in run(loop)] == expected


def test_misuse_is_refused() -> None:
    loop = BudgetLoop(Fake(popsize=3), max_evaluations=None)
    with pytest.raises(RuntimeError, match="without an asked batch"):
        loop.tell([1.0, 2.0, 3.0])
    assert loop.ask() is not None
    with pytest.raises(RuntimeError, match="before the last batch was told"):
        loop.ask()
    with pytest.raises(ValueError, match="got 2 fitnesses for a batch of 3 vectors"):
        loop.tell([1.0, 2.0])
    assert (loop.evaluations, loop.generation) == (0, 0)


def test_a_refused_tell_leaves_the_batch_pending_and_uncounted() -> None:
    opt = make_optimiser("random", 2, 0, {"batch_size": 2})
    loop = BudgetLoop(opt, max_evaluations=None)
    assert loop.ask() is not None
    with pytest.raises(TellMismatchError):
        loop.tell([1.0, math.inf])  # +inf is not a fitness
    assert (loop.evaluations, loop.generation) == (0, 0)
    loop.tell([1.0, 2.0])
    assert (loop.evaluations, loop.generation, opt.generation) == (2, 1, 1)


def test_within_budget_and_told_fitness() -> None:
    vectors = [np.full(2, float(i)) for i in range(5)]
    assert within_budget(vectors, 3, None) is vectors
    assert within_budget(vectors, 3, 8) is vectors
    assert [v[0] for v in within_budget(vectors, 3, 6)] == [0.0, 1.0, 2.0]
    assert within_budget(vectors, 9, 6) == []
    assert told_fitness({"status": "done", "fitness": 2.5}) == 2.5
    assert told_fitness({"status": "failed", "fitness": 2.5}) == -math.inf
    assert told_fitness({"status": "done", "fitness": None}) == -math.inf
    # a pruned evaluation is told its bound, below the threshold its optimiser sent
    assert told_fitness({"status": "pruned", "fitness": None, "upper_bound": -1.5}) == -1.5


def test_a_threshold_is_posted_for_min_runs_only() -> None:
    class Pruning:
        def prune_below(self) -> float | None:
            return 2.0

    assert prune_threshold(Pruning(), "min", 3) == 2.0
    assert prune_threshold(Pruning(), "mean", 3) is None
    assert prune_threshold(Pruning(), "min", 1) is None  # one trial: nothing to skip, the full score is kept
    assert prune_threshold(object(), "min", 3) is None  # an optimiser without prune_below (a plugin's)


def test_an_ask_that_raises_leaves_the_loop_where_it_was() -> None:
    class FailsOnce(Fake):
        def ask(self) -> list[list[float]]:
            if self.asks == 1 and not getattr(self, "failed", False):
                self.failed = True
                raise RuntimeError("the optimiser's ask failed")
            return super().ask()

    opt = FailsOnce(3)
    loop = BudgetLoop(opt, max_evaluations=6)
    first = loop.ask()
    assert first is not None
    loop.tell([0.0] * 3)
    with pytest.raises(RuntimeError, match="ask failed"):
        loop.ask()
    assert (loop.evaluations, loop.generation, loop.stop) == (3, 1, None)
    second = loop.ask()  # asked again: the same generation, nothing counted twice
    assert second is not None and (second.generation, second.start) == (1, 3)
    loop.tell([0.0] * 3)
    assert loop.ask() is None and loop.stop == "evaluations" and loop.evaluations == 6
