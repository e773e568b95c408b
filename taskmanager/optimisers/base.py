"""The optimiser contract shared by every algorithm.

An optimiser is a pure, seeded state machine driven by ask/tell:

    opt = make_optimiser("ga", dimension=9, seed=7, options={})
    while not opt.done:
        batch = opt.ask()                       # evaluate all of these, in parallel
        opt.tell(batch, [f(x) for x in batch])  # same vectors, same order

Invariants (relied on by the task manager's resume, which replays a run's stored
history through a fresh optimiser):

* No I/O, no printing, no global random state, nothing that depends on wall time
  or on dict/set iteration order. All randomness comes from one per-instance
  ``numpy.random.Generator`` built from the seed.
* Same seed + same fitnesses => the same sequence of asked vectors, bit for bit.
* ``ask()`` called again before ``tell()`` returns the same pending batch (copies)
  without consuming randomness, so a caller may ask, crash, and ask again.
* Vectors are float64 arrays of shape ``(dimension,)`` inside the bounds [-1, 1];
  callers get copies, so mutating them cannot corrupt the optimiser.
* Fitness is MAXIMISED. ``None``, NaN and ``-inf`` mean "failed evaluation" and are
  treated as the worst possible value; ``+inf`` is rejected.
* ``prune_below()`` (after ``ask()``) may name a score such that telling any value below
  it, instead of an evaluation's true fitness below it, changes nothing the optimiser does
  (its asks, its best): the task manager then lets the server prune an evaluation once one
  of its trials is below it, and tells the pruned evaluation its upper bound (the min of the
  trials run, below the threshold). Exact pruning is on by default; an optimiser for which
  such a score is an approximation offers it only behind an option (docs/optimisers.md,
  "Pruning").
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

LOWER = -1.0
UPPER = 1.0
# Two vectors are "the same ask" when every component agrees to this. Vectors told back
# may have gone through JSON and a database; both keep float64 exactly, but accept tiny
# differences rather than fail a run on a float32 hop. A run's history replayed on another
# CPU asks what was stored only up to rounding (numpy's BLAS kernel is chosen by the CPU
# and rounds differently: measured 4e-16 to 5e-10 on the committed runs, and two CMA-ES
# runs drifted past it), which the task manager's resume check, the audit's --replay and
# any offline replay (taskmanager.replay) accept through this same bound (docs/optimisers.md, "On another CPU").
SAME_VECTOR_ATOL = 1e-9


def max_abs_diff(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> float:
    """The largest |a_i - b_i|, what SAME_VECTOR_ATOL bounds: inf for vectors of different
    lengths or with a NaN, so that neither passes for the same ask."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        return math.inf
    diff = np.abs(x - y)
    return math.inf if bool(np.isnan(diff).any()) else float(diff.max(initial=0.0))


class OptimiserError(RuntimeError):
    """Base class of every error raised by an optimiser at run time."""


class TellMismatchError(OptimiserError, ValueError):
    """``tell()`` was given vectors or fitnesses that do not match the last ``ask()``."""


class OptimiserDoneError(OptimiserError):
    """``ask()`` was called on an optimiser whose own stop criterion has fired."""


class OptionsError(ValueError):
    """Unknown algorithm, or options that do not validate (message names the option)."""


def clip(x: np.ndarray) -> np.ndarray:
    """Project onto the box [-1, 1]^n (returns a new float64 array)."""
    return np.clip(np.asarray(x, dtype=float), LOWER, UPPER)


def uniform(rng: np.random.Generator, count: int, dimension: int) -> np.ndarray:
    """``count`` points drawn uniformly in the box, shape ``(count, dimension)``."""
    return rng.uniform(LOWER, UPPER, size=(count, dimension))


def _is_int(value: object) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


def as_fitness_array(fitnesses: Sequence[float | None], expected: int) -> np.ndarray:
    """Validate told fitnesses; failures (None, NaN, -inf) become ``-inf``."""
    values = list(fitnesses)
    if len(values) != expected:
        raise TellMismatchError(
            f"tell() got {len(values)} fitnesses for a batch of {expected} vectors"
        )
    out = np.empty(expected, dtype=float)
    for i, value in enumerate(values):
        if value is None:
            out[i] = -math.inf
            continue
        try:
            f = float(value)
        except (TypeError, ValueError) as exc:
            raise TellMismatchError(f"fitness #{i} is not a number: {value!r}") from exc
        if math.isnan(f):
            f = -math.inf
        elif f == math.inf:
            raise TellMismatchError(
                f"fitness #{i} is +inf; report failed evaluations as None or -inf"
            )
        out[i] = f
    return out


