"""Genetic algorithm of the report (chapter 4.2), for real vectors in [-1, 1]^n.

One generation = selection -> cross-over -> mutation -> evaluation:

* Selection (report, Algorithm 1): tournament elimination. Two distinct random
  individuals are drawn, the worse one is eliminated; repeat until half of the
  population is gone. The current best can never lose a tournament, so it always
  survives; ``elitism`` additionally shields the top-k from tournaments.
* Cross-over (report, Algorithm 2): two distinct random survivors a, b and
  lambda ~ U[lambda_min, lambda_max] give lambda*a + (1-lambda)*b and
  lambda*b + (1-lambda)*a, until the population is full again.
* Mutation (report, 4.2.3): each child, with probability ``mutation_rate``, moves by
  a Gaussian step whose covariance is that of the survivors ("population") or of
  its k nearest survivors ("neighbours"), scaled by ``mutation_scale``.
* Everything is clipped to the bounds.

Batching: generation 0 asks the whole population; every later generation asks only
the children (survivors keep their fitness), i.e. ``population - population // 2``.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from modgait.protocol.wire import MAX_BATCH
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, model_validator

from .base import Optimiser, OptionsError, clip, uniform


class GAOptions(BaseModel):
    """Options of the genetic algorithm (all optional)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    population_size: int | None = Field(
        None,
        ge=4,
        le=MAX_BATCH,  # a generation is one batch post
        description="Individuals per generation; default 4 * dimension (at least 4).",
    )
    lambda_min: float = Field(0.5, description="Lower end of the cross-over lambda range.")
    lambda_max: float = Field(
        1.4, description="Upper end of the cross-over lambda range (>1 extrapolates)."
    )
    mutation_rate: float = Field(
        0.5, ge=0.0, le=1.0, description="Probability that a child is mutated."
    )
    mutation_scale: float = Field(
        1.5, gt=0.0, description="Factor on the standard deviation of the mutation step."
    )
    covariance: Literal["population", "neighbours"] = Field(
        "neighbours",
        description="Mutation covariance: of all survivors, or of the child's k nearest survivors.",
    )
    neighbours: int | None = Field(
        None, ge=2, description="k for covariance='neighbours'; default dimension + 1."
    )
    min_sigma: float = Field(
        0.05,
        ge=0.0,
        description="Isotropic standard deviation added to every mutation (keeps a "
        "collapsed population from being stuck on a hyperplane).",
    )
    elitism: int = Field(
        1,
        ge=0,
        description="Best individuals exempt from tournaments (must be < survivors); the "
        "tournament itself never eliminates the single best.",
    )

    @model_validator(mode="after")
    def _check_lambda(self) -> GAOptions:
        if self.lambda_min > self.lambda_max:
            raise ValueError(
                f"lambda_min ({self.lambda_min}) must not exceed lambda_max ({self.lambda_max})"
            )
        return self

    @model_validator(mode="after")
    def _check_elitism(self, info: ValidationInfo) -> GAOptions:
        # Told the run's dimension (the server, a study), the survivors are known before a
        # run exists, so an elitism the GA would refuse at its first ask is refused here.
        dimension = (info.context or {}).get("dimension")
        if dimension is not None:
            survivors = survivor_count(self.population_size or population_size(dimension))
            if self.elitism >= survivors:
                raise ValueError(f"elitism ({self.elitism}) must be smaller than the number of survivors "
                                 f"({survivors} = population_size // 2)")
        return self


def population_size(dimension: int) -> int:
    """The report's 4n (at least 4, the smallest population the operators work with)."""
    return max(4, 4 * dimension)


def survivor_count(population: int) -> int:
    return population // 2


def elitism_message(elitism: int, survivors: int) -> str:
    return (f"ga: option 'elitism' ({elitism}) must be smaller than the number of survivors "
            f"({survivors} = population_size // 2)")


