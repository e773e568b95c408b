"""Random search (report, chapter 4.4): batches of uniform samples in [-1, 1]^n.

The baseline every other method must beat, and a test bench for the simulation.
Each ask returns ``batch_size`` fresh points; it never stops by itself.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from modgait.protocol.wire import MAX_BATCH
from pydantic import BaseModel, ConfigDict, Field

from .base import Optimiser, uniform


class RandomSearchOptions(BaseModel):
    """Options of random search (all optional)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    batch_size: int | None = Field(
        None, ge=1, le=MAX_BATCH, description="Points per ask; default 4 * dimension (at least 4)."
    )
    prune: bool = Field(
        True,
        description="Skip a vector's remaining trials once one scores below the best so far "
        "(exact: the result is the same; a min run only).",
    )


class RandomSearch(Optimiser):
    name = "random"

    def __init__(
        self, dimension: int, seed: int, options: RandomSearchOptions | None = None
    ) -> None:
        super().__init__(dimension, seed)
        self.options = options or RandomSearchOptions()
        self.batch_size = self.options.batch_size or max(4, 4 * dimension)

    def _propose(self) -> np.ndarray:
        return uniform(self.rng, self.batch_size, self.dimension)

    def _update(self, vectors: np.ndarray, fitnesses: np.ndarray) -> None:
        # Nothing to learn: the base class already tracks the best ever seen.
        return None

    def prune_below(self) -> float | None:
        # Exact: the only decision is the best, and a vector scoring below the best of the
        # batches before cannot become it (a tie neither: the earlier evaluation keeps it).
        if self.options.prune and self.pending and math.isfinite(self._best_f):
            return self._best_f
        return None

    def _summary(self) -> dict[str, Any]:
        return {"batch_size": self.batch_size}
