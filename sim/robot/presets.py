"""Preset robots and the ``robot`` part of a problem (a preset or a body tree).

=========  =====================================================================  ==========
preset     body                                                                   DoF
=========  =====================================================================  ==========
snake      core + ``segments`` x (joint + block) in a line; hinges alternate      segments
           sideways/up-down bending; ``joint="vertebra"`` uses 2-DoF vertebrae    (x2 vertebra)
quadruped  the report's four-legged creature: flat body (block-core-block across)  4
           with four legs (hinge + block) pointing forward and back, bending up/down
cross      core on top of a block; four legs (hinge + block) in a cross around    4
           the block, bending up/down
hexapod    core between a front and a back block; six sideways legs               6
           (hinge + block) bending up/down
gecko      Revolve2's gecko: two up/down front legs, a spine of two sideways      6
           hinges, two up/down back legs
spider     Revolve2's spider: four legs of a sideways hip and an up/down knee     8
=========  =====================================================================  ==========

Revolve2's bodies (``revolve2.standards.modular_robots_v1``: ``gecko_v1``, ``spider_v1``)
are written module for module. Its active hinge turns about its frame's y axis (x pointing
away from the parent, z up), so at rotation 0 it bends up/down and at pi/2 sideways; a
modgait hinge bends sideways at orientation 0 and up/down at 90 (``JOINT_AXES``), so a
Revolve2 rotation r is orientation r + 90 here. Revolve2's bricks rotated by -pi/2 only undo
their parent hinge's roll, which a modgait orientation (rolling the module alone with its
subtree) needs no module for.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from modgait.sim.robot.builder import Builder
from modgait.sim.robot.layout import FACE_ROTATION, JOINT_AXES, _rx
from modgait.sim.robot.spec import ModuleSpec
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag


def _pitch_orientation(parent_rotation: np.ndarray, face: str) -> int:
    """Orientation making a hinge on ``face`` bend up/down (horizontal axis)."""
    for orientation in (0, 90):
        rot = parent_rotation @ FACE_ROTATION[face] @ _rx(orientation)
        if (rot @ np.array(JOINT_AXES["hinge"][0]))[2] == 0:
            return orientation
    raise ValueError(f"no horizontal hinge axis on face {face}")  # unreachable for grid frames


def _leg(b: Builder, parent_rotation: np.ndarray, face: str) -> None:
    b.add_chain(face, [("hinge", _pitch_orientation(parent_rotation, face)), ("block", 0)])


def snake_body(segments: int, joint: str = "hinge") -> ModuleSpec:
    chain: list[tuple[str, int]] = []
    for i in range(segments):
        chain += [(joint, 0 if joint == "vertebra" or i % 2 == 0 else 90), ("block", 0)]
    return Builder().add_chain("front", chain).build()


def quadruped_body() -> ModuleSpec:
    b = Builder()
    for side, (front_face, back_face) in (
        ("left", ("right", "left")),
        ("right", ("left", "right")),
    ):
        b.add(side, "block").follow(side)
        rot = FACE_ROTATION[side]
        _leg(b, rot, front_face)
        _leg(b, rot, back_face)
        b.up()
    return b.build()


def cross_body() -> ModuleSpec:
    b = Builder().add("bottom", "block").follow("bottom")
    rot = FACE_ROTATION["bottom"]
    for face in ("top", "bottom", "left", "right"):
        _leg(b, rot, face)
    return b.build()


def hexapod_body() -> ModuleSpec:
    b = Builder()
    ident = FACE_ROTATION["front"]
    for face in ("left", "right"):
        _leg(b, ident, face)
    for end in ("front", "back"):
        b.add(end, "block").follow(end)
        rot = FACE_ROTATION[end]
        for face in ("left", "right"):
            _leg(b, rot, face)
        b.up()
    return b.build()


def _limb(*chain: tuple[str, int]) -> dict[str, Any]:
    """A chain of (hinge at orientation, block) pairs hanging from a face, as JSON."""
    (kind, orientation), rest = chain[0], chain[1:]
    block: dict[str, Any] = {"type": "block"}
    if rest:
        block["children"] = {"front": _limb(*rest)}
    return {"type": kind, "orientation": orientation, "children": {"front": block}}


def gecko_body() -> ModuleSpec:
    """Revolve2's ``gecko_v1``: 13 modules, 6 hinges."""
    back_legs = {"type": "block", "children": {"left": _limb(("hinge", 90)), "right": _limb(("hinge", 90))}}
    spine = {"type": "hinge", "orientation": 0, "children": {"front": {"type": "block", "children": {
        "front": {"type": "hinge", "orientation": 0, "children": {"front": back_legs}}}}}}
    return ModuleSpec.model_validate({"type": "core", "children": {
        "left": _limb(("hinge", 90)), "right": _limb(("hinge", 90)), "back": spine}})


