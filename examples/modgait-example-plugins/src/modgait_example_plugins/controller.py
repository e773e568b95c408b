"""``example-sine``: the controller contract of modgait.

Contract (docs/plugins.md): the plugin object has

* ``options_model``: the controller's *spec*, a pydantic model of its options (the
  problem's ``{"type": "example-sine", ...options}``); its instances have
  ``dimension(layout)``, the length of the parameter vector for a robot
  (``layout.n_dofs``, ``layout.joint_ranges()``, ``layout.edges``...), and optionally
  ``parameter_names(layout)``, one name per parameter (else ``p0``, ``p1``, ...). The
  server loads this module to validate problems: keep physics imports out of it.
* ``make(spec, params, layout)`` -> a stateful controller with ``n_dofs``,
  ``uses_feedback``, ``initial_targets()``, ``step(dt, qd)`` and ``plan_targets(periods)``
  (joint targets in radians, inside the joint ranges), deterministic in its inputs.
  ``params`` arrive checked: the right length, finite, clipped to [-1, 1].

Here: theta_j(t) = mid_j + h_j (o_j / 2 + a_j sin(2 pi f t + pi p_j)) per joint j, with
learned (a_j, o_j, p_j) and the frequency f of the options; dimension 3 n_dofs.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class SineSpec(BaseModel):
    """Options of the sine controller."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    frequency_hz: float = Field(1.5, gt=0.0, le=5.0, description="Frequency of every joint's sine.")

    def dimension(self, layout: Any) -> int:
        return 3 * int(layout.n_dofs)

    def parameter_names(self, layout: Any) -> list[str]:
        """Optional: what each parameter controls, in vector order (else p0, p1, ...)."""
        return [f"{what}.{dof.name}" for dof in layout.dofs for what in ("amplitude", "offset", "phase")]


class SineController:
    uses_feedback = False

    def __init__(self, spec: SineSpec, params: np.ndarray, layout: Any) -> None:
        lower, upper = layout.joint_ranges()
        self.n_dofs = len(lower)
        block = np.asarray(params, dtype=float).reshape(self.n_dofs, 3)
        half, mid = (upper - lower) / 2.0, (upper + lower) / 2.0
        self._amplitude = half * (block[:, 0] + 1.0) / 2.0
        self._offset = mid + half * block[:, 1] / 2.0
        self._phase = np.pi * block[:, 2]
        self._omega = 2.0 * np.pi * spec.frequency_hz
        self._lower, self._upper = lower, upper
        self._t = 0.0

    def _at(self, t: np.ndarray) -> np.ndarray:
        theta = self._offset + self._amplitude * np.sin(self._omega * t[:, None] + self._phase)
        return np.clip(theta, self._lower, self._upper)

    def initial_targets(self) -> np.ndarray:
        self._t = 0.0
        return self._at(np.zeros(1))[0]

    def step(self, dt: float, qd: np.ndarray | None = None) -> np.ndarray:
        self._t += dt
        return self._at(np.array([self._t]))[0]

    def plan_targets(self, periods: np.ndarray) -> np.ndarray:
        times = self._t + np.cumsum(periods)
        if len(times):
            self._t = float(times[-1])
        return self._at(times).reshape(len(periods), self.n_dofs)


class _Plugin:
    options_model = SineSpec
    summary = "Example plugin: one sine per joint (amplitude, offset, phase learned)."

    @staticmethod
    def make(spec: SineSpec, params: np.ndarray, layout: Any) -> SineController:
        return SineController(spec, params, layout)


plugin = _Plugin()
