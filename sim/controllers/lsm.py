"""Liquid state machine / echo-state reservoir controller (report ch. 3.3).

A fixed random reservoir of N tanh units runs in continuous time,
tau dx/dt = -x + tanh(W_r x), integrated with RK4 over each control period (so the
signal does not depend on the control rate). Joint angles are
theta = (pi/2) tanh(W_o x), clipped to the joint ranges; W_o (n_dofs x N) is learned.

The reservoir is built from ``reservoir_seed`` (and N) only, so every worker builds
the same one. Candidates W_r = rho W0 / spectral_radius(W0) with W0 ~ N(0, 1) are drawn
until one keeps oscillating: its unstable modes at the origin are complex (no real
eigenvalue above 1, so no stable non-zero fixed point appears) and a simulated run of 30
periods still has a clear swing in its last third. tau is set from the dominant complex
eigenvalue so the oscillation runs at about ``frequency_hz``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from modgait.sim.controllers.spec import LSMSpec

_MAX_CANDIDATES = 500


@lru_cache(maxsize=32)
def reservoir(
    neurons: int, spectral_radius: float, frequency_hz: float, seed: int
) -> tuple[np.ndarray, np.ndarray, float]:
    """(W_r, x0, tau) of the reservoir; deterministic in its arguments."""
    rng = np.random.default_rng([seed, neurons])
    for _ in range(_MAX_CANDIDATES):
        w0 = rng.normal(size=(neurons, neurons))
        x0 = rng.uniform(-0.5, 0.5, size=neurons)
        eig = np.linalg.eigvals(w0)
        w = spectral_radius * w0 / np.max(np.abs(eig))
        eig = eig * spectral_radius / np.max(np.abs(eig))
        unstable = eig[eig.real > 1.0]
        if unstable.size == 0 or np.any(np.abs(unstable.imag) < 1e-9):
            continue
        lead = unstable[np.argmax(unstable.real)]
        tau = abs(lead.imag) / (2.0 * np.pi * frequency_hz)
        if _keeps_oscillating(w, x0, tau, frequency_hz):
            return w, x0, tau
    raise RuntimeError(
        f"no oscillating reservoir found for seed {seed}, {neurons} neurons"
    )  # pragma: no cover


def run_reservoir(w: np.ndarray, x0: np.ndarray, tau: float, dt: float, steps: int) -> np.ndarray:
    """States after each of ``steps`` RK4 steps of length dt: shape (steps, N)."""
    out = np.empty((steps, len(x0)))
    x = x0.copy()
    for i in range(steps):
        x = _rk4(w, x, tau, dt)
        out[i] = x
    return out


def _rk4(w: np.ndarray, x: np.ndarray, tau: float, dt: float) -> np.ndarray:
    k1 = (np.tanh(w @ x) - x) / tau
    k2 = (np.tanh(w @ (x + 0.5 * dt * k1)) - (x + 0.5 * dt * k1)) / tau
    k3 = (np.tanh(w @ (x + 0.5 * dt * k2)) - (x + 0.5 * dt * k2)) / tau
    k4 = (np.tanh(w @ (x + dt * k3)) - (x + dt * k3)) / tau
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@lru_cache(maxsize=8)
def _cached_run(key: tuple[int, float, float, int], x_start: bytes, periods: bytes) -> np.ndarray:
    w, _, tau = reservoir(*key)
    x = np.frombuffer(x_start, dtype=float).copy()
    dts = np.frombuffer(periods, dtype=float)
    out = np.empty((len(dts), len(x)))
    for i, dt in enumerate(dts):
        x = _rk4(w, x, tau, float(dt))
        out[i] = x
    out.setflags(write=False)
    return out


def _keeps_oscillating(w: np.ndarray, x0: np.ndarray, tau: float, frequency_hz: float) -> bool:
    period = 1.0 / frequency_hz
    dt = period / 50.0
    states = run_reservoir(w, x0, tau, dt, 30 * 50)
    tail = states[-500:]
    swing = tail.max(axis=0) - tail.min(axis=0)
    return bool(np.all(np.isfinite(tail)) and swing.max() > 0.2)


class LSMController:
    uses_feedback = False

    def __init__(
        self, spec: LSMSpec, params: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> None:
        self.n_dofs = len(lower)
        self._w, self._x0, self._tau = reservoir(
            spec.neurons, spec.spectral_radius, spec.frequency_hz, spec.reservoir_seed
        )
        self._key = (spec.neurons, spec.spectral_radius, spec.frequency_hz, spec.reservoir_seed)
        self._wo = spec.weight_scale * params.reshape(self.n_dofs, spec.neurons)
        self._lower, self._upper = lower, upper
        self._x = self._x0.copy()

    def _theta(self) -> np.ndarray:
        return np.clip((np.pi / 2.0) * np.tanh(self._wo @ self._x), self._lower, self._upper)

    def initial_targets(self) -> np.ndarray:
        self._x = self._x0.copy()
        return self._theta()

    def step(self, dt: float, qd: np.ndarray | None = None) -> np.ndarray:
        self._x = _rk4(self._w, self._x, self._tau, dt)
        return self._theta()

    def plan_targets(self, periods: np.ndarray) -> np.ndarray:
        # the reservoir does not depend on W_o: its run is shared by every trial of the
        # same schedule in this process, the readout is one matrix product
        states = _cached_run(
            self._key, self._x.tobytes(), np.asarray(periods, dtype=float).tobytes()
        )
        if len(states):
            self._x = states[-1].copy()
        theta = (np.pi / 2.0) * np.tanh(states @ self._wo.T)
        return np.minimum(np.maximum(theta, self._lower), self._upper)
