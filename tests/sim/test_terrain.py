"""modgait.sim.terrain: the terrain specs in a problem, and the ground a trial seed draws (no physics)."""

from __future__ import annotations

import numpy as np
import pytest
from modgait.sim.problem import ProblemError, parse_problem, problem_json_schema, resolved_problem
from modgait.sim.terrain import (
    Box,
    FlatGround,
    RoughGround,
    RoughTerrain,
    SlopeGround,
    StepsGround,
    StepsTerrain,
    draw_ground,
)
from modgait.sim.trial import draw_plan


def loco(terrain: object = None) -> dict:
    sim = {} if terrain is None else {"terrain": terrain}
    return {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}, "sim": sim}


def test_flat_has_one_form_the_stored_string() -> None:
    forms = [resolved_problem(loco(t)) for t in (None, "flat", {"type": "flat"})]
    assert forms[0] == forms[1] == forms[2]
    assert forms[0]["sim"]["terrain"] == "flat"  # as every stored problem has it


@pytest.mark.parametrize(
    ("terrain", "resolved"),
    [
        ({"type": "rough"}, {"type": "rough", "height_m": 0.03, "cell_m": 0.2, "size_m": 24.0}),
        ({"type": "slope", "angle_deg": 10}, {"type": "slope", "angle_deg": 10.0}),
        ({"type": "steps", "depth_m": 0.5}, {"type": "steps", "height_m": 0.02, "depth_m": 0.5, "size_m": 24.0}),
    ],
)
def test_terrain_objects_are_normalised(terrain: dict, resolved: dict) -> None:
    first = resolved_problem(loco(terrain))
    assert first["sim"]["terrain"] == resolved
    assert resolved_problem(first) == first


@pytest.mark.parametrize(
    ("terrain", "loc", "words"),
    [
        ({"type": "hills"}, "sim.terrain", "unknown terrain"),
        ({}, "sim.terrain", "unknown terrain"),  # no type names no ground (the schema requires it)
        ("rough", "sim.terrain", "unknown terrain"),
        (3, "sim.terrain", "unknown terrain"),
        ({"type": "rough", "height_m": -0.01}, "sim.terrain.height_m", "greater than or equal to 0"),
        ({"type": "steps", "height_m": -0.01}, "sim.terrain.height_m", "greater than or equal to 0"),
        ({"type": "slope", "angle_deg": 46}, "sim.terrain.angle_deg", "less than or equal to 45"),
        ({"type": "rough", "cell_m": 0.02, "size_m": 50}, "sim.terrain", "field too large"),
        ({"type": "steps", "depth_m": 0.05, "size_m": 100}, "sim.terrain", "field too large"),
        ({"type": "rough", "height": 0.03}, "sim.terrain.height", "Extra inputs"),
        ({"type": "slope", "angle_deg": "10"}, "sim.terrain.angle_deg", "number"),
    ],
)
def test_bad_terrain_names_the_field(terrain: object, loc: str, words: str) -> None:
    with pytest.raises(ProblemError) as err:
        parse_problem(loco(terrain))
    assert [d["loc"] for d in err.value.details] == [loc]
    assert words in err.value.details[0]["msg"]
    assert loc in str(err.value)


def test_schema_takes_the_string_and_the_objects() -> None:
    schema = problem_json_schema()
    terrain = schema["$defs"]["SimSettings"]["properties"]["terrain"]
    assert terrain["default"] == "flat"
    assert {r["$ref"].rsplit("/", 1)[1] for r in terrain["oneOf"]} == {
        "FlatTerrain", "RoughTerrain", "SlopeTerrain", "StepsTerrain"}
    flat_string, flat_object = schema["$defs"]["FlatTerrain"]["anyOf"]
    assert flat_string == {"const": "flat", "type": "string"} and flat_object["required"] == ["type"]
    for name in ("RoughTerrain", "SlopeTerrain", "StepsTerrain"):
        assert schema["$defs"][name]["required"] == ["type"]


def test_the_ground_is_the_trial_seeds() -> None:
    spec = RoughTerrain(type="rough", height_m=0.04, cell_m=0.5, size_m=4.0)
    a, b, c = (draw_ground(spec, s) for s in (5, 5, 6))
    assert isinstance(a, RoughGround) and isinstance(b, RoughGround) and isinstance(c, RoughGround)
    assert a.heights.shape == (9, 9)  # 4 m / 0.5 m cells: 9 vertices a side
    assert np.array_equal(a.heights, b.heights)
    assert not np.array_equal(a.heights, c.heights)  # min of 3, held-out: each seed its own ground
    assert a.heights.min() >= 0.0 and a.heights.max() <= 0.04
    steps = StepsTerrain(type="steps", depth_m=0.4)
    offsets = {draw_ground(steps, s).offset_m for s in range(5)}  # type: ignore[union-attr]
    assert len(offsets) == 5 and all(0.0 <= o < 0.4 for o in offsets)


def test_the_ground_leaves_the_perturbations_alone() -> None:
    """The ground's stream is its own: the same seed perturbs a robot the same on every ground."""
    flat = draw_plan(parse_problem(loco()), 77)  # type: ignore[arg-type]
    rough = draw_plan(parse_problem(loco({"type": "rough"})), 77)  # type: ignore[arg-type]
    assert isinstance(flat.ground, FlatGround) and isinstance(rough.ground, RoughGround)
    assert (flat.heading_rad, flat.friction) == (rough.heading_rad, rough.friction)
    for name in ("joint_noise", "module_mass_factors", "torque_factors"):
        assert np.array_equal(getattr(flat, name), getattr(rough, name))


def test_highest_ground_under_a_footprint() -> None:
    heights = np.zeros((5, 5))
    heights[2, 3] = 0.03  # the vertex at x = +0.1, y = 0 (cell 0.1 m, field -0.2..0.2)
    rough = RoughGround(heights, 0.1)
    assert rough.max_height(Box(0.05, 0.08, -0.02, 0.02)) == 0.03  # a cell with that corner
    assert rough.max_height(Box(-0.2, -0.05, -0.2, 0.2)) == 0.0
    assert rough.max_height(Box(0.5, 0.6, 0.0, 0.1)) == 0.0  # beyond the field: the plane
    slope = SlopeGround(np.radians(45.0))
    assert slope.max_height(Box(-1.0, 0.5, 0.0, 1.0)) == pytest.approx(0.5)
    steps = StepsGround(height_m=0.02, depth_m=0.3, offset_m=0.1, first=-3, last=3)
    assert steps.max_height(Box(-0.05, 0.15, 0.0, 1.0)) == pytest.approx(0.0)  # tread 0 starts at x = 0.1
    assert steps.max_height(Box(-0.05, 0.05, 0.0, 1.0)) == pytest.approx(-0.02)
    assert steps.height_at(50.0, 0.0) == pytest.approx(0.06)  # the last tread runs on


def test_where_a_ground_was_built() -> None:
    rough = RoughGround(np.zeros((5, 5)), 0.1)  # -0.2..0.2 m
    assert rough.covers(0.2, -0.2) and not rough.covers(0.21, 0.0) and not rough.covers(0.0, -0.3)
    steps = StepsGround(height_m=0.02, depth_m=0.3, offset_m=0.1, first=-2, last=1)  # x -0.5..0.7
    assert steps.covers(-0.5, 99.0) and steps.covers(0.7, 0.0) and not steps.covers(0.71, 0.0)
    assert FlatGround().covers(1e6, 1e6) and SlopeGround(0.1).covers(-1e6, 0.0)
