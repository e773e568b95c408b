"""Central pattern generator: the EPFL coupled phase oscillators of report ch. 3.2.

One oscillator per DoF, coupled along the body (``RobotLayout.edges``):

    dphi_i/dt = 2 pi f + sum_j w r_j sin(phi_j - phi_i - phi_ij) [+ feedback_i]
    d2r_i/dt2 = a (a/4 (R_i - r_i) - dr_i/dt)         (critically damped, a = 20/s)
    d2x_i/dt2 = a (a/4 (X_i - x_i) - dx_i/dt)
    theta_i   = x_i + r_i cos(phi_i)

with phase biases phi_ij = psi_j - psi_i from learnable per-DoF phases psi (psi_1 = 0),
so the locked state has phi_i - phi_1 = psi_i: any gait with fixed phase lags (trot,
pace, walk, travelling wave) is reachable. The state starts at r = x = 0 (joints
straight; amplitudes and offsets then converge smoothly) with the phases at their
biases, and is integrated with classic RK4 over each control period. The coupling pulls
perturbed phases back to the pattern (and spreads the feedback term to neighbours); only
the feedback term perturbs them, so with ``feedback_gain`` 0 the phases stay locked from
the start and the coupling weight changes the targets only at rounding level (~1e-13 rad).

The optional sensory feedback is the report's extra term of eq. 1,
a_phi (qd_real - qd_des) / (r sin phi) with a_phi = ``feedback_gain`` (regularised near
sin phi = 0 and clipped to +-4 pi rad/s): with theta' = -r sin(phi) phi', a joint that
moves slower than commanded (e.g. a leg pushing on the ground) speeds its oscillator up,
and its neighbours through the coupling, as the report describes.

Parameters [f, R_1..n, X_1..n, psi_2..n] in [-1, 1] (with ``shared_offset`` one X for
every DoF) map to f in [freq_min, freq_max],
R_i in [0, h_i], X_i in [-o h_i/2, o h_i/2], psi_i in [-s pi, s pi] (h_i = joint half range;
o = ``offset_span`` and s = ``phase_span``, both 1 by default: with o = 2 the offset spans the
whole joint range, with s = 2 every phase lag is interior to the box).
"""

from __future__ import annotations

import numpy as np
from modgait.sim.controllers.spec import CPGSpec

