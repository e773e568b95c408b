"""Place a module tree on the grid, validate it, and list its degrees of freedom.

Pure numpy: the server uses this (through ``sim.problem``) to validate robots and count
parameters without importing pybullet. The physics adapter builds bodies from the
``RobotLayout`` this module returns.

Frames: every module has a local frame whose -x face is the one it hangs from, so its
children hang along +x ("front"). A child at face ``f`` of its parent gets the rotation
``R_parent @ FACE_ROTATION[f] @ roll(orientation)`` and sits one grid cell away along
the face normal. Rotations are exact integer matrices, so overlap tests are exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from modgait.sim.defaults import DEFAULTS
from modgait.sim.robot.spec import DOFS_BY_TYPE, FACES_BY_TYPE, ModuleSpec


class RobotError(ValueError):
    """An invalid robot structure; the message names the offending module."""


def _rz(deg: int) -> np.ndarray:
    c, s = {0: (1, 0), 90: (0, 1), 180: (-1, 0), 270: (0, -1)}[deg % 360]
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.int64)


def _ry(deg: int) -> np.ndarray:
    c, s = {0: (1, 0), 90: (0, 1), 180: (-1, 0), 270: (0, -1)}[deg % 360]
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.int64)


def _rx(deg: int) -> np.ndarray:
    c, s = {0: (1, 0), 90: (0, 1), 180: (-1, 0), 270: (0, -1)}[deg % 360]
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.int64)


# rotation taking a child's local frame to its parent's, per face of the parent
FACE_ROTATION: dict[str, np.ndarray] = {
    "front": _rz(0),
    "back": _rz(180),
    "left": _rz(90),
    "right": _rz(270),
    "top": _ry(270),  # child +x -> parent +z
    "bottom": _ry(90),  # child +x -> parent -z
}
# bending axes of joint modules in their local frame (orientation 0): a hinge bends about
# local z, so a hinge in a horizontal chain bends sideways; orientation 90 makes it bend
# up/down. A vertebra bends about local z, then local y (two joints at one point).
JOINT_AXES: dict[str, tuple[tuple[int, int, int], ...]] = {
    "hinge": ((0, 0, 1),),
    "vertebra": ((0, 0, 1), (0, 1, 0)),
}


@dataclass(frozen=True)
class PlacedModule:
    index: int
    path: str  # e.g. "core/left/front": the faces followed from the core
    type: str
    cell: tuple[int, int, int]  # grid cell of the module centre (units of module_size_m)
    rotation: np.ndarray  # 3x3 int, module frame -> robot frame
    parent: int | None
    face: str | None  # face of the parent this module hangs from


@dataclass(frozen=True)
class Dof:
    index: int
    module: int
    name: str  # "<module path>#<k>"
    axis: tuple[int, int, int]  # bending axis in the module frame
    lower: float
    upper: float
    torque: float


@dataclass(frozen=True)
class RobotLayout:
    modules: tuple[PlacedModule, ...]
    dofs: tuple[Dof, ...]
    # undirected coupling edges between DoF indices: DoFs whose modules are joined by
    # rigid parts only (no other joint in between), and the two DoFs of a vertebra
    edges: tuple[tuple[int, int], ...]

    @property
    def n_dofs(self) -> int:
        return len(self.dofs)

    def joint_ranges(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array([d.lower for d in self.dofs], dtype=float)
        hi = np.array([d.upper for d in self.dofs], dtype=float)
        return lo, hi


def build_layout(
    body: ModuleSpec, *, max_modules: int | None = None, max_dofs: int | None = None
) -> RobotLayout:
    """Validate ``body`` and place it. Raises ``RobotError`` naming the offending module."""
    max_modules = DEFAULTS.max_modules if max_modules is None else max_modules
    max_dofs = DEFAULTS.max_dofs if max_dofs is None else max_dofs
    if body.type != "core":
        raise RobotError(f"module 'core': the root of a robot must be a core, not a {body.type}")
    modules: list[PlacedModule] = []
    occupied: dict[tuple[int, int, int], str] = {}
    # (spec, path, parent index, face, cell, rotation), depth-first in face order
    stack: list[tuple[ModuleSpec, str, int | None, str | None, np.ndarray, np.ndarray]] = [
        (body, "core", None, None, np.zeros(3, dtype=np.int64), _rx(body.orientation))
    ]
    while stack:
        spec, path, parent, face, cell, rot = stack.pop()
        if len(modules) >= max_modules:
            raise RobotError(
                f"module '{path}': robot has more than {max_modules} modules (the limit)"
            )
        if spec.type == "core" and parent is not None:
            raise RobotError(f"module '{path}': a robot has exactly one core (at the root)")
        key = (int(cell[0]), int(cell[1]), int(cell[2]))
        if key in occupied:
            raise RobotError(
                f"module '{path}' overlaps module '{occupied[key]}' (same grid cell {key})"
            )
        occupied[key] = path
        index = len(modules)
        modules.append(PlacedModule(index, path, spec.type, key, rot, parent, face))
        allowed = FACES_BY_TYPE[spec.type]
        for child_face in reversed(list(spec.children)):
            if child_face not in allowed:
                raise RobotError(
                    f"module '{path}': unknown face '{child_face}' for a {spec.type} "
                    f"(allowed: {', '.join(allowed)})"
                )
            child = spec.children[child_face]
            normal = rot @ FACE_ROTATION[child_face] @ np.array([1, 0, 0], dtype=np.int64)
            child_rot = rot @ FACE_ROTATION[child_face] @ _rx(child.orientation)
            stack.append(
                (child, f"{path}/{child_face}", index, child_face, cell + normal, child_rot)
            )
    dofs = _dofs(modules)
    if not dofs:
        raise RobotError("module 'core': robot has no actuated joint (add a hinge or vertebra)")
    if len(dofs) > max_dofs:
        raise RobotError(
            f"module 'core': robot has {len(dofs)} degrees of freedom, more than {max_dofs}"
        )
    return RobotLayout(tuple(modules), tuple(dofs), _coupling_edges(modules, dofs))


def _dofs(modules: list[PlacedModule]) -> list[Dof]:
    dofs: list[Dof] = []
    for m in modules:
        for k, axis in enumerate(JOINT_AXES.get(m.type, ())):
            if m.type == "hinge":
                rng, torque = DEFAULTS.hinge_range_rad, DEFAULTS.hinge_torque_nm
            else:
                rng, torque = DEFAULTS.vertebra_range_rad, DEFAULTS.vertebra_torque_nm
            dofs.append(Dof(len(dofs), m.index, f"{m.path}#{k}", axis, -rng, rng, torque))
    assert all(len(JOINT_AXES.get(m.type, ())) == DOFS_BY_TYPE[m.type] for m in modules)
    return dofs


def _coupling_edges(modules: list[PlacedModule], dofs: list[Dof]) -> tuple[tuple[int, int], ...]:
    # rigid component of the distal side of every module: cubes share their parent's,
    # a joint starts a new one; a joint touches its parent's component and its own
    distal: list[int] = []
    incident: dict[int, list[int]] = {}
    n_comps = 1  # component 0 holds the core
    for m in modules:
        parent_comp = distal[m.parent] if m.parent is not None else 0
        if m.type in JOINT_AXES:
            comp, n_comps = n_comps, n_comps + 1
            incident.setdefault(parent_comp, []).append(m.index)
            incident.setdefault(comp, []).append(m.index)
        else:
            comp = parent_comp
        distal.append(comp)
    dofs_of: dict[int, list[int]] = {}
    for d in dofs:
        dofs_of.setdefault(d.module, []).append(d.index)
    edges: set[tuple[int, int]] = set()
    for mods in incident.values():
        for i, a in enumerate(mods):
            for b in mods[i + 1 :]:
                for da in dofs_of[a]:
                    for db in dofs_of[b]:
                        edges.add((min(da, db), max(da, db)))
    for ds in dofs_of.values():
        for i, a in enumerate(ds):
            for b in ds[i + 1 :]:
                edges.add((a, b))
    return tuple(sorted(edges))
