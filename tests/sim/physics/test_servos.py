"""The joint servos (sim/physics/servos.py): the envelope servo against its analytic
torque-speed envelope, and the idealised servo of stored problems bit for bit as stored."""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np
from modgait.sim.defaults import DEFAULTS
from modgait.sim.episode_values import EpisodePlan
from modgait.sim.physics import engine
from modgait.sim.physics.body import build_robot
from modgait.sim.physics.servos import EnvelopeServos, make_servos
from modgait.sim.physics.world import fresh_world
from modgait.sim.problem import parse_problem
from modgait.sim.trial import draw_plan

from modgait import sim

ROOT = Path(__file__).resolve().parents[3]
W0 = DEFAULTS.envelope_no_load_speed_rad_s
STALL = DEFAULTS.hinge_torque_nm
# the headline's best learned gait (docs/fast-gaits.md: shared-offset CPG, two descents of
# 1,440, seed 4), the vector as experiments/fast-gait-exploration.jsonl stores it
LEARNED = [0.7650868664346769, 0.11875969515373008, 0.6954272092832119, -0.2522867134548341,
           0.1266688120820243, -0.999899148032517, -0.5659560623298678, 0.7579660546934399,
           -0.8491032939793177]


def _one_hinge(block_kg: float = DEFAULTS.block_mass_kg) -> tuple[EnvelopeServos, int]:
    """A one-segment snake (core, hinge, block) with its core fixed in the air (a base of
    no mass is static) and no gravity: the hinge moves nothing but its own half and the
    block of ``block_kg``."""
    problem = parse_problem({"kind": "locomotion", "robot": {"preset": "snake", "segments": 1},
                             "controller": {"type": "cpg"}, "sim": {"servo": "envelope"}})
    layout = problem.layout
    fresh_world(1.0 / 240.0, 0.0, 0.9)
    masses = np.array([0.0, 1.0, 1.0, block_kg / DEFAULTS.block_mass_kg])  # core, hinge halves, block
    built = build_robot(layout, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), masses)
    plan = EpisodePlan(layout, problem.sim, 0.0, 0.9, np.zeros(1), np.ones(len(layout.modules)), np.ones(1))
    servos = make_servos(built, layout, plan)
    assert isinstance(servos, EnvelopeServos)
    return servos, built.body


def _drive(servos: EnvelopeServos, body: int, target: float, seconds: float) -> list[tuple[float, float]]:
    """Command ``target`` at 100 Hz (2-3 physics steps a tick, as a trial does); the joint's
    (speed, torque) after every physics step."""
    out = []
    for k in range(int(seconds * 100)):
        states = engine.joint_states(body, servos.joints)
        servos.observe(states)
        servos.command(np.array([target]), np.zeros(1), np.zeros(1), 0.01)
        for _ in range(int(math.floor((k + 1) * 2.4 + 1e-9)) - int(math.floor(k * 2.4 + 1e-9))):
            servos.before_step()
            engine.step()
            st = engine.joint_states(body, servos.joints)[0]
            out.append((st[1], st[3] + servos._bias[0]))
    return out


def test_a_free_joint_reaches_the_no_load_speed_and_no_more() -> None:
    servos, body = _one_hinge()
    engine.reset_joint(body, servos.joints[0], -1.5)
    speeds = [w for w, _ in _drive(servos, body, 1.5, 0.4)]
    assert 0.95 * W0 <= max(speeds) <= 1.05 * W0


def test_a_blocked_joint_holds_the_stall_torque() -> None:
    # a tonne 0.1 m from the axis: in 0.2 s the hinge turns it up to 0.03 rad/s, where the
    # envelope gives 99.5 % of the stall torque
    servos, body = _one_hinge(block_kg=1000.0)
    run = _drive(servos, body, 1.5, 0.2)
    assert max(abs(w) for w, _ in run) < 0.05
    torques = [tau for _, tau in run]
    assert np.allclose(torques, STALL, rtol=0.05)


def test_no_tick_of_a_learned_gait_has_more_power_than_the_envelope() -> None:
    # the driving power tau * w of a DC servo peaks at tau_stall * w0 / 4, at half its speed
    problem = parse_problem({"kind": "locomotion", "robot": {"preset": "quadruped"},
                             "controller": {"type": "cpg", "shared_offset": True},
                             "sim": {"duration_s": 2.0, "servo": "envelope"}})
    for seed in (1, 2):
        res = sim.evaluate(problem, LEARNED, seed)
        stall = STALL * float(np.max(draw_plan(problem, seed).torque_factors))
        m = res.metrics
        assert m["unphysical"] is None
        assert 0.5 * stall * W0 / 4 < m["joint_power_peak_w"] <= 1.02 * stall * W0 / 4
        assert 0.0 < m["joint_power_mean_w"] < m["joint_power_peak_w"]
        assert 0.0 < m["speed_limit_frac"] < 1.0 and 0.0 < m["torque_limit_frac"] < 1.0


def test_the_idealised_servo_draws_power_no_servo_has() -> None:
    # what the metrics are for: the same gait on the idealised motor peaks far above the
    # envelope and sits at its speed cap for most of the run (issue 31)
    problem = parse_problem({"kind": "locomotion", "robot": {"preset": "quadruped"},
                             "controller": {"type": "cpg", "shared_offset": True},
                             "sim": {"duration_s": 2.0}})
    m = sim.evaluate(problem, LEARNED, 1).metrics
    assert m["joint_power_peak_w"] > 2.0 * STALL * W0 / 4
    assert m["speed_limit_frac"] > 0.5


def _stored_trial_of_a_fast_gait_run() -> tuple[dict, list[float], int, float]:
    for line in (ROOT / "experiments" / "fast-gait-exploration.jsonl").open(encoding="utf-8"):
        record = json.loads(line)
        if record.get("label") == "cma-es-2x1440-shared-offset" and record.get("seed") == 4:
            return (record["problem"], record["best_params"], record["held_out_trial_seeds"][0],
                    record["held_out_trial_fitness"][0])
    raise AssertionError("the fast-gait study's record is missing")


def test_a_stored_problem_without_a_servo_simulates_bit_for_bit_as_stored() -> None:
    problem, params, seed, fitness = _stored_trial_of_a_fast_gait_run()
    assert "servo" not in problem.get("sim", {})  # stored as given, before the envelope servo
    assert sim.evaluate(problem, params, seed).fitness == fitness


def test_a_stored_normalised_problem_simulates_bit_for_bit_as_stored() -> None:
    with gzip.open(ROOT / "experiments" / "evaluations.jsonl.gz", "rt", encoding="utf-8") as fh:
        record = json.loads(fh.readline())
    assert record["problem"]["sim"]["servo"] == "position"  # the server wrote its default out
    trial = record["trials"][0]
    assert sim.evaluate(record["problem"], record["params"], trial["seed"]).fitness == trial["fitness"]
