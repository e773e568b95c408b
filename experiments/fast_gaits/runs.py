"""``run``: one optimiser run driven by ask/tell as the task manager drives it, then its
best vector held out; and the keys every run record shares."""

from __future__ import annotations

import argparse
import json
import math
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from modgait.protocol.aggregates import aggregate_groups

from modgait.experiment.aggregate import body_lengths_per_s
from modgait.experiment.validate import held_out_score, held_out_seeds
from modgait.offline import pool_note

from .common import BEST_SO_FAR_AT, HELD_OUT_EVALS, append, compute, quadruped_problem
from .reuse import ReusedPrefix, asks_what_the_source_asked, reusable_prefix


def cmd_run(args: argparse.Namespace) -> None:
    from modgait.sim.problem import parse_problem
    from modgait.taskmanager.asktell import BudgetLoop
    from modgait.taskmanager.optimisers import make_optimiser

    controller = json.loads(args.controller)
    problem = quadruped_problem(controller, args.robot)
    dim = parse_problem(problem).dimension
    options = json.loads(args.options)
    opt = make_optimiser(args.algorithm, dim, args.seed, options)
    # --around: a diagnostic local search, not a learner: the optimiser's x in [-1, 1]^n
    # becomes clip(x0 + scale x) around a given (hand-made) vector
    x0 = np.array(json.loads(args.around)) if args.around else None

    def vec(x: np.ndarray) -> list[float]:
        y = x if x0 is None else np.clip(x0 + args.scale * x, -1.0, 1.0)
        return [float(v) for v in y]
    t0 = time.time()
    fitness: list[float] = []
    best_x: list[float] | None = None
    best_f = -math.inf
    reuse = ReusedPrefix(*reusable_prefix(args, problem, options)) if args.reuse else None

    def simulate(base: int, xs: list[list[float]]) -> list[float]:
        return c.fitnesses(problem, xs, run_seed=args.seed, indices=range(base, base + len(xs)), trials=args.trials)

    with compute(args) as c:
        loop = BudgetLoop(opt, max_evaluations=args.budget)  # as the task manager's driver drives it
        while (batch := loop.ask()) is not None:
            base = batch.start
            xs = [vec(x) for x in batch.vectors]
            if reuse is not None and asks_what_the_source_asked(opt) and reuse.covers(base, len(xs)):
                fits = reuse.take(base, xs)
            else:
                if reuse is not None and not reuse.verified:
                    reuse.verify(simulate)
                fits = simulate(base, xs)
            for x, f in zip(xs, fits, strict=True):
                if f > best_f:
                    best_f, best_x = f, x
            fitness += fits
            loop.tell(fits)
            if not batch.cut:  # a progress line per told batch (the budget's cut last one is not)
                print(f"  {len(fitness):5d} evals  best {best_f:6.2f}", flush=True)
        if reuse is not None and not reuse.verified:
            reuse.verify(simulate)
        assert best_x is not None
        seeds = held_out_seeds(args.seed, args.trials * HELD_OUT_EVALS)
        trials = c.trials(problem, best_x, seeds, args.trials)
    record = {
        "kind": "run", "label": args.label, "around": x0.tolist() if x0 is not None else None,
        "around_scale": args.scale if x0 is not None else None, "robot": args.robot, "problem": problem,
        "algorithm": {"name": args.algorithm, "options": options}, "seed": args.seed,
        "budget": args.budget, "trials": args.trials, "computed_on": pool_note(args.procs),
        "optimiser": opt.state_summary(), "reused": reuse.record if reuse is not None else None,
        **run_outcome(problem, fitness, best_f, best_x, seeds, trials, args.trials, t0),
    }
    append(Path(args.out), record)
    print_outcome(record)


def run_outcome(problem: dict[str, Any], fitness: list[float], best_f: float, best_x: list[float],
             seeds: list[int], trials: list[float], per_evaluation: int, t0: float) -> dict[str, Any]:
    """The keys every run record shares: its trace, its best and that best's held-out score."""
    held = held_out_score(trials, per_evaluation)
    curve = np.maximum.accumulate(np.array(fitness)).tolist()
    now = time.time()
    return {
        "evaluations": len(fitness), "best": best_f, "best_params": best_x, "held_out_trial_seeds": seeds,
        "held_out_trial_fitness": trials, "held_out": held, "held_out_bl_s": body_lengths_per_s(problem, held),
        "held_out_scores": aggregate_groups("min", trials, per_evaluation),
        "best_so_far": [curve[k - 1] for k in BEST_SO_FAR_AT if k <= len(curve)],
        "started_utc": _utc(t0), "finished_utc": _utc(now), "wall_s": round(now - t0, 1), "fitness": fitness,
    }


def _utc(epoch_s: float) -> str:
    """A record's time stamp: so a document can say when a run was made from its data alone."""
    return datetime.fromtimestamp(epoch_s, UTC).isoformat(timespec="seconds")


def print_outcome(r: dict[str, Any]) -> None:
    print(f"{r['label']} seed {r['seed']}: best {r['best']:.2f} m, held-out {r['held_out']:.2f} m "
          f"({r['held_out_bl_s']:.3f} BL/s) {r['held_out_scores']}")
