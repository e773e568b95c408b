"""The problem JSON of docs/api.md as pydantic models (pure: no pybullet).

``parse_problem(data)`` validates and normalises a problem (defaults filled in, unknown
fields refused, strict types: no strings or booleans for numbers), ``Problem.dimension`` is the length of its parameter vectors and
``problem_json_schema()`` the JSON schema for OpenAPI. Locomotion robots are placed and
checked here (``sim.robot.layout``), so an impossible robot is refused when a run is
created, not when the first worker simulates it.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from modgait.sim.controllers import registry as controller_registry
from modgait.sim.controllers.parameters import Parameter, positional
from modgait.sim.controllers.spec import CONTROLLER_NAMES, CPGSpec, FourierSpec, LSMSpec
from modgait.sim.defaults import DEFAULTS, PERTURBATION
from modgait.sim.objectives import DEFAULT_OBJECTIVE, objective_unit
from modgait.sim.plugins import PluginError, objectives
from modgait.sim.robot.layout import RobotError, RobotLayout, build_layout
from modgait.sim.robot.presets import PRESET_NAMES, RobotSpec
from modgait.sim.robot.spec import ModuleSpec
from modgait.sim.strict import integral_floats
from modgait.sim.terrain import FLAT, TERRAIN_TYPES, AnyTerrain, TerrainSpec, dump_terrain
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    TypeAdapter,
    ValidationError,
    WithJsonSchema,
    field_serializer,
    field_validator,
    model_validator,
)

BENCHMARK_FUNCTIONS: tuple[str, ...] = ("sphere", "rosenbrock", "rastrigin")
MAX_BENCHMARK_DIMENSION = 1000

__all__ = [
    "BENCHMARK_FUNCTIONS",
    "CONTROLLER_NAMES",
    "PRESET_NAMES",
    "BenchmarkProblem",
    "CPGSpec",
    "FourierSpec",
    "LSMSpec",
    "LocomotionProblem",
    "ModuleSpec",
    "ObjectiveSpec",
    "PerturbationSpec",
    "Problem",
    "ProblemError",
    "SimSettings",
    "parse_problem",
    "new_problem",
    "problem_json_schema",
    "patched_problem",
    "resolved_problem",
]

# What a new run's problem gets where it says nothing, written out when the run is created
# (``new_problem``). The schema's own defaults stay those of the problems stored before,
# so a stored problem keeps its meaning: a real servo instead of the idealised motor, and a
# CPG offset that can reach the whole joint range (learned optima sat on the half range's
# bound, -0.785 rad, on all five seeds of the headline).
NEW_PROBLEM_SIM: dict[str, Any] = {"servo": "envelope"}
NEW_PROBLEM_CONTROLLER: dict[str, dict[str, Any]] = {"cpg": {"offset_span": 2.0}}


class ProblemError(ValueError):
    """An invalid problem. ``details`` lists ``{"loc": "a.b.c", "msg": "..."}`` entries."""

    def __init__(self, message: str, details: list[dict[str, Any]] | None = None) -> None:
        super().__init__(message)
        self.details: list[dict[str, Any]] = details or []


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PerturbationSpec(_Strict):
    """Per-trial perturbations drawn from the trial seed (uniform in +-value)."""

    enabled: bool = True
    heading_rad: float = Field(PERTURBATION.heading_rad, ge=0.0, le=math.pi)
    friction_rel: float = Field(PERTURBATION.friction_rel, ge=0.0, le=0.5)
    joint_angle_rad: float = Field(PERTURBATION.joint_angle_rad, ge=0.0, le=0.5)
    mass_rel: float = Field(PERTURBATION.mass_rel, ge=0.0, le=0.5)
    torque_rel: float = Field(PERTURBATION.torque_rel, ge=0.0, le=0.5)


class SimSettings(_Strict):
    """World and numerics of one trial. Defaults: ``sim.defaults.DEFAULTS``."""

    duration_s: float = Field(
        DEFAULTS.duration_s, gt=0.0, le=300.0, description="controlled run time"
    )
    timestep_s: float = Field(DEFAULTS.timestep_s, ge=1.0 / 2000.0, le=1.0 / 50.0)
    solver_iterations: int = Field(
        DEFAULTS.solver_iterations,
        ge=1,
        le=1000,
        description="contact/constraint solver iterations per physics step",
    )
    control_hz: float = Field(
        DEFAULTS.control_hz, ge=1.0, le=2000.0, description="servo/controller rate"
    )
    settle_max_s: float = Field(
        DEFAULTS.settle_max_s, ge=0.0, le=10.0, description="longest settle phase before the run"
    )
    # absent means "position", the model of every problem stored before "envelope" existed;
    # a new run's problem gets "envelope" written out instead (new_problem)
    servo: Literal["envelope", "position", "pid"] = Field(
        "position",
        description="joint servo: envelope (a real servo's torque-speed envelope, the default of new "
        "runs), position (idealised: full torque at any speed up to 7 rad/s; the meaning of an absent "
        "servo, as in runs stored before envelope) or the report's pid",
    )
    friction: float = Field(DEFAULTS.friction, gt=0.0, le=5.0)
    gravity_m_s2: float = Field(DEFAULTS.gravity_m_s2, ge=0.0, le=30.0)
    terrain: TerrainSpec = Field(
        default=FLAT,
        json_schema_extra={"default": "flat"},
        description='"flat" or {"type": flat | rough | slope | steps, ...} (sim.terrain)',
    )
    perturbation: PerturbationSpec = Field(default_factory=PerturbationSpec)

    @model_validator(mode="after")
    def _rate(self) -> SimSettings:
        if self.control_hz * self.timestep_s > 1.0 + 1e-9:
            raise ValueError(
                f"control_hz ({self.control_hz:g}) cannot exceed the physics rate 1/timestep_s "
                f"({1.0 / self.timestep_s:g})"
            )
        return self

    @field_serializer("terrain")
    def _dump_terrain(self, spec: AnyTerrain) -> str | dict[str, Any]:
        return dump_terrain(spec)


_CONTROLLER_SCHEMA = {
    "type": "object",
    "required": ["type"],
    "properties": {"type": {"type": "string", "description": "an installed controller plugin: fourier, cpg, lsm, ..."}},
    "additionalProperties": True,
    "description": "{\"type\": NAME, ...options}: the options are validated by the controller plugin's spec",
}


class ObjectiveSpec(_Strict):
    """Which objective scores a trial (``sim.objectives``), with its options."""

    name: str = Field(DEFAULT_OBJECTIVE, description="an installed objective plugin: distance, directed, distance-per-joule, ...")
    options: dict[str, Any] = Field(default_factory=dict, description="validated by the objective plugin's options model")
    _validated: Any = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _check(self) -> ObjectiveSpec:
        try:
            self._validated = objectives.validate_options(self.name, self.options)
        except PluginError:
            raise  # a ValueError: pydantic reports it at "objective", parse_problem refines it
        if isinstance(self._validated, BaseModel):  # normalised: every default filled in
            object.__setattr__(self, "options", self._validated.model_dump(mode="json"))
        return self

    @property
    def validated_options(self) -> Any:
        """The options as the plugin's options model (or the dict, for a plugin without one)."""
        return self._validated