_EPS = 0.05  # regularisation of the feedback term near sin(phi) = 0 (rad)
_FB_CLIP = 4.0 * np.pi  # bound on the feedback phase-velocity correction (rad/s)
_LOCK_TOL = 1e-10  # rad/s: coupling this small no longer changes the phases
_NO_FEEDBACK = 0.0  # the feedback term of a tick without feedback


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
        k = 1 if spec.shared_offset else n  # offset coordinates
        p_f, p_r, p_x, p_psi = (
            params[0],
            params[1 : 1 + n],
            np.broadcast_to(params[1 + n : 1 + n + k], (n,)),
            params[1 + n + k :],
        )
        self.frequency_hz = float(
            spec.freq_min_hz + (p_f + 1.0) / 2.0 * (spec.freq_max_hz - spec.freq_min_hz)
        )
        self._omega = 2.0 * np.pi * self.frequency_hz
        self.amplitude = (p_r + 1.0) / 2.0 * half
        # the default span keeps the report-era expression (bit-identical targets)
        span = spec.offset_span
        self.offset = mid + p_x * half / 2.0 if span == 1.0 else mid + p_x * (span * half) / 2.0
        self.phase = np.concatenate([[0.0], np.pi * spec.phase_span * p_psi])
        a = spec.convergence_gain
        # (r, dr, R)' = M (r, dr, R): the amplitude (and offset) dynamics are linear, so
        # their RK4 step is exactly the polynomial propagator of M (cached per period)
        self._M = np.array([[0.0, 1.0, 0.0], [-a * a / 4.0, -a, a * a / 4.0], [0.0, 0.0, 0.0]])
        self._props: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        w = np.zeros((n, n))
        for i, j in edges:
            w[i, j] = w[j, i] = spec.coupling_weight
        self._W = w
        # the same matrix as complex numbers: matmul casts W to complex on every call
        # otherwise (the product is the same either way)
        self._W_complex = w.astype(complex)
        self._coupled = bool(edges) and spec.coupling_weight > 0.0
        self._lower, self._upper = lower, upper
        self.reset()

    def reset(self) -> None:
        n = self.n_dofs
        # u = phi - psi: with consistent biases the coupling is
        # sum_j w_ij r_j sin(u_j - u_i) = Im(conj(e_i) (W (r e))_i), e = exp(i u)
        # phases start locked at their biases (phi(0) = psi): starting them equal would put
        # patterns like the walk's equal spacing exactly on an unstable equilibrium of the
        # coupling, where rounding decides which way the phases slip
        self._u = np.zeros(n)
        self._yr = np.stack([np.zeros(n), np.zeros(n), self.amplitude])  # r, dr, R
        self._yx = np.stack([np.zeros(n), np.zeros(n), self.offset])  # x, dx, X
        self._locked = False

    def _propagators(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        if h not in self._props:
            m = self._M
            eye = np.eye(3)
            k1 = m
            k2 = m @ (eye + h / 2 * k1)
            k3 = m @ (eye + h / 2 * k2)
            k4 = m @ (eye + h * k3)
            stages = np.stack([eye, eye + h / 2 * k1, eye + h / 2 * k2, eye + h * k3])[
                :, 0, :
            ]  # r row
            step = eye + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            self._props[h] = (stages, step)
        return self._props[h]

    def _phase_rate(self, u: np.ndarray, r: np.ndarray) -> np.ndarray:
        e = np.exp(1j * u)
        return self._omega + (e.conj() * (self._W_complex @ (r * e))).imag

    def _theta(self) -> np.ndarray:
        theta = self._yx[0] + self._yr[0] * np.cos(self._u + self.phase)
        return np.minimum(np.maximum(theta, self._lower), self._upper)

    def desired_velocity(self) -> np.ndarray:
        u, r = self._u, self._yr[0]
        dphi = self._phase_rate(u, r) if self._coupled else self._omega
        phi = u + self.phase
        return self._yx[1] + self._yr[1] * np.cos(phi) - r * np.sin(phi) * dphi

    def initial_targets(self) -> np.ndarray:
        self.reset()
        return self._theta()

    def step(self, dt: float, qd: np.ndarray | None = None) -> np.ndarray:
        """One classic RK4 step of length dt (phases coupled to the linear r, x stages)."""
        self._advance(dt, qd)
        return self._theta()

    def _advance(self, dt: float, qd: np.ndarray | None = None) -> None:
        stages, prop = self._propagators(dt)
        u = self._u
        if self.uses_feedback and qd is not None:
            phi = u + self.phase
            s = self._yr[0] * np.sin(phi)
            err = qd - self.desired_velocity()
            fb = np.clip(self._fb_gain * err * s / (s * s + _EPS * _EPS), -_FB_CLIP, _FB_CLIP)
            self._locked = False
        else:
            fb = _NO_FEEDBACK
        if self._coupled and not self._locked:
            rs = stages @ self._yr  # r at the four RK4 stages
            rate = self._phase_rate
            if fb is _NO_FEEDBACK:  # adding 0.0 to a rate (never -0.0: omega > 0) changes nothing
                k1 = rate(u, rs[0])
                k2 = rate(u + dt / 2 * k1, rs[1])
                k3 = rate(u + dt / 2 * k2, rs[2])
                k4 = rate(u + dt * k3, rs[3])
            else:
                k1 = rate(u, rs[0]) + fb
                k2 = rate(u + dt / 2 * k1, rs[1]) + fb
                k3 = rate(u + dt / 2 * k2, rs[2]) + fb
                k4 = rate(u + dt * k3, rs[3]) + fb
            self._u = u + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            # once phase-locked with settled amplitudes (and no feedback) every RK4 stage
            # returns omega to within 1e-10 rad/s: skip the coupling from then on
            self._locked = (
                not self.uses_feedback
                and float(np.abs(k1 - self._omega).max()) < _LOCK_TOL
                and float(np.abs(self._yr[1]).max()) < _LOCK_TOL
                and float(np.abs(self._yr[0] - self.amplitude).max()) < _LOCK_TOL
            )
        else:
            self._u = u + dt * (self._omega + fb)
        self._yr = prop @ self._yr
        self._yx = prop @ self._yx

    def plan_targets(self, periods: np.ndarray) -> np.ndarray:
        # the state advances period by period as ``step`` does; the targets, elementwise in
        # it (theta = x + r cos(u + psi), clipped), are then computed for all ticks at once:
        # the same numbers as step's, without a dozen numpy calls per tick. Once the phases
        # are locked (or uncoupled) every tick is the uncoupled update, done in bulk, bit for
        # bit: the phases as one cumulative sum (numpy accumulates in order) and the linear
        # amplitude/offset state until it repeats itself with the periods (_linear_ticks)
        n = len(periods)
        x, r, u = np.empty((n, self.n_dofs)), np.empty((n, self.n_dofs)), np.empty((n, self.n_dofs))
        dts = periods.tolist()
        k = 0
        while k < n and self._coupled and not self._locked:
            self._advance(dts[k])
            x[k], r[k], u[k] = self._yx[0], self._yr[0], self._u
            k += 1
        if k < n:
            # the uncoupled branch of _advance: u + dt * (omega + 0.0), tick after tick
            phases = np.empty((n - k + 1, self.n_dofs))
            phases[0] = self._u
            phases[1:] = (np.asarray(periods[k:], dtype=float) * (self._omega + 0.0))[:, None]
            phases = np.cumsum(phases, axis=0)
            u[k:] = phases[1:]
            self._u = phases[-1].copy()
            self._linear_ticks(dts, k, x, r)
        theta = x + r * np.cos(u + self.phase)
        return np.minimum(np.maximum(theta, self._lower), self._upper)

    def _linear_ticks(self, dts: list[float], k: int, x: np.ndarray, r: np.ndarray) -> None:
        """Ticks k.. of the amplitude/offset state (x, r: their first rows), as _advance steps
        it. In floating point the state never settles on a fixed point, but it does fall into
        a cycle with the periods' own (2, 2, 3, 2, 3 steps at 1/240 s and 100 Hz): once the
        state after a tick equals the one p ticks before and the periods repeat with period
        p, every later tick repeats the one p before, exactly (the step is a pure function
        of the state and the period), so those rows are copied instead of computed."""
        n = len(dts)
        p = _period(dts[k : n - 1])
        keys: list[bytes] = []
        states: list[tuple[np.ndarray, np.ndarray]] = []
        t = k
        while t < n:
            _, prop = self._propagators(dts[t])
            self._yr = prop @ self._yr
            self._yx = prop @ self._yx
            x[t], r[t] = self._yx[0], self._yr[0]
            states.append((self._yr, self._yx))
            keys.append(self._yr.tobytes() + self._yx.tobytes())
            j = t - k
            t += 1
            if p and j >= p and keys[j] == keys[j - p]:
                # the state after tick t - 1 is the state after tick t - 1 - p: tick t + q
                # repeats tick t - p + q while the periods repeat
                m = 0
                while t + m < n and dts[t + m] == dts[t + m - p]:
                    m += 1
                if m:
                    src = (t - p) + np.arange(m) % p
                    x[t : t + m], r[t : t + m] = x[src], r[src]
                    last = (t - p + (m - 1) % p) - k  # the state after the last copied tick
                    self._yr, self._yx = states[last]
                    t += m
                    keys.clear()
                    states.clear()
                    k = t  # indices of keys/states restart here


def _period(dts: list[float], longest: int = 64) -> int:
    """The smallest p <= longest with dts[i] == dts[i + p] for every i (0: none)."""
    for p in range(1, min(longest, len(dts) - 1) + 1):
        if all(a == b for a, b in zip(dts[:-p], dts[p:], strict=True)):
            return p
    return 0
