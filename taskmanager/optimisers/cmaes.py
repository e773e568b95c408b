"""CMA-ES through pycma (``cma.CMAEvolutionStrategy``), made pure and replayable.

* Bounds [-1, 1] by pycma's ``BoundTransform``; pycma minimises, so it is told
  ``-fitness``. A failed evaluation gets a finite cost worse than every finite one
  of its batch (pycma's stop criteria do arithmetic on costs).
* Determinism without global state: pycma draws its Gaussian samples through the
  ``randn`` option, which is bound here to the instance's ``numpy.random.Generator``;
  pycma's own ``seed`` is disabled (it would call ``np.random.seed``), and the global
  ``np.random`` state is saved and restored around every pycma call, since pycma
  still consumes it in places where the draw does not matter (stochastic rounding of
  an integer number of mirrored samples).
* Silent: ``verbose=-9``, no console output, no log files, no signals file read.
* Stop: pycma's ``stop()`` (tolx, tolfun, maxfevals, stagnation, ...) makes the
  optimiser done, unless ``max_restarts`` allows an IPOP restart: a new strategy from a
  fresh random mean with the population multiplied by ``incpopsize``. ``maxfevals``
  counts each strategy's own evaluations, so with ``incpopsize`` 1 it gives restarts on
  a fixed schedule: independent descents of one length within one run.

Batching: each ask returns one full CMA-ES population (``popsize`` vectors).
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterator
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
from modgait.protocol.wire import MAX_BATCH
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_serializer

from .base import LOWER, UPPER, Optimiser, OptionsError

if TYPE_CHECKING:
    import cma

# the longest x0 accepted: a problem's largest dimension is far below this
MAX_X0 = 10_000


def _cma() -> Any:
    """pycma, imported on first use: it pulls in scipy.stats and matplotlib (seconds), and
    the server loads this module for CMAESOptions alone (sim.plugins: heavy parts in make)."""
    with warnings.catch_warnings():
        # pycma warns at import time when matplotlib is missing; plotting is not used here.
        warnings.simplefilter("ignore")
        import cma

    return cma


class CMAESOptions(BaseModel):
    """Options of CMA-ES (all optional)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    popsize: int | None = Field(
        None, ge=2, le=MAX_BATCH, description="Population per generation; default pycma's 4 + floor(3 ln n)."
    )
    sigma0: float = Field(
        0.4, gt=0.0, le=2.0, description="Initial step size, in box units (range is 2)."
    )
    start: Literal["random", "center"] = Field(
        "random", description="Initial mean: a uniform random point, or the centre 0."
    )
    max_restarts: int = Field(
        0, ge=0, le=1000, description="IPOP restarts after pycma stops (0 = done at the first stop)."
    )
    incpopsize: float = Field(
        2.0, ge=1.0, description="Population multiplier applied at each restart."
    )
    tolx: float = Field(1e-11, gt=0.0, description="pycma tolx: stop when steps are this small.")
    tolfun: float = Field(
        1e-11, ge=0.0, description="pycma tolfun: stop when fitness differences are this small."
    )
    maxfevals: int | None = Field(
        None,
        ge=1,
        description="pycma maxfevals: stop a strategy after the first generation that takes "
        "its evaluations past this count (a fixed descent length; with max_restarts, "
        "restarts on a schedule).",
    )
    x0: list[Annotated[float, Field(ge=LOWER, le=UPPER, allow_inf_nan=False)]] | None = Field(
        None,
        min_length=1,
        max_length=MAX_X0,
        description="The first strategy's mean (one value in [-1, 1] per coordinate, as many "
        "as the run's dimension); overrides start. E.g. a co-evolved child's inherited brain.",
    )
    prune_quantile: float | None = Field(
        None,
        gt=0.0,
        lt=1.0,
        description="Approximate pruning, off by default: skip a vector's remaining trials once one "
        "scores below this quantile of the previous generation's fitnesses (a min run only). Not "
        "exact: pruned points are ranked among themselves by their upper bounds.",
    )

    @field_validator("x0")
    @classmethod
    def _x0_fits_the_dimension(
        cls, x0: list[float] | None, info: ValidationInfo
    ) -> list[float] | None:
        # the run's dimension, when the validator is told it (a run's creation, make_optimiser)
        dimension = (info.context or {}).get("dimension")
        if x0 is not None and dimension is not None and len(x0) != dimension:
            raise ValueError(f"{len(x0)} values for a problem of dimension {dimension}")
        return x0

    @model_serializer(mode="wrap")
    def _without_unset_x0(self, handler: Any) -> dict[str, Any]:
        # A run stores its options resolved; leaving x0 out when it is not given keeps the
        # stored options of every run without one exactly as they were before x0 existed.
        data = handler(self)
        for optional in ("x0", "prune_quantile"):  # likewise for runs from before prune_quantile
            if data.get(optional) is None:
                data.pop(optional, None)
        return data


@contextlib.contextmanager
def _isolated_numpy_global_state() -> Iterator[None]:
    state = np.random.get_state()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        np.random.set_state(state)


