"""modgait.sim.physics.urdf: the URDF of a body loads back into pybullet as the body we simulate."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pybullet as pb
import pytest
from modgait.sim.physics import world
from modgait.sim.physics.body import build_robot
from modgait.sim.physics.urdf import layout_to_urdf
from modgait.sim.problem import parse_problem

BASE = (0.0, 0.0, 1.0)
ORN = (0.0, 0.0, 0.0, 1.0)

ROBOTS = {
    "quadruped": {"preset": "quadruped"},
    "snake": {"preset": "snake"},
    "snake-vertebra": {"preset": "snake", "joint": "vertebra"},
    "hexapod": {"preset": "hexapod"},
    "cross": {"preset": "cross"},
}


def _layout(robot: dict) -> object:
    return parse_problem({"kind": "locomotion", "robot": robot, "controller": {"type": "cpg"}}).layout


@pytest.fixture
def client() -> int:
    """The process's pybullet client (sim.physics.world's, which every trial resets too):
    build_robot draws in pybullet's default client, so that is the one to use."""
    cid = world.client()
    assert cid == 0, "build_robot draws in pybullet's default client"
    pb.resetSimulation(physicsClientId=cid)
    return cid


def _frames(body: int, cid: int) -> list[tuple[float, ...]]:
    n = pb.getNumJoints(body, physicsClientId=cid)
    for j in range(n):
        pb.resetJointState(body, j, 0.0, physicsClientId=cid)
    out = []
    for j in range(n):
        state = pb.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=cid)
        out.append(tuple(state[4]) + tuple(state[5]))  # world link frame position + orientation
    return out


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_urdf_loads_back_as_the_simulated_body(name: str, tmp_path: Path, client: int) -> None:
    layout = _layout(ROBOTS[name])
    path = tmp_path / f"{name}.urdf"
    path.write_text(layout_to_urdf(layout, name))
    ET.parse(path)  # well-formed XML

    built = build_robot(layout, BASE, ORN)  # in pybullet's default client: ours
    loaded = pb.loadURDF(str(path), BASE, ORN, useFixedBase=False, physicsClientId=client)

    n = pb.getNumJoints(built.body, physicsClientId=client)
    assert pb.getNumJoints(loaded, physicsClientId=client) == n == built.n_links
    revolute = [j for j in range(n) if pb.getJointInfo(loaded, j, physicsClientId=client)[2] == pb.JOINT_REVOLUTE]
    assert revolute == built.joint_indices, "one revolute joint per DoF, at the same link"
    assert len(revolute) == layout.n_dofs
    for j in range(n):
        a = pb.getJointInfo(built.body, j, physicsClientId=client)
        b = pb.getJointInfo(loaded, j, physicsClientId=client)
        assert a[2] == b[2], f"joint {j} type"
        assert a[16] == b[16], f"joint {j} parent"
        assert a[13] == pytest.approx(b[13], abs=1e-9), f"joint {j} axis"
        if a[2] == pb.JOINT_REVOLUTE:
            dof = layout.dofs[built.joint_indices.index(j)]
            assert (b[8], b[9]) == pytest.approx((dof.lower, dof.upper)), "limits"
            assert b[10] == pytest.approx(dof.torque), "effort = the servo's torque"
    for j in range(-1, n):
        mass_a = pb.getDynamicsInfo(built.body, j, physicsClientId=client)[0]
        mass_b = pb.getDynamicsInfo(loaded, j, physicsClientId=client)[0]
        assert mass_b == pytest.approx(mass_a, rel=1e-9), f"link {j} mass"
    for j, (fa, fb) in enumerate(zip(_frames(built.body, client), _frames(loaded, client), strict=True)):
        # getLinkState answers in float32
        assert fb[:3] == pytest.approx(fa[:3], abs=1e-6), f"link {j} position"
        qa, qb = fa[3:], fb[3:]
        assert qb == pytest.approx(qa, abs=1e-6) or qb == pytest.approx([-x for x in qa], abs=1e-6), (
            f"link {j} orientation"
        )


def test_joint_names_follow_the_dofs() -> None:
    layout = _layout(ROBOTS["quadruped"])
    root = ET.fromstring(layout_to_urdf(layout))
    revolute = [j.get("name") for j in root.iter("joint") if j.get("type") == "revolute"]
    assert len(revolute) == layout.n_dofs == len(set(revolute))
    links = [link.get("name") for link in root.iter("link")]
    assert links[0] == "core" and len(links) == len(set(links))