class LocomotionProblem(_Strict):
    kind: Literal["locomotion"]
    robot: RobotSpec
    # a controller plugin's spec (``sim.controllers.registry``); JSON {"type": NAME, ...}
    controller: Annotated[Any, WithJsonSchema(_CONTROLLER_SCHEMA)]
    objective: ObjectiveSpec = Field(default_factory=ObjectiveSpec)
    sim: SimSettings = Field(default_factory=SimSettings)
    _layout: RobotLayout = PrivateAttr()
    _controller_name: str = PrivateAttr()

    @field_validator("controller", mode="before")
    @classmethod
    def _controller(cls, value: Any) -> Any:
        if isinstance(value, BaseModel):  # an already validated spec
            return value
        _, spec = controller_registry.parse_spec(value)
        return spec

    @model_validator(mode="wrap")
    @classmethod
    def _controller_plugin(cls, data: Any, handler: Any) -> LocomotionProblem:
        """Places the robot (an impossible one is refused here, not by the first worker)
        and checks the controller's dimension for it."""
        raw = data.get("controller") if isinstance(data, dict) else None
        problem = handler(data)
        name = raw.get("type") if isinstance(raw, dict) else getattr(problem.controller, "type", None)
        if not isinstance(name, str):
            raise ValueError("controller: give the controller plugin's name as 'type'")
        problem._controller_name = name
        try:
            problem._layout = build_layout(problem.robot.body())
        except RobotError as exc:
            raise ValueError(f"robot: {exc}") from None
        try:
            # the dimension, and names that fit it (a plugin's names are checked here, once)
            controller_registry.parameter_names(problem.controller, problem._layout)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"controller: {exc}") from None
        except Exception as exc:  # a plugin's bug is a refusal naming it, not a server error
            raise ValueError(f"controller {name!r}: {type(exc).__name__}: {exc}") from None
        return problem

    @field_serializer("controller")
    def _dump_controller(self, spec: Any) -> dict[str, Any]:
        return controller_registry.dump_spec(self._controller_name, spec)

    @property
    def controller_name(self) -> str:
        """The controller plugin's name (the JSON's ``controller.type``)."""
        return self._controller_name

    @property
    def layout(self) -> RobotLayout:
        return self._layout

    @property
    def dimension(self) -> int:
        return controller_registry.dimension(self.controller, self._layout)

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """What each coordinate of a parameter vector controls (``sim.controllers.parameters``)."""
        return controller_registry.parameter_names(self.controller, self._layout)


