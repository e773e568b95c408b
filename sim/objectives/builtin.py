"""The built-in objectives, registered through modgait's own entry points
(``[project.entry-points."modgait.objectives"]``) like any plugin package's."""

from __future__ import annotations

import math
from typing import Literal

from modgait.sim.objectives import ObjectivePlugin, TrialRecord
from pydantic import BaseModel, ConfigDict, Field


class _Options(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class DistanceOptions(_Options):
    """The distance objective has no options."""


def _distance(record: TrialRecord, options: DistanceOptions) -> float:
    # exactly the fitness of the days before objectives: math.hypot(dx, dy)
    return record.distance


class DirectedOptions(_Options):
    """Displacement along a target heading (directed locomotion)."""

    heading_rad: float = Field(
        0.0, ge=-math.pi, le=math.pi, description="target heading (rad, counter-clockwise)"
    )
    frame: Literal["robot", "world"] = Field(
        "robot",
        description="robot: the heading is relative to the robot's initial heading (its "
        "'forward' is 0, whatever the perturbed spawn yaw); world: relative to the world x axis",
    )
    lateral_weight: float = Field(
        0.0, ge=0.0, le=10.0, description="subtract this x |displacement across the target heading|"
    )


def _directed(record: TrialRecord, options: DirectedOptions) -> float:
    theta = options.heading_rad + (record.initial_heading_rad if options.frame == "robot" else 0.0)
    dx, dy = record.displacement
    along = dx * math.cos(theta) + dy * math.sin(theta)
    across = -dx * math.sin(theta) + dy * math.cos(theta)
    return along - options.lateral_weight * abs(across)


class DistancePerJouleOptions(_Options):
    """Distance per joule of joint work: energy-aware locomotion."""

    energy_floor_j: float = Field(
        1.0,
        gt=0.0,
        le=1000.0,
        description="added to the energy, so a robot that barely moves its joints is not "
        "rewarded for dividing by almost nothing (J)",
    )


def _distance_per_joule(record: TrialRecord, options: DistancePerJouleOptions) -> float:
    return record.distance / (record.energy_j + options.energy_floor_j)


class EnergyOptions(_Options):
    """The energy objective has no options."""


def _energy(record: TrialRecord, options: EnergyOptions) -> float:
    # every objective is maximised: the joints' mechanical work negated, so the most
    # economical gait scores highest (a still robot scores 0, its best: pair it with distance)
    return -record.energy_j


distance = ObjectivePlugin(_distance, DistanceOptions, "Planar distance of the core from its settled position (m).", "m")
directed = ObjectivePlugin(
    _directed, DirectedOptions, "Displacement along a target heading (m), optionally minus lateral drift.", "m"
)
distance_per_joule = ObjectivePlugin(
    _distance_per_joule, DistancePerJouleOptions, "Distance per joule of joint work (m/J).", "m/J"
)
energy = ObjectivePlugin(
    _energy, EnergyOptions, "Mechanical work of the joints, negated (-J): maximising it minimises energy.", "J"
)
