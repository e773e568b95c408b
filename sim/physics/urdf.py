"""A robot body as URDF: the same links, joints, masses and shapes as the multibody that
``sim.physics.body.build_robot`` simulates, for other simulators, ROS tools and
``pybullet.loadURDF``.

The link plan is body.py's own (``_plan_links``), so the two cannot disagree on the
tree; tests/sim/test_urdf.py loads the file back with pybullet and compares joint count,
joint types, limits, masses and every link's pose with the simulated body.

URDF puts a link's frame at its parent joint, exactly as body.py does (every link frame
sits at its module centre, oriented like the module); collision boxes and inertial frames
are offset within the link as in body.py. The "tiny" link between a vertebra's two
revolute joints has no shape, as in the simulation.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np
from modgait.sim.defaults import DEFAULTS
from modgait.sim.physics import engine
from modgait.sim.physics.body import _COLOURS, _JOINT_LEN, _Link, _plan_links
from modgait.sim.robot.layout import RobotLayout

_TINY_RADIUS = 0.005


def _matrix(q: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rpy(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """URDF's fixed-axis roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a quaternion."""
    r = _matrix(q)
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(r[2, 0]) < 1.0 - 1e-6:  # float noise near the lock would scramble roll and yaw
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: only roll - yaw (or roll + yaw) is defined; put it all in yaw
        roll = 0.0
        yaw = math.atan2(-r[0, 1], r[1, 1])
    return roll, pitch, yaw


def _num(v: float) -> str:
    v = 0.0 if abs(v) < 1e-12 else float(v)
    return repr(round(v, 12))


def _vec(v: tuple[float, ...] | np.ndarray) -> str:
    return " ".join(_num(float(x)) for x in v)


def _box_inertia(mass: float, ext: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal moments of a solid box of full extents `ext`."""
    a, b, c = ext
    return (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)


def _shape(shape: str) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
    """(full box extents, offset in the link frame) of a part; None for the tiny link."""
    size = DEFAULTS.module_size_m
    w = DEFAULTS.joint_width_m
    if shape == "cube":
        return (size, size, size), (0.0, 0.0, 0.0)
    if shape == "half_a":
        return (_JOINT_LEN, w, w), (-_JOINT_LEN / 2, 0.0, 0.0)
    if shape == "half_b":
        return (_JOINT_LEN, w, w), (_JOINT_LEN / 2, 0.0, 0.0)
    return None


def _link_xml(name: str, mass: float, shape: str, module_type: str) -> list[str]:
    box = _shape(shape)
    lines = [f"  <link name={quoteattr(name)}>"]
    if box is None:
        inertia = (2 / 5 * mass * _TINY_RADIUS**2,) * 3
        offset = (0.0, 0.0, 0.0)
    else:
        ext, offset = box
        inertia = _box_inertia(mass, ext)
    lines += [
        "    <inertial>",
        f'      <origin xyz="{_vec(offset)}" rpy="0 0 0"/>',
        f'      <mass value="{_num(mass)}"/>',
        f'      <inertia ixx="{_num(inertia[0])}" ixy="0" ixz="0" iyy="{_num(inertia[1])}" '
        f'iyz="0" izz="{_num(inertia[2])}"/>',
        "    </inertial>",
    ]
    if box is not None:
        ext, offset = box
        for tag in ("visual", "collision"):
            lines += [
                f"    <{tag}>",
                f'      <origin xyz="{_vec(offset)}" rpy="0 0 0"/>',
                f'      <geometry><box size="{_vec(ext)}"/></geometry>',
            ]
            if tag == "visual":
                lines.append(f'      <material name="{module_type}"/>')
            lines.append(f"    </{tag}>")
    lines.append("  </link>")
    return lines


def layout_to_urdf(layout: RobotLayout, name: str = "modgait_robot") -> str:
    """The URDF text of a robot layout. Link names follow the module paths
    (``core``, ``core_front_a``, ``core_front_b`` ...); each degree of freedom is a
    revolute joint named after the layout's DoF (``core/front#0`` -> ``core_front_0``)
    with its limits and torque."""
    links, dof_links = _plan_links(layout)
    link_names = _link_names(layout, links)
    dof_of_link = {link: dof for dof, link in zip(layout.dofs, dof_links, strict=True)}
    out = ['<?xml version="1.0"?>', f"<robot name={quoteattr(name)}>"]
    for module_type, rgba in _COLOURS.items():
        out.append(f'  <material name="{module_type}"><color rgba="{_vec(rgba)}"/></material>')
    out += _link_xml("core", DEFAULTS.core_mass_kg, "cube", "core")
    for i, lk in enumerate(links):
        out += _link_xml(link_names[i], lk.mass, lk.shape, lk.module_type)
    for i, lk in enumerate(links):
        parent = "core" if lk.parent < 0 else link_names[lk.parent]
        dof = dof_of_link.get(i)
        if lk.joint_type == engine.JOINT_REVOLUTE:
            assert dof is not None
            joint_name, kind = _safe(dof.name), "revolute"
        else:
            joint_name, kind = f"{link_names[i]}_fixed", "fixed"
        out += [
            f"  <joint name={quoteattr(joint_name)} type={quoteattr(kind)}>",
            f"    <parent link={quoteattr(parent)}/>",
            f"    <child link={quoteattr(link_names[i])}/>",
            f'    <origin xyz="{_vec(lk.position)}" rpy="{_vec(_rpy(lk.orientation))}"/>',
        ]
        if kind == "revolute":
            assert dof is not None
            out += [
                f'    <axis xyz="{_vec(lk.axis)}"/>',
                f'    <limit lower="{_num(dof.lower)}" upper="{_num(dof.upper)}" '
                f'effort="{_num(dof.torque)}" velocity="{_num(DEFAULTS.max_joint_speed_rad_s)}"/>',
            ]
        out.append("  </joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in text)


def _link_names(layout: RobotLayout, links: list[_Link]) -> list[str]:
    """One unique name per planned link, from its module's path and its part."""
    # _plan_links walks layout.modules in order and appends each module's parts in order,
    # so the parts of module m are the next 1 (block) or 2-3 (joint) links.
    names: list[str] = []
    suffix = {"cube": "", "half_a": "_a", "tiny": "_mid", "half_b": "_b"}
    for m in layout.modules[1:]:
        count = 1 if m.type == "block" else 1 + sum(1 for d in layout.dofs if d.module == m.index)
        for k in range(count):
            lk = links[len(names)]
            part = suffix[lk.shape] if lk.shape != "tiny" else f"_mid{k}"
            names.append(_safe(m.path) + part)
    assert len(names) == len(links)
    return names
