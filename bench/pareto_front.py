"""What a multi-objective run's front costs and what NSGA-II buys.

1. ``protocol.pareto.non_dominated``, which ``GET /runs/{id}/front`` and ``modgait runs
   show`` run on every done evaluation of a run: its time for random points and for the
   worst case, every point on the front (two objectives: a sweep; three: a loop over the
   front so far).
2. ``optuna-nsga2`` against as many uniformly random vectors, on two maximised objectives
   whose optima differ (minus the squared distance to (0.5, ...) and to (-0.5, ...)): the
   hypervolume of each one's front above the reference point (-9, -9) (higher is better), per seed.

    python bench/pareto_front.py
    python bench/pareto_front.py --evaluations 400 --seeds 10
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from modgait.protocol.pareto import non_dominated
from modgait.taskmanager.optimisers import make_optimiser

REFERENCE = (-9.0, -9.0)


def _time_front(label: str, points: list[list[float]]) -> None:
    started = time.perf_counter()
    front = non_dominated(points)
    print(f"  {label:<40} {len(points):>6} points  front {len(front):>6}  {1000 * (time.perf_counter() - started):8.1f} ms")


def front_timings() -> None:
    rng = np.random.default_rng(0)
    print("non_dominated:")
    for n in (1000, 10_000):
        _time_front("2 objectives, random", rng.uniform(size=(n, 2)).tolist())
        x = rng.uniform(size=n)
        _time_front("2 objectives, all on the front", np.column_stack([x, 1.0 - x]).tolist())
        _time_front("3 objectives, random", rng.uniform(size=(n, 3)).tolist())
    for n in (1000, 10_000):
        p = rng.dirichlet(np.ones(3), size=n)  # on the plane x + y + z = 1: none dominates another
        _time_front("3 objectives, all on the front", p.tolist())


def two(x: np.ndarray) -> list[float]:
    return [-float(np.sum((x - 0.5) ** 2)), -float(np.sum((x + 0.5) ** 2))]


def hypervolume(values: list[list[float]]) -> float:
    """The area the front of `values` dominates above REFERENCE (two maximised objectives)."""
    front = sorted((values[i] for i in non_dominated(values)), key=lambda v: -v[0])
    area, floor = 0.0, REFERENCE[1]
    for f0, f1 in front:  # f0 falling, f1 rising: one horizontal strip per point
        if f1 > floor and f0 > REFERENCE[0]:
            area += (f0 - REFERENCE[0]) * (f1 - floor)
            floor = f1
    return area


def nsga2_against_random(dimension: int, evaluations: int, population: int, seeds: int) -> None:
    print(f"hypervolume, dimension {dimension}, {evaluations} evaluations (NSGA-II population {population}):")
    rows = []
    for seed in range(seeds):
        opt = make_optimiser("optuna-nsga2", dimension, seed, {"population_size": population})
        told: list[list[float]] = []
        while opt.evaluations < evaluations:
            batch = opt.ask()
            values = [two(x) for x in batch]
            opt.tell(batch, values)
            told += values
        uniform = [two(x) for x in np.random.default_rng(seed).uniform(-1.0, 1.0, size=(evaluations, dimension))]
        rows.append((hypervolume(told[:evaluations]), hypervolume(uniform)))
        print(f"  seed {seed}: NSGA-II {rows[-1][0]:7.3f}   random {rows[-1][1]:7.3f}")
    print(f"  median: NSGA-II {statistics.median(r[0] for r in rows):7.3f}   "
          f"random {statistics.median(r[1] for r in rows):7.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dimension", type=int, default=6)
    parser.add_argument("--evaluations", type=int, default=240)
    parser.add_argument("--population", type=int, default=12)
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    front_timings()
    nsga2_against_random(args.dimension, args.evaluations, args.population, args.seeds)


if __name__ == "__main__":
    main()
