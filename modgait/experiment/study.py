"""Studies as data: a study file declares problems x methods x seeds x budgets, and its
cells run through a task server and its workers like the comparison grid's do.

A study file is JSON (``.json``) or TOML (``.toml``)::

    {
      "name": "two-descents",
      "description": "Is a second CMA-ES descent worth half the budget?",
      "problems": {"quadruped": {"robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}},
      "methods": {
        "one-descent": {"algorithm": "cma-es"},
        "two-descents": {"recipe": "cma-es-two-descents"}
      },
      "seeds": [0, 1, 2, 3, 4],
      "budgets": [2880],
      "trials": 3,
      "aggregate": "min"
    }

A problem is a problem document (docs/sim.md; ``kind`` defaults to locomotion). A method
is an optimiser with options, a recipe (``modgait.recipes``), or a recipe with explicit
``algorithm``/``options`` that win over the recipe's. ``budgets`` may be left out when every
method's recipe has a budget. Every cell is checked when the file is read (problem,
recipe, options), so a study with a typo fails before any run exists.

Each cell is one run named ``<study>-<problem>-<method>-s<seed>-b<budget>-t<trials>``; the
grid's executor (``execute.GridExecutor``) reuses a finished run of that name whose stored
settings are the cell's, resumes an unfinished one and creates a missing one. The export
(``export.export``, kind ``study``) adds ``study.json``, the study as read, so the page
(``study_report``) is written from the exported folder alone.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    ValidationError,
    model_validator,
)

from modgait.experiment.grid import Cell

STUDY_FILE = "study.json"  # the study as read, in its exported folder
NAME_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,39}$"  # goes into run names and file names
Name = Annotated[str, StringConstraints(pattern=NAME_PATTERN)]


class StudyError(ValueError):
    """A study file that cannot be run as written; the message says where and why."""


class MethodSpec(BaseModel):
    """An optimiser with options, or a named recipe (explicit algorithm/options win)."""

    model_config = ConfigDict(extra="forbid")

    algorithm: str | None = None
    options: dict[str, Any] = Field(default_factory=dict)
    recipe: str | None = None
    note: str = ""

    @model_validator(mode="after")
    def _something(self) -> MethodSpec:
        if self.algorithm is None and self.recipe is None:
            raise ValueError("give an algorithm or a recipe")
        return self


class StudySpec(BaseModel):
    """A study file's content."""

    model_config = ConfigDict(extra="forbid")

    name: Name
    description: str = ""
    problems: Annotated[dict[Name, dict[str, Any]], Field(min_length=1)]
    methods: Annotated[dict[Name, MethodSpec], Field(min_length=1)]
    seeds: Annotated[list[Annotated[int, Field(ge=0, le=2**31 - 1)]], Field(min_length=1)]
    budgets: Annotated[list[Annotated[int, Field(ge=1)]], Field(min_length=1)] | None = None
    trials: Annotated[int, Field(ge=1, le=20)] = 3
    aggregate: Literal["min", "mean", "median", "max"] = "min"

    @model_validator(mode="after")
    def _unique(self) -> StudySpec:
        for what, values in (("seeds", self.seeds), ("budgets", self.budgets or [])):
            if len(set(values)) != len(values):
                raise ValueError(f"{what} repeat a value")
        return self


@dataclass(frozen=True)
class StudyCell(Cell):
    """One run of a study: its problem and method as the study resolved them (JSON text,
    so the cell stays hashable). ``tag`` holds the problem's name in the study."""

    study: str = ""
    method_algorithm: str = ""
    options_json: str = "{}"
    problem_json: str = "{}"
    aggregate: str = "min"
    recipe: str = ""

    @property
    def name(self) -> str:
        return f"{self.study}-{self.tag}-{self.method}-s{self.seed}-b{self.budget}-t{self.trials}"

    @property
    def algorithm(self) -> str:
        return self.method_algorithm

    @property
    def options(self) -> dict[str, Any]:
        return json.loads(self.options_json)  # type: ignore[no-any-return]

    @property
    def origin(self) -> str:
        return f"recipe {self.recipe}" if self.recipe else "study"

    def problem(self) -> dict[str, Any]:
        return json.loads(self.problem_json)  # type: ignore[no-any-return]

    def spec(self) -> dict[str, Any]:
        from modgait.taskmanager.driver import run_spec

        return run_spec(self.problem(), algorithm=self.algorithm, options=self.options,
                        max_evaluations=self.budget, trials=self.trials, aggregate=self.aggregate,
                        seed=self.seed, name=self.name)


