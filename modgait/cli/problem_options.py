"""Click options that describe a problem, shared by simulate / render / optimise / coevolve.

Usage (the signature is stable)::

    from modgait.cli.problem_options import problem_options, problem_from_options, split_problem_options

    @click.command()
    @problem_options
    @click.option("--seed", type=int, default=1)
    def simulate(seed: int, **kw):
        problem = problem_from_options(**kw)   # normalised problem JSON (dict), validated
        ...

``problem_options`` adds these options (keyword names in brackets):

--problem [problem]            a whole problem as JSON text or @file.json; overrides the rest
--robot [robot]                preset name (snake|quadruped|...|spider: `modgait robots`) or @file.json holding a
                               robot ({"body": {...}} or {"preset": ...}); default quadruped
--segments [segments]          snake: number of segments
--joint [joint]                snake: hinge | vertebra
--controller [controller]      an installed controller plugin: cpg | fourier | lsm | ... (default cpg)
--controller-option [controller_options]  KEY=VALUE controller options (repeatable)
--objective [objective]        an installed objective plugin: distance | directed | distance-per-joule | ...
--objective-option [objective_options]    KEY=VALUE objective options (repeatable)
--objectives [objectives]      2-3 comma-separated objectives (a multi-objective run), e.g. distance,energy
--CONTROLLER-FIELD             one flag per field of every installed controller's spec, e.g.
                               --cpg-offset-span, --fourier-harmonics (modgait.cli.controller_options)
--duration [duration]          run time in seconds (default 20)
--timestep [timestep]          physics timestep in seconds (default 1/240)
--control-hz [control_hz]      control rate (default 100; the report also used 30)
--settle [settle]              longest settle phase in seconds
--servo [servo]                envelope | position | pid (a new problem's default: envelope)
--friction [friction]          ground friction coefficient
--terrain [terrain]            flat | rough | slope | steps (default flat)
--terrain-option [terrain_options]  KEY=VALUE terrain options (repeatable), e.g. height_m=0.03
--no-perturbation [no_perturbation]  switch the per-trial perturbations off
--function [function]          sphere | rosenbrock | rastrigin: a benchmark problem instead
--dimension [dimension]        benchmark dimension (default 10)

Unset options (None) keep the defaults of ``sim.problem``. ``problem_from_options(**kw)``
ignores keyword arguments that are not problem options, so a command can pass its whole
``**kwargs``; ``split_problem_options(kw)`` separates the two sets. Invalid combinations
raise ``click.BadParameter`` / ``click.UsageError`` with the validator's message.
"""

from __future__ import annotations

import json
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click
from pydantic import BaseModel

from modgait.cli.controller_options import ControllerOptions, controller_specs, json_or_text
from modgait.sim.objectives import DEFAULT_OBJECTIVE
from modgait.sim.plugins import controllers, objectives
from modgait.sim.problem import NEW_PROBLEM_SIM, BenchmarkProblem, SimSettings
from modgait.sim.robot.presets import PRESET_NAMES, SnakeRobot
from modgait.sim.terrain import TERRAIN_TYPES

F = TypeVar("F", bound=Callable[..., Any])

PRESETS = PRESET_NAMES
SERVOS: tuple[str, ...] = typing.get_args(SimSettings.model_fields["servo"].annotation)


def _default(model: type[BaseModel], field: str) -> str:
    """A field's default as help text shows it (``[2]``, ``[1.5]``): from the model itself, so
    the help cannot drift from what a problem gets."""
    return f"{model.model_fields[field].default:g}"


# every installed controller / objective plugin (entry-point metadata only)
CONTROLLERS = tuple(controllers.names())
OBJECTIVES = tuple(objectives.names())
FUNCTIONS: tuple[str, ...] = typing.get_args(BenchmarkProblem.model_fields["function"].annotation)
JOINTS: tuple[str, ...] = typing.get_args(SnakeRobot.model_fields["joint"].annotation)
_FIXED_KEYS: tuple[str, ...] = (
    "problem",
    "robot",
    "segments",
    "joint",
    "controller",
    "controller_options",
    "objective",
    "objective_options",
    "objectives",
    "duration",
    "timestep",
    "control_hz",
    "settle",
    "servo",
    "friction",
    "terrain",
    "terrain_options",
    "no_perturbation",
    "function",
    "dimension",
)


