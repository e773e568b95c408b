"""The ground of a trial: the ``sim.terrain`` specs (pydantic) and the ground a trial seed
draws from them (pure numpy: no pybullet; ``sim.physics.ground`` builds it in the engine).

``sim.terrain`` is ``"flat"`` (the stored form of flat ground, kept so stored problems
stay as they were) or an object: ``{"type": "flat"}``, ``{"type": "rough", "height_m",
"cell_m", "size_m"}`` (a heightfield of random heights), ``{"type": "slope",
"angle_deg"}`` (a plane rising along +x) or ``{"type": "steps", "height_m", "depth_m",
"size_m"}`` (a staircase rising along +x). ``{"type": "flat"}`` is normalised to
``"flat"``, so both spell one problem.

The random part of a ground (rough heights, where the step edges fall) is drawn from
``ground_rng(seed)``, a stream of its own derived from the trial seed: each trial seed
sees its own ground, and the perturbations (drawn from ``default_rng(seed)``) are not
shifted by it, so flat problems simulate bit for bit as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    GetJsonSchemaHandler,
    Tag,
    model_validator,
)
from pydantic.json_schema import JsonSchemaValue

TERRAIN_TYPES: tuple[str, ...] = ("flat", "rough", "slope", "steps")
# a larger heightfield is refused: every trial builds its own, at ~1 million vertices a
# second, so 250,000 already cost about as much as a whole flat trial
MAX_FIELD_VERTICES = 250_000
MAX_STEPS = 500  # treads; pybullet groups boxes 16 to a body
# the ground stream's key: default_rng([seed, key]) is independent of default_rng(seed)
_GROUND_STREAM = 0x67726F756E64  # b"ground"; any fixed constant, but never change it


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class FlatTerrain(_Strict):
    """A horizontal plane at z = 0 (the JSON string ``"flat"`` is the same ground)."""

    type: Literal["flat"]  # required, as every terrain's: {} names no ground

    @model_validator(mode="before")
    @classmethod
    def _from_string(cls, value: Any) -> Any:
        return {"type": "flat"} if value == "flat" else value

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema: Any, handler: GetJsonSchemaHandler) -> JsonSchemaValue:
        # the string is the stored form: the schema takes both spellings
        return {"anyOf": [{"const": "flat", "type": "string"}, handler(core_schema)]}


class RoughTerrain(_Strict):
    """A heightfield of ``size_m`` x ``size_m`` centred on the spawn, vertices every
    ``cell_m``, each at a height drawn uniformly in [0, ``height_m``]; flat (z = 0) beyond."""

    type: Literal["rough"]
    height_m: float = Field(0.03, ge=0.0, le=0.2, description="largest bump height")
    # 0.2 m: two modules; 0.1 m cells are rougher but cost ~1.5x a flat trial (docs/sim.md)
    cell_m: float = Field(0.2, ge=0.02, le=2.0, description="distance between heightfield vertices")
    # 24 m: the fastest gaits so far walk ~11 m in 20 s, from the centre in any direction
    size_m: float = Field(24.0, gt=0.0, le=200.0, description="side of the square field, centred on the spawn")

    @model_validator(mode="after")
    def _field_size(self) -> RoughTerrain:
        if self.vertices_per_side**2 > MAX_FIELD_VERTICES:
            raise ValueError(
                f"field too large: size_m / cell_m gives {self.vertices_per_side}^2 vertices, "
                f"at most {MAX_FIELD_VERTICES} (a larger cell_m or a smaller size_m)"
            )
        return self

    @property
    def vertices_per_side(self) -> int:
        return int(math.ceil(self.size_m / self.cell_m - 1e-9)) + 1


class SlopeTerrain(_Strict):
    """An endless plane rising along +x at ``angle_deg`` (z = x tan angle); the robot's
    random initial heading decides whether it walks up, down or across it."""

    type: Literal["slope"]
    angle_deg: float = Field(5.0, ge=0.0, le=45.0, description="inclination, 0-45 degrees")


class StepsTerrain(_Strict):
    """A staircase rising along +x: treads ``depth_m`` deep, each ``height_m`` above the
    one before, over ``size_m`` around the spawn (the outermost treads run on beyond)."""

    type: Literal["steps"]
    height_m: float = Field(0.02, ge=0.0, le=0.2, description="riser height")
    depth_m: float = Field(0.3, ge=0.05, le=10.0, description="tread depth along x")
    size_m: float = Field(24.0, gt=0.0, le=200.0, description="length of the staircase, centred on the spawn")

    @model_validator(mode="after")
    def _field_size(self) -> StepsTerrain:
        if self.size_m / self.depth_m > MAX_STEPS:
            raise ValueError(
                f"field too large: size_m / depth_m gives {self.size_m / self.depth_m:.0f} treads, "
                f"at most {MAX_STEPS}"
            )
        return self


def _terrain_tag(value: Any) -> str | None:
    if value == "flat":
        return "flat"
    kind = value.get("type") if isinstance(value, dict) else getattr(value, "type", None)
    return kind if kind in TERRAIN_TYPES else None


TerrainSpec = Annotated[
    Annotated[FlatTerrain, Tag("flat")]
    | Annotated[RoughTerrain, Tag("rough")]
    | Annotated[SlopeTerrain, Tag("slope")]
    | Annotated[StepsTerrain, Tag("steps")],
    Discriminator(
        _terrain_tag,
        custom_error_type="terrain_type",
        custom_error_message="unknown terrain: give \"flat\" or an object whose type is flat, rough, slope or steps",
    ),
]
AnyTerrain = FlatTerrain | RoughTerrain | SlopeTerrain | StepsTerrain
FLAT = FlatTerrain(type="flat")


def dump_terrain(spec: AnyTerrain) -> str | dict[str, Any]:
    """The JSON form: flat ground is the string ``"flat"`` (its stored form since the
    start), any other ground its object with every default written out."""
    return "flat" if isinstance(spec, FlatTerrain) else spec.model_dump(mode="json")


# --- the ground one trial seed draws -------------------------------------------------


def ground_rng(seed: int) -> np.random.Generator:
    """The trial's ground stream: a pure function of the trial seed, independent of the
    perturbation stream ``default_rng(seed)``."""
    return np.random.default_rng([int(seed), _GROUND_STREAM])


@dataclass(frozen=True)
class Box:
    """An axis-aligned rectangle of the ground plane (x0 <= x1, y0 <= y1)."""

    x0: float
    x1: float
    y0: float
    y1: float


@dataclass(frozen=True)
class FlatGround:
    def max_height(self, box: Box) -> float:
        return 0.0

    def height_at(self, x: float, y: float) -> float:
        return 0.0

    def covers(self, x: float, y: float) -> bool:
        return True


@dataclass(frozen=True, eq=False)  # an array field: compared by identity, never hashed by value
class RoughGround:
    """``heights[iy, ix]`` is the vertex at x = origin + ix*cell, y = origin + iy*cell."""

    heights: np.ndarray
    cell_m: float

    @property
    def origin_m(self) -> float:
        return -0.5 * (self.heights.shape[0] - 1) * self.cell_m

    def max_height(self, box: Box) -> float:
        """Highest ground under ``box``: the highest vertex of every cell it touches (the
        surface between vertices is never higher than its cell's corners)."""
        n = self.heights.shape[0]
        o, c = self.origin_m, self.cell_m
        ix0, ix1 = (int(np.clip(math.floor((v - o) / c), 0, n - 1)) for v in (box.x0, box.x1))
        iy0, iy1 = (int(np.clip(math.floor((v - o) / c), 0, n - 1)) for v in (box.y0, box.y1))
        if box.x1 < o or box.x0 > -o or box.y1 < o or box.y0 > -o:
            return 0.0  # wholly beyond the field: the plane at z = 0
        return float(self.heights[iy0 : iy1 + 2, ix0 : ix1 + 2].max())

    def height_at(self, x: float, y: float) -> float:
        """Height of the nearest vertex (the camera follows it; not the exact surface)."""
        n = self.heights.shape[0]
        ix = int(round((x - self.origin_m) / self.cell_m))
        iy = int(round((y - self.origin_m) / self.cell_m))
        return float(self.heights[iy, ix]) if 0 <= ix < n and 0 <= iy < n else 0.0

    def covers(self, x: float, y: float) -> bool:
        """Whether (x, y) is on the field (beyond it the ground is flat)."""
        half = -self.origin_m
        return abs(x) <= half and abs(y) <= half


@dataclass(frozen=True)
class SlopeGround:
    angle_rad: float

    def max_height(self, box: Box) -> float:
        return box.x1 * math.tan(self.angle_rad)  # rises along +x

    def height_at(self, x: float, y: float) -> float:
        return x * math.tan(self.angle_rad)

    def covers(self, x: float, y: float) -> bool:
        return True  # endless


@dataclass(frozen=True)
class StepsGround:
    """Tread k covers x in [offset + k*depth, offset + (k+1)*depth) at height k*height;
    treads ``first``..``last`` are built, the outermost ones extended to infinity."""

    height_m: float
    depth_m: float
    offset_m: float
    first: int
    last: int

    def tread(self, x: float) -> int:
        k = math.floor((x - self.offset_m) / self.depth_m)
        return min(max(k, self.first), self.last)

    def max_height(self, box: Box) -> float:
        return self.tread(box.x1) * self.height_m  # the staircase rises along +x

    def height_at(self, x: float, y: float) -> float:
        return self.tread(x) * self.height_m

    def covers(self, x: float, y: float) -> bool:
        """Whether (x, y) is on the staircase (beyond it the end treads are flat)."""
        return self.offset_m + self.first * self.depth_m <= x <= self.offset_m + (self.last + 1) * self.depth_m


Ground = FlatGround | RoughGround | SlopeGround | StepsGround


def draw_ground(spec: AnyTerrain, seed: int) -> Ground:
    """The ground of the trial with this seed (same spec + seed -> same ground)."""
    if isinstance(spec, FlatTerrain):
        return FlatGround()
    if isinstance(spec, SlopeTerrain):
        return SlopeGround(math.radians(spec.angle_deg))
    rng = ground_rng(seed)
    if isinstance(spec, RoughTerrain):
        n = spec.vertices_per_side
        return RoughGround(rng.uniform(0.0, spec.height_m, (n, n)), spec.cell_m)
    half = int(math.ceil(0.5 * spec.size_m / spec.depth_m))
    # where the edges fall relative to the spawn is the seed's: a robot starts anywhere on a tread
    offset = float(rng.uniform(0.0, spec.depth_m))
    return StepsGround(spec.height_m, spec.depth_m, offset, -half, half)
