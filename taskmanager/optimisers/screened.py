"""Screened CMA-ES: a CMA-ES descent, a uniform screen of chosen coordinates, a refinement.

Made for landscapes where a few coordinates hold narrow, isolated optima that a converging
CMA-ES does not leave: a CPG's phase lags on a quadruped (experiments/fast-gaits.md, "Screened
CMA-ES": at a legs-down posture 1 random lag pattern in 300 walks 10 m, and a lag moved by
pi/8 costs metres). Whether the screen pays is the experiment's to say: on the quadruped the
method did not beat plain ``cma-es`` given the same budget (same page). Three stages:

1. **descent**: CMA-ES (the ``cma-es`` defaults, or ``sigma0`` / ``popsize``) for whole
   generations until at least ``descent`` evaluations are told, or until it stops by itself;
   with the same seed it asks exactly what ``cma-es`` asks;
2. **screen**: one batch of ``screen`` vectors, each the best vector told so far with the
   ``coordinates`` redrawn uniformly in [-1, 1] (every coordinate when none are named);
3. **refine**: a new CMA-ES from the best vector told so far (screen included), step
   ``refine_sigma``, until the budget (the caller's) or its own stop.

Deterministic: the descent's CMA-ES has this optimiser's seed (so it is ``cma-es``'s run);
the screen and the refinement's seed draw from this optimiser's own Generator, seeded with
the same seed. Its stream is therefore the descent's again (the screen's first draws are the
numbers of the descent's random start, in other roles): harmless for a uniform screen, and
kept so that the committed runs recompute.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from modgait.protocol.wire import MAX_BATCH
from pydantic import BaseModel, ConfigDict, Field, field_validator

from .base import LOWER, UPPER, Optimiser, OptionsError
from .cmaes import CMAES, CMAESOptions

Stage = Literal["descent", "screen", "refine"]


class ScreenedCMAESOptions(BaseModel):
    """Options of screened CMA-ES (all optional)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    descent: int = Field(
        720,
        ge=1,
        description="Evaluations of the first CMA-ES descent (whole generations, at least this many).",
    )
    screen: int = Field(
        360,
        ge=1,
        description="Vectors of the screen: the best so far with the coordinates redrawn.",
    )
    coordinates: list[int] | None = Field(
        None,
        min_length=1,
        description="0-based coordinates the screen redraws uniformly; default every coordinate.",
    )
    refine_sigma: float = Field(
        0.05, gt=0.0, le=2.0, description="Initial step of the refining CMA-ES, in box units."
    )
    sigma0: float = Field(
        0.4, gt=0.0, le=2.0, description="Initial step of the descent, in box units."
    )
    popsize: int | None = Field(
        None,
        ge=2,
        le=MAX_BATCH,  # a generation is one batch post
        description="Population of both CMA-ES stages; default pycma's 4 + floor(3 ln n).",
    )
    prune: bool = Field(
        True,
        description="In the screen, skip a vector's remaining trials once one scores below the "
        "best so far (exact: only the best goes on; a min run only).",
    )

    @field_validator("coordinates")
    @classmethod
    def _distinct_indices(cls, value: list[int] | None) -> list[int] | None:
        if value is not None and (min(value) < 0 or len(set(value)) != len(value)):
            raise ValueError("must be distinct non-negative indices")
        return value

    def descent_options(self) -> CMAESOptions:
        """The descent's CMA-ES options (the refinement's too, with ``refine_sigma``): a
        ``cma-es`` run with this seed, ``sigma0`` and ``popsize`` asks what the descent asks."""
        return CMAESOptions(sigma0=self.sigma0, popsize=self.popsize)


class ScreenedCMAES(Optimiser):
    name = "screened-cma-es"

    def __init__(
        self, dimension: int, seed: int, options: ScreenedCMAESOptions | None = None
    ) -> None:
        super().__init__(dimension, seed)
        self.options = options or ScreenedCMAESOptions()
        coordinates = self.options.coordinates or list(range(dimension))
        if max(coordinates) >= dimension:
            raise OptionsError(
                f"screened-cma-es: option 'coordinates': indices must be below the dimension "
                f"{dimension}, got {coordinates}"
            )
        self.coordinates = np.array(sorted(coordinates))
        self.stage: Stage = "descent"
        self.stage_starts: dict[str, int] = {"descent": 0}
        # the descent is cma-es with this seed, so it asks exactly what `cma-es` asks
        self._cma = CMAES(dimension, seed, self.options.descent_options())
        self._screen_base: np.ndarray | None = None

    def _propose(self) -> np.ndarray:
        if self.stage == "screen":
            assert self._screen_base is not None
            batch = np.tile(self._screen_base, (self.options.screen, 1))
            batch[:, self.coordinates] = self.rng.uniform(
                LOWER, UPPER, size=(self.options.screen, len(self.coordinates))
            )
            return batch
        return np.array(self._cma.ask())

    def _update(self, vectors: np.ndarray, fitnesses: np.ndarray) -> None:
        if self.stage == "screen":
            self._start_refinement()
            return
        self._cma.tell(list(vectors), list(fitnesses))
        if self.stage == "descent" and (self.evaluations >= self.options.descent or self._cma.done):
            best = self.best
            # every evaluation failed: screen around the centre of the box
            self._screen_base = best[0] if best is not None else np.zeros(self.dimension)
            self.stage = "screen"
            self.stage_starts["screen"] = self.evaluations

    def _start_refinement(self) -> None:
        best = self.best
        start = best[0] if best is not None else self._screen_base
        seed = int(self.rng.integers(2**31))
        refine = self.options.descent_options().model_copy(
            update={"sigma0": self.options.refine_sigma}
        )
        self._cma = CMAES(self.dimension, seed, refine, x0=start)
        self.stage = "refine"
        self.stage_starts["refine"] = self.evaluations

    def prune_below(self) -> float | None:
        # The screen is exact to prune: the refinement starts from its best, nothing else of
        # it is kept. The descent and the refinement are CMA-ES, which ranks every point.
        if self.options.prune and self.pending and self.stage == "screen" and math.isfinite(self._best_f):
            return self._best_f
        return None

    def _is_done(self) -> bool:
        return self.stage == "refine" and self._cma.done

    def _summary(self) -> dict[str, Any]:
        inner = self._cma.state_summary()
        return {
            "stage": self.stage,
            "stage_starts": dict(self.stage_starts),
            "sigma": inner["sigma"],
            "popsize": inner["popsize"],
        }