# The problem options, in --help order (data, not logic: one click.option each).
_OPTIONS = [
    click.option(
        "--problem",
        "problem",
        default=None,
        metavar="JSON|@FILE",
        help="Whole problem as JSON (or @file.json), taken as given like a stored one (no sim.servo: the "
        "idealised motor); overrides the options below, which describe a new problem.",
    ),
    click.option(
        "--robot",
        default="quadruped",
        show_default=True,
        metavar="PRESET|@FILE",
        help=f"Robot preset ({'|'.join(PRESETS)}) or @file.json with a robot body tree.",
    ),
    click.option(
        "--segments",
        type=click.IntRange(1, 12),
        default=None,
        help=f"snake: number of segments [{_default(SnakeRobot, 'segments')}].",
    ),
    click.option(
        "--joint",
        type=click.Choice(JOINTS),
        default=None,
        help=f"snake: joint module [{SnakeRobot.model_fields['joint'].default}].",
    ),
    click.option(
        "--controller",
        type=click.Choice(CONTROLLERS),
        default="cpg",
        show_default=True,
        help="Controller: any installed controller plugin (`modgait plugins` lists them).",
    ),
    click.option(
        "--controller-option",
        "controller_options",
        multiple=True,
        metavar="KEY=VALUE",
        help="Controller option (repeatable; values read as JSON when they parse), e.g. for a plugin's controller.",
    ),
    click.option(
        "--objective",
        type=click.Choice(OBJECTIVES),
        default=None,
        help=f"Objective that scores a trial [{DEFAULT_OBJECTIVE}]; e.g. directed, distance-per-joule.",
    ),
    click.option(
        "--objective-option",
        "objective_options",
        multiple=True,
        metavar="KEY=VALUE",
        help="Objective option (repeatable), e.g. --objective directed --objective-option heading_rad=1.57.",
    ),
    click.option(
        "--objectives",
        default=None,
        metavar="NAME,NAME[,NAME]",
        help="Several objectives, comma-separated, each with its default options (a multi-objective run: "
        "--algorithm optuna-nsga2), e.g. distance,energy; the first is the fitness. Options: --problem.",
    ),
    click.option(
        "--duration",
        type=float,
        default=None,
        help=f"Run time of a trial in seconds [{_default(SimSettings, 'duration_s')}].",
    ),
    click.option(
        "--timestep",
        type=float,
        default=None,
        help=f"Physics timestep in seconds [1/{1.0 / SimSettings.model_fields['timestep_s'].default:g}].",
    ),
    click.option(
        "--control-hz",
        type=float,
        default=None,
        help=f"Servo/controller rate in Hz [{_default(SimSettings, 'control_hz')}].",
    ),
    click.option(
        "--settle",
        type=float,
        default=None,
        help=f"Longest settle phase in seconds [{_default(SimSettings, 'settle_max_s')}].",
    ),
    click.option(
        "--servo",
        type=click.Choice(SERVOS),
        default=None,
        help=f"Joint servo: envelope is a real servo's torque-speed envelope, position the idealised "
        f"motor of runs stored before it, pid the report's [{NEW_PROBLEM_SIM['servo']}].",
    ),
    click.option(
        "--friction",
        type=float,
        default=None,
        help=f"Ground friction coefficient [{_default(SimSettings, 'friction')}].",
    ),
    click.option(
        "--terrain",
        type=click.Choice(TERRAIN_TYPES),
        default=None,
        help="Ground [flat]: rough (a seeded heightfield), slope or steps; see docs/sim.md.",
    ),
    click.option(
        "--terrain-option",
        "terrain_options",
        multiple=True,
        metavar="KEY=VALUE",
        help="Terrain option (repeatable), e.g. --terrain rough --terrain-option height_m=0.03 "
        "--terrain-option cell_m=0.2; slope: angle_deg; steps: height_m, depth_m.",
    ),
    click.option(
        "--no-perturbation",
        is_flag=True,
        default=False,
        help="Switch per-trial perturbations off.",
    ),
    click.option(
        "--function",
        type=click.Choice(FUNCTIONS),
        default=None,
        help="Benchmark function: evaluate it instead of a robot.",
    ),
    click.option(
        "--dimension",
        type=click.IntRange(1, 1000),
        default=None,
        help="Benchmark dimension [10].",
    ),
]


