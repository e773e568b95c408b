"""Pure ask/tell optimisers: GA, Nelder-Mead, random search, CMA-ES, and any plugin.

    from modgait.taskmanager.optimisers import make_optimiser
    opt = make_optimiser("cma-es", dimension=9, seed=7, options={"popsize": 12})

Names are those of the entry-point group ``modgait.optimisers`` (``algorithm.name`` on the
wire): modgait's own, Optuna's samplers (``modgait[optuna]``) and any installed plugin
package's. Options are validated by each algorithm's pydantic model (unknown keys are
rejected); see
``options_schema(name)`` and ``default_options(name)``, and docs/optimisers.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from modgait.sim.plugins import PluginError, UnknownPlugin, optimisers
from pydantic import BaseModel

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
from .screened import ScreenedCMAES, ScreenedCMAESOptions


@dataclass(frozen=True)
class Algorithm:
    """A registered algorithm: its class, its options model and a one-line summary."""

    name: str
    cls: type[Optimiser]
    options_model: type[BaseModel]
    summary: str


# modgait's own optimisers (every lookup goes through the registry, ``sim.plugins``, where
# these are registered by modgait's entry points like any plugin's)
ALGORITHMS: dict[str, Algorithm] = {
    a.name: a
    for a in (
        Algorithm("ga", GeneticAlgorithm, GAOptions, "Genetic algorithm of the report."),
        Algorithm(
            "nelder-mead", NelderMead, NelderMeadOptions, "Batched downhill simplex with restarts."
        ),
        Algorithm("random", RandomSearch, RandomSearchOptions, "Uniform random search."),
        Algorithm("cma-es", CMAES, CMAESOptions, "CMA-ES (pycma) with optional IPOP restarts."),
        Algorithm(
            "screened-cma-es",
            ScreenedCMAES,
            ScreenedCMAESOptions,
            "CMA-ES descent, a uniform screen of chosen coordinates, a refinement.",
        ),
    )
}


def _registry_error(exc: PluginError) -> OptionsError:
    if isinstance(exc, UnknownPlugin):
        known = ", ".join(exc.installed) or "(none)"
        return OptionsError(
            f"unknown algorithm {exc.name!r} (known: {known}; more come from packages "
            "registering the entry-point group 'modgait.optimisers')"
        )
    return OptionsError(str(exc))


def validate_options(
    name: str, options: Mapping[str, Any] | None = None, *, dimension: int | None = None
) -> Any:
    """Validate ``options`` for the algorithm ``name`` (any registered optimiser plugin);
    returns its options model (or the dict, for a plugin without a model).

    Raises:
        OptionsError: unknown algorithm, unknown option, or a bad value; the message
            names the algorithm and every offending option.
    """
    try:
        return optimisers.validate_options(name, options, dimension=dimension)
    except PluginError as exc:
        raise _registry_error(exc) from None


def make_optimiser(
    name: str, dimension: int, seed: int, options: Mapping[str, Any] | None = None
) -> Optimiser:
    """Build a fresh optimiser of any registered optimiser plugin.

    Args:
        name: a name of the entry-point group ``modgait.optimisers`` ("ga", "cma-es", ...).
        dimension: length of the parameter vectors (>= 1).
        seed: non-negative integer; same seed + same fitnesses => same vectors.
        options: algorithm options (see ``options_schema``); None means defaults.

    Raises:
        OptionsError: unknown algorithm or invalid options (including options that
            are invalid for this dimension, e.g. GA elitism >= survivors).
        ValueError: bad dimension or seed.
    """
    model = validate_options(name, options, dimension=dimension)
    try:
        plugin = optimisers.load(name)
    except PluginError as exc:
        raise _registry_error(exc) from None
    return plugin.make(dimension, seed, model)


def algorithm_names() -> list[str]:
    """Every installed optimiser plugin, sorted."""
    return optimisers.names()


def default_options(name: str) -> dict[str, Any]:
    """The default options of an algorithm, JSON-safe (None = derived from the dimension)."""
    return resolved_options(name, {})


def resolved_options(name: str, options: Mapping[str, Any] | None) -> dict[str, Any]:
    """``options`` validated and completed with the algorithm's defaults (JSON-ready)."""
    try:
        return optimisers.resolved_options(name, options)
    except PluginError as exc:
        raise _registry_error(exc) from None


def options_schema(name: str) -> dict[str, Any]:
    """JSON schema of an algorithm's options (descriptions and defaults included)."""
    try:
        return optimisers.options_schema(name)
    except PluginError as exc:
        raise _registry_error(exc) from None


__all__ = [
    "ALGORITHMS",
    "Algorithm",
    "CMAES",
    "GeneticAlgorithm",
    "NelderMead",
    "Optimiser",
    "algorithm_names",
    "resolved_options",
    "OptimiserDoneError",
    "OptimiserError",
    "OptionsError",
    "RandomSearch",
    "ScreenedCMAES",
    "TellMismatchError",
    "default_options",
    "make_optimiser",
    "options_schema",
    "replay",
    "validate_options",
]
