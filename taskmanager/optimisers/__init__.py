"""Pure ask/tell optimisers: GA, Nelder-Mead, random search and CMA-ES.

    from taskmanager.optimisers import make_optimiser
    opt = make_optimiser("cma-es", dimension=9, seed=7, options={"popsize": 12})

Names are those of the wire protocol (``algorithm.name``). Options are validated
by one pydantic model per algorithm (unknown keys are rejected); see
``options_schema(name)`` and ``default_options(name)``, and docs/optimisers.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ValidationError

from .base import (
    Optimiser,
    OptimiserDoneError,
    OptimiserError,
    OptionsError,
    TellMismatchError,
    replay,
)
from .cmaes import CMAES, CMAESOptions
from .ga import GAOptions, GeneticAlgorithm
from .nelder_mead import NelderMead, NelderMeadOptions
from .random_search import RandomSearch, RandomSearchOptions


@dataclass(frozen=True)
class Algorithm:
    """A registered algorithm: its class, its options model and a one-line summary."""

    name: str
    cls: type[Optimiser]
    options_model: type[BaseModel]
    summary: str


ALGORITHMS: dict[str, Algorithm] = {
    a.name: a
    for a in (
        Algorithm("ga", GeneticAlgorithm, GAOptions, "Genetic algorithm of the report."),
        Algorithm(
            "nelder-mead", NelderMead, NelderMeadOptions, "Batched downhill simplex with restarts."
        ),
        Algorithm("random", RandomSearch, RandomSearchOptions, "Uniform random search."),
        Algorithm("cma-es", CMAES, CMAESOptions, "CMA-ES (pycma) with optional IPOP restarts."),
    )
}


def _algorithm(name: str) -> Algorithm:
    try:
        return ALGORITHMS[name]
    except (KeyError, TypeError):
        known = ", ".join(sorted(ALGORITHMS))
        raise OptionsError(f"unknown algorithm {name!r} (known: {known})") from None


def validate_options(name: str, options: Mapping[str, Any] | None = None) -> BaseModel:
    """Validate ``options`` for algorithm ``name``; returns the options model.

    Raises:
        OptionsError: unknown algorithm, unknown option, or a bad value; the message
            names the algorithm and every offending option.
    """
    algorithm = _algorithm(name)
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise OptionsError(f"{name}: options must be an object, got {type(options).__name__}")
    try:
        return algorithm.options_model.model_validate(dict(options))
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            where = ".".join(str(p) for p in err["loc"]) or "options"
            msg = "unknown option" if err["type"] == "extra_forbidden" else err["msg"]
            problems.append(f"option {where!r}: {msg}")
        raise OptionsError(f"{name}: " + "; ".join(problems)) from None


def make_optimiser(
    name: str, dimension: int, seed: int, options: Mapping[str, Any] | None = None
) -> Optimiser:
    """Build a fresh optimiser.

    Args:
        name: "ga" | "nelder-mead" | "random" | "cma-es".
        dimension: length of the parameter vectors (>= 1).
        seed: non-negative integer; same seed + same fitnesses => same vectors.
        options: algorithm options (see ``options_schema``); None means defaults.

    Raises:
        OptionsError: unknown algorithm or invalid options (including options that
            are invalid for this dimension, e.g. GA elitism >= survivors).
        ValueError: bad dimension or seed.
    """
    algorithm = _algorithm(name)
    model = validate_options(name, options)
    return algorithm.cls(dimension, seed, model)


def default_options(name: str) -> dict[str, Any]:
    """The default options of an algorithm, JSON-safe (None = derived from the dimension)."""
    return _algorithm(name).options_model().model_dump(mode="json")


def options_schema(name: str) -> dict[str, Any]:
    """JSON schema of an algorithm's options (descriptions and defaults included)."""
    return _algorithm(name).options_model.model_json_schema()


__all__ = [
    "ALGORITHMS",
    "Algorithm",
    "CMAES",
    "GeneticAlgorithm",
    "NelderMead",
    "Optimiser",
    "OptimiserDoneError",
    "OptimiserError",
    "OptionsError",
    "RandomSearch",
    "TellMismatchError",
    "default_options",
    "make_optimiser",
    "options_schema",
    "replay",
    "validate_options",
]
