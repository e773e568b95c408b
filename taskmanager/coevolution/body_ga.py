"""A plain generational GA over bodies: the baseline MAP-Elites is measured against.

Generation 0 asks ``population_size`` random bodies. Every later generation keeps the
``elitism`` fittest (they are not evaluated again) and asks ``population_size -
elitism`` children, each of a parent drawn by a tournament of ``tournament_size``
(drawn with replacement; the fittest wins, the earlier on a tie) and, with
``crossover_rate``, crossed with a second tournament's winner, then mutated
(``sim.robot.genome``). The children and the elites are the next population. A failed
evaluation ranks below every finite fitness.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from modgait.sim.robot.spec import ModuleSpec
from pydantic import Field, model_validator

from .base import BodyLoop, BodyLoopOptions, Payload, Scored


class BodyGAOptions(BodyLoopOptions):
    """Options of the body GA (all optional)."""

    population_size: int = Field(20, ge=2, le=10_000, description="bodies per generation")
    elitism: int = Field(
        2, ge=0, description="fittest bodies kept unchanged (less than population_size)"
    )
    tournament_size: int = Field(3, ge=1, description="bodies drawn per tournament")

    @model_validator(mode="after")
    def _check_sizes(self) -> BodyGAOptions:
        if self.elitism >= self.population_size:
            raise ValueError(
                f"elitism: {self.elitism} must be less than population_size "
                f"({self.population_size})"
            )
        if self.tournament_size > self.population_size:
            raise ValueError(
                f"tournament_size: {self.tournament_size} is more than population_size "
                f"({self.population_size})"
            )
        return self


class BodyGA(BodyLoop):
    name = "body-ga"
    options_model = BodyGAOptions
    options: BodyGAOptions

    def __init__(self, seed: int, options: BodyGAOptions | None = None) -> None:
        super().__init__(seed, options)
        self._population: list[Scored] = []
        self._elites: list[Scored] = []  # kept while their generation's children are out

    @property
    def population(self) -> list[Scored]:
        return list(self._population)

    def _ranked(self) -> list[Scored]:
        # stable: among equal fitnesses the earlier body ranks first
        return sorted(self._population, key=lambda s: -s.fitness)

    def _propose(self, rng: np.random.Generator) -> list[tuple[ModuleSpec, Payload]]:
        if not self._population:
            return self._random(rng, self.options.population_size)
        self._elites = self._ranked()[: self.options.elitism]
        count = self.options.population_size - self.options.elitism
        return [self._child(rng, self._tournament) for _ in range(count)]

    def _tournament(self, rng: np.random.Generator) -> Scored:
        """The fittest of ``tournament_size`` bodies drawn with replacement (the earlier
        on a tie)."""
        population = self._population
        drawn = rng.integers(len(population), size=self.options.tournament_size)
        return population[int(min(drawn, key=lambda i: (-population[int(i)].fitness, int(i))))]

    def _update(self, scored: list[Scored]) -> None:
        self._population = [*self._elites, *scored]
        self._elites = []

    def _kept(self) -> list[Scored]:
        return list(self._population)

    def _state(self) -> dict[str, Any]:
        return {
            "population": [s.to_json() for s in self._population],
            "elites": [s.to_json() for s in self._elites],
        }

    def _load_state(self, state: dict[str, Any]) -> None:
        self._population = [Scored.from_json(s) for s in state["population"]]
        self._elites = [Scored.from_json(s) for s in state["elites"]]
