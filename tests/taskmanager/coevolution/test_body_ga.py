"""The body GA: elitism, batch sizes, options checked at the boundary."""

from __future__ import annotations

import math

import numpy as np
import pytest
from modgait.taskmanager.coevolution import BodyGA, BodyGAOptions
from pydantic import ValidationError


def test_generation_zero_is_the_population_then_children_beside_the_elites():
    loop = BodyGA(1, BodyGAOptions(population_size=6, elitism=2))
    first = loop.ask()
    assert len(first) == 6 and loop.pending_parents == [None] * 6
    loop.tell(first, [3.0, None, 5.0, 1.0, 5.0, 2.0], [{"i": i} for i in range(6)])
    children = loop.ask()
    assert len(children) == 4
    loop.tell(children, [0.0] * 4)
    population = loop.population
    # the two fittest kept as they were (5.0 twice: the earlier first), then the children
    assert [s.payload for s in population[:2]] == [{"i": 2}, {"i": 4}]
    assert [s.body for s in population[:2]] == [first[2], first[4]]
    assert [s.body for s in population[2:]] == children
    assert loop.best.fitness == 5.0


@pytest.mark.parametrize("seed", range(20))
def test_a_tournament_is_won_by_the_fittest_body_drawn(seed):
    loop = BodyGA(4, BodyGAOptions(population_size=5, elitism=0, tournament_size=3))
    first = loop.ask()
    fitnesses = [None, 1.0, 3.0, 3.0, -2.0]
    loop.tell(first, fitnesses, [{"i": i} for i in range(5)])
    drawn = np.random.default_rng(seed).integers(5, size=3)  # what the tournament draws
    value = [-math.inf if f is None else f for f in fitnesses]  # a failure ranks last
    expected = min(drawn, key=lambda i: (-value[i], i))
    winner = loop._tournament(np.random.default_rng(seed))
    assert winner.payload == {"i": int(expected)}
    if any(fitnesses[i] is not None for i in drawn):
        assert winner.fitness == max(fitnesses[i] for i in drawn if fitnesses[i] is not None)


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"population_size": 4, "elitism": 4}, "elitism: 4 must be less than population_size"),
        ({"population_size": 4, "tournament_size": 5}, "tournament_size: 5 is more"),
        ({"population_size": 1}, "population_size"),
        ({"crossover_rate": 1.5}, "crossover_rate"),
        ({"mutation": "x"}, "mutation"),
    ],
)
def test_bad_options_are_refused_naming_the_field(options, field):
    with pytest.raises(ValidationError, match=field):
        BodyGAOptions.model_validate(options)
