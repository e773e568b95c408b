"""The committed grid's runs: ``extend`` continues one to a larger budget here, ``same-path``
checks that ``run`` runs what the grid ran."""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from modgait.protocol.seeds import derive_seed
from modgait.protocol.status import OPEN_STATUSES

from modgait.experiment.validate import held_out_seeds
from modgait.offline import pool_note, trial_fitnesses

from .common import HELD_OUT_EVALS, append, compute, quadruped_problem
from .runs import print_outcome, run_outcome

if TYPE_CHECKING:
    from modgait.experiment.dataset import Run

def extend_trace(run: Run, budget: int, dimension: int,
                 simulate: Callable[[Sequence[int], Sequence[list[float]]], list[float]]) -> Extension:
    """Drive `run`'s optimiser to `budget` evaluations.

    The optimiser is rebuilt from the stored record (``taskmanager.driver.run_optimiser``),
    driven by the task manager's own loop (``taskmanager.asktell.BudgetLoop``) and told the
    stored history by the product's replay (``taskmanager.replay.replay_history``): each
    stored evaluation must be asked again float for float (its exact check), in the
    generation it was posted in, and is told its stored fitness;
    the evaluations past the stored ones are ``simulate(indices, vectors)``. Before the first
    new one counts, the last stored batch's done evaluations are simulated again and must give
    the stored fitnesses bit for bit. So a run extended from budget B to B' asks and tells
    exactly what a run with budget B' from the start would have
    (``modgait.experiment.audit.replay_run`` accepts the result)."""
    from modgait.taskmanager.asktell import Batch, BudgetLoop, told_fitness
    from modgait.taskmanager.driver import run_optimiser
    from modgait.taskmanager.replay import StoredHistory, replay_history

    if any(s in OPEN_STATUSES for s in run.statuses):
        raise SystemExit(f"extend: {run.name!r} has evaluations still open at export; extend finished runs")
    n = len(run.params)
    opt = run_optimiser({"algorithm": run.algorithm, "dimension": dimension, "seed": run.seed})
    ext = Extension(opt)
    loop = BudgetLoop(opt, max_evaluations=budget)

    def told(step: Batch, fits: list[float]) -> None:
        batch = [v.tolist() for v in step.vectors]
        for x, f in zip(batch, fits, strict=True):
            if f > ext.best:
                ext.best, ext.best_params = f, x
        ext.fitness += fits
        ext.params += batch
        if not step.cut:  # a progress line per told batch (the budget's cut last one is not)
            print(f"  {len(ext.fitness):5d} evals  best {ext.best:6.2f}", flush=True)

    # exact: an extension is the longer run only if it asks what the stored one asked, float for float
    replayed = replay_history(loop, StoredHistory(run.params, run.fitness, run.statuses, run.generations,
                                                  run.upper_bounds), told, exact=True)
    if replayed.mismatch is not None and loop.stop is not None:  # the optimiser stopped before its history ran out
        raise SystemExit(f"extend: the optimiser of {run.name!r} stops after {replayed.checked} of its "
                         f"{n} stored evaluations; nothing to extend")
    if replayed.mismatch is not None:
        raise SystemExit(f"extend: evaluation {replayed.mismatch} asked differs from the stored one "
                         f"(or its generation): {replayed.why}")
    step = replayed.open_batch or loop.ask()  # the last stored batch's unstored rest, or the first new batch
    if step is not None:
        _verify(run, list(replayed.last), simulate)
        ext.verified = len(replayed.last)
    while step is not None:
        stored = [i for i in range(step.start, step.start + len(step.vectors)) if i < n]
        fits = [told_fitness({"status": run.statuses[i], "fitness": run.fitness[i]}) for i in stored]
        fits += simulate(range(step.start + len(stored), step.start + len(step.vectors)),
                         [v.tolist() for v in step.vectors[len(stored):]])
        loop.tell(fits)
        told(step, fits)
        step = loop.ask()
    if len(ext.fitness) <= n:  # the optimiser stopped by itself when its stored history ran out
        raise SystemExit(f"extend: the optimiser of {run.name!r} stops after {len(ext.fitness)} of its "
                         f"{n} stored evaluations; nothing to extend")
    return ext


def _verify(run: Run, indices: Sequence[int],
            simulate: Callable[[Sequence[int], Sequence[list[float]]], list[float]]) -> None:
    """The stored evaluations `indices` that finished, simulated again: the stored fitnesses
    bit for bit, or the physics, problem or trial seeds here are not the grid's."""
    done = [i for i in indices if run.statuses[i] == "done"]
    if simulate(done, [run.params[i] for i in done]) != [run.fitness[i] for i in done]:
        raise SystemExit("extend: the re-simulated stored batch differs from the stored fitnesses")


@dataclass
class Extension:
    """What ``extend_trace`` drove: the optimiser, every evaluation's vector and fitness
    (stored ones first), the best, and how many stored evaluations were simulated again."""

    optimiser: Any
    fitness: list[float] = field(default_factory=list)
    params: list[list[float]] = field(default_factory=list)
    best: float = -math.inf
    best_params: list[float] | None = None
    verified: int = 0


