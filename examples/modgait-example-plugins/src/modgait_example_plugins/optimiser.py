"""``example-hill-climber``: the optimiser contract of modgait, written from scratch.

Contract (``sim.plugins``, docs/plugins.md): the plugin object has ``make(dimension, seed,
options)`` returning an object with

* ``ask()`` -> a list of float vectors in [-1, 1]^dimension, all evaluated in parallel; asked
  again before ``tell`` it returns the same batch;
* ``tell(vectors, fitnesses)`` -> None: the fitnesses (maximised; None, NaN or -inf for a
  failed evaluation) of exactly the last asked vectors, in order;
* ``done`` -> True once it stops by itself (a budget is the task manager's business);
* ``best`` -> ``(vector, fitness)`` of the best told so far, or None;

and optionally ``options_model``, a pydantic model of its options (the server refuses a run
whose options it does not validate). All randomness comes from the seed, and the same seed
with the same fitnesses gives the same asks: ``modgait resume`` rebuilds the state by
replaying a run's stored history through a fresh instance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class HillClimberOptions(BaseModel):
    """Options of the hill climber (all optional)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    batch_size: int = Field(8, ge=1, le=1000, description="Mutants per generation.")
    step: float = Field(0.3, gt=0.0, le=2.0, description="Initial mutation step (std dev).")
    shrink: float = Field(0.85, gt=0.0, le=1.0, description="Step factor after a generation without progress.")
    min_step: float = Field(1e-6, ge=0.0, description="Stop when the step falls below this.")


class HillClimber:
    """Mutants around the best point so far; the step shrinks when none of them is better."""

    def __init__(self, dimension: int, seed: int, options: HillClimberOptions) -> None:
        self.dimension = int(dimension)
        self.options = options
        self._rng = np.random.default_rng(seed)
        self._centre = self._rng.uniform(-1.0, 1.0, self.dimension)
        self._centre_f = -math.inf
        self._step = options.step
        self._pending: np.ndarray | None = None
        self._first = True

    def ask(self) -> list[np.ndarray]:
        if self._pending is None:
            if self._first:  # evaluate the start point with the first mutants
                noise = self._rng.normal(0.0, self._step, (self.options.batch_size - 1, self.dimension))
                batch = np.vstack([self._centre, self._centre + noise])
            else:
                noise = self._rng.normal(0.0, self._step, (self.options.batch_size, self.dimension))
                batch = self._centre + noise
            self._pending = np.clip(batch, -1.0, 1.0)
        return [row.copy() for row in self._pending]

    def tell(self, vectors: Sequence[Sequence[float]], fitnesses: Sequence[float | None]) -> None:
        if self._pending is None or len(vectors) != len(self._pending) or len(fitnesses) != len(vectors):
            raise ValueError("tell() must get exactly the vectors of the last ask(), with one fitness each")
        values = [(-math.inf if f is None or math.isnan(float(f)) else float(f)) for f in fitnesses]
        k = int(np.argmax(values))
        if values[k] > self._centre_f:
            self._centre, self._centre_f = self._pending[k].copy(), values[k]
        else:
            self._step *= self.options.shrink
        self._pending = None
        self._first = False

    @property
    def done(self) -> bool:
        return self._pending is None and self._step < self.options.min_step

    @property
    def best(self) -> tuple[np.ndarray, float] | None:
        if not math.isfinite(self._centre_f):
            return None
        return self._centre.copy(), self._centre_f


class _Plugin:
    """The plugin object the entry point names."""

    options_model = HillClimberOptions
    summary = "Example plugin: a seeded hill climber with a shrinking step."

    @staticmethod
    def make(dimension: int, seed: int, options: HillClimberOptions) -> HillClimber:
        return HillClimber(dimension, seed, options)


plugin = _Plugin()
