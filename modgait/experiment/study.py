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
is an optimiser with options, a recipe (``modgait.recipes``), a recipe with explicit
``algorithm``/``options`` that win over the recipe's, or a co-evolution of bodies and
brains (``coevolve``: ``modgait coevolve``'s settings, its total budget the cell's; one
umbrella run per seed, ``taskmanager.coevolution``, whose best body is what is held out). ``budgets`` may be left out when every
method's recipe has a budget. A method may list its own ``budgets`` and the ``problems`` it
runs on, and ``cells`` may narrow one problem's methods and budgets
(``{"quadruped-rough": {"methods": ["cma-es"], "budgets": [720]}}``). ``held_out`` names
the grounds each finished run's best vector is validated on, each a patch of the run's
problem (``{"flat": {}, "rough": {"sim": {"terrain": {"type": "rough", "height_m": 0.025}}}}``;
``sim.problem.patched_problem``); without it, a run is held out on its own problem. Every
cell and ground is checked when the file is read (problem, recipe, options, patches), so a
study with a typo fails before any run exists.

Each cell is one run named ``<study>-<problem>-<method>-s<seed>-b<budget>-t<trials>``; the
grid's executor (``execute.GridExecutor``) reuses a finished run of that name whose stored
settings are the cell's, resumes an unfinished one and creates a missing one, then has the
server's workers validate its best vector on each held-out ground (a validation already
stored is found, not simulated again). The export (``export.export``, kind ``study``) reads
those validations into held-out.jsonl and adds ``study.json``, the study as read, so the page
(``study_report``) is written from the exported folder alone.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    ValidationError,
    model_validator,
)

from modgait.experiment.grid import Cell

if TYPE_CHECKING:
    from modgait.taskmanager.coevolution.config import CoevolutionConfig

STUDY_FILE = "study.json"  # the study as read, in its exported folder
EVOLVED = "evolved"  # a co-evolution cell's robot: its bodies are evolved, the problem's robot is replaced
OWN = ""  # the one held-out ground of a study without `held_out`: each run's own problem
NAME_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,39}$"  # goes into run names and file names
Name = Annotated[str, StringConstraints(pattern=NAME_PATTERN)]


class StudyError(ValueError):
    """A study file that cannot be run as written; the message says where and why."""


Budget = Annotated[int, Field(ge=1)]


class CoevolveSpec(BaseModel):
    """A method that co-evolves bodies and brains (``modgait coevolve``'s settings): the outer
    loop, each body's CMA-ES budget and options, Lamarckian starts, and how many elites the
    co-evolution validates on its own problem at its end. Its total budget is the cell's."""

    model_config = ConfigDict(extra="forbid")

    loop: Literal["map-elites", "body-ga"]
    inner_budget: Budget
    lamarckian: bool = False
    loop_options: dict[str, Any] = Field(default_factory=dict)
    inner_options: dict[str, Any] = Field(default_factory=dict)
    validate_top: Annotated[int, Field(ge=0, le=100)] = 3  # the study holds out the best body whatever it is


class MethodSpec(BaseModel):
    """An optimiser with options, a named recipe (explicit algorithm/options win), or a
    co-evolution (``coevolve``), and the budgets and problems it runs on (default: the
    study's budgets, every problem)."""

    model_config = ConfigDict(extra="forbid")

    algorithm: str | None = None
    options: dict[str, Any] = Field(default_factory=dict)
    recipe: str | None = None
    coevolve: CoevolveSpec | None = None
    note: str = ""
    budgets: Annotated[list[Budget], Field(min_length=1)] | None = None
    problems: Annotated[list[Name], Field(min_length=1)] | None = None

    @model_validator(mode="after")
    def _something(self) -> MethodSpec:
        if self.coevolve is not None:
            given = [key for key in ("algorithm", "recipe", "options") if getattr(self, key)]
            if given:
                # every body's brain is learned by CMA-ES: its options are coevolve.inner_options
                raise ValueError(f"{', '.join(given)}: a co-evolution method has none (its bodies learn by "
                                 "CMA-ES; give its options as coevolve.inner_options)")
        elif self.algorithm is None and self.recipe is None:
            raise ValueError("give an algorithm or a recipe (or coevolve, for a co-evolution)")
        return self


class ProblemCells(BaseModel):
    """Which cells one problem has when not all: its methods (default: every method that
    runs on it) and budgets (default: each method's)."""

    model_config = ConfigDict(extra="forbid")

    methods: Annotated[list[Name], Field(min_length=1)] | None = None
    budgets: Annotated[list[Budget], Field(min_length=1)] | None = None


