"""modgait.sim.problem: validation, normalisation, dimensions, robot structure checks (no physics)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from modgait.sim.problem import (
    ProblemError,
    new_problem,
    parse_problem,
    problem_json_schema,
    resolved_problem,
)
from modgait.sim.robot import Builder, ModuleSpec, RobotError, build_layout
from modgait.sim.robot.presets import quadruped_body, snake_body


def loco(robot: dict, controller: dict | None = None, **extra: object) -> dict:
    return {
        "kind": "locomotion",
        "robot": robot,
        "controller": controller or {"type": "cpg"},
        **extra,
    }


@pytest.mark.parametrize(
    ("robot", "dofs", "dims"),
    [
        ({"preset": "quadruped"}, 4, {"cpg": 12, "fourier": 20, "lsm": 20}),
        ({"preset": "snake"}, 4, {"cpg": 12, "fourier": 20, "lsm": 20}),
        ({"preset": "snake", "segments": 6}, 6, {"cpg": 18, "fourier": 30, "lsm": 30}),
        ({"preset": "snake", "joint": "vertebra"}, 8, {"cpg": 24, "fourier": 40, "lsm": 40}),
        ({"preset": "cross"}, 4, {"cpg": 12, "fourier": 20, "lsm": 20}),
        ({"preset": "hexapod"}, 6, {"cpg": 18, "fourier": 30, "lsm": 30}),
    ],
)
def test_preset_dimensions(robot: dict, dofs: int, dims: dict) -> None:
    for ctrl, dim in dims.items():
        p = parse_problem(loco(robot, {"type": ctrl}))
        assert p.layout.n_dofs == dofs
        assert p.dimension == dim


def test_controller_options_change_dimension() -> None:
    assert (
        parse_problem(loco({"preset": "quadruped"}, {"type": "fourier", "harmonics": 3})).dimension
        == 28
    )
    assert (
        parse_problem(loco({"preset": "quadruped"}, {"type": "lsm", "neurons": 20})).dimension == 80
    )


def test_defaults_filled_and_round_trip() -> None:
    p = parse_problem(loco({"preset": "snake"}, {"type": "fourier"}))
    dumped = p.model_dump(mode="json")
    assert dumped["robot"] == {"preset": "snake", "segments": 4, "joint": "hinge"}
    assert dumped["controller"] == {"type": "fourier", "harmonics": 2, "frequency_hz": 1.5}
    assert dumped["sim"]["duration_s"] == 20.0
    assert dumped["sim"]["control_hz"] == 100.0
    assert abs(dumped["sim"]["timestep_s"] - 1 / 240) < 1e-15
    assert dumped["sim"]["solver_iterations"] == 10  # docs/sim.md: the physics settings study
    again = parse_problem(json.loads(json.dumps(dumped)))
    assert again.model_dump(mode="json") == dumped
    assert again.dimension == p.dimension


def test_tree_robot_round_trip() -> None:
    body = snake_body(2).model_dump(mode="json")
    p = parse_problem(loco({"body": body}))
    assert p.layout.n_dofs == 2
    dumped = p.model_dump(mode="json")
    assert dumped["robot"]["body"]["type"] == "core"
    assert parse_problem(dumped).dimension == p.dimension == 6


@pytest.mark.parametrize(
    ("data", "loc"),
    [
        ({**loco({"preset": "quadruped"}), "colour": "red"}, "colour"),
        (loco({"preset": "quadruped", "legs": 6}), "robot.legs"),
        (loco({"preset": "quadruped"}, {"type": "cpg", "gain": 1}), "controller.gain"),
        (loco({"preset": "quadruped"}, sim={"duration": 3}), "sim.duration"),
        (loco({"preset": "quadruped"}, sim={"perturbation": {"wind": 1}}), "sim.perturbation.wind"),
        (
            loco({"body": {"type": "core", "colour": 1, "children": {"front": {"type": "hinge"}}}}),
            "robot.body.colour",
        ),
        ({"kind": "benchmark", "function": "sphere", "dimension": 3, "x": 1}, "x"),
    ],
)
def test_unknown_fields_rejected(data: dict, loc: str) -> None:
    with pytest.raises(ProblemError) as err:
        parse_problem(data)
    assert loc in [d["loc"] for d in err.value.details]
    assert loc in str(err.value)


def test_benchmark_dimension_bounds() -> None:
    assert (
        parse_problem({"kind": "benchmark", "function": "rastrigin", "dimension": 1}).dimension == 1
    )
    assert (
        parse_problem({"kind": "benchmark", "function": "rastrigin", "dimension": 1000}).dimension
        == 1000
    )
    for bad in (0, 1001, -3, 2.5, "ten"):
        with pytest.raises(ProblemError, match="dimension"):
            parse_problem({"kind": "benchmark", "function": "rastrigin", "dimension": bad})
    with pytest.raises(ProblemError, match="function"):
        parse_problem({"kind": "benchmark", "function": "ackley", "dimension": 2})


@pytest.mark.parametrize("data", [None, [], "quadruped", {"kind": "walking"}, {}])
def test_not_a_problem(data: object) -> None:
    with pytest.raises(ProblemError):
        parse_problem(data)


def test_sim_settings_checked() -> None:
    with pytest.raises(ProblemError, match="control_hz"):
        parse_problem(loco({"preset": "quadruped"}, sim={"control_hz": 500}))
    with pytest.raises(ProblemError, match="duration_s"):
        parse_problem(loco({"preset": "quadruped"}, sim={"duration_s": -1}))
    with pytest.raises(ProblemError, match="freq_min_hz"):
        parse_problem(
            loco({"preset": "quadruped"}, {"type": "cpg", "freq_min_hz": 3, "freq_max_hz": 2})
        )
    ok = parse_problem(loco({"preset": "quadruped"}, sim={"control_hz": 30, "timestep_s": 1 / 480}))
    assert ok.sim.control_hz == 30


def _tree(children: dict) -> dict:
    return loco({"body": {"type": "core", "children": children}})


def test_overlap_names_both_modules() -> None:
    # blocks turning left three times come back onto the hinge's cell
    turn = {
        "type": "block",
        "children": {"left": {"type": "block", "children": {"left": {"type": "block"}}}},
    }
    ring = {
        "front": {
            "type": "hinge",
            "children": {"front": {"type": "block", "children": {"left": turn}}},
        }
    }
    with pytest.raises(ProblemError) as err:
        parse_problem(_tree(ring))
    msg = str(err.value)
    assert "module 'core/front/front/left/left/left' overlaps module 'core/front'" in msg
    assert err.value.details[0]["loc"] == "robot"


def test_unknown_face_and_type() -> None:
    with pytest.raises(ProblemError, match=r"module 'core/front': unknown face 'left' for a hinge"):
        parse_problem(_tree({"front": {"type": "hinge", "children": {"left": {"type": "block"}}}}))
    with pytest.raises(ProblemError, match=r"unknown face 'up'"):
        parse_problem(_tree({"up": {"type": "hinge"}}))
    with pytest.raises(ProblemError) as err:
        parse_problem(_tree({"front": {"type": "wheel"}}))
    assert err.value.details[0]["loc"] == "robot.body.children.front.type"
    with pytest.raises(ProblemError, match="orientation"):
        parse_problem(_tree({"front": {"type": "hinge", "orientation": 45}}))


def test_no_actuated_joint() -> None:
    with pytest.raises(ProblemError, match="no actuated joint"):
        parse_problem(_tree({"front": {"type": "block"}}))


def test_core_rules() -> None:
    with pytest.raises(ProblemError, match="root of a robot must be a core"):
        parse_problem(loco({"body": {"type": "block", "children": {"front": {"type": "hinge"}}}}))
    with pytest.raises(ProblemError, match="exactly one core"):
        parse_problem(_tree({"front": {"type": "hinge", "children": {"front": {"type": "core"}}}}))


def test_too_many_modules_and_dofs() -> None:
    chain = {"type": "block"}
    for _ in range(45):
        chain = {"type": "hinge", "children": {"front": chain}}
    with pytest.raises(ProblemError, match="more than 40 modules"):
        parse_problem(_tree({"front": chain}))
    with pytest.raises(RobotError, match="more than 3"):
        build_layout(snake_body(4), max_dofs=3)


def test_builder_matches_preset_and_guards() -> None:
    b = Builder()
    b.add_chain("front", [("hinge", 0), ("block", 0), ("hinge", 90), ("block", 0)])
    assert b.build() == snake_body(2)
    with pytest.raises(ValueError, match="already taken"):
        Builder().add("front", "block").add("front", "hinge")
    with pytest.raises(ValueError, match="no face"):
        Builder().add("front", "hinge").follow("front").add("left", "block")
    assert isinstance(quadruped_body(), ModuleSpec)


def test_coupling_follows_body() -> None:
    quad = build_layout(quadruped_body())
    assert quad.edges == ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))  # legs share the body
    snake = build_layout(snake_body(4))
    assert snake.edges == ((0, 1), (1, 2), (2, 3))  # a chain
    vert = build_layout(snake_body(2, "vertebra"))
    assert (0, 1) in vert.edges and (2, 3) in vert.edges  # the two axes of one vertebra
    assert (0, 3) in vert.edges and (1, 2) in vert.edges


def test_quadruped_legs_bend_up_and_down() -> None:
    import numpy as np

    quad = build_layout(quadruped_body())
    for dof in quad.dofs:
        module = quad.modules[dof.module]
        axis = module.rotation @ np.array(dof.axis)
        assert axis[2] == 0  # horizontal bending axis: the leg lifts
        assert module.rotation[2, 0] == 0  # legs are horizontal at rest


def test_schema_is_json() -> None:
    schema = problem_json_schema()
    text = json.dumps(schema)
    assert "locomotion" in text and "benchmark" in text and "ModuleSpec" in text


def test_importing_sim_does_not_import_pybullet() -> None:
    code = (
        "import sys\nfrom modgait import sim\nimport modgait.sim.problem\n"
        "p = sim.parse_problem({'kind': 'locomotion', 'robot': {'preset': 'quadruped'}, 'controller': {'type': 'lsm'}})\n"
        "r = sim.evaluate({'kind': 'benchmark', 'function': 'sphere', 'dimension': 3}, [0, 0, 0], 1)\n"
        "assert p.dimension == 20 and r.fitness == 0.0\n"
        "print('pybullet' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("sim", "settle_max_s"), False),  # was coerced to 0.0
        (("sim", "duration_s"), "20"),  # was coerced to 20.0
        (("sim", "perturbation", "enabled"), 1),  # was coerced to True
        (("robot", "segments"), 4.5),
        (("robot", "segments"), True),
        (("controller", "harmonics"), "2"),
    ],
)
def test_types_are_strict(path: tuple[str, ...], value: object) -> None:
    """The problem's fields refuse wrong types instead of coercing them, as its schema says."""
    data: dict = {"kind": "locomotion", "robot": {"preset": "snake"}, "controller": {"type": "fourier"}}
    node = data
    for key in path[:-1]:
        node = node.setdefault(key, {})
    node[path[-1]] = value
    with pytest.raises(ProblemError) as err:
        parse_problem(data)
    assert ".".join(path) in str(err.value)