# the flags generated from the controllers' specs, after the fixed ones in --help; a generated
# spelling never takes a fixed one's (--KEY, and the repeatable --*-option flags)
_TAKEN = {f"--{key.replace('_', '-')}" for key in _FIXED_KEYS} | {"--controller-option", "--objective-option",
                                                                   "--terrain-option"}
CONTROLLER_OPTIONS = ControllerOptions(controller_specs(), _TAKEN)
PROBLEM_OPTION_KEYS: tuple[str, ...] = _FIXED_KEYS + CONTROLLER_OPTIONS.keys


def problem_options(func: F) -> F:
    """Add the problem options listed in this module's docstring to a click command."""
    for opt in reversed(_OPTIONS + CONTROLLER_OPTIONS.options):
        func = opt(func)
    return func


def split_problem_options(kw: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(problem options, everything else) of a command's keyword arguments."""
    problem = {k: v for k, v in kw.items() if k in PROBLEM_OPTION_KEYS}
    rest = {k: v for k, v in kw.items() if k not in PROBLEM_OPTION_KEYS}
    return problem, rest


def _load_json(text: str, what: str) -> Any:
    try:
        if text.startswith("@"):
            return json.loads(Path(text[1:]).read_text(encoding="utf-8"))
        return json.loads(text)
    except OSError as exc:
        raise click.BadParameter(
            f"cannot read {text[1:]}: {exc.strerror}", param_hint=what
        ) from None
    except json.JSONDecodeError as exc:
        raise click.BadParameter(f"not valid JSON: {exc}", param_hint=what) from None


def problem_from_options(**kw: Any) -> dict[str, Any]:
    """Build, validate and normalise the problem JSON from ``problem_options`` values."""
    return parsed_problem_from_options(**kw).model_dump(mode="json")


def parsed_problem_from_options(**kw: Any) -> Any:
    """The validated problem model (``sim.problem``) from ``problem_options`` values, for
    callers that need more than its JSON (its dimension), so it is parsed once."""
    # a problem described by the options is a new one: what it leaves out gets the defaults
    # of new runs (a real servo), as on the server; a whole problem given with --problem is
    # taken as given (often a stored one: without a servo it is the idealised motor)
    return parse_problem_document(problem_document_from_options(**kw), as_given=bool(kw.get("problem")))


def problem_document_from_options(**kw: Any) -> dict[str, Any]:
    """The problem document as the options give it, before validation and defaults (what
    a recipe adds its problem change to: ``modgait.recipes.apply_to_problem``)."""
    if kw.get("problem"):
        # --robot and --controller always carry their defaults, so they cannot be told apart
        ignored = [CONTROLLER_OPTIONS.flag_of_key(key) for key in PROBLEM_OPTION_KEYS
                   if key not in ("problem", "robot", "controller") and kw.get(key) not in (None, False, ())]
        if ignored:
            raise click.UsageError(f"--problem is the whole problem; {', '.join(ignored)} would be ignored: "
                                   "put them into the problem instead")
        return _load_json(kw["problem"], "--problem")  # type: ignore[no-any-return]
    if kw.get("function"):
        return {
            "kind": "benchmark",
            "function": kw["function"],
            "dimension": kw.get("dimension") or 10,
        }
    return _locomotion(kw)


def parse_problem_document(data: Any, *, as_given: bool = False) -> Any:
    """The validated problem model of a problem document; a usage error if it is invalid.

    A new problem (``as_given`` false) gets the defaults of new runs where it is silent; one
    taken as given (a whole ``--problem``, often a stored one) keeps the stored meaning."""
    from modgait.sim.problem import ProblemError, new_problem, parse_problem  # pure: no pybullet

    parse = parse_problem if as_given else new_problem
    try:
        return parse(data)
    except ProblemError as exc:
        raise click.UsageError(str(exc)) from None


# sim flag -> its field in the problem's `sim`
_SIM_FLAGS = (("duration", "duration_s"), ("timestep", "timestep_s"), ("control_hz", "control_hz"),
              ("settle", "settle_max_s"), ("servo", "servo"), ("friction", "friction"))


def _locomotion(kw: dict[str, Any]) -> dict[str, Any]:
    problem = {"kind": "locomotion", "robot": _robot(kw), "controller": _controller(kw), "sim": _sim(kw)}
    if kw.get("objective") or kw.get("objective_options"):
        problem["objective"] = {
            "name": kw.get("objective") or DEFAULT_OBJECTIVE,
            "options": key_values(kw.get("objective_options") or (), "--objective-option"),
        }
    if kw.get("objectives"):
        if kw.get("objective") or kw.get("objective_options"):
            raise click.UsageError("give --objective or --objectives, not both (--objectives' first is the fitness)")
        problem["objectives"] = [{"name": name.strip()} for name in str(kw["objectives"]).split(",")]
    return problem


def _robot(kw: dict[str, Any]) -> Any:
    robot_arg = kw.get("robot") or "quadruped"
    if robot_arg.startswith("@"):
        robot = _load_json(robot_arg, "--robot")
        if isinstance(robot, dict) and "type" in robot and "body" not in robot:
            robot = {"body": robot}  # a bare module tree
    elif robot_arg in PRESETS:
        robot = {"preset": robot_arg}
    else:
        raise click.BadParameter(
            f"unknown preset {robot_arg!r} (use one of {', '.join(PRESETS)} or @file.json)",
            param_hint="--robot",
        )
    if isinstance(robot, dict) and robot.get("preset") == "snake":
        for key in ("segments", "joint"):
            if kw.get(key) is not None:
                robot[key] = kw[key]
    elif kw.get("segments") is not None or kw.get("joint") is not None:
        raise click.UsageError("--segments and --joint apply to the snake preset only")
    return robot


def _controller(kw: dict[str, Any]) -> dict[str, Any]:
    controller: dict[str, Any] = {"type": kw.get("controller") or "cpg"}
    controller.update(CONTROLLER_OPTIONS.values(controller["type"], kw))
    controller.update(key_values(kw.get("controller_options") or (), "--controller-option"))
    return controller


def _sim(kw: dict[str, Any]) -> dict[str, Any]:
    sim_opts: dict[str, Any] = {field: kw[opt] for opt, field in _SIM_FLAGS if kw.get(opt) is not None}
    if kw.get("terrain_options") and not kw.get("terrain"):
        raise click.UsageError("--terrain-option needs --terrain rough, slope or steps")
    if kw.get("terrain"):
        sim_opts["terrain"] = {
            "type": kw["terrain"],
            **key_values(kw.get("terrain_options") or (), "--terrain-option"),
        }
    if kw.get("no_perturbation"):
        sim_opts["perturbation"] = {"enabled": False}
    return sim_opts


def key_values(pairs: tuple[str, ...] | list[str], hint: str) -> dict[str, Any]:
    """``key=value`` pairs; values are read as JSON when they parse (numbers, true, lists),
    as plain strings otherwise."""
    options: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise click.BadParameter(f"expected key=value, got {pair!r}", param_hint=hint)
        options[key] = json_or_text(raw)
    return options