class BenchmarkProblem(_Strict):
    kind: Literal["benchmark"]
    function: Literal["sphere", "rosenbrock", "rastrigin"]
    dimension: int = Field(ge=1, le=MAX_BENCHMARK_DIMENSION)

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """The function's coordinates, ``p0..`` (they have no other name)."""
        return positional(self.dimension)


Problem = Annotated[LocomotionProblem | BenchmarkProblem, Field(discriminator="kind")]
_ADAPTER: TypeAdapter[LocomotionProblem | BenchmarkProblem] = TypeAdapter(Problem)


def parse_problem(data: Any) -> LocomotionProblem | BenchmarkProblem:
    """Validate and normalise a problem dict (an already-parsed problem is returned as is).

    Raises ``ProblemError`` whose message names the offending field or module.
    """
    if isinstance(data, LocomotionProblem | BenchmarkProblem):
        return data
    if not isinstance(data, dict):
        raise ProblemError("problem must be a JSON object", [{"loc": "", "msg": "not an object"}])
    try:
        # strict: a string is no number and a boolean no number (they were coerced before);
        # 32.0 is the integer 32, as in JSON Schema, so the document's types are exact
        return _ADAPTER.validate_python(integral_floats(data), strict=True)
    except ValidationError as exc:
        details = []
        for err in exc.errors(include_url=False, include_input=False):
            loc = _clean_loc(err["loc"])
            cause = (err.get("ctx") or {}).get("error")
            if isinstance(cause, PluginError) and cause.details:
                # a plugin's options model names the option: keep it in the location
                # (objective options live under "objective.options")
                where = f"{loc}.options" if loc == "objective" else loc
                details.extend(
                    {"loc": f"{where}.{d['loc']}" if d["loc"] != "options" else where, "msg": d["msg"]}
                    for d in cause.details
                )
                continue
            details.append({"loc": loc, "msg": err["msg"].removeprefix("Value error, ")})
        for d in details:  # model-level robot checks carry their field in the message
            if not d["loc"] and d["msg"].startswith("robot: "):
                d["loc"], d["msg"] = "robot", d["msg"][len("robot: ") :]
        summary = "; ".join(
            f"{d['loc']}: {d['msg']}" if d["loc"] else d["msg"] for d in details[:5]
        )
        if len(details) > 5:
            summary += f"; and {len(details) - 5} more"
        raise ProblemError(f"invalid problem: {summary}", details) from None


def new_problem(data: Any) -> LocomotionProblem | BenchmarkProblem:
    """``parse_problem`` for a problem a new run is created from (the server's POST /runs,
    the CLI's problem options): what a locomotion problem leaves out of ``NEW_PROBLEM_SIM``
    and ``NEW_PROBLEM_CONTROLLER`` gets those values, which its normalised form then spells
    out. Raises ``ProblemError`` as ``parse_problem`` does."""
    if isinstance(data, dict) and data.get("kind") == "locomotion":
        data = dict(data)
        sim = data.get("sim", {})
        if isinstance(sim, dict):
            data["sim"] = {**NEW_PROBLEM_SIM, **sim}
        controller = data.get("controller")
        if isinstance(controller, dict) and isinstance(controller.get("type"), str):
            data["controller"] = {**NEW_PROBLEM_CONTROLLER.get(controller["type"], {}), **controller}
    return parse_problem(data)


