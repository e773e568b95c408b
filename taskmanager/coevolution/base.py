"""The contract of the outer loops over bodies: pure ask/tell, seeded, state as plain JSON.

    loop = MapElites(seed=7, options=MapElitesOptions(bins=(8, 8)))
    while budget_left:
        bodies = loop.ask()                    # ModuleSpec trees to learn and score
        parents = loop.pending_parents         # each child's first parent (or None)
        loop.tell(bodies, scores, payloads)    # same bodies, same order
    state = loop.to_state()                    # json.dumps-able; restore(state) resumes

Like ``taskmanager.optimisers`` (whose fitness rule this reuses): no I/O, no global random
state; ``ask()`` again before ``tell()`` returns the same pending batch. The randomness of
each ask comes from a generator seeded by ``(seed, generation)``, so a restored loop draws
what the uninterrupted one would have without storing a generator's internal state.
Fitness is maximised; None, NaN and -inf mean a failed evaluation. A ``payload`` is plain
JSON data kept with a body (e.g. its learned CPG parameters and held-out score) and handed
back with the body's children in ``pending_parents``, for a Lamarckian inner loop.
"""

from __future__ import annotations

import abc
import copy
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from modgait.sim.defaults import DEFAULTS
from modgait.sim.robot.genome import BodyLimits, GenomeError, crossover, mutate, random_body
from modgait.sim.robot.spec import ModuleSpec
from modgait.taskmanager.optimisers.base import TellMismatchError, as_fitness_array
from pydantic import BaseModel, ConfigDict, Field

STATE_VERSION = 1
# draws of parents before a child falls back to a random body: a mutation fails only when
# every operator has no valid edit (e.g. a one-joint body at max_dofs with no free face)
MAX_CHILD_ATTEMPTS = 20

Payload = dict[str, Any] | None


class LoopStateError(ValueError):
    """A stored loop state that cannot be restored (the message names the field)."""


