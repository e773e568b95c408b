"""The comparison grid and the tuning pass: which runs make up an experiment and how each
one is named.

A cell is (controller, method); each cell runs once per seed at its controller's budget.
Within one controller every method runs on exactly the same problem (robot, controller
settings, sim settings): a method is an optimiser with options, nothing else. The
controller settings are the library defaults, which the tuning pass (``tuning_cells``,
one procedure for every controller, on seeds disjoint from the grid's) picked.

Run names are deterministic (``cmp-quadruped-cpg-ga-report-s0-b720-d20-t3``) and encode
everything that changes a run's result besides the settings the server stores (those are
checked by ``execute.mismatch``), so rerunning the same command finds the runs it already
made and reuses or resumes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from modgait.experiment.dataset import SEPARATE_SUFFIX
from modgait.protocol.status import RunStatus

CONTROLLERS: tuple[str, ...] = ("cpg", "fourier", "lsm")


@dataclass(frozen=True)
class Method:
    """A learning method of the grid: an optimiser and its options.

    ``origin`` says whose method it is: ``report`` = as the report describes it (ch. 4),
    ``ours`` = a modgait variant. ``unspecified`` lists the settings a report method needs
    that the report does not give (what we chose for them).
    """

    algorithm: str
    options: dict[str, Any] = field(default_factory=dict)
    origin: Literal["report", "ours"] = "ours"
    note: str = ""
    unspecified: tuple[str, ...] = ()

    def describe(self) -> str:
        return f"{self.algorithm} {self.options}" if self.options else f"{self.algorithm} (defaults)"


# The report's GA (ch. 4.2): population 4n, uniform initialisation in [-1, 1], tournament
# elimination of half the population, barycentric cross-over with lambda ~ U[0.5, 1.4],
# Gaussian mutation with the covariance of the nearest neighbours. No isotropic floor and
# no elitism option: the report has neither, and the tournament never loses the single best,
# so the best is kept by construction. Elitism 1 would still change the run, not only its
# random draws: it changes who else survives (ga.py _select: with elitism 0 an element drawn
# against the best is always eliminated; with elitism 1 the best is out of the tournaments).
REPORT_GA = Method(
    "ga", {"min_sigma": 0.0, "elitism": 0}, "report",
    note="the report's GA (ch. 4.2): population 4n, tournament elimination of half, barycentric "
         "cross-over lambda ~ U[0.5, 1.4], Gaussian mutation with the covariance of the nearest neighbours; "
         "no mutation floor; the best is kept by construction (it never loses a tournament), so no elitism "
         "option is needed; survivors keep their fitness, as ch. 4.2 says (its ch. 5.3 counts imply otherwise: "
         "see the deviations)",
    unspecified=(
        "how many children are mutated (report: 'some elements'; we: each with probability 0.5)",
        "the scale of the mutation step (we: 1.5 x the neighbours' standard deviation)",
        "how many neighbours (report: 'p-nearest neighbours', p not given; we: n + 1)",
        "whether the two tournament contestants may be the same element (we: never)",
    ),
)
# The report's simplex (ch. 4.3): one point at a time (sequential), as its Algorithm 3.
REPORT_NM = Method(
    "nelder-mead", {"speculative": False}, "report",
    note="the report's simplex (ch. 4.3, Algorithm 3): reflection, expansion, contraction, shrink "
         "('homotetia'), evaluated one point at a time (sequential)",
    unspecified=(
        "the initial simplex (we: a random vertex and edges of 0.5 in random orthogonal directions)",
        "the inside contraction and the tie rules (we: Lagarias et al. 1998, which the listing abbreviates)",
        "what happens after convergence (report: 'until convergence'; we restart around the best point)",
    ),
)

# Table order = run priority: the report's two methods first (its GA-vs-simplex claims),
# then the strongest variant and the baseline, so an interrupted grid has the comparisons
# that matter most.
METHODS: dict[str, Method] = {
    "ga-report": REPORT_GA,
    "nm-report": REPORT_NM,
    "cma-es": Method("cma-es", {}, note="CMA-ES (pycma) with modgait's defaults (docs/optimisers.md)"),
    "random": Method("random", {}, note="uniform random search (the baseline)"),
    "ga-floor": Method("ga", {}, note="modgait's GA defaults: the report's operators plus an isotropic "
                                      "mutation floor (min_sigma 0.05), which is what sets it apart from "
                                      "`ga-report`; its elitism 1 takes the best out of the tournaments, which "
                                      "it would win anyway: the best survives either way, so elitism 1 changes "
                                      "only the random draws and who else survives (without it, an element "
                                      "drawn against the best is always eliminated)"),
    "nm-spec": Method("nelder-mead", {"speculative": True},
                      note="modgait's batched simplex: the four candidate points of an iteration in one batch"),
}
REPORT_METHODS: tuple[str, ...] = tuple(k for k, m in METHODS.items() if m.origin == "report")

# Budgets (evaluations per run). CPG: the report's GA needed 20 generations = 720
# evaluations to converge there (ch. 5.3.2). Fourier and LSM: the report's simplex
# converged on Fourier after ~400 evaluations (ch. 5.3.1); 600 = 1.5 x that shows whether
# ours levels off there, and ends on a generation boundary of the GA (80 + 13 x 40).
BUDGETS: dict[str, int] = {"cpg": 720, "fourier": 600, "lsm": 600}
GRID_SEEDS: tuple[int, ...] = (0, 1, 2, 3, 4)
TUNING_SEEDS: tuple[int, ...] = (100, 101)  # disjoint from GRID_SEEDS
HEADLINE_GENERATIONS = 40  # ch. 5.3.2: "The 40 generation took 12 hours on a 8 processor machine"


def default_duration_s() -> float:
    """The library's trial length (the report: 'about 20 sec of simulation', ch. 4.4)."""
    from modgait.sim.defaults import DEFAULTS

    return float(DEFAULTS.duration_s)


