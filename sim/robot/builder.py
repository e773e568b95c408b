"""Programmatic robot builder in the spirit of the report's MetaStructure.

    b = Builder()                       # cursor on the core
    b.add("front", "hinge").follow("front")
    b.add("front", "block")
    body = b.build()                    # -> ModuleSpec (the JSON tree)

``add`` hangs a module on a face of the cursor module, ``follow`` moves the cursor to the
child on that face, ``up`` moves back to the parent. ``add_chain`` appends a sequence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from modgait.sim.robot.spec import FACES_BY_TYPE, ModuleSpec


@dataclass
class _Node:
    type: str
    orientation: int = 0
    children: dict[str, _Node] = field(default_factory=dict)
    parent: _Node | None = None

    def to_spec(self) -> ModuleSpec:
        return ModuleSpec(
            type=self.type,  # type: ignore[arg-type]
            orientation=self.orientation,  # type: ignore[arg-type]
            children={face: c.to_spec() for face, c in self.children.items()},
        )


class Builder:
    def __init__(self, core_orientation: int = 0) -> None:
        self._root = _Node("core", core_orientation)
        self._cursor = self._root

    def add(self, face: str, module_type: str, orientation: int = 0) -> Builder:
        """Hang a new module on ``face`` of the cursor module (the cursor stays)."""
        allowed = FACES_BY_TYPE.get(self._cursor.type, ())
        if face not in allowed:
            raise ValueError(
                f"a {self._cursor.type} has no face '{face}' (allowed: {', '.join(allowed)})"
            )
        if face in self._cursor.children:
            raise ValueError(f"face '{face}' of this {self._cursor.type} is already taken")
        self._cursor.children[face] = _Node(module_type, orientation, parent=self._cursor)
        return self

    def follow(self, face: str) -> Builder:
        """Move the cursor to the child on ``face``."""
        if face not in self._cursor.children:
            raise ValueError(f"no module on face '{face}' to follow")
        self._cursor = self._cursor.children[face]
        return self

    def up(self) -> Builder:
        if self._cursor.parent is None:
            raise ValueError("the cursor is on the core already")
        self._cursor = self._cursor.parent
        return self

    def root(self) -> Builder:
        self._cursor = self._root
        return self

    def add_chain(self, face: str, chain: list[tuple[str, int]]) -> Builder:
        """Append ``[(type, orientation), ...]`` from ``face``, each on the previous one's front.

        The cursor returns to where it was.
        """
        start = self._cursor
        for i, (module_type, orientation) in enumerate(chain):
            f = face if i == 0 else "front"
            self.add(f, module_type, orientation).follow(f)
        self._cursor = start
        return self

    def build(self) -> ModuleSpec:
        return self._root.to_spec()
