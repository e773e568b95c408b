"""Build one pybullet multibody from a ``RobotLayout`` (the module -> body converter).

Every module part is one link of a single multibody, so pybullet's self-collision can be
switched on and the parts that may not collide are excluded pair by pair:

- core: the base; block: a cube link fixed to its parent;
- hinge: two slim halves, the first fixed to the parent, the second on a revolute joint
  at the module centre;
- vertebra: like a hinge, with a tiny massless-ish link between the halves so the two
  revolute joints (axes local z, then local y) meet at one point.

Excluded pairs: parts of one rigid group (connected by fixed joints) and the parts
meeting at a joint. Everything else collides, including a leg with the body.
All link frames sit at their module centre, oriented like the module; shapes are offset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from modgait.sim.defaults import DEFAULTS
from modgait.sim.physics import engine
from modgait.sim.robot.layout import RobotLayout

_JOINT_LEN = DEFAULTS.module_size_m / 2.0
_COLOURS = {
    "core": (0.85, 0.20, 0.10, 1.0),
    "block": (0.95, 0.70, 0.15, 1.0),
    "hinge": (0.30, 0.30, 0.30, 1.0),
    "vertebra": (0.45, 0.30, 0.60, 1.0),
}


@dataclass
class _Link:
    parent: int  # index into the link list, -1 = base
    joint_type: int
    axis: tuple[float, float, float]
    position: np.ndarray  # in the parent link frame
    orientation: tuple[float, float, float, float]
    mass: float
    shape: str  # "cube" | "half_a" | "half_b" | "tiny"
    module_type: str
    group: int  # rigid group id
    collides: bool = True


@dataclass
class BuiltRobot:
    body: int
    joint_indices: list[int]  # pybullet joint index of each DoF, in layout DoF order
    n_links: int


def _quat(r: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a proper rotation matrix."""
    m = r.astype(float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


_IDENTITY = (0.0, 0.0, 0.0, 1.0)
_TINY_MASS_KG = 0.005  # the massless-in-effect link between two DoFs of one module


def _plan_links(layout: RobotLayout) -> tuple[list[_Link], list[int]]:
    """Links (excluding the base) and, per DoF, the index of its link.

    Every module hangs off the link that carries its parent's children (`distal`); a block is
    one fixed link, a joint module a fixed half, then one revolute link per DoF. Each link
    belongs to a rigid group (links joined by fixed joints), which decides self-collisions.
    """
    links: list[_Link] = []
    distal: dict[int, int] = {}  # module index -> link carrying its children (-1 = base)
    group_of: dict[int, int] = {-1: 0}
    dof_links: list[int] = []
    dofs_by_module: dict[int, list[int]] = {}
    for d in layout.dofs:
        dofs_by_module.setdefault(d.module, []).append(d.index)

    def add(link: _Link) -> int:
        links.append(link)
        group_of[len(links) - 1] = link.group
        return len(links) - 1

    for m in layout.modules:
        if m.parent is None:
            distal[m.index] = -1
            continue
        pm = layout.modules[m.parent]
        parent_link = distal[pm.index]
        rel_pos = pm.rotation.T @ (np.array(m.cell) - np.array(pm.cell)) * DEFAULTS.module_size_m
        rel_orn = _quat(pm.rotation.T @ m.rotation)
        group = group_of[parent_link]
        if m.type == "block":
            distal[m.index] = add(_Link(parent_link, engine.JOINT_FIXED, (0, 0, 1), rel_pos, rel_orn,
                                        DEFAULTS.block_mass_kg, "cube", m.type, group))
            continue
        half_mass = DEFAULTS.hinge_half_mass_kg if m.type == "hinge" else DEFAULTS.vertebra_half_mass_kg
        prev = add(_Link(parent_link, engine.JOINT_FIXED, (0, 0, 1), rel_pos, rel_orn, half_mass,
                         "half_a", m.type, group))
        dof_ids = dofs_by_module[m.index]
        for k, dof_index in enumerate(dof_ids):
            axis = tuple(float(a) for a in layout.dofs[dof_index].axis)
            new_group = len(dof_links) + 1  # each DoF's link starts a rigid group of its own
            if k == len(dof_ids) - 1:  # the last DoF carries the module's second half
                link = _Link(prev, engine.JOINT_REVOLUTE, axis, np.zeros(3), _IDENTITY, half_mass,
                             "half_b", m.type, new_group)
            else:
                link = _Link(prev, engine.JOINT_REVOLUTE, axis, np.zeros(3), _IDENTITY, _TINY_MASS_KG,
                             "tiny", m.type, new_group, collides=False)
            prev = add(link)
            dof_links.append(prev)
        distal[m.index] = prev
    return links, dof_links


def build_robot(
    layout: RobotLayout,
    base_position: tuple[float, float, float],
    base_orientation: tuple[float, float, float, float],
    mass_factors: np.ndarray | None = None,
    visual: bool = False,
) -> BuiltRobot:
    """Create the robot in the connected pybullet world. ``mass_factors``: base, then links."""
    links, dof_links = _plan_links(layout)
    n = len(links)
    factors = np.ones(n + 1) if mass_factors is None else np.asarray(mass_factors, dtype=float)
    half = DEFAULTS.module_size_m / 2.0
    w = DEFAULTS.joint_width_m / 2.0
    offsets = {
        "cube": (0.0, 0.0, 0.0),
        "half_a": (-_JOINT_LEN / 2, 0.0, 0.0),
        "half_b": (_JOINT_LEN / 2, 0.0, 0.0),
        "tiny": (0.0, 0.0, 0.0),
    }
    shapes = {
        "cube": engine.box_shape([half] * 3),
        "half_a": engine.box_shape([_JOINT_LEN / 2, w, w], offsets["half_a"]),
        "half_b": engine.box_shape([_JOINT_LEN / 2, w, w], offsets["half_b"]),
        "tiny": engine.sphere_shape(0.005),
    }

    def vis(shape: str, module_type: str) -> int:
        if not visual or shape == "tiny":
            return -1
        ext = [half] * 3 if shape == "cube" else [_JOINT_LEN / 2, w, w]
        return engine.box_visual(ext, _COLOURS[module_type], offsets[shape])

    body = engine.create_multibody(
        self_collision=True,
        baseMass=DEFAULTS.core_mass_kg * float(factors[0]),
        baseCollisionShapeIndex=shapes["cube"],
        baseVisualShapeIndex=vis("cube", "core"),
        basePosition=base_position,
        baseOrientation=base_orientation,
        linkMasses=[lk.mass * float(f) for lk, f in zip(links, factors[1:], strict=True)],
        linkCollisionShapeIndices=[shapes[lk.shape] for lk in links],
        linkVisualShapeIndices=[vis(lk.shape, lk.module_type) for lk in links],
        linkPositions=[lk.position.tolist() for lk in links],
        linkOrientations=[lk.orientation for lk in links],
        linkInertialFramePositions=[offsets[lk.shape] for lk in links],
        linkInertialFrameOrientations=[(0.0, 0.0, 0.0, 1.0)] * n,
        # pybullet numbers links from 0 and the base is -1, our list index == link index
        linkParentIndices=[lk.parent + 1 for lk in links],
        linkJointTypes=[lk.joint_type for lk in links],
        linkJointAxis=[lk.axis for lk in links],
    )
    _filter_collisions(body, links)
    for dof, link in zip(layout.dofs, dof_links, strict=True):
        engine.set_joint_limits(body, link, dof.lower, dof.upper)
    return BuiltRobot(body=body, joint_indices=dof_links, n_links=n)


def _filter_collisions(body: int, links: list[_Link]) -> None:
    ids = [-1, *range(len(links))]
    group = {-1: 0, **{i: lk.group for i, lk in enumerate(links)}}
    parent = {i: lk.parent for i, lk in enumerate(links)}
    for i, lk in enumerate(links):
        if not lk.collides:
            engine.disable_link_collisions(body, i)
    for a_pos, a in enumerate(ids):
        for b in ids[a_pos + 1 :]:
            joined = parent.get(b) == a or parent.get(a) == b
            # a vertebra's halves meet through the tiny link: grandparent pairs too
            through_tiny = (
                b in parent
                and parent[b] >= 0
                and not links[parent[b]].collides
                and parent[parent[b]] == a
            )
            if group[a] == group[b] or joined or through_tiny:
                engine.disable_pair_collision(body, a, b)