@dataclass(frozen=True)
class GridConfig:
    controllers: tuple[str, ...] = CONTROLLERS
    methods: tuple[str, ...] = tuple(METHODS)
    seeds: tuple[int, ...] = GRID_SEEDS
    budgets: tuple[tuple[str, int], ...] = tuple(BUDGETS.items())
    duration_s: float = field(default_factory=default_duration_s)
    trials: int = 3  # trials per evaluation: the minimum of 3 (ch. 4.1)
    robot: str = "quadruped"
    prefix: str = "cmp"
    headline: bool = True  # the report's GA on the CPG for HEADLINE_GENERATIONS generations
    # past the report: one method on other bodies (CPG, its budget, the same seeds), run last
    robots: tuple[str, ...] = ()
    robot_method: str = "cma-es"

    def __post_init__(self) -> None:
        for name in self.controllers:
            if name not in CONTROLLERS:
                raise ValueError(f"unknown controller {name!r} (choose from {', '.join(CONTROLLERS)})")
        for name in (*self.methods, self.robot_method):
            if name not in METHODS:
                raise ValueError(f"unknown method {name!r} (choose from {', '.join(METHODS)})")
        if any(b < 1 for _, b in self.budgets):
            raise ValueError("budget must be at least 1 evaluation")
        if not self.seeds:
            raise ValueError("at least one seed is needed")
        if not 0 < self.duration_s <= 300:
            raise ValueError("duration_s must be in (0, 300]")

    def budget(self, controller: str) -> int:
        return dict(BUDGETS, **dict(self.budgets))[controller]