def test_integral_floats_are_integers_and_ints_are_floats() -> None:
    """JSON Schema's integer is a value: 4.0 is the integer 4; a number field takes 20."""
    p = parse_problem({"kind": "locomotion", "robot": {"preset": "snake", "segments": 4.0},
                       "controller": {"type": "fourier", "harmonics": 2.0}, "sim": {"duration_s": 20}})  # fmt: skip
    dumped = p.model_dump(mode="json")
    assert dumped["robot"]["segments"] == 4 and isinstance(dumped["robot"]["segments"], int)
    assert dumped["sim"]["duration_s"] == 20.0 and isinstance(dumped["sim"]["duration_s"], float)
    assert parse_problem({"kind": "benchmark", "function": "sphere", "dimension": 3.0}).dimension == 3


def test_resolved_problem_writes_out_every_default() -> None:
    short = {"kind": "locomotion", "robot": {"preset": "cross"}, "controller": {"type": "cpg"}}
    resolved = resolved_problem(short)
    assert resolved != short and resolved["sim"]["duration_s"] > 0
    assert resolved_problem(resolved) == resolved  # a resolved problem is its own resolved form
    other = {**short, "sim": {"duration_s": resolved["sim"]["duration_s"] + 1.0}}
    assert resolved_problem(other) != resolved


