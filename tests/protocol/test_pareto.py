"""protocol.pareto: the non-dominated front of maximised objectives, the same as the
definition (no point dominates a member) for two objectives' sweep and three's loop."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st
from modgait.protocol.pareto import dominates, non_dominated


def by_definition(points: list[list[float]]) -> list[int]:
    return [i for i, p in enumerate(points) if not any(dominates(q, p) for q in points)]


def test_the_front_is_every_point_no_other_dominates() -> None:
    points = [[1.0, 1.0], [2.0, 0.0], [0.5, 0.5], [0.0, 2.0], [2.0, 0.0], [1.0, 0.9]]
    assert non_dominated(points) == [0, 1, 3, 4]  # equal points are both on it
    assert dominates([1.0, 1.0], [1.0, 0.9]) and not dominates([1.0, 1.0], [1.0, 1.0])
    assert non_dominated([]) == []


# few distinct values, so ties in one objective and equal points are common
values = st.sampled_from([-1.0, 0.0, 0.5, 2.0])


@given(st.lists(st.lists(values, min_size=2, max_size=2), max_size=25))
def test_two_objectives_sweep_is_the_definition(points: list[list[float]]) -> None:
    assert non_dominated(points) == by_definition(points)


@given(st.lists(st.lists(values, min_size=3, max_size=3), max_size=25))
def test_three_objectives_are_the_definition(points: list[list[float]]) -> None:
    assert non_dominated(points) == by_definition(points)
