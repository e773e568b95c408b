"""One trial in pybullet: presets stand, metrics, determinism, gait quality, penalties."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import modgait.sim.physics.episode as episode
import numpy as np
import pytest
from modgait.sim.gaits import quadruped_cpg_walk

from modgait import sim

WALK = quadruped_cpg_walk()  # docs/sim.md: the hand-made walk, for the default CPG


def quad(controller: str = "cpg", **sim_opts: object) -> dict:
    return {
        "kind": "locomotion",
        "robot": {"preset": "quadruped"},
        "controller": {"type": controller},
        "sim": {"duration_s": 3.0, **sim_opts},
    }


def comparable(res: sim.TrialResult) -> str:
    metrics = {k: v for k, v in res.metrics.items() if k != "wall_time_s"}
    return json.dumps([repr(res.fitness), metrics], sort_keys=True)


@pytest.mark.parametrize(
    "robot",
    [
        {"preset": "quadruped"},
        {"preset": "snake"},
        {"preset": "cross"},
        {"preset": "hexapod"},
        {"preset": "snake", "segments": 3, "joint": "vertebra"},
    ],
)
def test_presets_build_and_stand(robot: dict) -> None:
    prob = sim.parse_problem(
        {
            "kind": "locomotion",
            "robot": robot,
            "controller": {"type": "fourier"},
            "sim": {"duration_s": 1.0},
        }
    )
    res = sim.evaluate(prob, np.zeros(prob.dimension), 3)  # joints held straight
    m = res.metrics
    assert m["unphysical"] is None
    assert m["settled"] and not m["flipped"]
    assert res.fitness < 0.01  # holding still, it stays put
    assert 0.03 < m["final_height_m"] < 0.25
    assert m["settle_time_s"] >= 0.25


def test_metrics_and_path() -> None:
    res = sim.evaluate(quad(duration_s=4.0), WALK, 1)
    m = res.metrics
    json.dumps(m)  # JSON-safe
    for key in (
        "distance",
        "heading_rad",
        "energy_j",
        "max_joint_speed_rad_s",
        "flipped",
        "sim_steps",
        "wall_time_s",
        "unphysical",
        "path",
        "settled",
    ):
        assert key in m
    assert res.fitness == pytest.approx(m["distance"], abs=1e-6)
    assert m["energy_j"] > 0 and m["max_joint_speed_rad_s"] > 0.5
    assert m["sim_steps"] == pytest.approx((4.0 + m["settle_time_s"]) * 240, abs=2)
    path = m["path"]
    assert 2 <= len(path) <= 200 and path[0] == [0.0, 0.0, 0.0]
    times = [p[0] for p in path]
    assert times == sorted(times) and times[-1] == pytest.approx(4.0, abs=0.01)
    assert math.hypot(path[-1][1], path[-1][2]) == pytest.approx(m["distance"], abs=1e-4)
    long = sim.evaluate(quad(duration_s=20.0), WALK, 1)
    assert len(long.metrics["path"]) <= 200


def test_same_seed_same_result_with_other_trials_in_between() -> None:
    prob = quad("lsm")
    x = np.random.default_rng(4).uniform(-1, 1, 20)
    first = sim.evaluate(prob, x, 7)
    sim.evaluate(
        {
            "kind": "locomotion",
            "robot": {"preset": "snake"},
            "controller": {"type": "cpg"},
            "sim": {"duration_s": 1.0},
        },
        np.ones(12),
        3,
    )
    again = sim.evaluate(prob, x, 7)
    assert comparable(first) == comparable(again)
    other_seed = sim.evaluate(prob, x, 8)
    assert other_seed.fitness != first.fitness  # the seed perturbs the trial


@pytest.mark.parametrize("terrain", ["flat", {"type": "rough", "height_m": 0.04}], ids=["flat", "rough"])
def test_bit_identical_across_processes(terrain: object) -> None:
    prob = quad("cpg", duration_s=2.0, terrain=terrain)
    code = (
        "import json, sys\nfrom modgait import sim\n"
        "prob, x = json.loads(sys.argv[1]), json.loads(sys.argv[2])\n"
        "res = sim.evaluate(prob, x, 11)\n"
        "m = {k: v for k, v in res.metrics.items() if k != 'wall_time_s'}\n"
        "print(json.dumps([repr(res.fitness), m], sort_keys=True))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, json.dumps(prob), json.dumps(WALK)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert out.stdout.strip() == comparable(sim.evaluate(prob, WALK, 11))


def test_no_perturbation_makes_seeds_equal() -> None:
    prob = quad("fourier", duration_s=1.0, perturbation={"enabled": False})
    x = np.random.default_rng(2).uniform(-1, 1, 20)
    assert comparable(sim.evaluate(prob, x, 1)) == comparable(sim.evaluate(prob, x, 2))
    assert sim.evaluate(prob, x, 1).metrics["initial_heading_rad"] == 0.0


def test_hand_made_walk_beats_random() -> None:
    prob = sim.parse_problem(quad("cpg", duration_s=5.0))
    walk = [sim.evaluate(prob, WALK, s).fitness for s in (1, 2)]
    rand = [
        sim.evaluate(prob, np.random.default_rng(100 + k).uniform(-1, 1, 12), k).fitness
        for k in range(6)
    ]
    assert min(walk) > 0.8  # metres in 5 s
    assert min(walk) > 2.0 * float(np.mean(rand))


def test_unphysical_is_penalised_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    strict = dataclasses.replace(episode.DEFAULTS, max_joint_speed_rad_s=0.5)
    monkeypatch.setattr(episode, "DEFAULTS", strict)
    res = sim.evaluate(quad(duration_s=2.0), WALK, 1)
    assert res.fitness == sim.DEFAULTS.penalty_fitness
    assert res.metrics["unphysical"] == "joint_speed"
    json.dumps(res.metrics)
    monkeypatch.setattr(
        episode, "DEFAULTS", dataclasses.replace(episode.DEFAULTS, max_core_height_m=0.01)
    )
    res = sim.evaluate(quad(duration_s=1.0), np.zeros(12), 1)
    assert res.metrics["unphysical"] == "exploded" and math.isfinite(res.fitness)


def test_bad_params_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="expected 12 values, got 3"):
        sim.evaluate(quad(), [0.0, 0.0, 0.0], 1)
    with pytest.raises(ValueError, match="not finite"):
        sim.evaluate(quad(), [0.0] * 11 + [float("inf")], 1)
    with pytest.raises(sim.ProblemError):
        sim.evaluate(
            {"kind": "locomotion", "robot": {"preset": "octopus"}, "controller": {"type": "cpg"}},
            [],
            1,
        )


@pytest.mark.parametrize(
    "opts",
    [
        {"control_hz": 30.0},
        {"servo": "pid"},
        {"timestep_s": 1 / 480},
        {"friction": 0.5},
        {"solver_iterations": 50},
        {"solver_iterations": 5},
    ],
)
def test_sim_options_run(opts: dict) -> None:
    res = sim.evaluate(quad(duration_s=2.0, **opts), WALK, 1)
    assert res.metrics["unphysical"] is None
    assert res.fitness > 0.05
    if "timestep_s" in opts:
        assert res.metrics["sim_steps"] == pytest.approx(
            (2.0 + res.metrics["settle_time_s"]) * 480, abs=2
        )


def test_solver_iterations_reach_the_engine() -> None:
    # a different iteration count changes the contact solution, so the trial differs
    a = sim.evaluate(quad(duration_s=2.0, solver_iterations=10), WALK, 1)
    b = sim.evaluate(quad(duration_s=2.0, solver_iterations=50), WALK, 1)
    assert a.fitness != b.fitness


def test_cpg_feedback_trial() -> None:
    prob = {
        "kind": "locomotion",
        "robot": {"preset": "quadruped"},
        "controller": {"type": "cpg", "feedback_gain": 0.5},
        "sim": {"duration_s": 2.0},
    }
    res = sim.evaluate(prob, WALK, 1)
    assert res.metrics["unphysical"] is None and res.fitness > 0.05


def test_tree_robot_trial() -> None:
    body = {
        "type": "core",
        "children": {
            "front": {"type": "vertebra", "children": {"front": {"type": "block"}}},
            "back": {"type": "hinge", "orientation": 90, "children": {"front": {"type": "block"}}},
        },
    }
    prob = sim.parse_problem(
        {
            "kind": "locomotion",
            "robot": {"body": body},
            "controller": {"type": "fourier"},
            "sim": {"duration_s": 1.0},
        }
    )
    assert prob.layout.n_dofs == 3 and prob.dimension == 15
    res = sim.evaluate(prob, np.random.default_rng(0).uniform(-1, 1, 15), 0)
    assert res.metrics["unphysical"] is None


def test_self_collision_between_parts() -> None:
    """A two-hinge arm folding back onto the core is stopped by the core (not passing through)."""
    import pybullet as pb
    from modgait.sim.physics.body import build_robot
    from modgait.sim.physics.world import fresh_world

    body = (
        sim.Builder()
        .add_chain("front", [("hinge", 0), ("block", 0), ("hinge", 0), ("block", 0)])
        .build()
    )
    layout = sim.build_layout(body)
    fresh_world(1 / 240, 0.0, 0.9)  # no gravity: only the servos act
    robot = build_robot(layout, (0, 0, 1.0), (0, 0, 0, 1))
    for j in robot.joint_indices:
        pb.setJointMotorControl2(
            robot.body, j, pb.POSITION_CONTROL, targetPosition=math.pi / 2, force=1.5, maxVelocity=3
        )
    for _ in range(480):
        pb.stepSimulation()
    tail = robot.joint_indices[-1] + 1  # the last block's link
    core = np.array(pb.getBasePositionAndOrientation(robot.body)[0])
    tip = np.array(pb.getLinkState(robot.body, tail)[0])
    contacts = pb.getContactPoints(robot.body, robot.body)
    assert contacts, "self-collision should produce contacts"
    assert (
        np.linalg.norm(tip - core) > 0.09
    )  # the folded block rests against the core, not inside it
    # parts meeting at a joint never collide with each other
    pairs = {tuple(sorted((c[3], c[4]))) for c in contacts}
    assert (robot.joint_indices[0] - 1, robot.joint_indices[0]) not in pairs


def test_pybullet_failure_is_penalised(monkeypatch: pytest.MonkeyPatch) -> None:
    import pybullet as pb

    def broken(*args: object) -> None:
        raise pb.error("simulated solver failure")

    monkeypatch.setattr(episode, "_run_episode", broken)
    res = sim.evaluate(quad(duration_s=1.0), WALK, 1)
    assert res.fitness == sim.DEFAULTS.penalty_fitness
    assert res.metrics["unphysical"].startswith("physics_error: simulated solver failure")


# a problem as the grid stored it (docs/results.md), shortened to 2 s
STORED_FLAT = {
    "controller": {"convergence_gain": 20.0, "coupling_weight": 10.0, "feedback_gain": 0.0, "freq_max_hz": 3.0,
                   "freq_min_hz": 1.5, "type": "cpg"},
    "kind": "locomotion",
    "robot": {"preset": "quadruped"},
    "sim": {"control_hz": 100.0, "duration_s": 2.0, "friction": 0.9, "gravity_m_s2": 9.81,
            "perturbation": {"enabled": True, "friction_rel": 0.1, "heading_rad": 3.141592653589793,
                             "joint_angle_rad": 0.05, "mass_rel": 0.05, "torque_rel": 0.05},
            "servo": "position", "settle_max_s": 1.5, "solver_iterations": 10, "terrain": "flat",
            "timestep_s": 0.004166666666666667},
}


@pytest.mark.parametrize("terrain", ["flat", {"type": "flat"}, None])
def test_flat_ground_simulates_bit_for_bit_as_before(terrain: object) -> None:
    """The fitnesses this stored problem gave before terrain became an object (2026-12-25)."""
    prob = json.loads(json.dumps(STORED_FLAT))
    if terrain is None:
        del prob["sim"]["terrain"]
    else:
        prob["sim"]["terrain"] = terrain
    assert sim.evaluate(prob, WALK, 7).fitness == 0.24522337989411644
    assert sim.evaluate(prob, WALK, 123456).fitness == 0.514845556242192


def test_a_trial_says_when_it_left_the_terrain() -> None:
    """Beyond a rough field or a staircase the ground is flat: the metrics say a trial got there."""
    def left(terrain: object) -> object:
        return sim.evaluate(quad(terrain=terrain), WALK, 1).metrics.get("left_terrain", "absent")

    assert left({"type": "rough"}) is False and left({"type": "slope"}) is False
    assert left({"type": "rough", "size_m": 0.4}) is True  # the walk covers ~0.6 m in 3 s
    assert left({"type": "steps", "size_m": 0.3}) is True
    assert left("flat") == "absent"  # flat trials' metrics are as they were