class Optimiser(abc.ABC):
    """Base class: batch bookkeeping, tell validation and best-ever tracking.

    Subclasses implement ``_propose()`` (the next batch, as an ``(m, n)`` array
    already inside the bounds), ``_update(vectors, fitnesses)`` (fitnesses already
    validated, failures as ``-inf``) and may override ``_is_done()`` and
    ``_summary()``. ``generation`` counts completed ask/tell rounds.
    """

    name: str = "optimiser"

    def __init__(self, dimension: int, seed: int) -> None:
        if not _is_int(dimension) or dimension < 1:
            raise ValueError(f"dimension must be a positive integer, got {dimension!r}")
        if not _is_int(seed) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.dimension = int(dimension)
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.generation = 0
        self.evaluations = 0
        self._pending: np.ndarray | None = None
        self._best_x: np.ndarray | None = None
        self._best_f = -math.inf

    # -- public contract -------------------------------------------------------------

    def ask(self) -> list[np.ndarray]:
        """Return the next batch of vectors to evaluate (all of them, in parallel).

        Raises:
            OptimiserDoneError: the optimiser's own stop criterion has fired.
        """
        if self._pending is None:
            if self.done:
                raise OptimiserDoneError(f"{self.name} optimiser is done; do not ask again")
            batch = np.atleast_2d(np.asarray(self._propose(), dtype=float))
            if batch.shape[1] != self.dimension or batch.shape[0] == 0:
                raise AssertionError(f"{self.name} proposed a batch of shape {batch.shape}")
            self._pending = clip(batch)
        return [row.copy() for row in self._pending]

    def tell(self, vectors: Sequence[Sequence[float]], fitnesses: Sequence[float | None]) -> None:
        """Report the fitnesses of the last asked batch.

        Args:
            vectors: exactly the vectors of the last ``ask()``, in the same order.
            fitnesses: one value per vector, maximised; None/NaN/-inf = failed.

        Raises:
            TellMismatchError: nothing was asked, or vectors/fitnesses do not match.
        """
        if self._pending is None:
            raise TellMismatchError("tell() without a pending ask()")
        pending = self._pending
        if len(vectors) != len(pending):
            raise TellMismatchError(
                f"tell() got {len(vectors)} vectors but the last ask() returned {len(pending)}"
            )
        for i, (given, asked) in enumerate(zip(vectors, pending, strict=True)):
            arr = np.asarray(given, dtype=float)
            if arr.shape != asked.shape or not np.allclose(arr, asked, rtol=0.0, atol=SAME_VECTOR_ATOL):
                raise TellMismatchError(
                    f"tell() vector #{i} is not vector #{i} of the last ask() "
                    "(tell exactly the asked vectors, in the same order)"
                )
        values = as_fitness_array(fitnesses, len(pending))
        # State is updated from our own copies, so round-trip noise never leaks in.
        self._pending = None
        for x, f in zip(pending, values, strict=True):
            if f > self._best_f:
                self._best_f = float(f)
                self._best_x = x.copy()
        self.evaluations += len(pending)
        self.generation += 1
        self._update(pending, values)

    def prune_below(self) -> float | None:
        """The pending batch's pruning threshold (module docstring): a finite score below
        which an evaluation's exact value cannot change this optimiser's next decision, or
        None (no pruning: the default, right for any optimiser that ranks every point)."""
        return None

    @property
    def done(self) -> bool:
        """True once the optimiser's own stop criterion has fired (a budget is the caller's)."""
        return self._pending is None and self._is_done()

    @property
    def best(self) -> tuple[np.ndarray, float] | None:
        """Best vector ever told with a finite fitness, and that fitness (or None)."""
        if self._best_x is None:
            return None
        return self._best_x.copy(), self._best_f

    @property
    def pending(self) -> bool:
        """True between an ``ask()`` and its ``tell()``."""
        return self._pending is not None

    def state_summary(self) -> dict[str, Any]:
        """Small JSON-safe dict for progress display."""
        summary: dict[str, Any] = {
            "algorithm": self.name,
            "generation": self.generation,
            "evaluations": self.evaluations,
            "best_fitness": None if self._best_x is None else self._best_f,
        }
        summary.update(self._summary())
        return summary

    # -- for subclasses ----------------------------------------------------------

    @abc.abstractmethod
    def _propose(self) -> np.ndarray:
        """The next batch, shape ``(m, dimension)`` with m >= 1."""

    @abc.abstractmethod
    def _update(self, vectors: np.ndarray, fitnesses: np.ndarray) -> None:
        """Absorb the results of the batch ``_propose()`` returned last."""

    def _is_done(self) -> bool:
        return False

    def _summary(self) -> dict[str, Any]:
        return {}


def replay(
    optimiser: Optimiser,
    lookup: Callable[[list[np.ndarray]], Sequence[float | None] | None],
) -> int:
    """Rebuild an optimiser's state from stored results; returns batches replayed.

    Repeatedly asks, and passes the batch to ``lookup``, which returns the stored
    fitnesses of those vectors in order, or None when that batch was not (fully)
    evaluated yet. Stops at the first None (the batch stays pending, ready to be
    posted) or when the optimiser is done. Because optimisers are deterministic,
    this reproduces exactly the state of the run that produced the history.
    """
    replayed = 0
    while not optimiser.done:
        batch = optimiser.ask()
        fitnesses = lookup(batch)
        if fitnesses is None:
            break
        optimiser.tell(batch, fitnesses)
        replayed += 1
    return replayed
