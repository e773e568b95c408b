"""Fourier-series controller (report ch. 1/3): each joint angle is a truncated Fourier series.

theta_j(t) = h_j * (c_j / 2 + (1/H) sum_k (a_jk cos(2 pi k f t) + b_jk sin(2 pi k f t)))

Parameter layout per DoF j (blocks of 1 + 2H): [c_j, a_j1, b_j1, ..., a_jH, b_jH].
"""

from __future__ import annotations

import numpy as np
from modgait.sim.controllers.spec import FourierSpec


class FourierController:
    uses_feedback = False

    def __init__(
        self, spec: FourierSpec, params: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> None:
        self.n_dofs = len(lower)
        h = spec.harmonics
        block = params.reshape(self.n_dofs, 1 + 2 * h)
        half = (upper - lower) / 2.0
        mid = (upper + lower) / 2.0
        self._lower, self._upper = lower, upper
        self._offset = mid + half * block[:, 0] / 2.0
        # a cos + b sin = Re((a - i b) exp(i w t))
        self._c = (half[:, None] * (block[:, 1::2] - 1j * block[:, 2::2]) / h).T  # (H, n_dofs)
        self._omega_k = 2.0 * np.pi * spec.frequency_hz * np.arange(1, h + 1)
        self._t = 0.0

    def targets_at(self, t: float | np.ndarray) -> np.ndarray:
        """Targets at time(s) ``t``: shape (n_dofs,) or (len(t), n_dofs)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        rot = np.exp(1j * tt[:, None] * self._omega_k[None, :])  # (T, H)
        theta = self._offset[None, :] + (rot @ self._c).real
        theta = np.minimum(np.maximum(theta, self._lower), self._upper)
        return theta[0] if np.ndim(t) == 0 else theta

    def initial_targets(self) -> np.ndarray:
        self._t = 0.0
        return self.targets_at(0.0)

    def step(self, dt: float, qd: np.ndarray | None = None) -> np.ndarray:
        self._t += dt
        return self.targets_at(self._t)

    def plan_targets(self, periods: np.ndarray) -> np.ndarray:
        times = self._t + np.cumsum(periods)
        self._t = float(times[-1]) if len(times) else self._t
        return self.targets_at(times)