class StudySpec(BaseModel):
    """A study file's content."""

    model_config = ConfigDict(extra="forbid")

    name: Name
    description: str = ""
    problems: Annotated[dict[Name, dict[str, Any]], Field(min_length=1)]
    methods: Annotated[dict[Name, MethodSpec], Field(min_length=1)]
    seeds: Annotated[list[Annotated[int, Field(ge=0, le=2**31 - 1)]], Field(min_length=1)]
    budgets: Annotated[list[Budget], Field(min_length=1)] | None = None
    trials: Annotated[int, Field(ge=1, le=20)] = 3
    aggregate: Literal["min", "mean", "median", "max"] = "min"
    # held-out grounds: a name -> a patch merged into each run's problem for its validation
    # ({} is the problem as trained); absent, each run is held out on its own problem
    held_out: Annotated[dict[Name, dict[str, Any]], Field(min_length=1)] | None = None
    cells: dict[Name, ProblemCells] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _unique(self) -> StudySpec:
        lists = [("seeds", self.seeds), ("budgets", self.budgets or [])]
        lists += [(f"methods.{m}.{key}", getattr(spec, key) or []) for m, spec in self.methods.items()
                  for key in ("budgets", "problems")]
        lists += [(f"cells.{p}.{key}", getattr(spec, key) or []) for p, spec in self.cells.items()
                  for key in ("methods", "budgets")]
        for what, values in lists:
            if len(set(values)) != len(values):
                raise ValueError(f"{what} repeat a value")
        return self

    @model_validator(mode="after")
    def _names(self) -> StudySpec:
        """Every problem and method named by a method's `problems` or by `cells` is the study's."""
        for m, spec in self.methods.items():
            for p in spec.problems or []:
                if p not in self.problems:
                    raise ValueError(f"methods.{m}.problems: {p!r} is none of the study's problems")
        for p, spec in self.cells.items():
            if p not in self.problems:
                raise ValueError(f"cells.{p}: {p!r} is none of the study's problems")
            for m in spec.methods or []:
                if m not in self.methods:
                    raise ValueError(f"cells.{p}.methods: {m!r} is none of the study's methods")
                if p not in (self.methods[m].problems or self.problems):
                    raise ValueError(f"cells.{p}.methods: method {m!r} does not run on {p!r} (its problems)")
        return self

    def budgets_of(self, method: MethodSpec) -> list[int | None]:
        """A method's budgets: its own, else the study's (None: its recipe's)."""
        return list(method.budgets or self.budgets or [None])

    def runs_on(self, problem: str, method_name: str) -> bool:
        method = self.methods[method_name]
        chosen = self.cells.get(problem)
        return (problem in (method.problems or self.problems)
                and (chosen is None or chosen.methods is None or method_name in chosen.methods))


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
    held_out_json: str = "{}"  # the study's held-out grounds: name -> problem patch ({"": {}} without any)
    coevolve_json: str = ""  # a co-evolution cell's CoevolutionConfig (its budget the cell's); "" for others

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

    @property
    def held_out_grounds(self) -> dict[str, dict[str, Any]]:
        """Where its best vector is held out: ground name -> patch of its problem (``OWN``: the
        run's own problem, for a study without ``held_out``)."""
        return json.loads(self.held_out_json)  # type: ignore[no-any-return]

    @property
    def coevolution(self) -> CoevolutionConfig | None:
        """A co-evolution cell's configuration (one umbrella run, ``taskmanager.coevolution``);
        None for an ordinary run."""
        if not self.coevolve_json:
            return None
        from modgait.taskmanager.coevolution.config import CoevolutionConfig

        return CoevolutionConfig.model_validate_json(self.coevolve_json)

    def spec(self) -> dict[str, Any]:
        """The body of POST /runs for this cell; a co-evolution's umbrella run as
        ``modgait coevolve`` makes it (``coevolution.driver.umbrella_spec``)."""
        from modgait.taskmanager.driver import run_spec

        config = self.coevolution
        if config is not None:
            from modgait.taskmanager.coevolution.driver import umbrella_spec

            return umbrella_spec(self.problem(), config, seed=self.seed, trials=self.trials,
                                 aggregate=self.aggregate, name=self.name)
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

    def grounds(self) -> dict[str, dict[str, Any]]:
        """The held-out grounds (name -> patch); ``{OWN: {}}`` without ``held_out``."""
        return dict(self.spec.held_out) if self.spec.held_out is not None else {OWN: {}}

    def cells(self) -> list[StudyCell]:
        """Every run, in the order they are run: per problem and budget, seed by seed, all
        methods of a seed together (an interrupted study has whole comparisons). A method
        runs at its budgets on its problems, and a problem's ``cells`` may narrow both."""
        spec = self.spec
        budgets = list(dict.fromkeys([b for m in spec.methods.values() for b in spec.budgets_of(m)]))
        budgets.sort(key=lambda b: (spec.budgets or []).index(b) if b in (spec.budgets or []) else len(budgets))
        grounds = json.dumps(self.grounds(), sort_keys=True)
        out = []
        for problem_name, problem in spec.problems.items():
            chosen = spec.cells.get(problem_name)
            for budget in budgets:
                for seed in spec.seeds:
                    for method_name, method in spec.methods.items():
                        if not spec.runs_on(problem_name, method_name) or budget not in spec.budgets_of(method):
                            continue
                        cell = _cell(spec, problem_name, problem, method_name, method, seed, budget, grounds)
                        if chosen is None or chosen.budgets is None or cell.budget in chosen.budgets:
                            out.append(cell)
        for problem_name, chosen in spec.cells.items():
            mine = {c.budget for c in out if c.tag == problem_name}
            missing = sorted(set(chosen.budgets or []) - mine)
            if missing:
                raise StudyError(f"cells.{problem_name}.budgets: no method of it runs at {missing}")
        for problem_name in spec.problems:
            if not any(c.tag == problem_name for c in out):
                raise StudyError(f"problems.{problem_name}: no method runs on it")
        return out


