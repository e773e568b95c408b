"""The comparison grid: which runs make up an experiment and how each one is named.

A cell is (controller, method); each cell is run once per seed at one equal budget of
evaluations. Run names are deterministic (``cmp-cpg-ga-s0-b300-d10``) and encode
everything that changes a run's result besides the method's options, so rerunning the
same command finds the runs it already made and reuses or resumes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

CONTROLLERS: tuple[str, ...] = ("fourier", "cpg", "lsm")

@dataclass(frozen=True)
class Method:
    """A learning method of the grid: an optimiser with options, and the controller
    settings it runs on where they differ from the library defaults (per controller type)."""

    algorithm: str
    options: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, dict[str, Any]] = field(default_factory=dict)
    note: str = ""  # what it is and why, for the report

    def describe(self) -> str:
        parts = [self.algorithm, str(self.options) if self.options else "(defaults)"]
        parts += [f"on {kind} {opts}" for kind, opts in self.controller.items()]
        return " ".join(parts)


# The CPG parameterisation modgait had before the tuning pass (bench/tune_push.py):
# the report states no frequency range, this was ours. The report-era baseline keeps it.
REPORT_ERA_CPG: dict[str, Any] = {"freq_min_hz": 0.2, "freq_max_hz": 2.0}
_DEFAULTS_NOTE = "modgait's defaults (docs/optimisers.md) on the tuned default CPG (1-2.5 Hz, docs/sim.md)"

# The four plain labels are the methods with their library defaults (docs/optimisers.md);
# the others are the "push past the report" variants, run on the CPG only unless asked.
METHODS: dict[str, Method] = {
    "ga": Method("ga", note=_DEFAULTS_NOTE + "; the GA's mutation floor and scale are tuned defaults"),
    "nelder-mead": Method("nelder-mead", note=_DEFAULTS_NOTE),
    "random": Method("random", note=_DEFAULTS_NOTE),
    "cma-es": Method("cma-es", note=_DEFAULTS_NOTE),
    # The report's winner (ch. 4.2, 5.3): its GA with its operators only -- population
    # 4n, tournament selection, lambda in [0.5, 1.4], mutation with the covariance of the
    # nearest neighbours, no isotropic floor, no elitism beyond the tournament -- on the
    # CPG as it was before any tuning.
    "ga-report": Method(
        "ga", {"min_sigma": 0.0, "elitism": 0}, {"cpg": REPORT_ERA_CPG},
        note="the report's winner: its GA with its own operators only (population 4n, tournament, "
             "lambda in [0.5, 1.4], nearest-neighbour covariance mutation; no mutation floor, no elitism) "
             "on the CPG as modgait had it before tuning (0.2-2 Hz)"),
    # A hand-picked CMA-ES (larger population and step size, IPOP restarts) on the
    # report-era CPG: what the first session tried before the tuning pass.
    "cma-es-tuned": Method(
        "cma-es", {"popsize": 16, "sigma0": 0.6, "max_restarts": 2}, {"cpg": REPORT_ERA_CPG},
        note="a hand-picked CMA-ES (larger population and step size) on the report-era CPG, tried "
             "before the tuning pass; no search behind it"),
}
BASE_METHODS: tuple[str, ...] = ("ga", "nelder-mead", "random", "cma-es")
PUSH_METHODS: tuple[str, ...] = ("ga-report", "cma-es-tuned")


@dataclass(frozen=True)
class GridConfig:
    controllers: tuple[str, ...] = CONTROLLERS
    methods: tuple[str, ...] = BASE_METHODS
    seeds: tuple[int, ...] = (0, 1)
    budget: int = 300  # evaluations per run
    duration_s: float = 10.0  # controlled run time of one trial
    trials: int = 3  # trials per evaluation (min of three, as the report)
    robot: str = "quadruped"
    push_methods: tuple[str, ...] = ()  # extra methods, on push_controllers only
    push_controllers: tuple[str, ...] = ("cpg",)
    prefix: str = "cmp"
    # a longer "push" comparison at the budget the report's GA needed to converge on the
    # CPG (720 evaluations, ch. 5.3.2): (budget, methods, seeds), None = not run
    long_push: tuple[int, tuple[str, ...], tuple[int, ...]] | None = None

    def __post_init__(self) -> None:
        for name in self.controllers + self.push_controllers:
            if name not in CONTROLLERS:
                raise ValueError(f"unknown controller {name!r} (choose from {', '.join(CONTROLLERS)})")
        long_methods = self.long_push[1] if self.long_push else ()
        for name in self.methods + self.push_methods + long_methods:
            if name not in METHODS:
                raise ValueError(f"unknown method {name!r} (choose from {', '.join(METHODS)})")
        if self.budget < 1 or (self.long_push is not None and self.long_push[0] < 1):
            raise ValueError("budget must be at least 1 evaluation")
        if not self.seeds:
            raise ValueError("at least one seed is needed")
        if not 0 < self.duration_s <= 300:
            raise ValueError("duration_s must be in (0, 300]")


@dataclass(frozen=True)
class Cell:
    """One run of the grid."""

    controller: str
    method: str
    seed: int
    budget: int
    duration_s: float
    trials: int
    robot: str
    prefix: str = "cmp"

    @property
    def name(self) -> str:
        duration = f"{self.duration_s:g}".replace(".", "p")
        return (
            f"{self.prefix}-{self.robot}-{self.controller}-{self.method}-s{self.seed}"
            f"-b{self.budget}-d{duration}-t{self.trials}"
        )

    @property
    def algorithm(self) -> str:
        return METHODS[self.method].algorithm

    @property
    def options(self) -> dict[str, Any]:
        return dict(METHODS[self.method].options)

    def problem(self) -> dict[str, Any]:
        controller = METHODS[self.method].controller.get(self.controller, {})
        return {
            "kind": "locomotion",
            "robot": {"preset": self.robot},
            "controller": {"type": self.controller, **controller},
            "sim": {"duration_s": self.duration_s},
        }

    def spec(self) -> dict[str, Any]:
        """The body of POST /runs for this cell."""
        from taskmanager.driver import run_spec

        return run_spec(
            self.problem(),
            algorithm=self.algorithm,
            options=self.options,
            max_evaluations=self.budget,
            trials=self.trials,
            aggregate="min",
            seed=self.seed,
            name=self.name,
        )


def cells(config: GridConfig) -> list[Cell]:
    """Every run of the grid, seed-major so that an interrupted grid has whole seeds
    of every cell done first (a partial grid still compares every cell)."""
    out: list[Cell] = []
    common = dict(budget=config.budget, duration_s=config.duration_s, trials=config.trials,
                  robot=config.robot, prefix=config.prefix)
    for seed in config.seeds:
        for controller in config.controllers:
            for method in config.methods:
                out.append(Cell(controller, method, seed, **common))
    for seed in config.seeds:
        for controller in config.push_controllers:
            for method in config.push_methods:
                cell = Cell(controller, method, seed, **common)
                if cell not in out:
                    out.append(cell)
    if config.long_push is not None:
        budget, methods, seeds = config.long_push
        for seed in seeds:
            for controller in config.push_controllers:
                for method in methods:
                    cell = Cell(controller, method, seed, **{**common, "budget": budget})
                    if cell not in out:
                        out.append(cell)
    return out


def label(cell: Cell, config: GridConfig) -> str:
    """The method's name in tables: ``cma-es``, or ``cma-es@720`` at another budget."""
    return cell.method if cell.budget == config.budget else f"{cell.method}@{cell.budget}"
