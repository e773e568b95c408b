"""Benchmark problems: values, optimum, the evaluate entry point."""

from __future__ import annotations

import math

import numpy as np
import pytest
from modgait.sim import benchmarks

from modgait import sim


@pytest.mark.parametrize("function", ["sphere", "rosenbrock", "rastrigin"])
@pytest.mark.parametrize("dimension", [1, 2, 10, 1000])
def test_optimum_is_zero(function: str, dimension: int) -> None:
    x = benchmarks.optimum(function, dimension)
    assert np.all(np.abs(x) <= 1.0)
    assert benchmarks.value(function, x) == pytest.approx(0.0, abs=1e-9)
    res = sim.evaluate({"kind": "benchmark", "function": function, "dimension": dimension}, x, 0)
    assert res.fitness == pytest.approx(0.0, abs=1e-9)
    worse = sim.evaluate(
        {"kind": "benchmark", "function": function, "dimension": dimension},
        np.full(dimension, 0.9),
        0,
    )
    assert worse.fitness < -1e-3


def test_known_values() -> None:
    assert benchmarks.value("sphere", np.ones(3)) == pytest.approx(3 * 5.12**2)
    # rosenbrock at x = 0: sum of (1 - 0)^2 over n - 1 terms
    assert benchmarks.value("rosenbrock", np.zeros(4)) == pytest.approx(3.0)
    x = np.array([0.5, -0.25]) * 2.048
    expected = 100 * (x[1] - x[0] ** 2) ** 2 + (1 - x[0]) ** 2
    assert benchmarks.value("rosenbrock", np.array([0.5, -0.25])) == pytest.approx(expected)
    # rastrigin at integer points x = 1: 10 n + sum(1 - 10) + 10 n ... = n
    p = np.full(5, 1 / 5.12)
    assert benchmarks.value("rastrigin", p) == pytest.approx(5.0)


def test_evaluate_benchmark_fitness_is_negated_and_seed_free() -> None:
    prob = {"kind": "benchmark", "function": "sphere", "dimension": 2}
    a = sim.evaluate(prob, [0.5, 0.5], 1)
    b = sim.evaluate(prob, [0.5, 0.5], 99)
    assert a.fitness == b.fitness == pytest.approx(-2 * 2.56**2)
    assert a.metrics["value"] == pytest.approx(-a.fitness)
    assert math.isfinite(a.fitness)


def test_evaluate_benchmark_bad_params() -> None:
    prob = {"kind": "benchmark", "function": "sphere", "dimension": 3}
    with pytest.raises(ValueError, match="expected 3 values, got 2"):
        sim.evaluate(prob, [0.0, 0.0], 0)
    with pytest.raises(ValueError, match="not finite"):
        sim.evaluate(prob, [0.0, float("nan"), 0.0], 0)
    # out-of-range values are clipped to the box, not an error
    assert sim.evaluate(prob, [5.0, 0, 0], 0).fitness == pytest.approx(-(5.12**2))
