"""The registry and per-algorithm options validation."""

from __future__ import annotations

import json

import pytest
from modgait.taskmanager.optimisers import (
    ALGORITHMS,
    OptionsError,
    algorithm_names,
    default_options,
    make_optimiser,
    options_schema,
    validate_options,
)


def test_names_are_those_of_the_protocol() -> None:
    assert sorted(ALGORITHMS) == ["cma-es", "ga", "nelder-mead", "random", "screened-cma-es"]
    assert set(ALGORITHMS) <= set(algorithm_names())  # registered through entry points
    for name, algorithm in ALGORITHMS.items():
        assert algorithm.cls.name == name
        assert make_optimiser(name, 3, seed=0).name == name
        assert make_optimiser(name, 3, seed=0, options={}).name == name


def test_unknown_algorithm_lists_the_known_ones() -> None:
    with pytest.raises(OptionsError, match=r"unknown algorithm 'pso'.*cma-es, ga, nelder-mead"):
        make_optimiser("pso", 3, seed=0)


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_unknown_option_is_rejected_by_name(name: str) -> None:
    with pytest.raises(OptionsError, match=rf"^{name}: option 'turbo': unknown option"):
        make_optimiser(name, 3, seed=0, options={"turbo": True})


def test_bad_values_are_named_all_at_once() -> None:
    with pytest.raises(OptionsError) as info:
        validate_options("cma-es", {"popsize": 1, "sigma0": -0.1})
    message = str(info.value)
    assert "'popsize'" in message and "'sigma0'" in message
    with pytest.raises(OptionsError, match="options must be an object"):
        validate_options("ga", [1, 2])  # type: ignore[arg-type]
    with pytest.raises(OptionsError, match="'speculative'"):
        validate_options("nelder-mead", {"speculative": "sometimes"})


def test_json_values_are_accepted() -> None:
    options = validate_options("ga", json.loads('{"population_size": 20, "mutation_rate": 1}'))
    assert options.population_size == 20 and options.mutation_rate == 1.0


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_schema_and_defaults_describe_every_option(name: str) -> None:
    schema = options_schema(name)
    defaults = default_options(name)
    assert schema["additionalProperties"] is False
    assert set(defaults) <= set(schema["properties"])
    # an option left out of the defaults is one stored only when given (cma-es's x0)
    for field in set(schema["properties"]) - set(defaults):
        assert schema["properties"][field]["default"] is None, f"{name}.{field} has no default"
    for field, spec in schema["properties"].items():
        assert spec.get("description"), f"{name}.{field} has no description"
    json.dumps(schema)
    json.dumps(defaults, allow_nan=False)
    # the defaults are themselves valid options
    assert make_optimiser(name, 4, seed=0, options=defaults).dimension == 4


@pytest.mark.parametrize("dimension", [0, -1, 2.5, True])
def test_bad_dimension(dimension) -> None:
    with pytest.raises(ValueError, match="dimension"):
        make_optimiser("random", dimension, seed=0)


@pytest.mark.parametrize("seed", [-1, 1.5, None])
def test_bad_seed(seed) -> None:
    with pytest.raises(ValueError, match="seed"):
        make_optimiser("ga", 3, seed=seed)
