"""Every method improves markedly on sphere and Rosenbrock within a fixed budget.

Budgets and thresholds are those documented in docs/optimisers.md; each threshold
sits several times above the worst result measured over seeds 0-4, so the tests
check the methods' quality rather than one lucky seed. Fitness = -f.
"""

from __future__ import annotations

import numpy as np
import pytest
from modgait.taskmanager.optimisers import make_optimiser

# (function, dimension, budget) -> largest acceptable f(best) per method
CASES = {
    ("sphere", 2, 400): {"ga": 1e-3, "nelder-mead": 1e-8, "cma-es": 1e-8},
    ("sphere", 5, 1000): {"ga": 0.1, "nelder-mead": 1e-8, "cma-es": 1e-8},
    ("rosenbrock", 2, 1000): {"ga": 0.05, "nelder-mead": 1e-8, "cma-es": 1e-8},
    # 5-D Rosenbrock has a local minimum (f ~ 3.93) a restarted simplex may keep
    ("rosenbrock", 5, 3000): {"ga": 6.0, "nelder-mead": 5.0, "cma-es": 1e-6},
}


def _run(bench, name: str, fn_name: str, n: int, budget: int, seed: int) -> tuple[float, float]:
    fn = getattr(bench, fn_name)
    opt = make_optimiser(name, n, seed)
    batch = opt.ask()
    opt.tell(batch, [fn(x) for x in batch])
    first = -opt.best[1]
    bench.drive(opt, fn, budget)
    assert opt.evaluations <= budget + 40  # at most one batch over
    return first, -opt.best[1]


@pytest.mark.parametrize("case", sorted(CASES), ids=lambda c: f"{c[0]}-{c[1]}d-{c[2]}")
@pytest.mark.parametrize("seed", [0, 1])
def test_methods_improve_markedly(bench, case: tuple[str, int, int], seed: int) -> None:
    fn_name, n, budget = case
    first, random_final = _run(bench, "random", fn_name, n, budget, seed)
    # random search still gets several times better than its first batch ...
    assert random_final < first / 3
    for name, limit in CASES[case].items():
        start, final = _run(bench, name, fn_name, n, budget, seed)
        # ... and every real method beats it by far, and meets its documented bound
        assert final <= limit, f"{name}: f={final:.3g} > {limit}"
        assert final < random_final, f"{name}: f={final:.3g} vs random {random_final:.3g}"
        assert final < start / 50


@pytest.mark.parametrize(
    ("name", "n", "budget", "options"),
    [
        ("cma-es", 2, 1000, {}),
        ("cma-es", 3, 1500, {}),
        ("cma-es", 5, 3000, {}),
        ("nelder-mead", 2, 1000, {}),
        ("nelder-mead", 3, 1500, {}),
        ("nelder-mead", 4, 2500, {}),
        # restarts around the best can stay in 5-D Rosenbrock's local minimum;
        # random restarts escape it
        ("nelder-mead", 5, 6000, {"restart": "random"}),
    ],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_lands_near_rosenbrock_optimum(
    bench, name: str, n: int, budget: int, options: dict, seed: int
) -> None:
    opt = make_optimiser(name, n, seed, options)
    bench.drive(opt, bench.rosenbrock, budget)
    vector, fitness = opt.best
    assert np.max(np.abs(vector - bench.rosenbrock_optimum(n))) < 1e-3
    assert fitness > -1e-6
