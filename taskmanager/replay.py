"""Tell a stored history to a rebuilt optimiser, checking each ask against what was stored.

A run is reproducible only if its optimiser, rebuilt from the stored algorithm, options and
seed and told the stored fitnesses in order, asks the stored vectors again. Everything that
relies on that checks it here, to one tolerance (``SAME_VECTOR_ATOL``: float for float on
the arithmetic that made the data, within rounding on another CPU's BLAS kernel): the
driver resuming a run (``taskmanager.driver``), the audit's replay of committed runs
(``modgait.experiment.audit.replay_run``) and any study that continues or reuses a recorded
run offline.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from modgait.protocol.status import OPEN_STATUSES, EvalStatus
from modgait.taskmanager.asktell import Batch, BudgetLoop, Stop, told_values
from modgait.taskmanager.optimisers import OptimiserError
from modgait.taskmanager.optimisers.base import SAME_VECTOR_ATOL, max_abs_diff

Vector = Sequence[float] | np.ndarray


@dataclass(frozen=True)
class AskCheck:
    """Asked vectors compared with stored ones, in order, up to the first that differs."""

    diffs: tuple[float, ...]  # |asked - stored| of each vector compared; the last may be the mismatch
    bound: float = SAME_VECTOR_ATOL  # what a vector may differ by (0.0: an exact check)

    @property
    def mismatch(self) -> int | None:
        """Position of the first vector further than ``bound`` from its stored one."""
        return len(self.diffs) - 1 if self.diffs and not self.diffs[-1] <= self.bound else None

    @property
    def max_abs_diff(self) -> float:
        """The largest difference of the vectors that matched (0.0: float for float)."""
        matched = self.diffs if self.mismatch is None else self.diffs[:-1]
        return max(matched, default=0.0)


def check_asks(asked: Sequence[Vector], stored: Sequence[Vector], *, exact: bool = False) -> AskCheck:
    """Compare `asked` with `stored` pairwise (as many pairs as the shorter has), up to the
    first pair further apart than SAME_VECTOR_ATOL (`exact`: than 0, float for float)."""
    bound = 0.0 if exact else SAME_VECTOR_ATOL
    diffs: list[float] = []
    for a, s in zip(asked, stored, strict=False):
        diffs.append(max_abs_diff(a, s))
        if not diffs[-1] <= bound:
            break
    return AskCheck(tuple(diffs), bound)


def differs(asked: Vector, stored: Vector, rounding: float = 0.0) -> str:
    """Why an asked vector is not the stored one, for a person reading a replay's verdict."""
    a, s = [float(v) for v in asked], [float(v) for v in stored]
    if len(a) != len(s):
        return f"the optimiser asks a {len(a)}-vector, the stored one has {len(s)} values"
    worst = max(range(len(a)), key=lambda i: abs(a[i] - s[i]))
    why = f"the optimiser asks a different vector (component {worst}: asked {a[worst]!r}, stored {s[worst]!r})"
    if rounding > 0.0:  # the earlier asks matched only to rounding: this CPU's arithmetic is not the data's
        why += (f", after earlier asks that agreed only to rounding (max |diff| {rounding:.2g}): on this "
                "CPU's arithmetic the rounding grew past the bound or sent the optimiser another way; check "
                "this run on the data's kind of CPU and BLAS kernel")
    return why


@dataclass(frozen=True)
class StoredHistory:
    """A run's stored evaluations in index order."""

    params: Sequence[Sequence[float]]
    fitness: Sequence[float | None]
    statuses: Sequence[str] = ()  # empty: every evaluation done
    generations: Sequence[int] = ()  # empty: the generation each was posted in is not known
    upper_bounds: Sequence[float | None] = ()  # a pruned evaluation's bound (told as the driver told it)
    # a multi-objective run's: each evaluation's value of every objective (None: failed or
    # without), told as the driver tells them (``told_values``) to an optimiser of several
    fitnesses: Sequence[Sequence[float] | None] = ()


