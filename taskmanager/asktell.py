"""The ask/tell budget loop: how an optimiser is driven under a budget, written once.

The task manager's driver (``taskmanager.driver.RunDriver.drive``), the audit's offline
replay of a stored run (``modgait.experiment.audit.replay_run``) and a study's local runs
(experiments/fast_gaits: ``run`` and ``extend``) all drive an optimiser through
`BudgetLoop`, so that a run resumed, audited or continued is asked and told exactly what
the original run was::

    loop = BudgetLoop(optimiser, max_evaluations=720)
    while (batch := loop.ask()) is not None:
        loop.tell([evaluate(x) for x in batch.vectors])  # one fitness per (cut) vector
    loop.stop  # why it stopped: "evaluations", "generations", "optimiser" or "cut"

The rules, in order: stop after a batch the budget cut; stop when the evaluation budget is
reached, or the generation budget, or when the optimiser stopped by itself (``done``); else
ask, and cut the population to what is left of the budget (`within_budget`). Every batch
counts its evaluations and a generation, but only a whole one is told: a cut population is
never told (the run ends there), so optimisers needing whole populations are not fed a
partial one.

Pure and synchronous: no I/O, no logging. Evaluating the vectors, and for a replay matching
them against stored ones, are the caller's, between `BudgetLoop.ask` and `BudgetLoop.tell`
(so a caller's own work after a tell, e.g. reporting the generation, comes before the next
ask, as the driver has always done it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from modgait.protocol.status import EvalStatus

# Why a loop stopped, in the order the checks are made.
Stop = Literal["cut", "evaluations", "generations", "optimiser"]


def within_budget(vectors: list[np.ndarray], done: int, max_evaluations: int | None) -> list[np.ndarray]:
    """What of an asked population is evaluated after `done` evaluations: all of it, or
    only what fits when it would overrun the budget. A cut population is never told (the
    run ends there), so optimisers needing whole populations are not fed a partial one."""
    if max_evaluations is not None and len(vectors) > max_evaluations - done:
        return vectors[: max(0, max_evaluations - done)]
    return vectors


def told_fitness(evaluation: Mapping[str, Any]) -> float:
    """The value told to the optimiser: a failed evaluation is the worst possible; a pruned
    one its upper bound, below the threshold its optimiser asked for (``prune_below``), so
    any value there gives the same decision."""
    if evaluation["status"] == EvalStatus.PRUNED and evaluation.get("upper_bound") is not None:
        return float(evaluation["upper_bound"])
    if evaluation["status"] != EvalStatus.DONE or evaluation.get("fitness") is None:
        return -math.inf
    return float(evaluation["fitness"])


def told_values(evaluation: Mapping[str, Any], objectives: int = 1) -> float | list[float] | None:
    """What a stored evaluation tells an optimiser of `objectives` values per vector: the
    fitness (``told_fitness``) for one; for several the evaluation's ``fitnesses`` (each
    objective's aggregate), or None, a failed evaluation, when it is not done with them."""
    if objectives == 1:
        return told_fitness(evaluation)
    values = evaluation.get("fitnesses")
    if evaluation["status"] != EvalStatus.DONE or not isinstance(values, list) or len(values) != objectives:
        return None
    return [float(v) for v in values]


def prune_threshold(optimiser: Any, aggregate_name: str, trials: int) -> float | None:
    """The ``prune_below`` a batch is posted with: the optimiser's threshold for its pending
    batch (``Optimiser.prune_below``; None from one without it, a plugin's), for a run whose
    aggregate is ``min`` (one trial bounds a min, not a mean) and whose evaluations have
    more than one trial (with one there is no trial to skip: pruning would only store an
    upper bound where the full score is known)."""
    ask = getattr(optimiser, "prune_below", None)
    value = ask() if aggregate_name == "min" and trials > 1 and ask is not None else None
    return float(value) if value is not None and math.isfinite(value) else None


@dataclass(frozen=True)
class Batch:
    """One asked generation and what of it is evaluated."""

    generation: int  # 0 for the first batch
    start: int  # index of its first evaluation in the run (the evaluations before it)
    asked: list[np.ndarray]  # the whole population, as the optimiser asked it (float64)
    vectors: list[np.ndarray]  # what is evaluated: `asked`, or its first part if the budget cut it

    @property
    def cut(self) -> bool:
        """The budget cut the population: this batch is the last and is not told."""
        return len(self.vectors) < len(self.asked)


class BudgetLoop:
    """Drives `optimiser` from its first ask under `max_evaluations` and/or
    `max_generations` (None: no such budget).

    Call `ask` for the next batch (None once stopped, `stop` saying why), then `tell`
    with one fitness per vector of `Batch.vectors` before asking again. Exceptions of the
    optimiser's ``ask`` and ``tell`` pass through and leave the loop where it was.
    """

    def __init__(
        self,
        optimiser: Any,
        *,
        max_evaluations: int | None,
        max_generations: int | None = None,
    ) -> None:
        self.optimiser = optimiser
        self.max_evaluations = max_evaluations
        self.max_generations = max_generations
        self.evaluations = 0  # of the batches told so far (cut or not)
        self.generation = 0  # batches told so far: the next batch's generation number
        self.stop: Stop | None = None
        self._pending: Batch | None = None
        self._cut = False

    def _stop_reason(self) -> Stop | None:
        if self._cut:
            return "cut"
        if self.max_evaluations is not None and self.evaluations >= self.max_evaluations:
            return "evaluations"
        if self.max_generations is not None and self.generation >= self.max_generations:
            return "generations"
        if self.optimiser.done:
            return "optimiser"
        return None

    def ask(self) -> Batch | None:
        """The next batch, or None when the loop stops (then and after: `stop` says why)."""
        if self._pending is not None:
            raise RuntimeError("BudgetLoop.ask() again before the last batch was told")
        if self.stop is None:
            self.stop = self._stop_reason()
        if self.stop is not None:
            return None
        asked = [np.asarray(v, dtype=float) for v in self.optimiser.ask()]
        self._pending = Batch(
            self.generation,
            self.evaluations,
            asked,
            within_budget(asked, self.evaluations, self.max_evaluations),
        )
        return self._pending

    def tell(self, fitnesses: Sequence[Any]) -> None:
        """The fitnesses of the last batch's `vectors`: told to the optimiser if the batch
        is whole (a cut one is not told), then counted as its evaluations and a generation."""
        batch = self._pending
        if batch is None:
            raise RuntimeError("BudgetLoop.tell() without an asked batch")
        if len(fitnesses) != len(batch.vectors):
            raise ValueError(
                f"BudgetLoop.tell() got {len(fitnesses)} fitnesses for a batch of "
                f"{len(batch.vectors)} vectors"
            )
        if not batch.cut:
            self.optimiser.tell(batch.asked, fitnesses)
        # counted only once told: an optimiser refusing the fitnesses leaves the batch pending
        self._pending = None
        self.evaluations += len(batch.vectors)
        self.generation += 1
        self._cut = batch.cut
