"""Named recipes: the built-ins are registered, explicit choices win, a problem change
applies only to the controller it was made for."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from modgait.sim.problem import parse_problem
from modgait.taskmanager.driver import run_spec

from modgait.cli import main
from modgait.recipes import Recipe, RecipeError, apply_to_problem, load_recipe, recipes, resolve

QUADRUPED_CPG = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
SPHERE = {"kind": "benchmark", "function": "sphere", "dimension": 3}
TWO_DESCENTS = {"maxfevals": 1440, "max_restarts": 1, "incpopsize": 1.0}


def test_builtin_recipes_are_registered_entry_points():
    assert {"cma-es-two-descents", "fast-gait"} <= set(recipes.names())
    assert recipes.info("fast-gait").target == "modgait.recipes:fast_gait"
    fast = load_recipe("fast-gait")
    assert (fast.algorithm, dict(fast.options), fast.budget) == ("cma-es", TWO_DESCENTS, 2880)
    assert "changes the problem" in recipes.summary("fast-gait")
    assert "left as given" in recipes.summary("cma-es-two-descents")


def test_fast_gait_resolves_to_the_documented_run():
    method = resolve("fast-gait", QUADRUPED_CPG)
    assert (method.algorithm, method.options, method.budget, method.recipe) == (
        "cma-es", TWO_DESCENTS, 2880, "fast-gait")
    assert method.problem["controller"] == {"type": "cpg", "shared_offset": True}
    assert "shared_offset" not in QUADRUPED_CPG["controller"]  # the caller's document is not edited
    assert parse_problem(method.problem).dimension == 9  # docs/fast-gaits.md: 9 parameters, not 12
    # what the run stores: every option resolved, the recipe's among them
    stored = run_spec(method.problem, algorithm=method.algorithm, options=method.options,
                      max_evaluations=method.budget)["algorithm"]["options"]
    assert {k: stored[k] for k in TWO_DESCENTS} == TWO_DESCENTS


def test_explicit_choices_win_over_the_recipe():
    method = resolve("fast-gait", QUADRUPED_CPG, options={"maxfevals": 720}, budget=1440)
    assert method.options == {**TWO_DESCENTS, "maxfevals": 720}
    assert method.budget == 1440
    assert method.problem["controller"]["shared_offset"] is True
    # another algorithm: the recipe's options belong to CMA-ES and are dropped
    other = resolve("cma-es-two-descents", SPHERE, algorithm="random", options={"batch": 8})
    assert (other.algorithm, other.options, other.budget) == ("random", {"batch": 8}, 2880)


def test_a_problem_change_is_refused_for_another_controller():
    with pytest.raises(RecipeError, match="sets cpg controller options .*fourier controller"):
        resolve("fast-gait", {**QUADRUPED_CPG, "controller": {"type": "fourier"}})
    with pytest.raises(RecipeError, match="benchmark problem"):
        resolve("fast-gait", SPHERE)
    # a recipe without a problem change applies to any problem
    assert resolve("cma-es-two-descents", SPHERE).problem == SPHERE


def test_unknown_recipe_lists_the_installed_ones():
    with pytest.raises(RecipeError, match="unknown recipe 'nope'.*fast-gait"):
        resolve("nope", SPHERE)
    with pytest.raises(RecipeError, match="algorithm or a recipe"):
        resolve(None, SPHERE)


def test_recipe_definition_checks():
    with pytest.raises(ValueError, match="controller type"):
        Recipe("cma-es", "x", controller_options={"shared_offset": True})
    with pytest.raises(ValueError, match="budget"):
        Recipe("cma-es", "x", budget=0)
    recipe = Recipe("cma-es", "x", controller="cpg", controller_options={"freq_max_hz": 2.0})
    assert apply_to_problem(recipe, QUADRUPED_CPG)["controller"]["freq_max_hz"] == 2.0


def test_plugins_lists_recipes_with_their_description():
    out = CliRunner().invoke(main, ["plugins", "--json"])
    assert out.exit_code == 0, out.output
    rows = {(r["kind"], r["name"]): r for r in json.loads(out.output)}
    fast = rows[("recipe", "fast-gait")]
    assert fast["package"] == "modgait" and "shared_offset" in fast["summary"]
    table = CliRunner().invoke(main, ["plugins"]).output
    assert any(line.startswith("recipe") and "cma-es-two-descents" in line for line in table.splitlines())


def test_a_problem_that_already_says_otherwise_is_refused_not_silently_kept():
    # a written-out problem (a stored one, `--problem`) names every controller option: the
    # recipe's change must not be left out without a word
    written_out = parse_problem({"kind": "locomotion", "robot": {"preset": "quadruped"},
                                 "controller": {"type": "cpg"}}).model_dump(mode="json")
    assert written_out["controller"]["shared_offset"] is False
    with pytest.raises(RecipeError, match="already sets shared_offset=false"):
        resolve("fast-gait", written_out)
    agreeing = json.loads(json.dumps(written_out))
    agreeing["controller"]["shared_offset"] = True
    assert resolve("fast-gait", agreeing).problem["controller"]["shared_offset"] is True