@dataclass(frozen=True)
class Replayed:
    """How far a stored history replays: the stored evaluations asked again within the
    tolerance (``checked``), the first that is not (``mismatch``, None: none) and why."""

    checked: int
    mismatch: int | None = None
    why: str = ""
    max_abs_diff: float = 0.0  # largest |asked - stored| of the vectors asked again
    last: range = range(0)  # the stored evaluations of the last batch asked
    open_batch: Batch | None = None  # that batch, not told: stored only in part, or with open evaluations

    @property
    def ok(self) -> bool:
        return self.mismatch is None


# why a loop that stopped while evaluations are still stored should not have them
_STOPPED: dict[Stop, str] = {
    "cut": "stored after the budget cut the last generation",
    "evaluations": "stored beyond the budget of {budget} evaluations",
    "generations": "stored beyond the generation budget",
    "optimiser": "stored after the optimiser stopped by itself",
}


def replay_history(loop: BudgetLoop, history: StoredHistory,
                   on_told: Callable[[Batch, list[float]], None] | None = None, *, exact: bool = False) -> Replayed:
    """Drive `loop` through `history`: every batch it asks must be the stored vectors (to
    SAME_VECTOR_ATOL, in the generation they were stored under) and is told their stored
    fitnesses (``told_values``: a failed one is the worst possible; a multi-objective
    optimiser is told each objective's value); ``on_told(batch,
    fitnesses)`` after each tell. Stops at the first evaluation that does not fit, or when
    the history runs out; a last batch stored only in part, or with evaluations still open
    (pending/running), is compared but not told and handed back as ``open_batch``. `exact`:
    the asks must be the stored vectors float for float (``check_asks``)."""
    n, worst, last = len(history.params), 0.0, range(0)
    objectives = int(getattr(loop.optimiser, "objectives", 1))  # as the driver asks it

    def result(checked: int, at: int | None = None, why: str = "", batch: Batch | None = None) -> Replayed:
        return Replayed(checked, at, why, worst, last, batch)

    while loop.evaluations < n:
        done = loop.evaluations
        try:
            batch = loop.ask()
        except OptimiserError as err:
            return result(done, done, f"the optimiser cannot ask: {err}")
        if batch is None:
            assert loop.stop is not None  # ask() returns None only once stopped
            return result(done, done, _STOPPED[loop.stop].format(budget=loop.max_evaluations))
        if not batch.asked:
            return result(done, done, "the optimiser asks an empty generation")
        last = stored = range(done, min(done + len(batch.vectors), n))
        moved = next((k for k in stored if history.generations and history.generations[k] != batch.generation), None)
        span = stored if moved is None else range(done, moved + 1)
        check = check_asks(batch.vectors[: len(span)], [history.params[k] for k in span], exact=exact)
        worst = max(worst, check.max_abs_diff)
        if check.mismatch is not None:
            k = done + check.mismatch
            return result(k, k, differs(batch.vectors[check.mismatch], history.params[k], worst))
        if moved is not None:
            return result(moved, moved, f"asked in generation {batch.generation}, stored in generation "
                                        f"{history.generations[moved]}")
        if len(stored) < len(batch.vectors):
            return result(stored.stop, batch=batch)  # the history ends in this batch (stored mid-generation)
        statuses = [history.statuses[k] if history.statuses else EvalStatus.DONE for k in stored]
        if any(s in OPEN_STATUSES for s in statuses):
            if stored.stop < n:
                return result(stored.stop, stored.stop, f"stored after generation {batch.generation}, which was still open")
            return result(stored.stop, batch=batch)
        told = [told_values({"status": s, "fitness": history.fitness[k],
                             "upper_bound": history.upper_bounds[k] if history.upper_bounds else None,
                             "fitnesses": list(f) if (f := history.fitnesses[k] if history.fitnesses else None) else None},
                            objectives)
                for s, k in zip(statuses, stored, strict=True)]
        try:
            loop.tell(told)  # to the optimiser only if the budget did not cut the batch
        except OptimiserError as err:
            return result(stored.stop, stored.start, f"the optimiser refuses the stored fitnesses: {err}")
        if on_told is not None:
            on_told(batch, told)
    return result(loop.evaluations)
