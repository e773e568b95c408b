"""Nelder-Mead downhill simplex (report, chapter 4.3), batched for parallel workers.

The report's pseudocode (reflection, expansion, contraction, shrink = "homotetia")
is implemented with the standard decision rules of Lagarias et al. (1998), which the
report's listing abbreviates: the centroid excludes the worst vertex, and there are
an outside (x_g + 0.5 (x_g - x_n), the report's x_c) and an inside
(x_g - 0.5 (x_g - x_n)) contraction. Fitness is maximised; x_0 is the best vertex.

Batching (one ask/tell round trip = one "generation"):

* start / restart: the simplex as one batch (n + 1 points; n when the best point
  already known is reused as a vertex);
* ``speculative=True`` (default): reflection, expansion and both contractions in ONE
  batch of 4, so every iteration costs one round trip whatever the branch taken;
  ``speculative=False`` asks the reflection alone, then at most one more point
  (2 round trips, 1-2 evaluations per iteration) for when evaluations are scarce;
* shrink: the n moved vertices as one batch.

Restarts: when the simplex collapses (vertex spread below ``xtol``, fitness spread
below ``ftol``) or the best vertex has not improved for ``patience`` iterations, a
new randomly oriented simplex of size ``step`` is built around the best point ever
seen (``restart="best"``) or a uniform random point (``restart="random"``).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .base import LOWER, UPPER, Optimiser, clip


class NelderMeadOptions(BaseModel):
    """Options of the Nelder-Mead simplex (all optional)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    start: Literal["random", "center"] = Field(
        "random", description="First vertex: a uniform random point, or the centre 0."
    )
    step: float = Field(
        0.5, gt=0.0, le=2.0, description="Edge length of the (re)started simplex, in box units."
    )
    speculative: bool = Field(
        True, description="Evaluate all candidate points of an iteration in one batch."
    )
    xtol: float = Field(1e-6, ge=0.0, description="Restart when all vertices are this close.")
    ftol: float = Field(
        1e-12,
        ge=0.0,
        description="Restart when best - worst fitness <= ftol * max(1, |best|) (flat simplex).",
    )
    patience: int | None = Field(
        None,
        ge=1,
        description="Restart after this many steps (iterations or shrinks) without a better "
        "best vertex; "
        "default 10 * (dimension + 1).",
    )
    restart: Literal["best", "random"] = Field(
        "best", description="Centre of a restarted simplex: best point ever seen, or random."
    )
    max_restarts: int | None = Field(
        None, ge=0, description="Restarts allowed before done; default unlimited."
    )
    prune: bool = Field(
        True,
        description="Skip a candidate's remaining trials once one scores below what could "
        "change the step (exact: the run is the same; a min run only).",
    )