def spider_body() -> ModuleSpec:
    """Revolve2's ``spider_v1``: 17 modules, 8 hinges (hip sideways, knee up/down)."""
    leg = _limb(("hinge", 0), ("hinge", 90))
    return ModuleSpec.model_validate({"type": "core", "children": {face: leg for face in ("left", "right", "front", "back")}})


class _RobotBase(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    def body(self) -> ModuleSpec:  # pragma: no cover - overridden
        raise NotImplementedError


class SnakeRobot(_RobotBase):
    preset: Literal["snake"]
    segments: int = Field(4, ge=1, le=12, description="number of joint + block segments")
    joint: Literal["hinge", "vertebra"] = Field("hinge", description="joint module of each segment")

    def body(self) -> ModuleSpec:
        return snake_body(self.segments, self.joint)


class QuadrupedRobot(_RobotBase):
    preset: Literal["quadruped"]

    def body(self) -> ModuleSpec:
        return quadruped_body()


class CrossRobot(_RobotBase):
    preset: Literal["cross"]

    def body(self) -> ModuleSpec:
        return cross_body()


class HexapodRobot(_RobotBase):
    preset: Literal["hexapod"]

    def body(self) -> ModuleSpec:
        return hexapod_body()


class GeckoRobot(_RobotBase):
    preset: Literal["gecko"]

    def body(self) -> ModuleSpec:
        return gecko_body()


class SpiderRobot(_RobotBase):
    preset: Literal["spider"]

    def body(self) -> ModuleSpec:
        return spider_body()


class TreeRobot(_RobotBase):
    """Any robot, given as its module tree (see ``sim.robot.spec``)."""

    body_: ModuleSpec = Field(alias="body")
    model_config = ConfigDict(
        extra="forbid", frozen=True, populate_by_name=True, serialize_by_alias=True
    )

    def body(self) -> ModuleSpec:
        return self.body_


def _robot_tag(value: Any) -> str:
    if isinstance(value, dict):
        return str(value.get("preset", "tree")) if "preset" in value else "tree"
    return getattr(value, "preset", "tree")


RobotSpec = Annotated[
    Annotated[SnakeRobot, Tag("snake")]
    | Annotated[QuadrupedRobot, Tag("quadruped")]
    | Annotated[CrossRobot, Tag("cross")]
    | Annotated[HexapodRobot, Tag("hexapod")]
    | Annotated[GeckoRobot, Tag("gecko")]
    | Annotated[SpiderRobot, Tag("spider")]
    | Annotated[TreeRobot, Tag("tree")],
    Discriminator(_robot_tag),
]

PRESET_NAMES: tuple[str, ...] = ("snake", "quadruped", "cross", "hexapod", "gecko", "spider")
PRESET_MODELS: dict[str, type[_RobotBase]] = {
    "snake": SnakeRobot,
    "quadruped": QuadrupedRobot,
    "cross": CrossRobot,
    "hexapod": HexapodRobot,
    "gecko": GeckoRobot,
    "spider": SpiderRobot,
}
PRESET_HELP: dict[str, str] = {
    "snake": "core + N x (joint + block) in a line (default N=4, hinges alternate sideways/up-down)",
    "quadruped": "flat body (block-core-block) with four hinge+block legs bending up/down",
    "cross": "core on top of a block with four hinge+block legs in a cross",
    "hexapod": "core between two blocks with six sideways hinge+block legs",
    "gecko": "Revolve2's gecko: up/down front legs, a spine of two sideways hinges, up/down back legs",
    "spider": "Revolve2's spider: four legs of a sideways hip and an up/down knee",
}