@dataclass(frozen=True)
class Cell:
    """One run. ``settings`` = controller settings given explicitly (tuning candidates;
    the grid itself runs on the library defaults); ``tag`` names them in the run name.

    The executor (``execute``) and the export use a cell only through ``name``,
    ``algorithm``, ``options``, ``origin``, ``problem()`` and ``spec()``, so another
    experiment's cells (``study.StudyCell``) run and export the same way."""

    controller: str
    method: str
    seed: int
    budget: int
    duration_s: float
    trials: int
    robot: str
    prefix: str = "cmp"
    settings: tuple[tuple[str, Any], ...] = ()
    tag: str = ""

    @property
    def name(self) -> str:
        duration = f"{self.duration_s:g}".replace(".", "p")
        tag = f"-{self.tag}" if self.tag else ""
        return (
            f"{self.prefix}-{self.robot}-{self.controller}{tag}-{self.method}-s{self.seed}"
            f"-b{self.budget}-d{duration}-t{self.trials}"
        )

    @property
    def algorithm(self) -> str:
        return METHODS[self.method].algorithm

    @property
    def options(self) -> dict[str, Any]:
        return dict(METHODS[self.method].options)

    @property
    def origin(self) -> str:
        """Whose method it is (``Method.origin``), for the exported rows."""
        return METHODS[self.method].origin

    @property
    def held_out_grounds(self) -> dict[str, dict[str, Any]]:
        """Where the executor has the server's workers validate the finished run's best vector:
        ground name -> patch of the run's problem. None for the grid's cells: their held-out
        scores are the export's (``validate.held_out``)."""
        return {}

    def problem(self) -> dict[str, Any]:
        return {
            "kind": "locomotion",
            "robot": {"preset": self.robot},
            "controller": {"type": self.controller, **dict(self.settings)},
            "sim": {"duration_s": self.duration_s},
        }

    def spec(self) -> dict[str, Any]:
        """The body of POST /runs for this cell. Its problem goes with every default written
        out: the server fills what a problem leaves out with the defaults of new runs (a real
        servo, sim.problem.new_problem), and this grid is the study it was when it ran."""
        from modgait.sim.problem import resolved_problem
        from modgait.taskmanager.driver import run_spec

        return run_spec(
            resolved_problem(self.problem()),
            algorithm=self.algorithm,
            options=self.options,
            max_evaluations=self.budget,
            trials=self.trials,
            aggregate="min",
            seed=self.seed,
            name=self.name,
        )