class NelderMead(Optimiser):
    name = "nelder-mead"

    # Standard coefficients (the report's: reflection 1, expansion 2, contraction 0.5,
    # shrink 0.5).
    ALPHA, GAMMA, RHO, SIGMA = 1.0, 2.0, 0.5, 0.5

    def __init__(self, dimension: int, seed: int, options: NelderMeadOptions | None = None) -> None:
        super().__init__(dimension, seed)
        self.options = options or NelderMeadOptions()
        self.patience = self.options.patience or 10 * (dimension + 1)
        self.restarts = 0
        self.iterations = 0
        self._x: np.ndarray | None = None  # (n+1, n) vertices, best first
        self._f: np.ndarray | None = None  # (n+1,) fitness, descending
        self._phase = "init"  # init | iterate | expand | outside | inside | shrink
        self._cand: dict[str, np.ndarray] = {}
        self._fr = -math.inf  # reflection fitness (sequential mode)
        self._reused: tuple[np.ndarray, float] | None = None  # known vertex of a restart
        self._stall = 0
        self._collapsed = False

    # -- ask/tell ------------------------------------------------------------------

    def _propose(self) -> np.ndarray:
        if self._phase == "init":
            return self._new_simplex()
        if self._phase == "shrink":
            x0 = self._x[0]
            return clip(x0 + self.SIGMA * (self._x[1:] - x0))
        if self._phase == "iterate":
            xg = self._x[:-1].mean(axis=0)
            d = xg - self._x[-1]
            self._cand = {
                "r": clip(xg + self.ALPHA * d),
                "e": clip(xg + self.GAMMA * d),
                "oc": clip(xg + self.RHO * d),
                "ic": clip(xg - self.RHO * d),
            }
            keys = ("r", "e", "oc", "ic") if self.options.speculative else ("r",)
            return np.array([self._cand[k] for k in keys])
        # sequential mode, second point of an iteration
        key = {"expand": "e", "outside": "oc", "inside": "ic"}[self._phase]
        return self._cand[key][None, :]

    def _update(self, vectors: np.ndarray, fitnesses: np.ndarray) -> None:
        phase = self._phase
        if phase == "init":
            if self._reused is not None:
                vx, vf = self._reused
                vectors = np.vstack([vx[None, :], vectors])
                fitnesses = np.concatenate([[vf], fitnesses])
                self._reused = None
            self._x, self._f = vectors.copy(), fitnesses.copy()
            self._stall = 0
            self._finish_step(previous_best=-math.inf)
            return
        previous_best = float(self._f[0])
        if phase == "shrink":
            self._x[1:], self._f[1:] = vectors, fitnesses
            self._finish_step(previous_best)
            return
        if phase == "iterate" and self.options.speculative:
            got = dict(zip(("r", "e", "oc", "ic"), fitnesses, strict=True))
            self._decide(got["r"], got)
        elif phase == "iterate":
            self._fr = float(fitnesses[0])
            self._decide(self._fr, None)
        else:
            key = {"expand": "e", "outside": "oc", "inside": "ic"}[phase]
            self._decide(self._fr, {key: float(fitnesses[0])})
        if self._phase not in ("expand", "outside", "inside", "shrink"):
            self._finish_step(previous_best)

    def prune_below(self) -> float | None:
        """Exact thresholds of the pending batch (``_decide``): a candidate scoring below the
        worst vertex decides nothing by its value (a reflection there means the inside
        contraction, an expansion or contraction there is rejected) and never enters the
        simplex; in sequential mode an expansion or outside contraction only competes with the
        reflection's fitness. A start and a shrink keep every value: no pruning."""
        if not self.options.prune or not self.pending or self._f is None:
            return None
        if self._phase in ("iterate", "inside"):
            bound = float(self._f[-1])
        elif self._phase in ("expand", "outside"):
            bound = self._fr
        else:
            return None
        return bound if math.isfinite(bound) else None

    # -- the simplex rules ---------------------------------------------------------

    def _decide(self, fr: float, got: dict[str, float] | None) -> None:
        """Apply one Nelder-Mead decision; ``got`` holds the evaluated extra points.

        In sequential mode a missing extra point switches ``_phase`` to ask for it.
        """
        f = self._f
        if fr > f[0]:
            branch = "e"
        elif fr > f[-2]:
            self._replace_worst("r", fr)
            return
        elif fr > f[-1]:
            branch = "oc"
        else:
            branch = "ic"
        if got is None or branch not in got:
            self._phase = {"e": "expand", "oc": "outside", "ic": "inside"}[branch]
            return
        fb = got[branch]
        if branch == "e":
            if fb > fr:
                self._replace_worst("e", fb)
            else:
                self._replace_worst("r", fr)
        elif (branch == "oc" and fb >= fr) or (branch == "ic" and fb > f[-1]):
            self._replace_worst(branch, fb)
        else:
            self._phase = "shrink"

    def _replace_worst(self, key: str, fitness: float) -> None:
        self._x[-1], self._f[-1] = self._cand[key], fitness
        self._phase = "iterate"

    def _finish_step(self, previous_best: float) -> None:
        """Re-sort the simplex after a completed step and check for a restart."""
        order = np.argsort(-self._f, kind="stable")  # stable: ties keep older vertices first
        self._x, self._f = self._x[order], self._f[order]
        self._phase = "iterate"
        self.iterations += 1
        self._stall = 0 if self._f[0] > previous_best else self._stall + 1
        if self._converged() or self._stall >= self.patience:
            if self.options.max_restarts is not None and self.restarts >= self.options.max_restarts:
                self._collapsed = True
                return
            self.restarts += 1
            self._phase = "init"

    def _converged(self) -> bool:
        size = float(np.max(np.abs(self._x[1:] - self._x[0])))
        f0, fn = float(self._f[0]), float(self._f[-1])
        flat = f0 == fn or (math.isfinite(fn) and f0 - fn <= self.options.ftol * max(1.0, abs(f0)))
        return size <= self.options.xtol or flat

    def _new_simplex(self) -> np.ndarray:
        """Vertices of a new randomly oriented simplex (the known centre excluded)."""
        n = self.dimension
        reuse = self.restarts > 0 and self.options.restart == "best" and self._best_x is not None
        if reuse:
            x0 = self._best_x.copy()
            self._reused = (x0, self._best_f)
        elif self.restarts == 0 and self.options.start == "center":
            x0 = np.zeros(n)
        else:
            x0 = self.rng.uniform(LOWER, UPPER, size=n)
        # Random orientation, so that a restart around the same point explores new
        # directions instead of replaying the previous descent.
        q, r = np.linalg.qr(self.rng.standard_normal((n, n)))
        q = q * np.sign(np.diag(r))
        vertices = []
        for i in range(n):
            d = self.options.step * q[:, i]
            plus, minus = x0 + d, x0 - d
            # keep the edge inside the box when one of the two directions allows it
            over_plus = np.sum(np.abs(plus - clip(plus)))
            over_minus = np.sum(np.abs(minus - clip(minus)))
            vertices.append(clip(plus if over_plus <= over_minus else minus))
        if reuse:
            return np.array(vertices)
        return np.vstack([x0[None, :], vertices])

    def _is_done(self) -> bool:
        return self._collapsed

    def _summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "phase": self._phase,
            "iterations": self.iterations,
            "restarts": self.restarts,
        }
        if self._x is not None:
            out["simplex_size"] = float(np.max(np.abs(self._x[1:] - self._x[0])))
            f0, fn = float(self._f[0]), float(self._f[-1])
            out["fitness_spread"] = f0 - fn if math.isfinite(f0) and math.isfinite(fn) else None
        return out
