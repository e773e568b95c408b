"""Aggregation of a grid's histories: best-so-far curves, final best per cell (mean and
spread over seeds) and how many evaluations it took to get half way. Pure numpy, no I/O."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from modgait.protocol.status import EvalStatus


@dataclass
class RunHistory:
    """One finished run: fitness of each evaluation in index order (None = failed)."""

    name: str
    controller: str
    method: str
    seed: int
    fitness: list[float | None]
    run_id: str = ""
    best_params: list[float] | None = None
    best_trial_seeds: list[int] = field(default_factory=list)
    best_trial_fitness: list[float | None] = field(default_factory=list)
    trial_wall_s: list[float] = field(default_factory=list)
    problem: dict | None = None  # the run's stored (normalised) problem
    held_out: float | None = None  # mean distance of best_params on held-out trial seeds

    @property
    def best(self) -> float | None:
        finite = [f for f in self.fitness if f is not None and math.isfinite(f)]
        return max(finite) if finite else None


def parse_export_csv(text: str) -> list[float | None]:
    """Fitness per evaluation, in index order, from ``GET /runs/{id}/export?format=csv``."""
    rows = list(csv.DictReader(io.StringIO(text)))
    rows.sort(key=lambda r: int(r["index"]))
    out: list[float | None] = []
    for row in rows:
        value = row.get("fitness") or ""
        out.append(float(value) if row.get("status") == EvalStatus.DONE and value != "" else None)
    return out


def best_so_far(fitness: Sequence[float | None]) -> np.ndarray:
    """best_so_far[k] = best fitness among evaluations 0..k (NaN before the first finite one)."""
    values = np.array([np.nan if f is None or not math.isfinite(f) else f for f in fitness], dtype=float)
    if values.size == 0:
        return values
    filled = np.where(np.isnan(values), -np.inf, values)
    curve = np.maximum.accumulate(filled)
    return np.where(np.isneginf(curve), np.nan, curve)


def evaluations_to_reach(fitness: Sequence[float | None], target: float) -> int | None:
    """How many evaluations (1-based count) until the best so far is >= target; None if never."""
    curve = best_so_far(fitness)
    hit = np.nonzero(np.nan_to_num(curve, nan=-np.inf) >= target)[0]
    return int(hit[0]) + 1 if hit.size else None


def evaluations_to_half_best(fitness: Sequence[float | None]) -> int | None:
    """Evaluations needed to reach half of the run's own final best (a convergence speed);
    None when the best is not positive (half of a non-positive distance means nothing)."""
    finite = [f for f in fitness if f is not None and math.isfinite(f)]
    if not finite or max(finite) <= 0:
        return None
    return evaluations_to_reach(fitness, 0.5 * max(finite))


def mean_std(values: Sequence[float]) -> tuple[float | None, float | None]:
    """Mean and sample standard deviation (ddof 1; 0 for a single value)."""
    if not values:
        return None, None
    arr = np.asarray(values, dtype=float)
    return float(arr.mean()), float(arr.std(ddof=1)) if arr.size > 1 else 0.0


@dataclass
class CellStats:
    controller: str
    method: str
    seeds: list[int]
    finals: list[float]
    final_mean: float | None
    final_std: float | None
    half_own: list[int | None]  # per seed: evaluations to half of its own best
    half_own_mean: float | None
    half_grid: list[int | None]  # per seed: evaluations to half of the grid's best
    curves: list[np.ndarray]  # best-so-far per seed
    held_out: list[float] = field(default_factory=list)  # per seed with one: held-out mean
    held_out_mean: float | None = None
    held_out_std: float | None = None

    @property
    def n(self) -> int:
        return len(self.seeds)

    def evals_to_fraction(self, fraction: float) -> list[int | None]:
        """Per seed: evaluations until the best so far reached `fraction` of that seed's
        final best (0.9 = where the run had nearly converged); None if the best is <= 0."""
        out: list[int | None] = []
        for curve in self.curves:
            finite = curve[~np.isnan(curve)]
            if finite.size == 0 or finite[-1] <= 0:
                out.append(None)
                continue
            hit = np.nonzero(np.nan_to_num(curve, nan=-np.inf) >= fraction * finite[-1])[0]
            out.append(int(hit[0]) + 1)
        return out

    def mean_curve(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mean, min, max) over seeds of the best-so-far curves, up to the shortest one."""
        length = min(len(c) for c in self.curves)
        stack = np.vstack([c[:length] for c in self.curves])
        return np.nanmean(stack, axis=0), np.nanmin(stack, axis=0), np.nanmax(stack, axis=0)


def cell_stats(histories: Iterable[RunHistory], grid_best: float | None = None) -> list[CellStats]:
    """One CellStats per (controller, method) present, in first-seen order. `grid_best`
    defaults to the best fitness over all histories given."""
    runs = list(histories)
    if grid_best is None:
        bests = [r.best for r in runs if r.best is not None]
        grid_best = max(bests) if bests else None
    groups: dict[tuple[str, str], list[RunHistory]] = {}
    for run in runs:
        groups.setdefault((run.controller, run.method), []).append(run)
    out: list[CellStats] = []
    for (controller, method), members in groups.items():
        members.sort(key=lambda r: r.seed)
        finals = [r.best for r in members if r.best is not None]
        half_own = [evaluations_to_half_best(r.fitness) for r in members]
        known = [h for h in half_own if h is not None]
        half_grid = [
            evaluations_to_reach(r.fitness, 0.5 * grid_best) if grid_best is not None and grid_best > 0 else None
            for r in members
        ]
        mean, std = mean_std(finals)
        held = [r.held_out for r in members if r.held_out is not None]
        held_mean, held_std = mean_std(held)
        out.append(CellStats(
            controller, method, [r.seed for r in members], finals, mean, std, half_own,
            float(np.mean(known)) if known else None, half_grid, [best_so_far(r.fitness) for r in members],
            held, held_mean, held_std,
        ))
    return out


def body_length_m(problem: dict) -> float:
    """Longest horizontal extent of the robot in its straight posture (module cells x
    module size), e.g. 0.5 m for the quadruped: the body length speeds are quoted in."""
    from modgait.sim import DEFAULTS
    from modgait.sim.problem import parse_problem

    prob = parse_problem(problem)
    cells = np.array([m.cell for m in prob.layout.modules], dtype=float)
    extent = cells.max(axis=0) - cells.min(axis=0) + 1.0
    return float(max(extent[0], extent[1]) * DEFAULTS.module_size_m)


def body_lengths_per_s(problem: dict, metres: float) -> float:
    """`metres` covered in one trial of `problem`, in its robot's body lengths per second:
    the unit every speed of the report and of experiments/fast-gaits.md is quoted in."""
    return metres / float(problem["sim"]["duration_s"]) / body_length_m(problem)


def busy_seconds(spans: Iterable[tuple[float, float]]) -> float:
    """Length of the union of (start, end) intervals: the time at least one run was
    active, so a grid finished over several sittings is not charged for the pauses."""
    total, end = 0.0, -math.inf
    for a, b in sorted(spans):
        if b <= end:
            continue
        total += b - max(a, end)
        end = b
    return total