def generations_budget(problem: dict[str, Any], method: str, generations: int) -> int:
    """Evaluations of `generations` generations of a GA method on `problem`: the first
    generation evaluates the whole population, every later one only the children."""
    from modgait.sim.problem import parse_problem
    from modgait.taskmanager.optimisers import make_optimiser

    opt = make_optimiser(METHODS[method].algorithm, parse_problem(problem).dimension, 0,
                         METHODS[method].options)
    population = opt.population_size  # type: ignore[attr-defined]
    return population + (generations - 1) * (population - population // 2)


def headline_cell(config: GridConfig) -> Cell:
    """The report's headline experiment: its GA on the CPG for 40 generations."""
    base = Cell("cpg", "ga-report", 0, 1, config.duration_s, config.trials, config.robot, config.prefix,
                tag=f"{HEADLINE_GENERATIONS}gen")
    budget = generations_budget(base.problem(), "ga-report", HEADLINE_GENERATIONS)
    return Cell("cpg", "ga-report", 0, budget, config.duration_s, config.trials, config.robot, config.prefix,
                tag=f"{HEADLINE_GENERATIONS}gen")


def prefix_cell(config: GridConfig) -> Cell | None:
    """The grid cell whose run is the first evaluations of the headline run, or None.

    The headline run and the grid's ``ga-report`` seed-0 CPG cell have the same problem,
    options and seed; neither the GA's asks nor the trial seeds (derived from run seed,
    evaluation index and trial) depend on the budget, and the driver cuts a population
    only at the very end. When the CPG budget ends on a generation boundary (720 = 48 +
    28 x 24) the cell's run would repeat the headline's first evaluations exactly, so it
    is not run again: its evaluations are those of the headline run (split_prefix_runs).
    Whether the headline run exists is the caller's question (`cells`).
    """
    if not ("cpg" in config.controllers and "ga-report" in config.methods and 0 in config.seeds):
        return None
    head = headline_cell(config)
    population = generations_budget(head.problem(), "ga-report", 1)
    children = population - population // 2
    budget = config.budget("cpg")
    if budget > head.budget or budget < population or (budget - population) % children:
        return None
    return Cell("cpg", "ga-report", 0, budget, config.duration_s, config.trials, config.robot, config.prefix)


def cells(config: GridConfig, *, runnable: bool = False, headline_finished: bool = False) -> list[Cell]:
    """Every run of the grid, in the order they are run: the headline run, then per
    controller the methods two at a time (in table order), all seeds of a pair before
    the next pair, so an interrupted grid has whole comparisons of the leading methods.

    ``runnable=True`` leaves out the cell that is a prefix of the headline run whenever
    that run is made anyway: when the headline is part of the grid, or (``headline_finished``)
    when a finished headline run already exists, e.g. for a grid run without the headline."""
    out: list[Cell] = []
    if config.headline and "cpg" in config.controllers:
        out.append(headline_cell(config))
    skip = prefix_cell(config) if runnable and (config.headline or headline_finished) else None
    for controller in config.controllers:
        for k in range(0, len(config.methods), 2):
            for seed in config.seeds:
                for method in config.methods[k:k + 2]:
                    cell = Cell(controller, method, seed, config.budget(controller), config.duration_s,
                                config.trials, config.robot, config.prefix)
                    if cell != skip:
                        out.append(cell)
    for robot in config.robots:
        for seed in config.seeds:
            out.append(Cell("cpg", config.robot_method, seed, config.budget("cpg"), config.duration_s, config.trials,
                            robot, config.prefix))
    return out


# -- the tuning pass ---------------------------------------------------------------------

# Candidate settings per controller: the frequency (range) and, where the controller has
# one, its scale parameter. Four candidates for every controller (the first is the
# setting the grid used before the pass), so every controller gets the same effort.
TUNING_CANDIDATES: dict[str, dict[str, dict[str, Any]]] = {
    "cpg": {
        "f1-2p5": {"freq_min_hz": 1.0, "freq_max_hz": 2.5},
        "f0p2-2": {"freq_min_hz": 0.2, "freq_max_hz": 2.0},
        "f0p5-3": {"freq_min_hz": 0.5, "freq_max_hz": 3.0},
        "f1p5-3": {"freq_min_hz": 1.5, "freq_max_hz": 3.0},
    },
    "fourier": {
        "f1": {"frequency_hz": 1.0},
        "f0p5": {"frequency_hz": 0.5},
        "f1p5": {"frequency_hz": 1.5},
        "f2": {"frequency_hz": 2.0},
    },
    "lsm": {
        "f1-w2": {"frequency_hz": 1.0, "weight_scale": 2.0},
        "f1-w4": {"frequency_hz": 1.0, "weight_scale": 4.0},
        "f2-w2": {"frequency_hz": 2.0, "weight_scale": 2.0},
        "f2-w4": {"frequency_hz": 2.0, "weight_scale": 4.0},
    },
}
# Random search: the same for every controller and neutral between the compared
# learners (at this budget every population method is still in its random first
# generation anyway: 48 on the CPG, 80 on Fourier and LSM).
TUNING_METHOD = "random"


@dataclass(frozen=True)
class TuningConfig:
    controllers: tuple[str, ...] = CONTROLLERS
    seeds: tuple[int, ...] = TUNING_SEEDS
    budget: int = 48  # = one GA population on the CPG; 4 candidates x 2 seeds per controller
    duration_s: float = field(default_factory=default_duration_s)
    trials: int = 3
    robot: str = "quadruped"
    prefix: str = "tune"

    def __post_init__(self) -> None:
        clash = set(self.seeds) & set(GRID_SEEDS)
        if clash:
            raise ValueError(f"tuning seeds {sorted(clash)} are grid seeds; tuning must use other seeds")
        for name in self.controllers:
            if name not in CONTROLLERS:
                raise ValueError(f"unknown controller {name!r}")
        if self.budget < 1 or not self.seeds:
            raise ValueError("a tuning pass needs a budget and seeds")


def tuning_cells(config: TuningConfig) -> list[Cell]:
    """Every candidate of every controller on every tuning seed, controller by controller
    (CPG first: its winner is the default the headline run and the first grid cells need)."""
    return [Cell(controller, TUNING_METHOD, seed, config.budget, config.duration_s, config.trials, config.robot,
                 config.prefix, tuple(sorted(settings.items())), tag)
            for controller in config.controllers for seed in config.seeds
            for tag, settings in TUNING_CANDIDATES[controller].items()]


def _index(row: dict[str, Any]) -> int:
    return int(row["index"])


def split_prefix_runs(rows: list[dict[str, Any]], metas: list[dict[str, Any]]
                      ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """An export's evaluation rows and run records with every ``run`` value naming one run.

    The grid's `ga-report` CPG seed-0 cell is the first evaluations of the headline run
    (``prefix_cell``): its rows are the headline's first `budget` rows under the cell's
    name, marked ``derived_from``. An unfinished run the cell made of its own (a grid
    started without the headline run) keeps its rows under ``<cell>-separate`` (kind
    ``separate``): listed, never counted. A cell that ran to its end on its own is left
    as it is. The export applies it (``modgait.experiment.export``), so the committed files
    hold its result and are read as they are; idempotent."""

    by_run: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        by_run.setdefault(row["run"], []).append(row)
    meta_by = {m["run"]: m for m in metas}
    for name, mine in list(by_run.items()):
        first = mine[0]
        if first.get("kind") != "headline" or first.get("tag") != f"{HEADLINE_GENERATIONS}gen":
            continue
        cell = prefix_cell(GridConfig(duration_s=float(first["problem"]["sim"]["duration_s"]),
                                      trials=int(first["trials_per_evaluation"]), robot=first.get("robot", "")))
        if cell is None:
            continue
        own = by_run.get(cell.name)
        if own is not None and (own[0].get("derived_from") or (meta_by.get(cell.name) or {}).get("status")
                                == RunStatus.FINISHED):
            continue  # already split, or the cell ran to its end on its own: that run counts
        prefix = sorted(mine, key=_index)[:cell.budget]
        if len(prefix) < cell.budget or any(r["trials"] and any(t.get("fitness") is None for t in r["trials"])
                                            for r in prefix):
            continue  # the headline has not got that far yet
        if own is not None:
            separate = cell.name + SEPARATE_SUFFIX
            own = sorted(own, key=_index)
            repeats = len(own) <= len(prefix) and all(
                a["params"] == b["params"] and (a["fitness"] is None or a["fitness"] == b["fitness"])
                for a, b in zip(own, prefix, strict=False))
            by_run[separate] = [dict(r, run=separate, kind="separate") for r in own]
            own_meta = meta_by.pop(cell.name, {"run": cell.name})
            meta_by[separate] = dict(own_meta, run=separate, kind="separate", superseded_by=name,
                                     repeats_prefix=repeats, cell=cell.name)
        by_run[cell.name] = [dict(r, run=cell.name, kind="grid", budget=cell.budget, tag="", derived_from=name)
                             for r in prefix]
        workers = sorted({t["worker_id"] for r in prefix for t in r["trials"] if t.get("worker_id")})
        meta_by[cell.name] = dict(meta_by.get(name, {}), run=cell.name, kind="grid", status=str(RunStatus.FINISHED),
                                  evaluations=cell.budget, workers=workers, derived_from=name)
    out_rows = [r for name in by_run for r in by_run[name]]
    return out_rows, list(meta_by.values())
