"""What exact pruning saves on the comparison grid's runs, replayed from their stored trials.

Each finished grid run of an optimiser with an exact threshold (random search, both
Nelder-Mead variants) is asked again batch by batch from its seed, as the driver does it
(``BudgetLoop``, ``prune_threshold``), and told what a pruning run would have been told:
an evaluation with a trial strictly below the batch's ``prune_below`` gets its upper bound
(the min of its trials up to that one), every other evaluation its stored fitness. The
asks must stay the stored ones and the best the stored best: that is the exactness check
on real data. Two figures of trials saved are printed per method:

* ``ideal``: an evaluation's trials run one after the other, so every trial after the
  first one below the threshold is skipped;
* ``W workers``: the server's order (a pruning batch trial by trial, ``rules.claim_order``)
  on W workers claiming one job at a time, each trial taking its stored wall time; a trial
  is skipped only if a trial of its evaluation below the threshold had finished when it
  would be claimed.

    python bench/pruning.py                      # every finished grid run, W = 4 and 16
    python bench/pruning.py --workers 1 8 --method random
"""

from __future__ import annotations

import argparse
import heapq
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from modgait.protocol.aggregates import prunes
from modgait.protocol.status import EvalStatus
from modgait.server.store.rules import claim_order
from modgait.sim.problem import parse_problem
from modgait.taskmanager.asktell import BudgetLoop, prune_threshold
from modgait.taskmanager.driver import run_optimiser
from modgait.taskmanager.replay import check_asks

from modgait.experiment import dataset

EXACT = ("random", "nelder-mead")  # the grid's algorithms with an exact threshold


@dataclass
class Tally:
    runs: int = 0
    evaluations: int = 0
    trials: int = 0  # trials the stored (unpruned) runs ran
    pruned: int = 0  # evaluations a pruning run would store as pruned
    ideal: int = 0  # trials skipped, trials one after the other
    scheduled: dict[int, int] = field(default_factory=lambda: defaultdict(int))  # workers -> trials skipped
    same_asks: int = 0  # runs whose every ask stayed the stored one
    same_best: int = 0
    max_abs_diff: float = 0.0


def first_below(fitnesses: Sequence[float], threshold: float) -> int | None:
    """The index of the first trial strictly below the threshold (the one that prunes)."""
    return next((t for t, f in enumerate(fitnesses) if prunes(f, threshold)), None)


def scheduled_skips(trials: list[list[float]], walls: list[list[float]], threshold: float, workers: int) -> int:
    """Trials of one batch skipped in the server's claim order on `workers` workers."""
    free = [0.0] * workers
    done: dict[int, list[tuple[float, float]]] = defaultdict(list)  # evaluation -> (finished at, fitness)
    skipped = 0
    for i, t in claim_order(len(trials), len(trials[0]) if trials else 0, threshold):
        now = heapq.heappop(free)
        if any(at <= now and prunes(f, threshold) for at, f in done[i]):
            skipped += 1
            heapq.heappush(free, now)
            continue
        end = now + walls[i][t]
        done[i].append((end, trials[i][t]))
        heapq.heappush(free, end)
    return skipped


def replay(run: dataset.Run, tally: Tally, workers: Sequence[int]) -> None:
    """Replay one stored run with pruning, adding its figures to `tally`."""
    optimiser = run_optimiser({"algorithm": run.algorithm, "dimension": parse_problem(run.problem).dimension,
                               "seed": run.seed})
    loop = BudgetLoop(optimiser, max_evaluations=run.budget)
    k, same = 0, True
    pruned_best = -math.inf
    while (batch := loop.ask()) is not None and k + len(batch.vectors) <= len(run.params):
        stored = range(k, k + len(batch.vectors))
        check = check_asks(batch.vectors, [run.params[j] for j in stored])
        tally.max_abs_diff = max(tally.max_abs_diff, check.max_abs_diff)
        if check.mismatch is not None:
            same = False
            break
        threshold = prune_threshold(optimiser, "min", run.trials_per_evaluation)
        told, trials, walls = [], [], []
        for j in stored:
            values = [float(t["fitness"]) for t in run.trials[j] if t.get("fitness") is not None]
            done = (run.statuses[j] if run.statuses else EvalStatus.DONE) == EvalStatus.DONE
            tally.evaluations += 1
            tally.trials += len(values)
            cut = first_below(values, threshold) if done and threshold is not None else None
            if cut is None:
                told.append(float(run.fitness[j]) if done and run.fitness[j] is not None else -math.inf)
                if done and run.fitness[j] is not None:
                    pruned_best = max(pruned_best, float(run.fitness[j]))
            else:
                tally.pruned += 1
                tally.ideal += len(values) - (cut + 1)
                told.append(min(values[: cut + 1]))
            if done and len(values) == run.trials_per_evaluation:
                trials.append(values)
                walls.append([float(t.get("wall_time_s") or 1.0) for t in run.trials[j]])
        if threshold is not None and trials:
            for w in workers:
                tally.scheduled[w] += scheduled_skips(trials, walls, threshold, w)
        loop.tell(told)
        k += len(batch.vectors)
    tally.runs += 1
    tally.same_asks += int(same and k == len(run.params))
    tally.same_best += int(run.best is not None and pruned_best == run.best)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("experiments"), help="folder of evaluations.jsonl.gz")
    parser.add_argument("--workers", type=int, nargs="+", default=[4, 16], help="worker counts of the scheduled figure")
    parser.add_argument("--method", action="append", help="only these grid methods (e.g. random, nm-spec)")
    args = parser.parse_args()
    tallies: dict[str, Tally] = defaultdict(Tally)
    for run in dataset.load(args.data):
        if run.kind != "grid" or not run.finished or run.algorithm.get("name") not in EXACT:
            continue
        if args.method and run.method not in args.method:
            continue
        replay(run, tallies[run.method], args.workers)
    print(f"{'method':<10} {'runs':>4} {'evals':>6} {'trials':>7} {'pruned':>7} {'ideal saved':>12} "
          + " ".join(f"{f'{w} workers':>11}" for w in args.workers) + "  same asks  same best  max |diff|")
    for method, t in sorted(tallies.items()):
        shares = " ".join(f"{t.scheduled[w] / t.trials:>11.1%}" for w in args.workers)
        print(f"{method:<10} {t.runs:>4} {t.evaluations:>6} {t.trials:>7} {t.pruned:>7} {t.ideal / t.trials:>12.1%} "
              f"{shares}  {t.same_asks:>4}/{t.runs:<4}  {t.same_best:>4}/{t.runs:<4}  {t.max_abs_diff:.2g}")


if __name__ == "__main__":
    main()