class GeneticAlgorithm(Optimiser):
    name = "ga"

    def __init__(self, dimension: int, seed: int, options: GAOptions | None = None) -> None:
        super().__init__(dimension, seed)
        self.options = options or GAOptions()
        self.population_size = self.options.population_size or population_size(dimension)
        self.survivor_count = survivor_count(self.population_size)
        if self.options.elitism >= self.survivor_count:
            raise OptionsError(elitism_message(self.options.elitism, self.survivor_count))
        self.neighbours = self.options.neighbours or dimension + 1  # capped by survivors
        self._pop: np.ndarray | None = None  # (p, n) evaluated population
        self._fit: np.ndarray | None = None  # (p,)
        self._survivors: tuple[np.ndarray, np.ndarray] | None = None  # waiting for children

    # -- ask/tell ------------------------------------------------------------------

    def _propose(self) -> np.ndarray:
        if self._pop is None:
            return uniform(self.rng, self.population_size, self.dimension)
        keep = self._select()
        parents_x, parents_f = self._pop[keep], self._fit[keep]
        self._survivors = (parents_x, parents_f)
        children = self._crossover(parents_x, self.population_size - len(keep))
        return np.array([clip(self._mutate(c, parents_x)) for c in children])

    def _update(self, vectors: np.ndarray, fitnesses: np.ndarray) -> None:
        if self._survivors is None:
            self._pop, self._fit = vectors.copy(), fitnesses.copy()
        else:
            sx, sf = self._survivors
            self._pop = np.vstack([sx, vectors])
            self._fit = np.concatenate([sf, fitnesses])
            self._survivors = None

    # -- operators -----------------------------------------------------------------

    def _select(self) -> np.ndarray:
        """Indices of the survivors (sorted), by the report's tournament elimination."""
        assert self._fit is not None
        fit = self._fit
        order = np.argsort(-fit, kind="stable")
        protected = [int(i) for i in order[: self.options.elitism]]
        alive = sorted(set(range(len(fit))) - set(protected))
        to_eliminate = len(fit) - self.survivor_count
        for _ in range(to_eliminate):
            a, b = self.rng.choice(len(alive), size=2, replace=False)
            # maximising: the report keeps X1 on a tie
            loser = b if fit[alive[a]] >= fit[alive[b]] else a
            del alive[int(loser)]
        return np.array(sorted(protected + alive))

    def _crossover(self, parents: np.ndarray, count: int) -> list[np.ndarray]:
        lo, hi = self.options.lambda_min, self.options.lambda_max
        children: list[np.ndarray] = []
        while len(children) < count:
            i, j = self.rng.choice(len(parents), size=2, replace=False)
            a, b = parents[i], parents[j]
            lam = self.rng.uniform(lo, hi)
            children.append(lam * a + (1.0 - lam) * b)
            if len(children) < count:
                children.append(lam * b + (1.0 - lam) * a)
        return children

    def _mutate(self, child: np.ndarray, parents: np.ndarray) -> np.ndarray:
        if self.rng.random() >= self.options.mutation_rate:
            return child
        if self.options.covariance == "neighbours":
            dist = np.linalg.norm(parents - child, axis=1)
            k = min(self.neighbours, len(parents))
            pool = parents[np.argsort(dist, kind="stable")[:k]]
        else:
            pool = parents
        # A draw from N(0, cov(pool)) without factorising the covariance:
        # sum_j z_j (x_j - mean) / sqrt(k - 1) with z ~ N(0, I_k) has exactly that law.
        dev = pool - pool.mean(axis=0)
        z = self.rng.standard_normal(len(pool))
        step = (z @ dev) / math.sqrt(len(pool) - 1)
        step = self.options.mutation_scale * step
        if self.options.min_sigma > 0.0:
            step = step + self.options.min_sigma * self.rng.standard_normal(self.dimension)
        return child + step

    # -- display -------------------------------------------------------------------

    def _summary(self) -> dict[str, Any]:
        if self._pop is None:
            return {"population_size": self.population_size}
        finite = self._fit[np.isfinite(self._fit)]
        return {
            "population_size": self.population_size,
            "diversity": float(np.mean(np.std(self._pop, axis=0))),
            "mean_fitness": float(np.mean(finite)) if len(finite) else None,
            "failed": int(len(self._fit) - len(finite)),
        }
