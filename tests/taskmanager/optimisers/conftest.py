"""Shared helpers for the optimiser tests.

Benchmark functions are defined here (not imported from sim) so that these tests
only exercise the optimisers. Same mapping as sim.benchmarks: p in [-1, 1]^n is
scaled to the usual domain; the fitness is the negated function value (maximised).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from modgait.taskmanager.optimisers import Optimiser

ROSENBROCK_SCALE = 2.048


def sphere(p: np.ndarray) -> float:
    x = 5.12 * np.asarray(p)
    return -float(x @ x)


def rosenbrock(p: np.ndarray) -> float:
    x = ROSENBROCK_SCALE * np.asarray(p)
    return -float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def rosenbrock_optimum(n: int) -> np.ndarray:
    return np.full(n, 1.0 / ROSENBROCK_SCALE)


Fitness = Callable[[np.ndarray], float]


def drive(opt: Optimiser, fn: Fitness, budget: int) -> list[np.ndarray]:
    """Ask/tell until ``budget`` evaluations or done; returns every asked batch."""
    batches = []
    while opt.evaluations < budget and not opt.done:
        batch = opt.ask()
        batches.append(np.array(batch))
        opt.tell(batch, [fn(x) for x in batch])
    return batches


class Bench:
    sphere = staticmethod(sphere)
    rosenbrock = staticmethod(rosenbrock)
    rosenbrock_optimum = staticmethod(rosenbrock_optimum)
    drive = staticmethod(drive)


@pytest.fixture
def bench() -> type[Bench]:
    return Bench