class BodyLoopOptions(BaseModel):
    """Options every outer loop shares."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_modules: int = Field(
        DEFAULTS.max_modules,
        ge=2,
        le=DEFAULTS.max_modules,
        description="module limit of every body (at most a problem's)",
    )
    max_dofs: int = Field(
        DEFAULTS.max_dofs,
        ge=1,
        le=DEFAULTS.max_dofs,
        description="DoF limit of every body (at most a problem's)",
    )
    crossover_rate: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="probability that a child is a crossover of two parents (then mutated); "
        "otherwise it is a mutation of one",
    )

    @property
    def limits(self) -> BodyLimits:
        return BodyLimits(max_modules=self.max_modules, max_dofs=self.max_dofs)


@dataclass(frozen=True)
class Scored:
    """A told body with its fitness (-inf if it failed) and its payload."""

    body: ModuleSpec
    fitness: float
    payload: Payload = None

    def to_json(self) -> dict[str, Any]:
        return {
            "body": self.body.model_dump(mode="json"),
            "fitness": self.fitness if math.isfinite(self.fitness) else None,
            "payload": self.payload,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Scored:
        fitness = data["fitness"]
        return cls(
            ModuleSpec.model_validate(data["body"]),
            -math.inf if fitness is None else float(fitness),
            data.get("payload"),
        )


def _check_payload(payload: Payload, index: int) -> Payload:
    if payload is None:
        return None
    if not isinstance(payload, dict):
        raise TellMismatchError(f"payload #{index} must be a JSON object or None")
    try:
        text = json.dumps(payload, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise TellMismatchError(f"payload #{index} is not plain JSON data: {exc}") from exc
    return json.loads(text)  # the loop's own copy: the caller's later edits cannot reach it


class BodyLoop(abc.ABC):
    """Batch bookkeeping, tell validation, child making and the JSON state."""

    name: ClassVar[str]
    options_model: ClassVar[type[BodyLoopOptions]]

    def __init__(self, seed: int, options: BodyLoopOptions | None = None) -> None:
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.seed = seed
        self.options = options or self.options_model()
        self.limits = self.options.limits
        self.generation = 0
        self.evaluations = 0
        self._pending: list[tuple[ModuleSpec, Payload]] | None = None

    # -- public contract -------------------------------------------------------------

    def ask(self) -> list[ModuleSpec]:
        """The next batch of bodies to evaluate (the same batch until it is told)."""
        if self._pending is None:
            rng = np.random.default_rng([self.seed, self.generation])
            self._pending = self._propose(rng)
            assert self._pending, f"{self.name} proposed an empty batch"
        return [body for body, _ in self._pending]

    @property
    def pending_parents(self) -> list[Payload]:
        """The payload of each pending child's first parent (None for a random body)."""
        self.ask()
        assert self._pending is not None
        return [copy.deepcopy(payload) for _, payload in self._pending]

    def tell(
        self,
        bodies: Sequence[ModuleSpec | dict[str, Any]],
        fitnesses: Sequence[float | None],
        payloads: Sequence[Payload] | None = None,
    ) -> None:
        """Report the fitnesses (and payloads) of exactly the last asked bodies, in order."""
        if self._pending is None:
            raise TellMismatchError("tell() without a pending ask()")
        asked = [body for body, _ in self._pending]
        if len(bodies) != len(asked):
            raise TellMismatchError(
                f"tell() got {len(bodies)} bodies but the last ask() returned {len(asked)}"
            )
        for i, (given, body) in enumerate(zip(bodies, asked, strict=True)):
            if ModuleSpec.model_validate(given) != body:
                raise TellMismatchError(f"tell() body #{i} is not body #{i} of the last ask()")
        values = as_fitness_array(fitnesses, len(asked))
        told = [None] * len(asked) if payloads is None else list(payloads)
        if len(told) != len(asked):
            raise TellMismatchError(f"tell() got {len(told)} payloads for {len(asked)} bodies")
        scored = [
            Scored(body, float(f), _check_payload(p, i))
            for i, (body, f, p) in enumerate(zip(asked, values, told, strict=True))
        ]
        self._pending = None
        self.generation += 1
        self.evaluations += len(scored)
        self._update(scored)

    @property
    def best(self) -> Scored | None:
        """The best body kept (finite fitness), or None."""
        kept = [s for s in self._kept() if math.isfinite(s.fitness)]
        return max(kept, key=lambda s: s.fitness) if kept else None

    @property
    def kept(self) -> list[Scored]:
        """The bodies the loop keeps now (the archive's elites, the GA's population)."""
        return list(self._kept())

    def to_state(self) -> dict[str, Any]:
        """Everything a restored loop needs, as plain JSON data (no pickle)."""
        return {
            "algorithm": self.name,
            "version": STATE_VERSION,
            "seed": self.seed,
            "options": self.options.model_dump(mode="json"),
            "generation": self.generation,
            "evaluations": self.evaluations,
            "pending": None
            if self._pending is None
            else [
                {"body": body.model_dump(mode="json"), "parent": payload}
                for body, payload in self._pending
            ],
            **self._state(),
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> BodyLoop:
        if state.get("algorithm") != cls.name:
            raise LoopStateError(f"algorithm: {state.get('algorithm')!r} is not {cls.name!r}")
        if state.get("version") != STATE_VERSION:
            raise LoopStateError(f"version: {state.get('version')!r}, expected {STATE_VERSION}")
        try:
            loop = cls(int(state["seed"]), cls.options_model.model_validate(state["options"]))
            loop.generation = int(state["generation"])
            loop.evaluations = int(state["evaluations"])
            pending = state["pending"]
            loop._pending = (
                None
                if pending is None
                else [(ModuleSpec.model_validate(p["body"]), p["parent"]) for p in pending]
            )
            loop._load_state(state)
        except (KeyError, TypeError, ValueError) as exc:
            raise LoopStateError(f"{cls.name} state: {exc!s}") from exc
        return loop

    # -- children ----------------------------------------------------------------------

    def _child(self, rng: np.random.Generator, pick: Any) -> tuple[ModuleSpec, Payload]:
        """A child of parents drawn by ``pick(rng) -> Scored``: with ``crossover_rate`` a
        crossover of two, then a mutation; a random body if every draw fails."""
        for _ in range(MAX_CHILD_ATTEMPTS):
            first = pick(rng)
            try:
                body = first.body
                if rng.random() < self.options.crossover_rate:
                    body = crossover(body, pick(rng).body, rng, self.limits)
                return mutate(body, rng, self.limits), first.payload
            except GenomeError:
                continue
        return random_body(rng, self.limits), None

    def _random(self, rng: np.random.Generator, count: int) -> list[tuple[ModuleSpec, Payload]]:
        return [(random_body(rng, self.limits), None) for _ in range(count)]

    # -- for subclasses ----------------------------------------------------------------

    @abc.abstractmethod
    def _propose(self, rng: np.random.Generator) -> list[tuple[ModuleSpec, Payload]]:
        """The next batch: (body, first parent's payload) pairs."""

    @abc.abstractmethod
    def _update(self, scored: list[Scored]) -> None:
        """Absorb the told batch."""

    @abc.abstractmethod
    def _kept(self) -> list[Scored]:
        """The bodies the loop keeps (the archive's elites, the GA's population)."""

    @abc.abstractmethod
    def _state(self) -> dict[str, Any]:
        """The subclass's part of ``to_state()``."""

    @abc.abstractmethod
    def _load_state(self, state: dict[str, Any]) -> None:
        """Restore the subclass's part from ``state``."""
