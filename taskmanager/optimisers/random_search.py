"""Random search (report, chapter 4.4): batches of uniform samples in [-1, 1]^n.

The baseline every other method must beat, and a test bench for the simulation.
Each ask returns ``batch_size`` fresh points; it never stops by itself.
"""

from __future__ import annotations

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

    def _summary(self) -> dict[str, Any]:
        return {"batch_size": self.batch_size}