def _cell(spec: StudySpec, problem_name: str, problem: dict[str, Any], method_name: str, method: MethodSpec,
          seed: int, budget: int | None, grounds: str = "{}") -> StudyCell:
    from modgait.recipes import RecipeError, resolve
    from modgait.sim.problem import ProblemError, new_problem
    from modgait.taskmanager.optimisers import OptionsError, make_optimiser, validate_options

    where = f"problem {problem_name!r} x method {method_name!r}"
    document = {"kind": "locomotion", **problem}
    if method.coevolve is not None:
        return _coevolution_cell(spec, problem_name, document, method_name, method.coevolve, seed, budget, grounds)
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
                     recipe=method.recipe or "", held_out_json=grounds)


def _coevolution_cell(spec: StudySpec, problem_name: str, document: dict[str, Any], method_name: str,
                      coevolve: CoevolveSpec, seed: int, budget: int | None, grounds: str) -> StudyCell:
    """A co-evolution's cell: one umbrella run over the problem (its robot replaced by every
    body), checked as ``modgait coevolve`` checks it before anything is stored."""
    from modgait.sim.problem import ProblemError, new_problem
    from modgait.taskmanager.coevolution.config import (
        INNER_ALGORITHM,
        CoevolutionConfig,
        CoevolutionConfigError,
        check_config,
    )

    where = f"problem {problem_name!r} x method {method_name!r}"
    if budget is None:
        raise StudyError(f"{where}: no budget (a co-evolution's is the study's or the method's budgets)")
    try:
        parsed = new_problem(document)
    except ProblemError as err:
        raise StudyError(f"{where}: {err}") from None
    normal = parsed.model_dump(mode="json")
    try:
        config = CoevolutionConfig(**coevolve.model_dump(), budget=budget)
        inner = check_config(config, normal)
    except ValidationError as exc:
        raise StudyError(f"{where}: coevolve: {exc.errors(include_url=False)[0]['msg']}") from None
    except CoevolutionConfigError as err:
        # its message names the configuration's field: budget is the cell's, the rest coevolve's
        field = str(err) if str(err).startswith("budget") else f"coevolve.{err}"
        raise StudyError(f"{where}: {field}") from None
    controller = (normal.get("controller") or {}).get("type") or normal["kind"]
    duration = float((normal.get("sim") or {}).get("duration_s") or 0.0)
    return StudyCell(controller, method_name, seed, budget, duration, spec.trials, EVOLVED, spec.name,
                     tag=problem_name, study=spec.name, method_algorithm=INNER_ALGORITHM,
                     options_json=json.dumps(inner, sort_keys=True), problem_json=json.dumps(normal, sort_keys=True),
                     aggregate=spec.aggregate, held_out_json=grounds,
                     coevolve_json=config.model_dump_json())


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
        cells = study.cells()  # every cell checked now, before any run exists
        _check_grounds(study, cells)
    except StudyError as err:
        raise StudyError(f"{path}: {err}") from None
    return study


def _check_grounds(study: Study, cells: list[StudyCell]) -> None:
    """Each held-out ground makes a valid problem of each problem's runs, as the server will
    check it when the validation is asked (``sim.problem.patched_problem``)."""
    from modgait.sim.problem import ProblemError, patched_problem

    problems = {c.tag: c.problem() for c in cells}
    for ground, patch in study.grounds().items():
        for name, problem in problems.items():
            try:
                patched_problem(problem, patch)
            except ProblemError as err:
                raise StudyError(f"held_out.{ground}: on problem {name!r}: {err}") from None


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
