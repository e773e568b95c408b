"""Named parameters (sim.controllers.parameters): every built-in controller names each
coordinate of its vector after the robot's joints; a plugin may, or gets p0.."""

from __future__ import annotations

from typing import Any

import pytest
from modgait.sim.controllers.parameters import Parameter, check_parameters, parameters
from modgait.sim.plugins import controllers
from modgait.sim.problem import ProblemError, parse_problem, stored_parameters
from modgait.sim.robot.presets import PRESET_NAMES
from pydantic import BaseModel, ConfigDict


def _problem(controller: dict[str, Any], preset: str = "quadruped") -> dict[str, Any]:
    return {"kind": "locomotion", "robot": {"preset": preset}, "controller": controller}


@pytest.mark.parametrize("preset", PRESET_NAMES)
@pytest.mark.parametrize(
    "controller",
    [{"type": "cpg"}, {"type": "cpg", "shared_offset": True}, {"type": "fourier", "harmonics": 3},
     {"type": "lsm", "neurons": 3}],
)
def test_every_builtin_names_each_coordinate_once(preset: str, controller: dict[str, Any]) -> None:
    problem = parse_problem(_problem(controller, preset))
    names = [p.name for p in problem.parameters]
    assert len(names) == problem.dimension and len(set(names)) == len(names)
    joints = [d.name for d in problem.layout.dofs]
    # every joint of the robot appears in the names (its module path from the core)
    assert all(any(joint in name for name in names) for joint in joints)


def test_cpg_names_in_vector_order_with_units() -> None:
    problem = parse_problem(_problem({"type": "cpg"}))
    joints = [d.name for d in problem.layout.dofs]
    assert joints[0] == "core/left/right#0"
    expected = [("frequency", "Hz")]
    expected += [(f"amplitude.{j}", "rad") for j in joints] + [(f"offset.{j}", "rad") for j in joints]
    expected += [(f"lag.{j}", "rad") for j in joints[1:]]  # the first joint is the phase reference
    assert [(p.name, p.unit) for p in problem.parameters] == expected
    shared = parse_problem(_problem({"type": "cpg", "shared_offset": True})).parameters
    assert [p.name for p in shared][5:7] == ["offset", f"lag.{joints[1]}"]


def test_fourier_and_lsm_blocks_follow_their_layout() -> None:
    fourier = parse_problem(_problem({"type": "fourier", "harmonics": 2})).parameters
    j0 = "core/left/right#0"
    assert [p.name for p in fourier[:5]] == [f"offset.{j0}", f"cos1.{j0}", f"sin1.{j0}", f"cos2.{j0}", f"sin2.{j0}"]
    lsm = parse_problem(_problem({"type": "lsm", "neurons": 5})).parameters
    assert [p.name for p in lsm[4:6]] == [f"weight.{j0}.n4", "weight.core/left/left#0.n0"]
    assert {p.unit for p in lsm} == {None}


def test_benchmark_coordinates_are_positional() -> None:
    problem = parse_problem({"kind": "benchmark", "function": "sphere", "dimension": 3})
    assert [p.name for p in problem.parameters] == ["p0", "p1", "p2"]


class _Dim:
    def dimension(self, layout: Any) -> int:
        return 3


def test_a_spec_without_names_gets_positional_ones() -> None:
    assert parameters(_Dim(), None, 3) == (Parameter("p0"), Parameter("p1"), Parameter("p2"))


@pytest.mark.parametrize(
    ("names", "message"),
    [(["a", "b"], "gave 2 names for 3"), (["a", "a", "b"], "given twice"), (["a", "b c", "d"], "not a valid name"),
     ("abc", "list of names"), (["a", "b", 3], "neither a str"), (["a", "b", Parameter("c", "")], "unit")],
)
def test_bad_names_are_refused_naming_the_fault(names: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        check_parameters(names, 3)


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    names: list[str] | None = None

    def dimension(self, layout: Any) -> int:
        return int(layout.n_dofs)

    def parameter_names(self, layout: Any) -> list[str]:
        if self.names is None:
            raise KeyError("a bug in the plugin")
        return self.names


class _Plugin:
    options_model = _Spec

    @staticmethod
    def make(spec: Any, params: Any, layout: Any) -> Any:  # pragma: no cover - never simulated here
        raise AssertionError


@pytest.fixture
def named_plugin(monkeypatch: pytest.MonkeyPatch) -> str:
    """A controller plugin whose names come from its options (an already loaded plugin)."""
    monkeypatch.setitem(controllers._loaded, "names-test", _Plugin())
    return "names-test"


def test_a_plugins_names_are_used_and_bad_ones_refuse_the_problem(named_plugin: str) -> None:
    good = parse_problem(_problem({"type": named_plugin, "names": ["w", "x", "y", "z"]}))
    assert [p.name for p in good.parameters] == ["w", "x", "y", "z"]
    with pytest.raises(ProblemError, match="controller: parameter_names gave 2 names for 4 parameters"):
        parse_problem(_problem({"type": named_plugin, "names": ["w", "x"]}))
    # a plugin raising anything is a refusal naming it, not a crash
    with pytest.raises(ProblemError, match="'names-test': KeyError"):
        parse_problem(_problem({"type": named_plugin}))


def test_stored_problem_names_fall_back_to_positions(named_plugin: str) -> None:
    cpg = parse_problem(_problem({"type": "cpg"})).model_dump(mode="json")
    assert stored_parameters(cpg, 12)[0] == Parameter("frequency", "Hz")
    # a dimension that no longer fits, a plugin not installed here, junk: p0..
    assert stored_parameters(cpg, 11) == tuple(Parameter(f"p{i}") for i in range(11))
    assert stored_parameters(_problem({"type": "not-installed"}), 2) == (Parameter("p0"), Parameter("p1"))
    assert stored_parameters({"kind": float("nan")}, 1) == (Parameter("p0"),)
    stored = _problem({"type": named_plugin, "names": ["a", "b", "c", "d"]})
    assert [p.name for p in stored_parameters(stored, 4)] == ["a", "b", "c", "d"]


def test_the_deepest_robot_allowed_still_gets_its_names() -> None:
    # a chain of the most modules a robot may have: the last joint's path is the longest
    # name a built-in gives (the fuzzer found the first limit too short)
    from modgait.sim.defaults import DEFAULTS

    node: dict[str, Any] = {"type": "block"}
    for k in range(DEFAULTS.max_modules - 2):
        node = {"type": "hinge" if k % 2 == 0 else "block", "children": {"front": node}}
    body = {"type": "core", "children": {"front": node}}
    problem = parse_problem({"kind": "locomotion", "robot": {"body": body}, "controller": {"type": "cpg"}})
    longest = max((p.name for p in problem.parameters), key=len)
    assert len(problem.layout.modules) == DEFAULTS.max_modules and len(longest) > 200
