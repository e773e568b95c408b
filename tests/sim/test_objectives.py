"""Objectives: the default is today's distance bit for bit; directed and distance per joule
compute what their docs say from the trial's record; bad objectives are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
from modgait.sim.controllers import make_controller
from modgait.sim.gaits import quadruped_cpg_walk
from modgait.sim.objectives import TrialRecord, objective_names
from modgait.sim.physics import run_episode
from modgait.sim.problem import ProblemError, parse_problem
from modgait.sim.trial import draw_plan

from modgait import sim

WALK = quadruped_cpg_walk()


def quad(objective: dict | None = None, **sim_opts: object) -> dict:
    problem = {
        "kind": "locomotion",
        "robot": {"preset": "quadruped"},
        "controller": {"type": "cpg"},
        "sim": {"duration_s": 2.0, **sim_opts},
    }
    if objective is not None:
        problem["objective"] = objective
    return problem


def test_builtins_are_registered() -> None:
    assert {"distance", "directed", "distance-per-joule"} <= set(objective_names())


@pytest.mark.parametrize("seed", [0, 11])
def test_default_objective_is_the_old_distance_bit_for_bit(seed: int) -> None:
    # the fitness before objectives existed: math.hypot of the core's end minus its
    # settled start, straight from the physics outcome
    prob = parse_problem(quad())
    out = run_episode(draw_plan(prob, seed), make_controller(prob.controller, WALK, prob.layout, "cpg"))
    old = math.hypot(out.end_xyz[0] - out.start_xy[0], out.end_xyz[1] - out.start_xy[1])
    for problem in (quad(), quad({"name": "distance"}), quad({"name": "distance", "options": {}})):
        res = sim.evaluate(problem, WALK, seed)
        assert res.fitness == old  # exactly, not approximately
        assert res.metrics["objective"] == "distance"
    assert old > 0.05  # the walk walks, so the comparison is not 0 == 0


def test_default_objective_is_normalised_into_the_problem() -> None:
    assert parse_problem(quad()).model_dump(mode="json")["objective"] == {"name": "distance", "options": {}}


def test_directed_is_the_displacement_along_the_heading() -> None:
    seed = 3
    base = sim.evaluate(quad(), WALK, seed)
    dx, dy = base.metrics["displacement"]
    start = base.metrics["initial_heading_rad"]
    for heading, frame in [(0.0, "robot"), (math.pi / 2, "robot"), (1.0, "world")]:
        res = sim.evaluate(quad({"name": "directed", "options": {"heading_rad": heading, "frame": frame}}), WALK, seed)
        theta = heading + (start if frame == "robot" else 0.0)
        assert res.fitness == pytest.approx(dx * math.cos(theta) + dy * math.sin(theta), abs=1e-5)
        assert res.metrics["distance"] == base.metrics["distance"]  # same trial, other score
    # lateral drift is subtracted when asked for
    straight = sim.evaluate(quad({"name": "directed", "options": {"frame": "world"}}), WALK, seed).fitness
    penalised = sim.evaluate(quad({"name": "directed", "options": {"frame": "world", "lateral_weight": 1.0}}), WALK, seed).fitness
    assert penalised == pytest.approx(straight - abs(dy), abs=1e-5)


def test_distance_per_joule() -> None:
    seed = 4
    base = sim.evaluate(quad(), WALK, seed)
    res = sim.evaluate(quad({"name": "distance-per-joule", "options": {"energy_floor_j": 2.0}}), WALK, seed)
    assert base.metrics["energy_j"] > 0
    assert res.fitness == pytest.approx(base.fitness / (base.metrics["energy_j"] + 2.0), rel=1e-5)


def test_unphysical_trials_are_penalised_whatever_the_objective() -> None:
    from modgait.sim.defaults import DEFAULTS
    from modgait.sim.episode_values import EpisodeOutcome
    from modgait.sim.objectives import ObjectivePlugin  # noqa: F401  (the contract's helper exists)
    from modgait.sim.trial import result_from_outcome

    prob = parse_problem(quad({"name": "directed"}))
    plan = draw_plan(prob, 0)
    out = EpisodeOutcome(end_xyz=(5.0, 0.0, 0.1), unphysical="joint_speed")
    assert result_from_outcome(out, plan, 0.0, 0, prob.objective).fitness == DEFAULTS.penalty_fitness


def test_record_carries_what_objectives_need() -> None:
    from modgait.sim.episode_values import EpisodeOutcome
    from modgait.sim.trial import trial_record

    prob = parse_problem(quad())
    plan = draw_plan(prob, 0)
    out = EpisodeOutcome(start_xy=(1.0, 1.0), end_xyz=(4.0, 5.0, 0.1), energy_j=7.0, path=[[0.0, 0.0, 0.0], [1.0, 3.0, 4.0]])
    rec = trial_record(out, plan)
    assert isinstance(rec, TrialRecord)
    assert rec.displacement == (3.0, 4.0) and rec.distance == 5.0 and rec.energy_j == 7.0
    assert rec.path[-1] == (1.0, 3.0, 4.0) and rec.n_dofs == 4 and rec.duration_s == 2.0
    # the mass pybullet simulates for the nominal robot (perturbations: +-5 % per module)
    import pybullet as pb
    from modgait.sim.physics import engine
    from modgait.sim.physics.body import build_robot
    from modgait.sim.physics.world import fresh_world

    fresh_world(1 / 240, 9.81, 0.9)
    body = build_robot(prob.layout, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)).body
    cid = engine.client()
    n_links = pb.getNumJoints(body, physicsClientId=cid)
    simulated = sum(pb.getDynamicsInfo(body, link, physicsClientId=cid)[0] for link in range(-1, n_links))
    assert rec.mass_kg == pytest.approx(simulated, rel=0.05)


@pytest.mark.parametrize(
    ("objective", "loc"),
    [
        ({"name": "height"}, "objective"),
        ({"name": "directed", "options": {"heading_rad": 9}}, "objective.options.heading_rad"),
        ({"name": "distance", "options": {"turbo": 1}}, "objective.options.turbo"),
        ({"name": "directed", "extra": 1}, "objective.extra"),
    ],
)
def test_bad_objectives_are_refused(objective: dict, loc: str) -> None:
    with pytest.raises(ProblemError) as err:
        parse_problem(quad(objective))
    assert loc in [d["loc"] for d in err.value.details], err.value.details
    if objective["name"] == "height":
        assert "installed objectives are" in str(err.value) and "distance" in str(err.value)


def test_benchmark_problems_have_no_objective() -> None:
    with pytest.raises(ProblemError):
        parse_problem({"kind": "benchmark", "function": "sphere", "dimension": 2, "objective": {"name": "distance"}})
    assert np.isfinite(sim.evaluate({"kind": "benchmark", "function": "sphere", "dimension": 2}, [0.1, 0.2], 0).fitness)


def test_several_objectives_give_each_value_and_the_first_as_fitness() -> None:
    seed = 4
    base = sim.evaluate(quad(), WALK, seed)
    several = {**quad(), "objectives": [{"name": "distance"}, {"name": "energy"}]}
    res = sim.evaluate(several, WALK, seed)
    assert res.fitness == base.fitness and res.fitnesses is not None
    assert res.fitnesses[0] == base.fitness
    # energy is maximised, so it is the joints' work negated (exactly what was recorded, up to its rounding)
    assert res.fitnesses[1] == pytest.approx(-base.metrics["energy_j"], abs=1e-5) and res.fitnesses[1] < 0
    assert base.fitnesses is None  # a single-objective trial carries no list
