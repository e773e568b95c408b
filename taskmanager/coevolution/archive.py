"""MAP-Elites over bodies: a grid over two morphological descriptors, one elite per cell.

Mouret and Clune (2015)'s algorithm over ``sim.robot.genome``'s trees: generation 0 asks ``initial_size`` random bodies; every later generation asks
``batch_size`` children of elites drawn uniformly from the filled cells (a crossover of
two with ``crossover_rate``, then a mutation; ``sim.robot.genome``). A told body goes to
the cell of its descriptors (``sim.robot.descriptors``; a value on or past a range's end
falls in the edge bin) and replaces the cell's elite only if it is strictly fitter; a
failed evaluation is never kept. If no body has been kept yet, the next ask is random
bodies again.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from modgait.sim.robot.descriptors import DESCRIPTORS, GRID_DESCRIPTORS, describe
from modgait.sim.robot.spec import ModuleSpec
from pydantic import Field, model_validator

from .base import BodyLoop, BodyLoopOptions, Payload, Scored

Cell = tuple[int, int]


class MapElitesOptions(BodyLoopOptions):
    """Options of MAP-Elites over bodies (all optional)."""

    descriptors: tuple[str, str] = Field(
        GRID_DESCRIPTORS,
        description="the grid's two axes, names from sim.robot.descriptors "
        f"({', '.join(DESCRIPTORS)})",
    )
    bins: tuple[int, int] = Field((10, 10), description="bins along each axis (1..100)")
    ranges: tuple[tuple[float, float], tuple[float, float]] = Field(
        ((0.0, 1.0), (0.0, 1.0)), description="[low, high] of each axis (low < high)"
    )
    initial_size: int = Field(20, ge=1, le=10_000, description="random bodies of generation 0")
    batch_size: int = Field(10, ge=1, le=10_000, description="children asked per generation")

    @model_validator(mode="after")
    def _check_grid(self) -> MapElitesOptions:
        for i, name in enumerate(self.descriptors):
            if name not in DESCRIPTORS:
                raise ValueError(
                    f"descriptors[{i}]: unknown descriptor {name!r} "
                    f"(known: {', '.join(DESCRIPTORS)})"
                )
        if self.descriptors[0] == self.descriptors[1]:
            raise ValueError("descriptors: the two axes must differ")
        for i, n in enumerate(self.bins):
            if not 1 <= n <= 100:
                raise ValueError(f"bins[{i}]: {n} is not in 1..100")
        for i, (low, high) in enumerate(self.ranges):
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise ValueError(f"ranges[{i}]: [{low}, {high}] is empty (need low < high)")
        return self


class MapElites(BodyLoop):
    name = "map-elites"
    options_model = MapElitesOptions
    options: MapElitesOptions

    def __init__(self, seed: int, options: MapElitesOptions | None = None) -> None:
        super().__init__(seed, options)
        self._cells: dict[Cell, Scored] = {}

    # -- the grid ----------------------------------------------------------------------

    def features(self, body: ModuleSpec) -> tuple[float, float]:
        values = describe(body)
        first, second = self.options.descriptors
        return values[first], values[second]

    def cell_of(self, features: tuple[float, float]) -> Cell:
        index = []
        for value, bins, (low, high) in zip(
            features, self.options.bins, self.options.ranges, strict=True
        ):
            k = math.floor((value - low) / (high - low) * bins)
            index.append(min(max(k, 0), bins - 1))
        return index[0], index[1]

    @property
    def elites(self) -> dict[Cell, Scored]:
        """The archive, cell -> elite, in cell order."""
        return {cell: self._cells[cell] for cell in sorted(self._cells)}

    @property
    def coverage(self) -> float:
        """Share of the grid's cells holding an elite."""
        return len(self._cells) / (self.options.bins[0] * self.options.bins[1])

    # -- ask/tell ----------------------------------------------------------------------

    def _propose(self, rng: np.random.Generator) -> list[tuple[ModuleSpec, Payload]]:
        if not self._cells:
            return self._random(rng, self.options.initial_size)
        elites = list(self.elites.values())

        def pick(r: np.random.Generator) -> Scored:
            return elites[int(r.integers(len(elites)))]

        return [self._child(rng, pick) for _ in range(self.options.batch_size)]

    def _update(self, scored: list[Scored]) -> None:
        for entry in scored:
            if not math.isfinite(entry.fitness):
                continue
            cell = self.cell_of(self.features(entry.body))
            incumbent = self._cells.get(cell)
            if incumbent is None or entry.fitness > incumbent.fitness:
                self._cells[cell] = entry

    def _kept(self) -> list[Scored]:
        return list(self.elites.values())

    # -- state -------------------------------------------------------------------------

    def _state(self) -> dict[str, Any]:
        return {
            "archive": [
                {"cell": list(cell), **entry.to_json()} for cell, entry in self.elites.items()
            ]
        }

    def _load_state(self, state: dict[str, Any]) -> None:
        self._cells = {}
        for item in state["archive"]:
            cell = (int(item["cell"][0]), int(item["cell"][1]))
            entry = Scored.from_json(item)
            if self.cell_of(self.features(entry.body)) != cell:
                raise ValueError(f"archive: the body stored in cell {list(cell)} belongs elsewhere")
            self._cells[cell] = entry
