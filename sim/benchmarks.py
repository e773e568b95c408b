"""Benchmark functions for testing optimisers fast (no physics).

Parameters p in [-1, 1]^n are mapped to each function's usual domain, x = scale * p:

===========  ==============  ===========================  ===========================
function     scale (domain)  f(x)                         optimum (f = 0)
===========  ==============  ===========================  ===========================
sphere       5.12            sum x_i^2                    p = 0
rosenbrock   2.048           sum 100 (x_i+1 - x_i^2)^2    p = 1/2.048 (x = 1)
                             + (1 - x_i)^2
rastrigin    5.12            10 n + sum (x_i^2            p = 0
                             - 10 cos(2 pi x_i))
===========  ==============  ===========================  ===========================

The fitness is -f (maximised). For n = 1, rosenbrock has no pair terms and is (1 - x)^2.
"""

from __future__ import annotations

import numpy as np

SCALE: dict[str, float] = {"sphere": 5.12, "rosenbrock": 2.048, "rastrigin": 5.12}


def to_domain(function: str, params: np.ndarray) -> np.ndarray:
    return SCALE[function] * np.asarray(params, dtype=float)


def value(function: str, params: np.ndarray) -> float:
    """f(x) of the mapped parameters (>= 0, 0 at the optimum)."""
    x = to_domain(function, params)
    if function == "sphere":
        return float(np.sum(x * x))
    if function == "rosenbrock":
        return (
            float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2) + np.sum((1.0 - x[:-1]) ** 2))
            if x.size > 1
            else float((1.0 - x[0]) ** 2)
        )
    if function == "rastrigin":
        return float(10.0 * x.size + np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x)))
    raise ValueError(f"unknown benchmark function {function!r}")


def optimum(function: str, dimension: int) -> np.ndarray:
    """The parameter vector (in [-1, 1]) where f = 0."""
    x_opt = 1.0 if function == "rosenbrock" else 0.0
    return np.full(dimension, x_opt / SCALE[function])
