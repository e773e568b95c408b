"""Optuna's samplers (TPE, CMA-ES, GP) as modgait optimisers, through Optuna's ask/tell API.

Installed with ``pip install 'modgait[optuna]'`` (``optuna-gp`` also needs torch). This
module imports optuna only when an optimiser is made, so the server validates the options
of a run without optuna installed.

Each parameter is an Optuna float ``x<i>`` in [-1, 1]; one ``ask()`` asks Optuna for
``batch_size`` trials at once (evaluated in parallel by the workers) and ``tell`` hands
their fitnesses back, a failed evaluation (None/NaN/-inf) as a FAIL trial. The study is
in memory and maximises. Determinism: the sampler is seeded with the run's seed and
Optuna's samplers draw from their own seeded generators only, so the same seed and the
same fitnesses give the same asks, which is what resume's replay through a fresh
instance needs (tests/taskmanager/optimisers/test_optuna.py checks it).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from modgait.sim.plugins import OptimiserPlugin
from pydantic import BaseModel, ConfigDict, Field

from .base import Optimiser, OptionsError


class _Options(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    batch_size: int | None = Field(
        None, ge=1, le=10_000, description="Trials asked per batch; default 8 (CMA-ES: its population)."
    )


class TPEOptions(_Options):
    """Options of Optuna's TPE sampler (all optional)."""

    n_startup_trials: int = Field(10, ge=0, description="Random trials before TPE starts modelling.")
    multivariate: bool = Field(True, description="Model the parameters jointly (Optuna's multivariate TPE).")
    constant_liar: bool = Field(
        True, description="Avoid proposing near trials still running (a batch is evaluated in parallel)."
    )


class CmaEsOptions(_Options):
    """Options of Optuna's CMA-ES sampler (all optional)."""

    sigma0: float | None = Field(
        None, gt=0.0, le=2.0, description="Initial step size; default a sixth of the box width (1/3)."
    )
    n_startup_trials: int = Field(0, ge=0, description="Random trials before CMA-ES starts.")


class NSGAIIOptions(BaseModel):
    """Options of Optuna's NSGA-II sampler, a multi-objective optimiser (all optional)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    objectives: int = Field(
        2, ge=2, le=3, description="Objectives told per vector: the server sets the run's problem's count."
    )
    population_size: int = Field(8, ge=2, le=10_000, description="Vectors per generation (asked as one batch).")
    crossover_prob: float = Field(0.9, ge=0.0, le=1.0, description="Probability that a child is a crossover.")
    swapping_prob: float = Field(0.5, ge=0.0, le=1.0, description="Uniform crossover: a gene's chance to come from the other parent.")
    mutation_prob: float | None = Field(
        None, ge=0.0, le=1.0, description="A gene's chance to be mutated; default 1/dimension (Optuna's)."
    )


class GPOptions(_Options):
    """Options of Optuna's Gaussian-process sampler (all optional; needs torch)."""

    n_startup_trials: int = Field(10, ge=0, description="Random trials before the GP starts modelling.")


def _optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise OptionsError(
            "the optuna-* optimisers need Optuna on the task manager's host: "
            "pip install 'modgait[optuna]'"
        ) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


class OptunaOptimiser(Optimiser):
    """An in-memory Optuna study driven batch by batch."""

    name = "optuna"

    def __init__(self, dimension: int, seed: int, options: BaseModel, sampler: Any, batch_size: int,
                 objectives: int = 1) -> None:
        super().__init__(dimension, seed)
        optuna = _optuna()
        self.options = options
        self.batch_size = batch_size
        self.objectives = objectives
        self._optuna = optuna
        self._distributions = {
            f"x{i}": optuna.distributions.FloatDistribution(-1.0, 1.0) for i in range(dimension)
        }
        self._study = optuna.create_study(directions=["maximize"] * objectives, sampler=sampler)
        self._trials: list[Any] = []

    def _propose(self) -> np.ndarray:
        with warnings.catch_warnings():  # ExperimentalWarning of multivariate TPE etc.
            warnings.simplefilter("ignore")
            self._trials = [self._study.ask(self._distributions) for _ in range(self.batch_size)]
        keys = list(self._distributions)
        return np.array([[t.params[k] for k in keys] for t in self._trials], dtype=float)

    def _update(self, vectors: np.ndarray, fitnesses: np.ndarray) -> None:
        fail = self._optuna.trial.TrialState.FAIL
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for trial, f in zip(self._trials, fitnesses, strict=True):
                values = np.atleast_1d(f)  # one value, or one per objective
                if np.isfinite(values).all():
                    self._study.tell(trial, [float(v) for v in values] if self.objectives > 1 else float(values[0]))
                else:
                    self._study.tell(trial, state=fail)
        self._trials = []

    def _summary(self) -> dict[str, Any]:
        return {"batch_size": self.batch_size}


