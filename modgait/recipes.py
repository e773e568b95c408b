"""Named recipes: a method setup that is more than an algorithm name, under one name.

A recipe is an optimiser with its options and a budget, and optionally a change to the
problem: options for one controller type (e.g. the CPG's ``shared_offset``). A recipe that
changes the problem says so in its summary, because its runs then solve another problem
than the same command without it. Whatever a user gives explicitly wins over the recipe:
``--algorithm``, ``-o KEY=VALUE``, ``--budget`` and a controller option already set in the
problem. What a run stores is the resolved result (algorithm, every option, the problem),
never the recipe, so a run replays the same after a recipe's definition changes; the
recipe's name goes into the run's default name for the record.

Recipes are plugins like optimisers (``modgait.sim.plugins``): an entry point in the group
``modgait.recipes`` naming a ``Recipe`` (or any object with its attributes)::

    [project.entry-points."modgait.recipes"]
    my-schedule = "my_lab.recipes:my_schedule"

modgait's own recipes are declared the same way in its pyproject.toml. The registry lives
here, above the task manager, and not in ``modgait.sim.plugins``: nothing below the CLI and
the experiment application needs recipes (the server and the workers never see one).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from modgait.sim.plugins import PluginError, Registry

RECIPES_GROUP = "modgait.recipes"

recipes = Registry("recipe", RECIPES_GROUP)


@dataclass(frozen=True)
class Recipe:
    """A named method setup.

    ``controller`` / ``controller_options``: the problem change, if any. The options are
    set on a locomotion problem whose controller is of type ``controller`` (keys the
    problem sets already win); any other problem is refused, since the recipe was made
    for that controller. ``budget``: evaluations, when the user gives none.
    """

    algorithm: str
    summary: str
    options: Mapping[str, Any] = field(default_factory=dict)
    budget: int | None = None
    controller: str | None = None
    controller_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.budget is not None and self.budget < 1:
            raise ValueError("a recipe's budget must be at least 1 evaluation")
        if self.controller_options and not self.controller:
            raise ValueError("a recipe's controller_options need the controller type they are for")


class RecipeError(ValueError):
    """A recipe that cannot be used as asked (unknown, broken, or not for this problem)."""


@dataclass(frozen=True)
class ResolvedMethod:
    """What a run is made with once a recipe (if any) and the explicit choices are merged."""

    algorithm: str
    options: dict[str, Any]
    budget: int | None
    problem: dict[str, Any]  # the raw problem document with the recipe's change applied
    recipe: str | None = None


def load_recipe(name: str) -> Recipe:
    """The recipe registered as ``name``, as a checked ``Recipe`` (a plugin may register any
    object with its attributes); ``RecipeError`` listing the installed ones if none."""
    try:
        obj = recipes.load(name)
    except PluginError as err:
        raise RecipeError(str(err)) from err
    if isinstance(obj, Recipe):
        return obj
    try:
        return Recipe(obj.algorithm, obj.summary, dict(getattr(obj, "options", None) or {}),
                      getattr(obj, "budget", None), getattr(obj, "controller", None),
                      dict(getattr(obj, "controller_options", None) or {}))
    except (AttributeError, TypeError, ValueError) as err:
        raise RecipeError(f"recipe {name!r} is not a recipe (modgait.recipes.Recipe has the attributes): "
                          f"{type(err).__name__}: {err}") from err


def apply_to_problem(recipe: Recipe, problem: Mapping[str, Any], name: str = "") -> dict[str, Any]:
    """``problem`` (a raw problem document) with the recipe's controller options set where
    the problem does not set them; ``RecipeError`` where it sets them to something else. A
    recipe without a problem change returns a copy."""
    out = copy.deepcopy(dict(problem))
    if not recipe.controller_options:
        return out
    controller = out.get("controller")
    kind = out.get("kind", "locomotion")
    ctype = controller.get("type") if isinstance(controller, dict) else None
    if kind != "locomotion" or ctype != recipe.controller:
        what = f"the {ctype} controller" if ctype else f"a {kind} problem"
        raise RecipeError(
            f"recipe {name or '?'} sets {recipe.controller} controller options "
            f"({', '.join(sorted(recipe.controller_options))}); this problem has {what}"
        )
    # A problem that already says otherwise is refused, not overridden or kept silently: a
    # written-out problem (a stored one, `--problem`) names every option, so "set where it
    # is silent" would leave the recipe's change out without a word.
    clashes = {key: controller[key] for key, value in recipe.controller_options.items()
               if key in controller and controller[key] != value}
    if clashes:
        said = ", ".join(f"{key}={json.dumps(controller[key])} (the recipe: "
                         f"{json.dumps(recipe.controller_options[key])})" for key in sorted(clashes))
        raise RecipeError(f"recipe {name or '?'} changes the problem, which already sets {said}: "
                          "drop those from the problem or choose another recipe")
    for key, value in recipe.controller_options.items():
        controller.setdefault(key, copy.deepcopy(value))
    return out


def resolve(
    recipe_name: str | None,
    problem: Mapping[str, Any],
    *,
    algorithm: str | None = None,
    options: Mapping[str, Any] | None = None,
    budget: int | None = None,
) -> ResolvedMethod:
    """Merge a recipe with what was given explicitly (explicit wins, option by option).

    Without a recipe, ``algorithm`` must be given. Options given for another algorithm than
    the recipe's replace the recipe's options altogether (they belong to another optimiser).
    """
    if recipe_name is None:
        if algorithm is None:
            raise RecipeError("give an algorithm or a recipe")
        return ResolvedMethod(algorithm, dict(options or {}), budget, copy.deepcopy(dict(problem)))
    recipe = load_recipe(recipe_name)
    chosen = algorithm or recipe.algorithm
    base = dict(recipe.options) if chosen == recipe.algorithm else {}
    merged = {**copy.deepcopy(base), **dict(options or {})}
    return ResolvedMethod(
        chosen,
        merged,
        budget if budget is not None else recipe.budget,
        apply_to_problem(recipe, problem, recipe_name),
        recipe_name,
    )


# -- modgait's own recipes (registered in pyproject.toml like a lab's would be) ----------

# docs/fast-gaits.md: pycma stops the first descent after 1,440 evaluations and restarts
# from a new random mean with the same population (incpopsize 1: no IPOP growth); the better
# descent's best is the run's. Held out 1.00 BL/s on the quadruped's shared-offset CPG.
_TWO_DESCENTS = {"maxfevals": 1440, "max_restarts": 1, "incpopsize": 1.0}

cma_es_two_descents = Recipe(
    "cma-es",
    "two CMA-ES descents of 1,440 evaluations (budget 2,880); the problem is left as given",
    _TWO_DESCENTS,
    budget=2880,
)

fast_gait = Recipe(
    "cma-es",
    "the fast-gait recipe (docs/fast-gaits.md): two CMA-ES descents of 1,440 evaluations "
    "(budget 2,880); changes the problem: CPG with shared_offset=true (one offset for every leg)",
    _TWO_DESCENTS,
    budget=2880,
    controller="cpg",
    controller_options={"shared_offset": True},
)
