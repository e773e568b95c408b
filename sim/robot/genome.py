"""Bodies as genomes: variation operators over the module trees of ``sim.robot.spec``.

The genotype is the body tree itself (a ``ModuleSpec``, JSON as in docs/sim.md), not an
indirect encoding: what is evolved is exactly what a problem's ``{"body": ...}`` builds.
Every operator takes a body, a ``numpy.random.Generator`` and the ``BodyLimits`` and
returns a new body that ``build_layout`` accepts within those limits (no overlapping
modules, at least one joint, at most ``max_modules`` / ``max_dofs``), or raises
``GenomeError`` naming the operator and why no valid child exists. Same body, same
generator state, same child: candidate edits are listed in tree order and drawn with the
generator, never from set or hash order.

Operators:

* ``add_module``: hang one block, hinge or vertebra on a free face (one whose grid cell
  is empty);
* ``remove_module``: cut a module and its subtree (never the last joint);
* ``swap_module``: change a module's type in place (a cube with children on faces other
  than ``front`` cannot become a joint, which has only that face);
* ``change_orientation``: roll a module, and so its subtree, by another multiple of 90
  degrees (for a hinge this changes its bending axis);
* ``grow_limb``: hang a chain of 1-3 (joint + block) segments on a free face;
* ``crossover``: homologous subtree exchange: the child is the first parent with the
  subtree on one face of one module replaced by the second parent's subtree at the same
  place (the same path of faces from the core), so a body crossed with itself is itself.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from modgait.sim.defaults import DEFAULTS
from modgait.sim.robot.layout import FACE_ROTATION, RobotError, RobotLayout, build_layout
from modgait.sim.robot.spec import DOFS_BY_TYPE, FACES_BY_TYPE, JOINT_FACES, ModuleSpec

Path = tuple[str, ...]  # faces followed from the core; () is the core
Slot = tuple[Path, str]  # (path of a module, one of its faces)

NON_CORE_TYPES: tuple[str, ...] = ("block", "hinge", "vertebra")
JOINT_TYPES: tuple[str, ...] = ("hinge", "vertebra")
ORIENTATIONS: tuple[int, ...] = (0, 90, 180, 270)
MAX_LIMB_SEGMENTS = 3
_UNIT_X = np.array([1, 0, 0], dtype=np.int64)


class GenomeError(RobotError):
    """No valid child: ``operator`` names the operator, ``reason`` says why."""

    def __init__(self, operator: str, reason: str) -> None:
        super().__init__(f"{operator}: {reason}")
        self.operator = operator
        self.reason = reason


@dataclass(frozen=True)
class BodyLimits:
    """The limits every child must respect (the problem's defaults unless told)."""

    max_modules: int = DEFAULTS.max_modules
    max_dofs: int = DEFAULTS.max_dofs

    def __post_init__(self) -> None:
        # a body past the problem's own limits would build here and be refused as a problem
        if not 2 <= self.max_modules <= DEFAULTS.max_modules:
            raise ValueError(
                f"max_modules must be in 2..{DEFAULTS.max_modules} (a core and a joint, "
                f"up to a problem's limit), got {self.max_modules}"
            )
        if not 1 <= self.max_dofs <= DEFAULTS.max_dofs:
            raise ValueError(
                f"max_dofs must be in 1..{DEFAULTS.max_dofs} (a problem's limit), "
                f"got {self.max_dofs}"
            )


def check_body(body: ModuleSpec, limits: BodyLimits = BodyLimits()) -> RobotLayout:
    """The body's layout; ``RobotError`` (naming the module) if it is not a valid robot."""
    return build_layout(body, max_modules=limits.max_modules, max_dofs=limits.max_dofs)


def is_valid(body: ModuleSpec, limits: BodyLimits = BodyLimits()) -> bool:
    try:
        check_body(body, limits)
    except RobotError:
        return False
    return True


# -- tree access (bodies are frozen: every edit rebuilds the path from the core) ----------


def module_at(body: ModuleSpec, path: Path) -> ModuleSpec | None:
    """The module at ``path``, or None if there is none."""
    node: ModuleSpec | None = body
    for face in path:
        if node is None:
            return None
        node = node.children.get(face)
    return node


def replace_at(body: ModuleSpec, path: Path, new: ModuleSpec | None) -> ModuleSpec:
    """``body`` with the subtree at ``path`` replaced by ``new`` (None cuts it off).

    The parent of ``path`` must exist; a replaced face keeps its place among its
    siblings (the DoF order follows it), a new face goes last.
    """
    if not path:
        if new is None:
            raise ValueError("the core cannot be removed")
        return new
    face, rest = path[0], path[1:]
    child = body.children.get(face)
    if rest:
        if child is None:
            raise ValueError(f"no module on face '{face}' to descend into")
        new_child: ModuleSpec | None = replace_at(child, rest, new)
    else:
        new_child = new
    children = dict(body.children)
    if new_child is None:
        children.pop(face, None)
    else:
        children[face] = new_child
    return body.model_copy(update={"children": children})


def module_paths(body: ModuleSpec) -> list[Path]:
    """Every module's path, depth first in the children's order (the core first)."""
    paths: list[Path] = []

    def walk(node: ModuleSpec, path: Path) -> None:
        paths.append(path)
        for face, child in node.children.items():
            walk(child, (*path, face))

    walk(body, ())
    return paths


def _path_of(placed_path: str) -> Path:
    return tuple(placed_path.split("/")[1:])  # "core/left/front" -> ("left", "front")


def free_slots(layout: RobotLayout) -> list[Slot]:
    """Faces without a child whose neighbouring grid cell is empty, in layout order."""
    occupied = {m.cell for m in layout.modules}
    taken = {(m.parent, m.face) for m in layout.modules if m.parent is not None}
    slots: list[Slot] = []
    for m in layout.modules:
        for face in FACES_BY_TYPE[m.type]:
            if (m.index, face) in taken:
                continue
            normal = m.rotation @ FACE_ROTATION[face] @ _UNIT_X
            cell = tuple(int(c) for c in np.asarray(m.cell) + normal)
            if cell not in occupied:
                slots.append((_path_of(m.path), face))
    return slots


def _first_valid(
    operator: str,
    candidates: Sequence[Callable[[], ModuleSpec]],
    rng: np.random.Generator,
    limits: BodyLimits,
    none_reason: str,
) -> ModuleSpec:
    """The first candidate, in an order drawn from ``rng``, that builds within the limits."""
    if not candidates:
        raise GenomeError(operator, none_reason)
    last: RobotError | None = None
    for i in rng.permutation(len(candidates)):
        child = candidates[int(i)]()
        try:
            check_body(child, limits)
        except RobotError as exc:
            last = exc
            continue
        return child
    raise GenomeError(
        operator, f"none of {len(candidates)} candidate edits is a valid robot (last: {last})"
    )


def _dofs_of(body: ModuleSpec) -> int:
    return DOFS_BY_TYPE[body.type] + sum(_dofs_of(c) for c in body.children.values())


# -- mutations ----------------------------------------------------------------------------


def add_module(
    body: ModuleSpec, rng: np.random.Generator, limits: BodyLimits = BodyLimits()
) -> ModuleSpec:
    """Hang one new module (type and orientation drawn) on a free face."""
    layout = check_body(body, limits)
    if len(layout.modules) >= limits.max_modules:
        raise GenomeError(
            "add_module", f"the body has {limits.max_modules} modules already (max_modules)"
        )
    spare_dofs = limits.max_dofs - layout.n_dofs
    types = [t for t in NON_CORE_TYPES if DOFS_BY_TYPE[t] <= spare_dofs]
    slots = free_slots(layout)
    if not slots:
        raise GenomeError("add_module", "no free face: every face is taken or faces a module")
    path, face = slots[int(rng.integers(len(slots)))]
    new = ModuleSpec(
        type=types[int(rng.integers(len(types)))], orientation=int(rng.choice(ORIENTATIONS))
    )
    child = replace_at(body, (*path, face), new)
    check_body(child, limits)  # valid by construction: a free cell, within both limits
    return child


def remove_module(
    body: ModuleSpec, rng: np.random.Generator, limits: BodyLimits = BodyLimits()
) -> ModuleSpec:
    """Cut one module and its subtree, keeping at least one joint."""
    check_body(body, limits)
    total = _dofs_of(body)
    paths = [p for p in module_paths(body)[1:] if _dofs_of(module_at(body, p)) < total]  # type: ignore[arg-type]
    if not paths:
        raise GenomeError(
            "remove_module",
            "every module holds the last joint (removing it leaves no actuated joint)",
        )
    path = paths[int(rng.integers(len(paths)))]
    child = replace_at(body, path, None)
    check_body(child, limits)  # a subtree cut: no new overlap, fewer modules, one joint left
    return child


def swap_module(
    body: ModuleSpec, rng: np.random.Generator, limits: BodyLimits = BodyLimits()
) -> ModuleSpec:
    """Change one module's type (block / hinge / vertebra) in place."""
    check_body(body, limits)
    candidates: list[Callable[[], ModuleSpec]] = []
    for path in module_paths(body)[1:]:
        node = module_at(body, path)
        assert node is not None
        for new_type in NON_CORE_TYPES:
            if new_type == node.type:
                continue
            if new_type in JOINT_TYPES and not set(node.children) <= set(JOINT_FACES):
                continue  # a joint has only its front face
            candidates.append(
                lambda p=path, n=node, t=new_type: replace_at(
                    body, p, n.model_copy(update={"type": t})
                )
            )
    return _first_valid(
        "swap_module", candidates, rng, limits, "the body has no module besides its core"
    )


def change_orientation(
    body: ModuleSpec, rng: np.random.Generator, limits: BodyLimits = BodyLimits()
) -> ModuleSpec:
    """Roll one module (and its subtree) to another multiple of 90 degrees."""
    check_body(body, limits)
    candidates: list[Callable[[], ModuleSpec]] = []
    for path in module_paths(body):
        node = module_at(body, path)
        assert node is not None
        for orientation in ORIENTATIONS:
            if orientation != node.orientation:
                candidates.append(
                    lambda p=path, n=node, o=orientation: replace_at(
                        body, p, n.model_copy(update={"orientation": o})
                    )
                )
    return _first_valid("change_orientation", candidates, rng, limits, "no module to roll")


def _limb(rng: np.random.Generator, segments: int) -> ModuleSpec:
    """A chain of ``segments`` (joint + block), joint types and orientations drawn."""
    drawn = [
        (JOINT_TYPES[int(rng.integers(len(JOINT_TYPES)))], int(rng.choice(ORIENTATIONS)))
        for _ in range(segments)
    ]
    limb: ModuleSpec | None = None
    for joint, orientation in reversed(drawn):
        block = ModuleSpec(type="block", children={"front": limb} if limb is not None else {})
        limb = ModuleSpec(type=joint, orientation=orientation, children={"front": block})
    assert limb is not None
    return limb


def _cut_limb(limb: ModuleSpec, segments: int) -> ModuleSpec:
    """The first ``segments`` (joint + block) of a limb."""
    block = limb.children["front"]
    if segments == 1:
        return limb.model_copy(
            update={"children": {"front": block.model_copy(update={"children": {}})}}
        )
    rest = _cut_limb(block.children["front"], segments - 1)
    return limb.model_copy(
        update={"children": {"front": block.model_copy(update={"children": {"front": rest}})}}
    )


def grow_limb(
    body: ModuleSpec, rng: np.random.Generator, limits: BodyLimits = BodyLimits()
) -> ModuleSpec:
    """Hang a new limb of 1-3 (joint + block) segments on a free face.

    The limb is drawn once; on a face where it would overlap the body or pass a limit it
    is shortened, one segment at a time, before the next face is tried.
    """
    layout = check_body(body, limits)
    if len(layout.modules) + 2 > limits.max_modules or layout.n_dofs + 1 > limits.max_dofs:
        raise GenomeError(
            "grow_limb", "no room for a joint and a block within max_modules / max_dofs"
        )
    slots = free_slots(layout)
    if not slots:
        raise GenomeError("grow_limb", "no free face: every face is taken or faces a module")
    limb = _limb(rng, int(rng.integers(1, MAX_LIMB_SEGMENTS + 1)))
    segments = 1
    node = limb
    while "front" in node.children["front"].children:
        segments, node = segments + 1, node.children["front"].children["front"]
    for i in rng.permutation(len(slots)):
        path, face = slots[int(i)]
        for length in range(segments, 0, -1):
            child = replace_at(body, (*path, face), _cut_limb(limb, length))
            if is_valid(child, limits):
                return child
    raise GenomeError(
        "grow_limb", f"no free face of {len(slots)} takes even one segment within the limits"
    )


MUTATIONS: dict[str, Callable[[ModuleSpec, np.random.Generator, BodyLimits], ModuleSpec]] = {
    "add_module": add_module,
    "remove_module": remove_module,
    "swap_module": swap_module,
    "change_orientation": change_orientation,
    "grow_limb": grow_limb,
}


def mutate(
    body: ModuleSpec, rng: np.random.Generator, limits: BodyLimits = BodyLimits()
) -> ModuleSpec:
    """One mutation, the operator drawn uniformly; an operator without a valid child gives
    way to the others, in a drawn order. ``GenomeError`` only if none has a child."""
    reasons: list[str] = []
    names = list(MUTATIONS)
    for i in rng.permutation(len(names)):
        try:
            return MUTATIONS[names[int(i)]](body, rng, limits)
        except GenomeError as exc:
            reasons.append(str(exc))
    raise GenomeError("mutate", "no operator has a valid child (" + "; ".join(reasons) + ")")


# -- crossover ----------------------------------------------------------------------------


def _homologous_slots(a: ModuleSpec, b: ModuleSpec) -> list[Slot]:
    """(module path, face) present in both parents where their subtrees differ, a's tree
    order first, then b's."""
    slots: list[Slot] = []
    seen: set[Slot] = set()
    for parent in (a, b):
        for path in module_paths(parent):
            node_a, node_b = module_at(a, path), module_at(b, path)
            if node_a is None or node_b is None:
                continue
            for face in FACES_BY_TYPE[node_a.type]:
                slot = (path, face)
                if slot in seen or face not in FACES_BY_TYPE[node_b.type]:
                    continue
                sub_a, sub_b = node_a.children.get(face), node_b.children.get(face)
                if sub_a != sub_b:
                    seen.add(slot)
                    slots.append(slot)
    return slots


def crossover(
    a: ModuleSpec, b: ModuleSpec, rng: np.random.Generator, limits: BodyLimits = BodyLimits()
) -> ModuleSpec:
    """``a`` with the subtree on one face replaced by ``b``'s at the same path (homologous
    subtree exchange; the face may gain or lose its subtree). Parents that do not differ
    anywhere give ``a`` back; parents that differ but admit no valid exchange raise."""
    check_body(a, limits)
    check_body(b, limits)
    slots = _homologous_slots(a, b)
    if not slots:
        return a
    candidates = [
        (lambda p=path, f=face: replace_at(a, (*p, f), module_at(b, (*p, f))))
        for path, face in slots
    ]
    return _first_valid("crossover", candidates, rng, limits, "the parents do not differ")


# -- random bodies ------------------------------------------------------------------------


def random_body(
    rng: np.random.Generator, limits: BodyLimits = BodyLimits(), modules: int | None = None
) -> ModuleSpec:
    """A random valid body of about ``modules`` modules (drawn in 3..12 if not given): a
    core with one joint on a drawn face, grown by ``add_module`` and ``grow_limb`` until
    the size is reached or neither finds room."""
    target = int(rng.integers(3, 13)) if modules is None else modules
    target = max(2, min(target, limits.max_modules))
    joint = JOINT_TYPES[int(rng.integers(len(JOINT_TYPES)))] if limits.max_dofs >= 2 else "hinge"
    first = ModuleSpec(type=joint, orientation=int(rng.choice(ORIENTATIONS)))
    face = FACES_BY_TYPE["core"][int(rng.integers(len(FACES_BY_TYPE["core"])))]
    body = ModuleSpec(type="core", children={face: first})
    growers = (add_module, grow_limb)
    while len(module_paths(body)) < target:
        grown: ModuleSpec | None = None
        for i in rng.permutation(len(growers)):
            try:
                candidate = growers[int(i)](body, rng, limits)
            except GenomeError:
                continue
            if len(module_paths(candidate)) <= target:  # a limb may overshoot: try the other
                grown = candidate
                break
        if grown is None:
            break
        body = grown
    check_body(body, limits)
    return body
