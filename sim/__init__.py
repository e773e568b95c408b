"""modgait simulation: robots, controllers and one-trial evaluation in pybullet.

Public API (pybullet is imported only when a locomotion trial is simulated, so
``import modgait.sim`` and ``import modgait.sim.problem`` stay light for the server):

- ``parse_problem(data) -> Problem``, ``ProblemError``, ``problem_json_schema()``
- ``evaluate(problem, params, seed) -> TrialResult``
- ``evaluate_many(problem, params, seeds) -> list[TrialResult]`` (an evaluation's fitness from
  its trials is the run's aggregate, ``modgait.protocol.aggregates``; ``modgait.offline`` scores them)
- ``render_gif(problem, params, seed, out_path, ...)``, ``render_mp4(...)`` (with ffmpeg)
- ``replay_gui(problem, params, seed)``: the trial in pybullet's GUI window (a desktop)
- ``PRESET_NAMES``, ``PRESET_HELP``, ``Builder``, ``build_layout``, ``DEFAULTS``
"""

from __future__ import annotations

import importlib
from typing import Any

from modgait.sim.defaults import DEFAULTS, PERTURBATION, PhysicalDefaults
from modgait.sim.problem import (
    BenchmarkProblem,
    LocomotionProblem,
    Problem,
    ProblemError,
    parse_problem,
    problem_json_schema,
)
from modgait.sim.robot import (
    PRESET_HELP,
    PRESET_NAMES,
    Builder,
    ModuleSpec,
    RobotError,
    build_layout,
)

# names served lazily from their modules (``modgait.sim.render`` pulls in pybullet when used)
_LAZY: dict[str, str] = {
    "TrialResult": "modgait.sim.trial",
    "evaluate": "modgait.sim.trial",
    "evaluate_many": "modgait.sim.trial",
    "render_gif": "modgait.sim.render",
    "render_mp4": "modgait.sim.render",
    "ffmpeg_path": "modgait.sim.render",
    "replay_gui": "modgait.sim.replay",
}

__all__ = [
    "DEFAULTS",
    "PERTURBATION",
    "PRESET_HELP",
    "PRESET_NAMES",
    "BenchmarkProblem",
    "Builder",
    "LocomotionProblem",
    "ModuleSpec",
    "PhysicalDefaults",
    "Problem",
    "ProblemError",
    "RobotError",
    "TrialResult",
    "build_layout",
    "evaluate",
    "evaluate_many",
    "parse_problem",
    "problem_json_schema",
    "ffmpeg_path",
    "render_gif",
    "render_mp4",
    "replay_gui",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'modgait.sim' has no attribute {name!r}")
