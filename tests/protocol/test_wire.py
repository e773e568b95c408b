"""Wire models (protocol/wire.py) that more than one package relies on."""

import pytest
from modgait.protocol.wire import ResultItem, TrialOutcome
from pydantic import ValidationError


def test_a_trial_outcome_cannot_be_changed_after_validation():
    """The API hands the validated outcome to the store as it is, so it must stay as validated."""
    outcome = TrialOutcome(fitness=1.0)
    with pytest.raises(ValidationError):
        outcome.fitness = 2.0  # type: ignore[misc]
    item = ResultItem(job_id="j-0", lease_token="secret", error="boom")
    with pytest.raises(ValidationError):
        item.error = None  # type: ignore[misc]
    assert (outcome.fitness, item.error) == (1.0, "boom")


def test_the_wire_accepts_exactly_the_aggregates_the_rule_knows() -> None:
    import typing

    from modgait.protocol.aggregates import AGGREGATES, aggregate, aggregate_groups
    from modgait.protocol.wire import Aggregate

    assert typing.get_args(Aggregate) == AGGREGATES
    for name in AGGREGATES:
        aggregate(name, [1.0, 2.0])
    assert aggregate_groups("min", [3.0, 1.0, 2.0, 5.0, 4.0, 6.0], 3) == [1.0, 4.0]
    assert aggregate_groups("mean", [1.0, 3.0], 2) == [2.0]
    with pytest.raises(ValueError):
        aggregate_groups("min", [1.0, 2.0], 3)


def test_a_multi_objective_outcome_carries_its_fitness_first() -> None:
    from modgait.protocol.aggregates import aggregate_objectives

    assert TrialOutcome(fitness=2.0, fitnesses=[2.0, -3.0]).fitnesses == [2.0, -3.0]
    for bad in ({"fitness": 1.0, "fitnesses": [2.0, -3.0]}, {"error": "x", "fitnesses": [1.0, 2.0]},
                {"fitness": 1.0, "fitnesses": [1.0]}, {"fitness": 1.0, "fitnesses": [1.0, 2.0, 3.0, 4.0]},
                {"fitness": 1.0, "fitnesses": [1.0, float("nan")]}):
        with pytest.raises(ValidationError):
            TrialOutcome.model_validate(bad)
    assert aggregate_objectives("min", [[2.0, -5.0], [1.0, -3.0], [3.0, -9.0]]) == [1.0, -9.0]

