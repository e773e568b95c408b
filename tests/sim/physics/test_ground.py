"""modgait.sim.physics.ground: the engine's ground is the drawn ground, and robots spawn resting on it."""

from __future__ import annotations

import pybullet as pb
import pytest
from modgait.sim.controllers import make_controller
from modgait.sim.defaults import DEFAULTS
from modgait.sim.gaits import quadruped_cpg_walk
from modgait.sim.physics import engine
from modgait.sim.physics.episode import _spawn
from modgait.sim.physics.world import fresh_world
from modgait.sim.problem import parse_problem
from modgait.sim.terrain import RoughGround, RoughTerrain, SlopeTerrain, StepsTerrain, draw_ground
from modgait.sim.trial import draw_plan

from modgait import sim

WALK = quadruped_cpg_walk()


def quad(terrain: object, duration_s: float = 1.5) -> dict:
    return {
        "kind": "locomotion",
        "robot": {"preset": "quadruped"},
        "controller": {"type": "cpg"},
        "sim": {"duration_s": duration_s, "terrain": terrain},
    }


def ray_z(x: float, y: float) -> float:
    hit = pb.rayTest([x, y, 5.0], [x, y, -5.0], physicsClientId=engine.client())[0]
    assert hit[0] >= 0, f"no ground under ({x}, {y})"
    return hit[3][2]


@pytest.mark.parametrize(
    "spec",
    [
        RoughTerrain(type="rough", height_m=0.05, cell_m=0.25, size_m=6.0),
        SlopeTerrain(type="slope", angle_deg=20.0),
        StepsTerrain(type="steps", height_m=0.04, depth_m=0.3, size_m=6.0),
    ],
    ids=["rough", "slope", "steps"],
)
def test_the_engine_ground_is_the_drawn_ground(spec: object) -> None:
    ground = draw_ground(spec, 11)  # type: ignore[arg-type]
    fresh_world(1 / 240, 9.81, 0.9, ground=ground)
    if isinstance(ground, RoughGround):  # at the vertices the surface is the drawn height
        o, c = ground.origin_m, ground.cell_m
        for iy, ix in ((1, 1), (3, 17), (12, 5), (23, 23), (12, 12)):  # inner vertices
            assert ray_z(o + ix * c, o + iy * c) == pytest.approx(ground.heights[iy, ix], abs=1e-6)
        assert ray_z(10.0, -10.0) == pytest.approx(0.0, abs=1e-9)  # beyond the field: the plane
        return
    for x in (-7.3, -1.05, -0.2, 0.0, 0.35, 2.9, 8.0):  # slope and steps: everywhere
        for y in (-3.0, 0.4):
            assert ray_z(x, y) == pytest.approx(ground.height_at(x, y), abs=1e-6)


@pytest.mark.parametrize(
    "terrain",
    [
        "flat",
        {"type": "rough", "height_m": 0.05},
        {"type": "rough", "height_m": 0.2, "cell_m": 0.05, "size_m": 4.0},
        {"type": "slope", "angle_deg": 30.0},
        {"type": "slope", "angle_deg": 45.0},
        {"type": "steps", "height_m": 0.1, "depth_m": 0.12},
    ],
)
def test_the_robot_spawns_resting_on_the_ground(terrain: object) -> None:
    """Neither inside the ground nor dropped from high: the nearest ground is within the clearance."""
    prob = parse_problem(quad(terrain))
    clearance = DEFAULTS.spawn_clearance_m
    for seed in (1, 2, 3):
        plan = draw_plan(prob, seed)  # type: ignore[arg-type]
        s = plan.settings
        bodies = fresh_world(s.timestep_s, s.gravity_m_s2, plan.friction, s.solver_iterations, plan.ground)
        controller = make_controller(prob.controller, WALK, prob.layout)  # type: ignore[union-attr]
        built, _ = _spawn(plan, controller, False, bodies)
        gaps = [engine.closest_distance(built.body, g, 1.0) for g in bodies]
        gap = min(d for d in gaps if d is not None)
        assert 0.0 <= gap <= 2.0 * clearance + 1e-4, (terrain, seed, gap)


@pytest.mark.parametrize(
    "terrain",
    [{"type": "rough", "height_m": 0.03}, {"type": "slope", "angle_deg": 10.0}, {"type": "steps"}],
    ids=["rough", "slope", "steps"],
)
def test_trials_on_terrain_are_determined_by_their_seed(terrain: dict) -> None:
    prob = sim.parse_problem(quad(terrain))
    a, b = sim.evaluate(prob, WALK, 4), sim.evaluate(prob, WALK, 4)
    assert a.fitness == b.fitness and a.metrics["path"] == b.metrics["path"]
    assert a.metrics["unphysical"] is None and a.metrics["settled"]
    assert a.fitness != sim.evaluate(sim.parse_problem(quad("flat")), WALK, 4).fitness