@dataclass(frozen=True)
class Study:
    spec: StudySpec
    path: Path

    @property
    def name(self) -> str:
        return self.spec.name

    def data_dir(self) -> Path:
        """Where its export goes by default: a folder named after it, beside the file."""
        return self.path.parent / self.spec.name

    def cells(self) -> list[StudyCell]:
        """Every run, in the order they are run: per problem and budget, seed by seed, all
        methods of a seed together (an interrupted study has whole comparisons)."""
        out = []
        for problem_name, problem in self.spec.problems.items():
            for budget in self.spec.budgets or [None]:
                for seed in self.spec.seeds:
                    for method_name, method in self.spec.methods.items():
                        out.append(_cell(self.spec, problem_name, problem, method_name, method, seed, budget))
        return out


def _cell(spec: StudySpec, problem_name: str, problem: dict[str, Any], method_name: str, method: MethodSpec,
          seed: int, budget: int | None) -> StudyCell:
    from modgait.recipes import RecipeError, resolve
    from modgait.sim.problem import ProblemError, new_problem
    from modgait.taskmanager.optimisers import OptionsError, make_optimiser, validate_options

    where = f"problem {problem_name!r} x method {method_name!r}"
    document = {"kind": "locomotion", **problem}
    try:
        resolved = resolve(method.recipe, document, algorithm=method.algorithm, options=method.options,
                           budget=budget)
        # a study's problems are new ones: where they are silent, the defaults of new runs (a
        # real servo), written out, so the run the server stores is the cell's problem exactly
        parsed = new_problem(resolved.problem)
        options = validate_options(resolved.algorithm, resolved.options).model_dump(mode="json")
        # built once as a run would build it: options that only fail against the problem's
        # dimension (an x0 of the wrong length, a GA's elitism past its survivors) fail here,
        # before any run exists
        make_optimiser(resolved.algorithm, parsed.dimension, seed, resolved.options)
    except (RecipeError, ProblemError, OptionsError, ValueError) as err:
        raise StudyError(f"{where}: {err}") from None
    if resolved.budget is None:
        raise StudyError(f"{where}: no budget (give the study's budgets, or use a recipe that has one)")
    normal = parsed.model_dump(mode="json")
    controller = (normal.get("controller") or {}).get("type") or normal.get("function") or normal["kind"]
    robot = (resolved.problem.get("robot") or {}).get("preset") or ("body" if normal["kind"] == "locomotion" else "")
    duration = float((normal.get("sim") or {}).get("duration_s") or 0.0)
    return StudyCell(controller, method_name, seed, resolved.budget, duration, spec.trials, robot, spec.name,
                     tag=problem_name, study=spec.name, method_algorithm=resolved.algorithm,
                     options_json=json.dumps(options, sort_keys=True),
                     problem_json=json.dumps(normal, sort_keys=True), aggregate=spec.aggregate,
                     recipe=method.recipe or "")


def parse_study(data: Any, path: Path) -> Study:
    """A study from a file's parsed content; ``StudyError`` naming every bad field."""
    try:
        spec = StudySpec.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(str(p) for p in e['loc']) or 'study'}: {e['msg']}"
                             for e in exc.errors(include_url=False))
        raise StudyError(f"{path}: {problems}") from None
    study = Study(spec, path)
    try:
        study.cells()  # every cell checked now, before any run exists
    except StudyError as err:
        raise StudyError(f"{path}: {err}") from None
    return study


def load_study(path: Path) -> Study:
    """Read a study file (``.json`` or ``.toml``)."""
    try:
        text = path.read_text()
    except OSError as err:
        raise StudyError(f"{path}: cannot read it ({err.strerror})") from None
    try:
        if path.suffix == ".toml":
            data = tomllib.loads(text)
        elif path.suffix == ".json":
            data = json.loads(text)
        else:
            raise StudyError(f"{path}: a study file is .json or .toml")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        raise StudyError(f"{path}: not valid {path.suffix[1:].upper()}: {err}") from None
    return parse_study(data, path)


def write_study_record(study: Study, out_dir: Path) -> Path:
    """The study as read, into its exported folder (what the page reads besides the data)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / STUDY_FILE
    path.write_text(json.dumps(study.spec.model_dump(mode="json"), indent=1, sort_keys=True) + "\n")
    return path