def cmd_extend(args: argparse.Namespace) -> None:
    """A committed grid run continued to ``--budget`` evaluations in the local pool
    (``extend_trace``), on the server's trial seeds, then its best vector held out."""
    from modgait.sim.problem import parse_problem

    from modgait.experiment import dataset

    run = next((r for r in dataset.load(Path(args.data)) if r.name == args.grid_run), None)
    if run is None:
        raise SystemExit(f"extend: no run {args.grid_run!r} in {args.data}")
    if args.budget <= len(run.params):
        raise SystemExit(f"extend: {args.grid_run!r} already holds {len(run.params)} evaluations")
    problem, per = run.problem, run.trials_per_evaluation
    t0 = time.time()
    with compute(args) as c:
        def simulate(indices: Sequence[int], xs: Sequence[list[float]]) -> list[float]:
            return c.fitnesses(problem, xs, run_seed=run.seed, indices=indices, trials=per)

        ext = extend_trace(run, args.budget, parse_problem(problem).dimension, simulate)
        assert ext.best_params is not None
        seeds = held_out_seeds(run.seed, per * HELD_OUT_EVALS)
        trials = c.trials(problem, ext.best_params, seeds, per)
    record = {
        "kind": "run", "label": args.label, "around": None, "around_scale": None, "robot": run.robot,
        "problem": problem, "algorithm": run.algorithm, "method": run.method, "seed": run.seed,
        "budget": args.budget, "trials": per, "optimiser": ext.optimiser.state_summary(),
        "computed_on": f"evaluations 1-{len(run.params)}: the committed grid run {run.name} (server + "
                       f"workers); the rest and the held-out trials: {pool_note(args.procs)}",
        "reused": {"grid_run": run.name, "evaluations": len(run.params), "verified_evaluations": ext.verified},
        **run_outcome(problem, ext.fitness, ext.best, ext.best_params, seeds, trials, per, t0),
    }
    append(Path(args.out), record)
    print_outcome(record)


# -- same path ----------------------------------------------------------------------------

def same_path(grid_run: str, data_dir: Path, simulate: bool) -> dict[str, Any]:
    """Compare ``run``'s path with a committed grid run of the CPG's cma-es cell (what is
    compared: cli.py's docstring, ``same-path``); returns the record
    ``cmd_same_path`` appends."""
    from modgait.sim.problem import parse_problem, resolved_problem
    from modgait.taskmanager.optimisers import make_optimiser, resolved_options

    from modgait.experiment.dataset import EVALUATIONS, read_jsonl_gz

    rows = sorted((r for r in read_jsonl_gz(data_dir / EVALUATIONS) if r["run"] == grid_run),
                  key=lambda r: int(r["index"]))
    if not rows:
        raise SystemExit(f"same-path: no run {grid_run!r} in {data_dir / EVALUATIONS}")
    first = rows[0]
    if (first["controller"], first["method"], first.get("robot")) != ("cpg", "cma-es", "quadruped"):
        # `run` with its defaults is the quadruped's CPG with CMA-ES's default options
        raise SystemExit(f"same-path: {grid_run!r} is not a quadruped cpg/cma-es grid run")
    seed, options = int(first["seed"]), dict(first["algorithm"]["options"])
    problem = quadruped_problem({"type": "cpg"})  # what `run` builds with its defaults
    same_problem = resolved_problem(problem) == resolved_problem(first["problem"])
    opt = make_optimiser(first["algorithm"]["name"], parse_problem(problem).dimension, seed, {})
    batch = [[float(v) for v in x] for x in opt.ask()]
    stored = [r["params"] for r in rows[:len(batch)]]
    record: dict[str, Any] = {
        "kind": "same-path", "grid_run": grid_run, "seed": seed, "stored_options": options,
        # both sides resolved by today's schema: an option added since (at its default) changes nothing
        "same_problem": same_problem,
        "options_equal": resolved_options(first["algorithm"]["name"], {}) == resolved_options(first["algorithm"]["name"], options),
        "asks_compared": len(batch), "asks_equal": batch == stored,
    }
    if simulate:
        seeds = [derive_seed(seed, 0, t) for t in range(len(first["trials"]))]
        stored_trials = [t["fitness"] for t in first["trials"]]
        again = trial_fitnesses((problem, batch[0], seeds))
        record.update({"trial_seeds_equal": seeds == [t["seed"] for t in first["trials"]],
                       "trials": again, "stored_trials": stored_trials, "trials_equal": again == stored_trials,
                       "computed_on": pool_note(1)})
    return record


def cmd_same_path(args: argparse.Namespace) -> None:
    record = same_path(args.grid_run, Path(args.data), simulate=not args.no_sim)
    record["checked_at"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    append(Path(args.out), record)
    print(json.dumps({k: v for k, v in record.items() if k not in ("trials", "stored_trials")}, sort_keys=True))
    ok = (record["same_problem"] and record["options_equal"] and record["asks_equal"] and record.get("trials_equal", True)
          and record.get("trial_seeds_equal", True))
    if not ok:
        raise SystemExit("same-path: the two paths differ")
