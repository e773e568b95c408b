"""Central pattern generator: the EPFL coupled phase oscillators of report ch. 3.2.

One oscillator per DoF, coupled along the body (``RobotLayout.edges``):

    dphi_i/dt = 2 pi f + sum_j w r_j sin(phi_j - phi_i - phi_ij) [+ feedback_i]
    d2r_i/dt2 = a (a/4 (R_i - r_i) - dr_i/dt)         (critically damped, a = 20/s)
    d2x_i/dt2 = a (a/4 (X_i - x_i) - dx_i/dt)
    theta_i   = x_i + r_i cos(phi_i)

with phase biases phi_ij = psi_j - psi_i from learnable per-DoF phases psi (psi_1 = 0),
so the locked state has phi_i - phi_1 = psi_i: any gait with fixed phase lags (trot,
pace, travelling wave) is reachable. The state starts at phi = r = x = 0 (joints
straight) and is integrated with classic RK4 over each control period.

The optional sensory feedback (report eq. 1 with a_phi = ``feedback_gain``) lets the
phase follow the measured joint motion: the phase-velocity error implied by the joint
velocity error, -(qd_real - qd_des) / (r sin phi), regularised near sin phi = 0 and
clipped, so a blocked joint slows its oscillator and, through the coupling, its
neighbours.

Parameters [f, R_1..n, X_1..n, psi_2..n] in [-1, 1] map to f in [freq_min, freq_max],
R_i in [0, h_i], X_i in [-h_i/2, h_i/2], psi_i in [-pi, pi] (h_i = joint half range).
"""

from __future__ import annotations

import numpy as np

from sim.controllers.spec import CPGSpec

_EPS = 0.05  # regularisation of the feedback term near sin(phi) = 0 (rad)
_FB_CLIP = 4.0 * np.pi  # bound on the feedback phase-velocity correction (rad/s)


class CPGController:
    def __init__(
        self,
        spec: CPGSpec,
        params: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        edges: tuple[tuple[int, int], ...],
    ) -> None:
        n = len(lower)
        self.n_dofs = n
        self.uses_feedback = spec.feedback_gain > 0.0
        self._fb_gain = spec.feedback_gain
        half = (upper - lower) / 2.0
        mid = (upper + lower) / 2.0
        p_f, p_r, p_x, p_psi = params[0], params[1 : 1 + n], params[1 + n : 1 + 2 * n], params[1 + 2 * n :]
        self.frequency_hz = spec.freq_min_hz + (p_f + 1.0) / 2.0 * (spec.freq_max_hz - spec.freq_min_hz)
        self._omega = 2.0 * np.pi * self.frequency_hz
        self._R = (p_r + 1.0) / 2.0 * half
        self._X = mid + p_x * half / 2.0
        psi = np.concatenate([[0.0], np.pi * p_psi])
        self._a = spec.convergence_gain
        # coupling matrix W (symmetric, on body edges) and bias matrix B_ij = psi_j - psi_i
        w = np.zeros((n, n))
        for i, j in edges:
            w[i, j] = w[j, i] = spec.coupling_weight
        self._W = w
        self._B = psi[None, :] - psi[:, None]
        self._lower, self._upper = lower, upper
        self.reset()

    def reset(self) -> None:
        # rows: phi, r, dr, x, dx
        self._y = np.zeros((5, self.n_dofs))

    def _deriv(self, y: np.ndarray, fb: np.ndarray | float) -> np.ndarray:
        phi, r, dr, x, dx = y
        coupling = (self._W * r[None, :] * np.sin(phi[None, :] - phi[:, None] - self._B)).sum(axis=1)
        a = self._a
        return np.stack(
            [
                self._omega + coupling + fb,
                dr,
                a * (a / 4.0 * (self._R - r) - dr),
                dx,
                a * (a / 4.0 * (self._X - x) - dx),
            ]
        )

    def _theta(self) -> np.ndarray:
        phi, r, _, x, _ = self._y
        return np.clip(x + r * np.cos(phi), self._lower, self._upper)

    def desired_velocity(self) -> np.ndarray:
        d = self._deriv(self._y, 0.0)
        phi, r = self._y[0], self._y[1]
        return d[3] + d[1] * np.cos(phi) - r * np.sin(phi) * d[0]

    def initial_targets(self) -> np.ndarray:
        self.reset()
        return self._theta()

    def step(self, dt: float, qd: np.ndarray | None = None) -> np.ndarray:
        fb: np.ndarray | float = 0.0
        if self.uses_feedback and qd is not None:
            phi, r = self._y[0], self._y[1]
            s = r * np.sin(phi)
            err = qd - self.desired_velocity()
            fb = np.clip(-self._fb_gain * err * s / (s * s + _EPS * _EPS), -_FB_CLIP, _FB_CLIP)
        y = self._y
        k1 = self._deriv(y, fb)
        k2 = self._deriv(y + 0.5 * dt * k1, fb)
        k3 = self._deriv(y + 0.5 * dt * k2, fb)
        k4 = self._deriv(y + dt * k3, fb)
        self._y = y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return self._theta()