class CMAES(Optimiser):
    name = "cma-es"

    def __init__(
        self,
        dimension: int,
        seed: int,
        options: CMAESOptions | None = None,
        x0: np.ndarray | None = None,
    ) -> None:
        """``x0``: the first strategy's mean, for a caller that starts CMA-ES from a point
        of its own (screened CMA-ES's refinement); overrides ``start`` and the ``x0``
        option (a run's stored start, e.g. a Lamarckian child's)."""
        super().__init__(dimension, seed)
        self.options = options or CMAESOptions()
        if x0 is None and self.options.x0 is not None:
            x0 = np.asarray(self.options.x0, dtype=float)
        self._x0 = None if x0 is None else np.clip(np.asarray(x0, dtype=float), LOWER, UPPER)
        if self._x0 is not None and self._x0.shape != (dimension,):
            raise OptionsError(
                f"cma-es: x0 must have {dimension} coordinates (the dimension), got {self._x0.size}"
            )
        self.restarts = 0
        self.restarted_at: list[int] = []  # evaluations told when each restart fired
        self.failed_batches = 0
        self.last_stop: dict[str, Any] = {}
        self._stopped = False
        self._solutions: list[np.ndarray] = []
        self._last_fitnesses: np.ndarray | None = None  # the finite ones of the last batch told
        self._es = self._new_strategy(self.options.popsize)

    def _randn(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)

    def _new_strategy(self, popsize: int | None) -> cma.CMAEvolutionStrategy:
        if self.restarts == 0 and self._x0 is not None:
            x0 = self._x0.copy()
        elif self.restarts == 0 and self.options.start == "center":
            x0 = np.zeros(self.dimension)
        else:
            x0 = self.rng.uniform(LOWER, UPPER, size=self.dimension)
        opts: dict[str, Any] = {
            "bounds": [LOWER, UPPER],
            "randn": self._randn,
            "seed": math.nan,  # never touch np.random.seed; randn above is the source
            "verbose": -9,
            "verb_disp": 0,
            "verb_log": 0,
            "verb_time": False,
            "signals_filename": "",
            "tolx": self.options.tolx,
            "tolfun": self.options.tolfun,
        }
        if self.options.maxfevals is not None:
            opts["maxfevals"] = self.options.maxfevals
        if popsize is not None:
            opts["popsize"] = popsize
        if self.dimension == 1:
            # pycma 4.x fails in 1-D when it caps a coordinate's std at its default
            # maxstd (a third of the bound range): DiagonalDecoding.set_i raises
            # "not yet initialized". No cap in 1-D; the bounds still hold.
            opts["maxstd"] = math.inf
        with _isolated_numpy_global_state():
            return _cma().CMAEvolutionStrategy(x0, self.options.sigma0, opts)

    # -- ask/tell ------------------------------------------------------------------

    def _propose(self) -> np.ndarray:
        with _isolated_numpy_global_state():
            self._solutions = self._es.ask()
        return np.array(self._solutions, dtype=float)

    def prune_below(self) -> float | None:
        # Opt-in and approximate (docs/optimisers.md, "Pruning"): CMA-ES ranks every point,
        # and active CMA weighs the worst ones too, so a bound in place of a value can move
        # a pruned point's rank among the pruned ones.
        q = self.options.prune_quantile
        if q is None or not self.pending or self._last_fitnesses is None or not len(self._last_fitnesses):
            return None
        return float(np.quantile(self._last_fitnesses, q))

    def _update(self, vectors: np.ndarray, fitnesses: np.ndarray) -> None:
        self._last_fitnesses = fitnesses[np.isfinite(fitnesses)]
        costs = -fitnesses
        finite = costs[np.isfinite(costs)]
        if len(finite) == 0:
            # A wholly failed batch carries no ranking information, and telling pycma
            # equal values would trip its flat-fitness stop: drop it; the next ask
            # samples afresh from the same distribution.
            self.failed_batches += 1
            self._solutions = []
            return
        if len(finite) < len(costs):
            worst = float(np.max(finite))
            costs = np.where(np.isfinite(costs), costs, worst + max(1.0, abs(worst)))
        with _isolated_numpy_global_state():
            # pycma wants the very objects its ask() returned
            self._es.tell(self._solutions, [float(c) for c in costs])
            stop = dict(self._es.stop())
        self._solutions = []
        if not stop:
            return
        self.last_stop = {str(k): _json_safe(v) for k, v in sorted(stop.items())}
        if self.restarts < self.options.max_restarts:
            self.restarts += 1
            self.restarted_at.append(self.evaluations)
            popsize = int(round(self._es.popsize * self.options.incpopsize))
            self._es = self._new_strategy(popsize)
        else:
            self._stopped = True

    def _is_done(self) -> bool:
        return self._stopped

    def _summary(self) -> dict[str, Any]:
        return {
            "sigma": float(self._es.sigma),
            "popsize": int(self._es.popsize),
            "restarts": self.restarts,
            "restarted_at": list(self.restarted_at),
            "failed_batches": self.failed_batches,
            "stop": dict(self.last_stop),
        }


def _json_safe(value: Any) -> Any:
    if isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool):
        number = float(value)
        return number if math.isfinite(number) else None
    return str(value)
