"""The presets written from Revolve2's standard bodies: its gecko and spider, module for
module, each hinge bending the way Revolve2's does."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from modgait.sim import build_layout
from modgait.sim.problem import parse_problem
from modgait.sim.robot.presets import gecko_body, spider_body
from modgait.sim.robot.spec import ModuleSpec

ROOT = Path(__file__).resolve().parents[3]


def bending(body: ModuleSpec) -> dict[str, str]:
    """Each joint's module path -> how it bends with the robot at rest."""
    layout = build_layout(body)
    out = {}
    for dof in layout.dofs:
        axis = np.array(layout.modules[dof.module].rotation) @ np.array(dof.axis)
        out[dof.name.split("#")[0]] = "up/down" if abs(axis[2]) < 1e-9 else "sideways"
    return out


def test_the_gecko_is_revolve2s():
    # gecko_v1: core.left/right = hinge(0) + brick; core.back = hinge(pi/2), brick, hinge(pi/2),
    # brick with left/right = hinge(0) + brick (a Revolve2 hinge at rotation 0 bends up/down)
    layout = build_layout(gecko_body())
    assert len(layout.modules) == 13 and len(layout.dofs) == 6
    assert bending(gecko_body()) == {
        "core/left": "up/down", "core/right": "up/down",
        "core/back": "sideways", "core/back/front/front": "sideways",
        "core/back/front/front/front/left": "up/down", "core/back/front/front/front/right": "up/down",
    }


def test_the_spider_is_revolve2s():
    # spider_v1: four legs of hinge(pi/2) (the hip, sideways), brick, hinge(0) (the knee, up/down), brick
    layout = build_layout(spider_body())
    assert len(layout.modules) == 17 and len(layout.dofs) == 8
    expected = {}
    for face in ("left", "right", "front", "back"):
        expected[f"core/{face}"] = "sideways"
        expected[f"core/{face}/front/front"] = "up/down"
    assert bending(spider_body()) == expected


@pytest.mark.parametrize(("name", "body"), [("gecko", gecko_body), ("spider", spider_body)])
def test_a_preset_names_the_body_and_the_co_evolution_study_writes_the_same_tree(name, body):
    problem = parse_problem({"kind": "locomotion", "robot": {"preset": name}, "controller": {"type": "cpg"}})
    assert problem.robot.body() == body()
    study = tomllib.loads((ROOT / "experiments" / "coevolution.toml").read_text())
    assert ModuleSpec.model_validate(study["problems"][name]["robot"]["body"]) == body()
