"""The comparison grid: which runs make up an experiment and how each one is named.

A cell is (controller, method); each cell is run once per seed at one equal budget of
evaluations. Run names are deterministic (``cmp-cpg-ga-s0-b300-d10``) and encode
everything that changes a run's result besides the method's options, so rerunning the
same command finds the runs it already made and reuses or resumes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

CONTROLLERS: tuple[str, ...] = ("fourier", "cpg", "lsm")

# method label -> (algorithm, options). The four plain labels are the methods with
# their library defaults (docs/optimisers.md); the others are the "push past the report"
# variants, run on the CPG only unless asked otherwise.
METHODS: dict[str, tuple[str, dict[str, Any]]] = {
    "ga": ("ga", {}),
    "nelder-mead": ("nelder-mead", {}),
    "random": ("random", {}),
    "cma-es": ("cma-es", {}),
    # The report's GA (ch. 4.2): population 4n, its operators only -- tournament
    # selection, lambda in [0.5, 1.4], mutation with the covariance of the nearest
    # neighbours, no isotropic floor and no elitism beyond the tournament.
    "ga-report": ("ga", {"min_sigma": 0.0, "elitism": 0}),
    # CMA-ES with a larger population and step size: fewer, better-informed updates for a
    # noisy (min-of-three, randomised) fitness, and one IPOP restart if it stalls.
    "cma-es-tuned": ("cma-es", {"popsize": 16, "sigma0": 0.6, "max_restarts": 2}),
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
        return METHODS[self.method][0]

    @property
    def options(self) -> dict[str, Any]:
        return dict(METHODS[self.method][1])

    def problem(self) -> dict[str, Any]:
        return {
            "kind": "locomotion",
            "robot": {"preset": self.robot},
            "controller": {"type": self.controller},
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
