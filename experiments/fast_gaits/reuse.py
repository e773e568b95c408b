"""``run --reuse``: a recorded run's fitness trace told for the batches a new run asks
exactly as the recorded one did, and how that is checked."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from modgait.taskmanager.replay import check_asks

from .common import read

# The cma-es options that act only in pycma's stop() or after it (the restarts): two runs whose
# options differ only in these, with one seed and told the same fitnesses, ask the same vectors
# until the first stop fires (tests/experiments/fast_gaits/test_reuse.py checks it on cma-es).
STOP_OPTIONS = ("tolx", "tolfun", "maxfevals", "max_restarts", "incpopsize")


def sampling_options(options: Any) -> dict[str, Any]:
    """The cma-es options (the validated model) that decide a run's asks before its first stop."""
    return {k: v for k, v in options.model_dump(mode="json").items() if k not in STOP_OPTIONS}


def reusable_prefix(args: argparse.Namespace, problem: dict[str, Any],
                     options: dict[str, Any]) -> tuple[list[float], dict[str, Any] | None]:
    """``--reuse``: the longest recorded fitness trace of a run that asked the same vectors
    as this one does, and where it came from. For cma-es that is before its first restart,
    for screened-cma-es during its descent (same problem, seed, trials, CMA-ES options equal
    but for STOP_OPTIONS, no restart of its own); for ga the whole run, since a GA's asks
    never depend on its budget (same problem, seed, trials and resolved options). A record
    that itself reused holds its whole trace, the reused part verified, so it is a source too."""
    from modgait.taskmanager.optimisers import resolved_options, validate_options

    if args.algorithm not in ("cma-es", "screened-cma-es", "ga") or args.around:
        raise SystemExit("--reuse is for cma-es, screened-cma-es and ga runs without --around")

    def sampling(o: dict[str, Any]) -> dict[str, Any]:
        return sampling_options(validate_options("cma-es", o))

    if args.algorithm == "screened-cma-es":  # its descent is a cma-es run: compare those options
        options = validate_options("screened-cma-es", options).descent_options().model_dump()

    def asks_the_same(r: dict[str, Any]) -> bool:
        name, recorded = r["algorithm"]["name"], r["algorithm"]["options"]
        if args.algorithm == "ga":
            return name == "ga" and resolved_options("ga", recorded) == resolved_options("ga", options)
        return (name == "cma-es" and sampling(recorded) == sampling(options)
                and r.get("optimiser", {}).get("restarts") == 0)

    from modgait.sim.problem import resolved_problem

    wanted = resolved_problem(problem)  # a grid run's record stores its problem resolved
    best: tuple[list[float], dict[str, Any] | None] = ([], None)
    for line, r in enumerate(read(Path(args.out)), start=1):
        if (r["kind"] == "run" and r.get("fitness") and resolved_problem(r["problem"]) == wanted and r["seed"] == args.seed
                and r["trials"] == args.trials and r.get("around") is None and asks_the_same(r)
                and len(r["fitness"]) > len(best[0])):
            best = (r["fitness"], {"from_line": line, "from_label": r["label"], "from_budget": r["budget"],
                                   "from_options": r["algorithm"]["options"],
                                   "from_best_evaluation": int(np.argmax(r["fitness"])),
                                   "from_best_params": r["best_params"]})
    if best[1] is None:
        raise SystemExit("--reuse: no recorded run with a fitness trace matches this one")
    return best


@dataclass
class ReusedPrefix:
    """``--reuse``'s part of a run: the source run's recorded fitnesses, told for each batch
    whose asks are still the source's, and how that was checked.

    On the source's own arithmetic the asks are the source's bit for bit, and re-simulating
    the last reused batch must give its recorded fitnesses bit for bit. On a CPU whose BLAS
    kernel rounds otherwise the asks are the source's only to rounding, which can grow or
    branch (docs/optimisers.md, "On another CPU"), and a re-simulated trial can move by
    contact chaos. The one stored vector of the source, its best, then is the check: the ask
    at that evaluation must be within SAME_VECTOR_ATOL of it, and nothing after its batch is
    reused, since nothing after it could be checked."""

    fitness: list[float]  # the source's trace, cut after the best's batch when that matched only to rounding
    source: dict[str, Any]  # reusable_prefix's origin: from_line, ..., from_best_evaluation, from_best_params
    record: dict[str, Any] | None = None  # what the run record says of the reuse; None until a batch is reused
    last: tuple[int, list[list[float]]] | None = None  # the last reused batch: its start and its asks

    def covers(self, base: int, count: int) -> bool:
        return base + count <= len(self.fitness)

    def take(self, base: int, xs: list[list[float]]) -> list[float]:
        """The recorded fitnesses of the batch `xs` asked at evaluation `base`."""
        if self.record is None:
            self.record = {k: v for k, v in self.source.items() if k != "from_best_params"}
        self.record["evaluations"] = base + len(xs)
        self.last = (base, xs)
        k = self.source["from_best_evaluation"]
        if base <= k < base + len(xs):
            check = check_asks([xs[k - base]], [self.source["from_best_params"]])  # the product's replay check
            diff = check.diffs[0]
            if check.mismatch is not None:
                raise SystemExit(f"--reuse: evaluation {k} asks a vector {diff:.3g} away from the source run's best")
            self.record["best_vector_max_abs_diff"] = diff
            if diff > 0.0:  # only to rounding: the asks after this batch cannot be checked, so they are simulated
                del self.fitness[base + len(xs):]
        return self.fitness[base:base + len(xs)]

    @property
    def verified(self) -> bool:
        return self.record is None or "verified_evaluations" in self.record

    def verify(self, simulate: Callable[[int, list[list[float]]], list[float]]) -> None:
        """Re-simulate the last reused batch (``simulate(base, xs)`` -> fitnesses) and record
        how many fitnesses came out bit for bit; on the source's arithmetic all must."""
        assert self.last is not None and self.record is not None
        base, xs = self.last
        again, stored = simulate(base, xs), self.fitness[base:base + len(xs)]
        equal = sum(a == b for a, b in zip(again, stored, strict=True))
        if equal < len(xs) and not self.record.get("best_vector_max_abs_diff", 0.0) > 0.0:
            unchecked = ("" if "best_vector_max_abs_diff" in self.record else
                         " (the source's best evaluation is not among the reused ones, so on another CPU's "
                         "arithmetic its asks cannot be checked)")
            raise SystemExit("--reuse: the re-simulated batch differs from the source run's fitnesses" + unchecked)
        self.record.update(verified_evaluations=len(xs), resimulated_equal=equal,
                           resimulated_max_abs_diff=max(abs(a - b) for a, b in zip(again, stored, strict=True)))


def asks_what_the_source_asked(opt: Any) -> bool:
    """Whether the optimiser's next asks are still the reused source run's: a GA's always
    are (given the same told fitnesses); a CMA-ES's until its first restart, a screened
    run's during its descent (a cma-es run of its ``descent_options``, which never restarts).
    The runs that reuse start from no ``x0`` of their own (``--reuse`` refuses ``--around``)."""
    from modgait.taskmanager.optimisers.cmaes import CMAES
    from modgait.taskmanager.optimisers.ga import GeneticAlgorithm
    from modgait.taskmanager.optimisers.screened import ScreenedCMAES

    if isinstance(opt, ScreenedCMAES):
        return opt.stage == "descent"
    if isinstance(opt, CMAES):
        return opt.restarts == 0
    return isinstance(opt, GeneticAlgorithm)
