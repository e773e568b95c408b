"""Objectives: a trial's fitness from what the trial recorded.

A problem names its objective, ``"objective": {"name": "distance", "options": {}}``
(the default: the planar distance of the core, as before objectives existed). Objectives
are plugins of the entry-point group ``modgait.objectives`` (``sim.plugins``); the
built-ins (``sim.objectives.builtin``): ``distance``, ``directed`` (displacement along a
target heading), ``distance-per-joule`` and ``energy`` (the joints' work negated, -J: every
objective is maximised). A problem's ``"objectives"`` names 2-3 of them for a
multi-objective run (``sim.problem.LocomotionProblem.objective_specs``).

An objective plugin object has ``fitness(record, options) -> float`` (maximised; it must be
deterministic in the record and options) and optionally ``options_model``, a pydantic
model of its options, and ``unit``, the unit of its fitness. ``record`` is a ``TrialRecord``. A trial the physics flagged as
unphysical gets ``DEFAULTS.penalty_fitness`` whatever the objective says, and so does a
non-finite objective value (``metrics["objective_invalid"]`` says so).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from modgait.sim.plugins import PluginError, objectives
from pydantic import BaseModel

DEFAULT_OBJECTIVE = "distance"


@dataclass(frozen=True)
class TrialRecord:
    """What one locomotion trial recorded (SI units, world frame; the start is where the
    core came to rest after settling).

    ``path`` holds ``[t, x, y]`` samples of the core relative to the start (at most
    ``DEFAULTS.path_points``); ``heading_rad`` is the core's final yaw and
    ``initial_heading_rad`` the yaw it was spawned with; ``energy_j`` the mechanical work
    of the joints (sum over ticks of |torque x joint speed| x period); ``mass_kg`` the
    robot's (perturbed) total mass; ``outcome`` the physics' raw ``EpisodeOutcome``.
    """

    displacement: tuple[float, float]
    distance: float
    path: tuple[tuple[float, ...], ...]
    heading_rad: float
    initial_heading_rad: float
    energy_j: float
    max_joint_speed_rad_s: float
    flipped: bool
    final_height_m: float
    settled: bool
    sim_time_s: float
    duration_s: float
    mass_kg: float
    gravity_m_s2: float
    n_dofs: int
    outcome: Any = None


@dataclass(frozen=True)
class ObjectivePlugin:
    """A ready-made objective plugin object (any object with these attributes will do)."""

    fitness: Callable[[TrialRecord, Any], float]
    options_model: type[BaseModel] | None = None
    summary: str = ""
    unit: str | None = None  # of the fitness ("m", "m/J"), shown on the dashboard's axes


def objective_unit(name: str) -> str | None:
    """The unit of an objective's fitness (its plugin's optional ``unit``); None when it
    gives none (or not a short string) or the plugin is not installed here."""
    try:
        unit = getattr(objectives.load(name), "unit", None)
    except PluginError:
        return None
    return unit if isinstance(unit, str) and 0 < len(unit) <= 20 else None


def objective_names() -> list[str]:
    return objectives.names()


def fitness_of(name: str, options: Any, record: TrialRecord) -> float:
    """The objective's value of a record (NaN when it gives no finite number)."""
    value = objectives.load(name).fitness(record, options)
    try:
        value = float(value)
    except (TypeError, ValueError):
        return math.nan
    return value


__all__ = [
    "DEFAULT_OBJECTIVE",
    "ObjectivePlugin",
    "TrialRecord",
    "fitness_of",
    "objective_names",
]
