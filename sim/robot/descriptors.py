"""Morphological descriptors of a body: Miras et al. (2018)'s measures, each in [0, 1].

Miras, Haasdijk, Glette, Eiben, "Search Space Analysis of Evolvable Robot Morphologies"
(EvoApplications 2018), as Revolve2 computes them (``revolve2.standards.
morphological_measures``), written for modgait's modules: cubes (core, block) with six
faces, of which a block uses five (the sixth is where it hangs), and joints (hinge,
vertebra) with one child face. ``m`` is the number of modules, the core included.

* ``branching``: cubes with every usable face taken (core: 6 children, block: 5), over
  the most a body of ``m`` modules can have, ``(m - 2) // 5`` (Revolve2's
  ``(m - 2) // 3`` for its 2-D bricks), at most 1 + the number of blocks.
* ``limbs``: modules other than the core without children (limb ends), over the most
  ``m`` modules can have, ``m - 1 - max(0, (m - 3) // 5)`` (Revolve2: ``// 3``).
* ``length_of_limbs``: blocks and joints with exactly one child (inner limb modules),
  over ``blocks + joints - 1`` (all in one chain).
* ``coverage``: ``m`` over the cells of the body's bounding box.
* ``joints``: joint modules with a child (joints that move something), over ``m - 2``,
  the most a body can have (a chain of joints ending in one more module). Miras et al.
  divide by ``(m - 1) // 2`` (each joint between two cubes), which modgait's chained
  joints would exceed; Revolve2's standards have no joints measure.
* ``symmetry``: for each plane through the core's centre normal to a robot axis, the
  share of the modules off the plane whose mirror cell holds a module of the same type;
  the best of the three planes (a plane with no module off it scores 0, as in Revolve2).
  Revolve2's loops visit only part of its padded grid; this counts every module.

For a MAP-Elites grid pick ``limbs`` x ``length_of_limbs`` (``GRID_DESCRIPTORS``): they
split the two ways a body spends its modules (many short legs against few long ones: a hexapod against a snake), every
``add_module``, ``grow_limb`` or ``remove_module`` moves them by about one module's
share, and they do not depend on size, so a small and a large body of one shape share a
cell. ``symmetry`` is the third axis if three are wanted (gaits need it; random bodies
mostly lack it); ``coverage`` falls with size and ``joints`` mostly with the joint
budget, so those two measure the limits more than the shape.
"""

from __future__ import annotations

from collections.abc import Callable

from modgait.sim.robot.layout import RobotLayout, build_layout
from modgait.sim.robot.spec import DOFS_BY_TYPE, ModuleSpec

CUBE_TYPES = ("core", "block")
USABLE_FACES = {"core": 6, "block": 5}
GRID_DESCRIPTORS: tuple[str, str] = ("limbs", "length_of_limbs")
_NO_LIMIT = 10**9  # descriptors measure any tree, whatever a problem's limits


def _layout(body: ModuleSpec | RobotLayout) -> RobotLayout:
    if isinstance(body, RobotLayout):
        return body
    return build_layout(body, max_modules=_NO_LIMIT, max_dofs=_NO_LIMIT)


def _child_counts(layout: RobotLayout) -> list[int]:
    counts = [0] * len(layout.modules)
    for m in layout.modules:
        if m.parent is not None:
            counts[m.parent] += 1
    return counts


def _ratio(count: int, maximum: int) -> float:
    return count / maximum if maximum > 0 else 0.0


def branching(body: ModuleSpec | RobotLayout) -> float:
    layout = _layout(body)
    m = len(layout.modules)
    counts = _child_counts(layout)
    blocks = sum(1 for mod in layout.modules if mod.type == "block")
    filled = sum(
        1
        for mod in layout.modules
        if mod.type in CUBE_TYPES and counts[mod.index] == USABLE_FACES[mod.type]
    )
    return _ratio(filled, min(max(0, (m - 2) // 5), 1 + blocks))


def limbs(body: ModuleSpec | RobotLayout) -> float:
    layout = _layout(body)
    m = len(layout.modules)
    counts = _child_counts(layout)
    ends = sum(1 for mod in layout.modules if mod.parent is not None and counts[mod.index] == 0)
    return _ratio(ends, m - 1 - max(0, (m - 3) // 5))


def length_of_limbs(body: ModuleSpec | RobotLayout) -> float:
    layout = _layout(body)
    counts = _child_counts(layout)
    inner = sum(1 for mod in layout.modules if mod.parent is not None and counts[mod.index] == 1)
    return _ratio(inner, max(0, len(layout.modules) - 2))


def coverage(body: ModuleSpec | RobotLayout) -> float:
    layout = _layout(body)
    cells = [mod.cell for mod in layout.modules]
    volume = 1
    for axis in range(3):
        values = [c[axis] for c in cells]
        volume *= max(values) - min(values) + 1
    return len(cells) / volume


def joints(body: ModuleSpec | RobotLayout) -> float:
    layout = _layout(body)
    counts = _child_counts(layout)
    moving = sum(
        1 for mod in layout.modules if DOFS_BY_TYPE[mod.type] > 0 and counts[mod.index] > 0
    )
    return _ratio(moving, len(layout.modules) - 2)


def symmetry(body: ModuleSpec | RobotLayout) -> float:
    layout = _layout(body)
    type_at = {mod.cell: mod.type for mod in layout.modules}
    core = layout.modules[0].cell
    best = 0.0
    for axis in range(3):
        off_plane = matched = 0
        for cell, kind in type_at.items():
            if cell[axis] == core[axis]:
                continue
            off_plane += 1
            mirror = list(cell)
            mirror[axis] = 2 * core[axis] - cell[axis]
            matched += type_at.get((mirror[0], mirror[1], mirror[2])) == kind
        best = max(best, _ratio(matched, off_plane))
    return best


DESCRIPTORS: dict[str, Callable[[ModuleSpec | RobotLayout], float]] = {
    "branching": branching,
    "limbs": limbs,
    "length_of_limbs": length_of_limbs,
    "coverage": coverage,
    "joints": joints,
    "symmetry": symmetry,
}


def describe(body: ModuleSpec | RobotLayout) -> dict[str, float]:
    """Every descriptor of ``body``, by name (the body is placed once)."""
    layout = _layout(body)
    return {name: fn(layout) for name, fn in DESCRIPTORS.items()}