def _make_tpe(dimension: int, seed: int, options: TPEOptions) -> OptunaOptimiser:
    optuna = _optuna()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sampler = optuna.samplers.TPESampler(
            seed=seed,
            n_startup_trials=options.n_startup_trials,
            multivariate=options.multivariate,
            constant_liar=options.constant_liar,
            warn_independent_sampling=False,
        )
    opt = OptunaOptimiser(dimension, seed, options, sampler, options.batch_size or 8)
    opt.name = "optuna-tpe"
    return opt


def _make_cmaes(dimension: int, seed: int, options: CmaEsOptions) -> OptunaOptimiser:
    optuna = _optuna()
    try:
        import cmaes  # noqa: F401  (Optuna's CmaEsSampler needs it)
    except ImportError:
        raise OptionsError("optuna-cmaes needs the cmaes package: pip install 'modgait[optuna]'") from None
    popsize = options.batch_size or 4 + int(3 * math.log(dimension))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sampler = optuna.samplers.CmaEsSampler(
            seed=seed,
            sigma0=options.sigma0,
            popsize=popsize,
            n_startup_trials=options.n_startup_trials,
            # the first population is sampled at random before CMA-ES has a search space
            warn_independent_sampling=False,
        )
    opt = OptunaOptimiser(dimension, seed, options, sampler, popsize)
    opt.name = "optuna-cmaes"
    return opt


def _make_gp(dimension: int, seed: int, options: GPOptions) -> OptunaOptimiser:
    optuna = _optuna()
    try:
        import torch  # noqa: F401  (Optuna's GPSampler needs it)
    except ImportError:
        raise OptionsError("optuna-gp needs PyTorch on the task manager's host: pip install torch") from None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sampler = optuna.samplers.GPSampler(seed=seed, n_startup_trials=options.n_startup_trials)
    opt = OptunaOptimiser(dimension, seed, options, sampler, options.batch_size or 8)
    opt.name = "optuna-gp"
    return opt


def _make_nsga2(dimension: int, seed: int, options: NSGAIIOptions) -> OptunaOptimiser:
    optuna = _optuna()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sampler = optuna.samplers.NSGAIISampler(
            seed=seed,
            population_size=options.population_size,
            mutation_prob=options.mutation_prob,
            crossover_prob=options.crossover_prob,
            swapping_prob=options.swapping_prob,
        )
    # one batch is one generation: NSGA-II selects parents among whole generations
    opt = OptunaOptimiser(dimension, seed, options, sampler, options.population_size, options.objectives)
    opt.name = "optuna-nsga2"
    return opt


tpe = OptimiserPlugin(_make_tpe, TPEOptions, "Optuna's TPE sampler (pip install 'modgait[optuna]').")
cmaes = OptimiserPlugin(_make_cmaes, CmaEsOptions, "Optuna's CMA-ES sampler (pip install 'modgait[optuna]').")
gp = OptimiserPlugin(_make_gp, GPOptions, "Optuna's Gaussian-process sampler (needs optuna and torch).")
nsga2 = OptimiserPlugin(
    _make_nsga2, NSGAIIOptions, "Optuna's NSGA-II: several objectives, a Pareto front (pip install 'modgait[optuna]').",
    multi_objective=True,
)