def test_an_absent_servo_is_the_idealised_motor_of_stored_problems() -> None:
    # problems stored before the envelope servo (as given, or normalised with "position"
    # written out) keep their motor; only a new run's problem gets the real servo
    stored = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    assert parse_problem(stored).sim.servo == "position"
    assert parse_problem(stored).controller.offset_span == 1.0
    new = new_problem(stored)
    assert new.sim.servo == "envelope" and new.controller.offset_span == 2.0
    assert resolved_problem(new.model_dump(mode="json")) == new.model_dump(mode="json")  # written out
    assert stored == {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}


def test_a_new_problem_keeps_what_it_says() -> None:
    said = {"kind": "locomotion", "robot": {"preset": "quadruped"},
            "controller": {"type": "cpg", "offset_span": 1.0}, "sim": {"servo": "position", "duration_s": 5.0}}
    new = new_problem(said)
    assert (new.sim.servo, new.sim.duration_s, new.controller.offset_span) == ("position", 5.0, 1.0)
    fourier = new_problem({"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "fourier"}})
    assert fourier.sim.servo == "envelope"
    assert new_problem({"kind": "benchmark", "function": "sphere", "dimension": 3}).dimension == 3
    with pytest.raises(ProblemError, match="sim"):
        new_problem({"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
                     "sim": {"servo": "stepper"}})


def test_a_patched_problem_keeps_what_the_stored_problem_says():
    from modgait.sim.problem import merge_patch, patched_problem

    assert merge_patch({"a": {"b": 1, "c": 2}, "d": "x"}, {"a": {"b": 3}, "d": {"e": 1}}) == {"a": {"b": 3, "c": 2},
                                                                                            "d": {"e": 1}}
    stored = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}  # before servos
    rough = patched_problem(stored, {"sim": {"terrain": {"type": "rough", "height_m": 0.025}}})
    assert rough["sim"]["servo"] == "position"  # the stored meaning of no servo, not a new run's envelope
    assert rough["sim"]["terrain"]["height_m"] == 0.025 and rough["controller"]["offset_span"] == 1.0
    assert patched_problem(rough, {"sim": {"terrain": "flat"}})["sim"]["terrain"] == "flat"