def resolved_problem(data: Any) -> dict[str, Any]:
    """A problem as JSON with every default written out: two dicts are the same problem
    exactly when their resolved forms are equal (one may spell out what the other leaves
    to its defaults). Raises ``ProblemError`` as ``parse_problem`` does."""
    return parse_problem(data).model_dump(mode="json")


def merge_patch(target: Any, patch: Any) -> Any:
    """`target` with `patch` merged in: objects key by key, recursively; any other value of
    the patch (a number, a string, a list) replaces the target's. JSON merge patch (RFC 7396)
    without its deletions: a patch sets values, it cannot unset one."""
    if not isinstance(patch, dict):
        return patch
    out = dict(target) if isinstance(target, dict) else {}
    for key, value in patch.items():
        out[key] = merge_patch(out.get(key), value)
    return out


def patched_problem(stored: Any, patch: dict[str, Any]) -> dict[str, Any]:
    """A stored problem with `patch` merged in (``merge_patch``), validated and normalised as
    a stored problem (the schema's defaults, not a new run's: what the stored problem says is
    kept exactly), for re-evaluating its runs' vectors elsewhere, e.g. a held-out validation
    on rough ground. Raises ``ProblemError`` naming the field for a patch that makes an
    invalid problem, sets a field to null, or changes the problem's kind or dimension (the
    vectors would not fit)."""
    nulls = _null_paths(patch)
    if nulls:
        raise ProblemError(f"invalid problem patch: {nulls[0]}: null cannot be applied (a patch sets values; "
                           "give the value wanted)", [{"loc": n, "msg": "null"} for n in nulls])
    before = parse_problem(stored)
    if "kind" in patch and patch["kind"] != before.kind:
        raise ProblemError(f"invalid problem patch: kind: {patch['kind']!r} is not the problem's {before.kind!r}",
                           [{"loc": "kind", "msg": "changed"}])
    after = parse_problem(merge_patch(stored, patch))
    if after.dimension != before.dimension:
        raise ProblemError(f"invalid problem patch: it changes the problem's dimension from {before.dimension} to "
                           f"{after.dimension}, so the run's vectors do not fit it", [{"loc": "", "msg": "dimension"}])
    return after.model_dump(mode="json")


def _null_paths(patch: Any, prefix: str = "") -> list[str]:
    if not isinstance(patch, dict):
        return []
    out = []
    for key, value in patch.items():
        where = f"{prefix}.{key}" if prefix else str(key)
        out += [where] if value is None else _null_paths(value, where)
    return out


_UNION_TAGS = {
    "": ("locomotion", "benchmark"),
    "robot": (*PRESET_NAMES, "tree"),
    "controller": CONTROLLER_NAMES,
    "terrain": TERRAIN_TYPES,
}


def _clean_loc(loc: tuple[int | str, ...]) -> str:
    """Drop pydantic's union-tag entries ('locomotion', 'quadruped', ...) from a location."""
    out: list[str] = []
    for part in loc:
        prev = out[-1] if out else ""
        if isinstance(part, str) and part in _UNION_TAGS.get(prev, ()) and (prev or not out):
            continue
        out.append(str(part))
    return ".".join(out)


def problem_json_schema() -> dict[str, Any]:
    """JSON schema of a problem (a discriminated union on ``kind``)."""
    return _ADAPTER.json_schema()


def stored_fitness_unit(data: Any) -> str | None:
    """The unit of a stored problem's fitness: its objective's (``sim.objectives.
    objective_unit``); None for a benchmark function or an objective without one."""
    if not isinstance(data, dict) or data.get("kind") != "locomotion":
        return None
    objective = data.get("objective")
    name = objective.get("name", DEFAULT_OBJECTIVE) if isinstance(objective, dict) else DEFAULT_OBJECTIVE
    return objective_unit(name) if isinstance(name, str) else None


def stored_parameters(data: Any, dimension: int) -> tuple[Parameter, ...]:
    """The parameter names of a stored run's problem (``data``, its JSON) with vectors of
    ``dimension``: the problem's, or ``p0..`` when it no longer parses here (a controller
    plugin uninstalled) or its dimension changed."""
    try:
        names = parse_problem(data).parameters
    except Exception:  # noqa: BLE001 - any plugin failure: the vector keeps positional names
        return positional(dimension)
    return names if len(names) == dimension else positional(dimension)
