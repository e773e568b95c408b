"""MAP-Elites over bodies: the grid, insert-if-better, options checked at the boundary."""

from __future__ import annotations

import pytest
from modgait.sim.robot import descriptors as d
from modgait.sim.robot.presets import cross_body, hexapod_body, quadruped_body, snake_body
from modgait.taskmanager.coevolution import MapElites, MapElitesOptions
from pydantic import ValidationError


def test_a_body_lands_in_the_cell_of_its_descriptors_and_edges_clip():
    loop = MapElites(0, MapElitesOptions(bins=(4, 10)))
    # the snake: limbs 1/7 -> bin 0 of 4; length of limbs 1.0 -> the last bin, not past it
    assert loop.features(snake_body(4)) == (d.limbs(snake_body(4)), 1.0)
    assert loop.cell_of(loop.features(snake_body(4))) == (0, 9)
    assert loop.cell_of((0.5, 0.46)) == (2, 4)
    tight = MapElites(0, MapElitesOptions(ranges=((0.2, 0.4), (0.0, 0.5))))
    assert tight.cell_of((0.1, 0.9)) == (0, 9)  # outside the ranges: the edge bins


def test_insert_only_if_strictly_better_and_never_a_failure():
    loop = MapElites(0, MapElitesOptions(initial_size=4))
    bodies = loop.ask()
    loop.tell(bodies, [None] * len(bodies))
    assert loop.elites == {}  # failures are not kept; the next ask is random bodies again
    assert len(loop.ask()) == 4
    cell = loop.cell_of(loop.features(quadruped_body()))

    def tell_quadruped(fitness, payload):
        loop._pending = [(quadruped_body(), None)]
        loop.tell([quadruped_body()], [fitness], [payload])

    tell_quadruped(1.0, {"first": True})
    tell_quadruped(1.0, {"tie": True})
    assert loop.elites[cell].payload == {"first": True}  # a tie keeps the incumbent
    tell_quadruped(0.5, {"worse": True})
    assert loop.elites[cell].payload == {"first": True}
    tell_quadruped(2.0, {"better": True})
    assert loop.elites[cell].fitness == 2.0 and loop.elites[cell].payload == {"better": True}
    assert loop.best.fitness == 2.0
    assert loop.coverage == 1 / 100


def test_distinct_presets_fill_distinct_cells():
    loop = MapElites(0, MapElitesOptions(initial_size=4))
    presets = [snake_body(4), quadruped_body(), cross_body(), hexapod_body()]
    loop._pending = [(b, None) for b in presets]
    loop.tell(presets, [1.0, 2.0, 3.0, 4.0])
    # snake (0.14, 1.0), quadruped (0.44, 0.44), cross (0.5, 0.5), hexapod (0.5, 0.46)
    assert sorted(loop.elites) == [(1, 9), (4, 4), (5, 4), (5, 5)]
    assert loop.elites[(5, 4)].fitness == 4.0  # the hexapod


def test_children_are_drawn_from_the_elites():
    loop = MapElites(9, MapElitesOptions(initial_size=4, batch_size=12, crossover_rate=0.0))
    loop._pending = [(quadruped_body(), {"parent": "quadruped"})]
    loop.tell([quadruped_body()], [1.0], [{"parent": "quadruped"}])
    assert loop.pending_parents == [{"parent": "quadruped"}] * 12
    children = loop.ask()
    assert all(c != quadruped_body() for c in children)  # each one mutation away


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"ranges": [[0.5, 0.5], [0, 1]]}, "ranges[0]: [0.5, 0.5] is empty"),
        ({"ranges": [[0, 1], [1, 0]]}, "ranges[1]"),
        ({"descriptors": ["limbs", "legs"]}, "descriptors[1]: unknown descriptor 'legs'"),
        ({"descriptors": ["limbs", "limbs"]}, "the two axes must differ"),
        ({"bins": [0, 10]}, "bins[0]"),
        ({"batch_size": 0}, "batch_size"),
        ({"max_dofs": 0}, "max_dofs"),
        ({"max_modules": 41}, "max_modules"),
        ({"grid": 3}, "grid"),
    ],
)
def test_bad_options_are_refused_naming_the_field(options, field):
    with pytest.raises(ValidationError, match=field.replace("[", r"\[").replace("]", r"\]")):
        MapElitesOptions.model_validate(options)
