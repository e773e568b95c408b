"""Common interface of the stateful controllers (numpy only)."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Controller(Protocol):
    """Maps time (and optionally measured joint velocities) to joint targets in radians.

    ``initial_targets()`` is the posture held during the settle phase; ``step(dt, qd)``
    advances the controller by one control period ``dt`` (seconds) and returns the new
    targets, already clipped to the joint ranges. ``qd`` are the measured joint
    velocities (rad/s), used only by controllers with sensory feedback.
    """

    n_dofs: int
    uses_feedback: bool

    def initial_targets(self) -> np.ndarray: ...

    def step(self, dt: float, qd: np.ndarray | None = None) -> np.ndarray: ...

    def plan_targets(self, periods: np.ndarray) -> np.ndarray:
        """Targets after each of the given control periods, computed in one go: shape
        (len(periods), n_dofs). Only for controllers without feedback; the result is
        what calling ``step`` once per period would return."""
        ...


def check_params(params: np.ndarray, dimension: int) -> np.ndarray:
    """Validate a parameter vector: right length, finite, in [-1, 1] (clipped)."""
    vec = np.asarray(params, dtype=float).reshape(-1)
    if vec.shape[0] != dimension:
        raise ValueError(f"params: expected {dimension} values, got {vec.shape[0]}")
    if not np.all(np.isfinite(vec)):
        bad = int(np.flatnonzero(~np.isfinite(vec))[0])
        raise ValueError(f"params: value {bad} is not finite ({vec[bad]})")
    return np.clip(vec, -1.0, 1.0)
