"""JSON description of a robot body: a tree of modules (no physics).

A robot is the report's MetaStructure: one ``core`` (the head, a cube) at the root,
``block`` cubes, ``hinge`` joints (1 DoF) and ``vertebra`` joints (2 DoF). A child hangs
from a named face of its parent; cubes have six faces, joints only ``front`` (the far
side of the joint). ``orientation`` rolls a module (and its subtree) about the axis
through the face it hangs from, in steps of 90 degrees; for a hinge this picks the axis
it bends around. Example, a two-segment snake::

    {"type": "core", "children": {"front": {"type": "hinge", "children": {
        "front": {"type": "block"}}}}}

Geometry and semantic checks (overlaps, faces, limits) live in ``sim.robot.layout``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

ModuleType = Literal["core", "block", "hinge", "vertebra"]
Face = Literal["front", "back", "left", "right", "top", "bottom"]
CUBE_FACES: tuple[str, ...] = ("front", "back", "left", "right", "top", "bottom")
JOINT_FACES: tuple[str, ...] = ("front",)
FACES_BY_TYPE: dict[str, tuple[str, ...]] = {
    "core": CUBE_FACES,
    "block": CUBE_FACES,
    "hinge": JOINT_FACES,
    "vertebra": JOINT_FACES,
}
DOFS_BY_TYPE: dict[str, int] = {"core": 0, "block": 0, "hinge": 1, "vertebra": 2}


class ModuleSpec(BaseModel):
    """One module and the subtree hanging from its faces."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    type: ModuleType = Field(description="core (one, at the root) | block | hinge | vertebra")
    orientation: Literal[0, 90, 180, 270] = Field(
        0,
        description="roll about the attachment axis in degrees; for a hinge it selects the bending axis",
    )
    children: dict[str, ModuleSpec] = Field(
        default_factory=dict,
        description="face name -> child module (cubes: front/back/left/right/top/bottom; joints: front)",
    )


ModuleSpec.model_rebuild()
