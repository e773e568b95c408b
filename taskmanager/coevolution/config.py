"""What a co-evolution run is configured with, checked before anything is stored.

A co-evolution is an umbrella run on the server (docs/coevolution.md, "On the service")
plus this configuration, kept in the umbrella's ``coevolution.json`` artifact. Every
check here runs on the client before the umbrella run is created, and every message
names the field, so a bad configuration leaves nothing on the server.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from modgait.sim.problem import LocomotionProblem, parse_problem
from modgait.taskmanager.optimisers import OptionsError, resolved_options
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from . import LOOPS, BodyLoop

# The inner loop's optimiser: every body's brain is learned by CMA-ES (issue 34)
INNER_ALGORITHM = "cma-es"
LoopName = Literal["map-elites", "body-ga"]


class CoevolutionConfigError(ValueError):
    """A co-evolution that cannot be run as configured (the message names the field)."""


class CoevolutionConfig(BaseModel):
    """The outer loop, the inner loop's budget and options, and the total budget."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    loop: LoopName = Field("map-elites", description="the outer loop over bodies")
    loop_options: dict[str, Any] = Field(
        default_factory=dict,
        description="the outer loop's options (MapElitesOptions, BodyGAOptions)",
    )
    budget: int = Field(ge=1, description="total inner evaluations of the whole co-evolution")
    inner_budget: int = Field(ge=1, description="evaluations of each body's CMA-ES run")
    inner_options: dict[str, Any] = Field(
        default_factory=dict, description="CMA-ES options of every body run (not x0)"
    )
    lamarckian: bool = Field(
        False, description="start each child's CMA-ES mean from its parent's learned brain"
    )
    duration_s: float | None = Field(
        None, gt=0, description="start no outer generation after this many seconds"
    )
    validate_top: int = Field(
        0, ge=0, le=100, description="elites whose brains get held-out scores at the end"
    )
    validate_trials: int | None = Field(
        None,
        ge=1,
        le=100,
        description="held-out trials per elite, a multiple of the trials per evaluation "
        "(None: the server's default, three evaluations' worth)",
    )
    render_top: int = Field(
        0, ge=0, le=100, description="elites whose learned gait is rendered to best.gif at the end"
    )


def default_popsize(dimension: int) -> int:
    """pycma's default population for a dimension (``4 + floor(3 ln n)``)."""
    return 4 + int(3 * math.log(dimension))


def make_loop(config: CoevolutionConfig, seed: int) -> BodyLoop:
    """A fresh outer loop of ``config`` (options validated; names the bad field)."""
    cls = LOOPS[config.loop]
    try:
        options = cls.options_model.model_validate(config.loop_options)
    except ValidationError as exc:
        raise CoevolutionConfigError(f"loop options: {_first_error(exc)}") from None
    return cls(seed, options)


def check_config(config: CoevolutionConfig, problem: dict[str, Any]) -> dict[str, Any]:
    """Refuse what cannot run, before anything is stored; returns the inner CMA-ES options
    resolved (defaults filled in, as each body run stores them).

    Checks: the base problem is a locomotion problem; the loop's options; the inner
    options (no ``x0``: the driver sets it for Lamarckian children); an inner budget of at
    least one CMA-ES generation of the largest body the loop may build; a total budget
    that covers the first generation; a controller that inheritance knows for
    ``lamarckian``.
    """
    try:
        parsed = parse_problem(problem)
    except ValueError as exc:
        raise CoevolutionConfigError(f"problem: {exc}") from None
    if not isinstance(parsed, LocomotionProblem):
        raise CoevolutionConfigError(
            "problem: co-evolution needs a locomotion problem, not a benchmark"
        )
    loop = make_loop(config, seed=0)
    if "x0" in config.inner_options:
        raise CoevolutionConfigError(
            "inner_options.x0: set by the driver (Lamarckian start), not by hand"
        )
    try:
        inner = resolved_options(INNER_ALGORITHM, config.inner_options)
    except OptionsError as exc:
        raise CoevolutionConfigError(f"inner_options: {exc}") from None
    largest = parsed.controller.dimension(loop.limits.max_dofs)
    generation = inner.get("popsize") or default_popsize(largest)
    if config.inner_budget < generation:
        raise CoevolutionConfigError(
            f"inner_budget: {config.inner_budget} is smaller than one CMA-ES generation "
            f"({generation} evaluations"
            + (
                ""
                if inner.get("popsize")
                else f", pycma's default for the largest body's {largest} parameters"
            )
            + "); raise it or set the inner popsize"
        )
    first = len(loop.ask()) * config.inner_budget
    if config.budget < first:
        raise CoevolutionConfigError(
            f"budget: {config.budget} evaluations do not cover the first generation "
            f"({len(loop.ask())} bodies x inner_budget {config.inner_budget} = {first})"
        )
    if config.lamarckian and parsed.controller_name not in LAMARCKIAN_CONTROLLERS:
        raise CoevolutionConfigError(
            f"lamarckian: inheritance is defined for the {', '.join(LAMARCKIAN_CONTROLLERS)} "
            f"controllers, not {parsed.controller_name!r}"
        )
    return inner


# the controllers sim.controllers.inherit maps from parent to child
LAMARCKIAN_CONTROLLERS = ("cpg", "fourier", "lsm")


def _first_error(exc: ValidationError) -> str:
    err = exc.errors(include_url=False, include_input=False)[0]
    where = ".".join(str(p) for p in err["loc"])
    msg = err["msg"].removeprefix("Value error, ")
    return f"{where}: {msg}" if where else msg
