"""What experiments/coevolution.toml will cost: `python bench/coevolution_study_cost.py [--trials 3]`.

Simulates `--trials` trials of each fixed body of the study (its problems as the study resolves
them: 20 s, envelope servo) with random CPG vectors, prints each trial's CPU and wall time (and
how far the random gaits went: the bodies build and move), and
the study's total CPU hours: every arm's evaluations x the study's trials per evaluation x the
mean trial cost (a co-evolved body is charged the fixed bodies' mean: its size is between theirs).
On a shared machine the wall time is the load's; the CPU time is the one to compare.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from modgait.sim import evaluate
from modgait.sim.problem import parse_problem

from modgait.experiment.study import load_study

STUDY = Path(__file__).resolve().parents[1] / "experiments" / "coevolution.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3, help="trials timed per fixed body")
    args = parser.parse_args()
    study = load_study(STUDY)
    cells = study.cells()
    costs: list[float] = []
    seen: set[str] = set()
    for cell in cells:
        if cell.coevolution is not None or cell.tag in seen:
            continue
        seen.add(cell.tag)
        problem = cell.problem()
        rng = np.random.default_rng(0)
        cpu, wall, metres = [], [], []
        for k in range(args.trials):
            params = list(rng.uniform(-1.0, 1.0, parse_problem(problem).dimension))
            c0, w0 = time.process_time(), time.monotonic()
            metres.append(evaluate(problem, params, k).fitness)
            cpu.append(time.process_time() - c0)
            wall.append(time.monotonic() - w0)
        costs += cpu
        print(f"{cell.tag:<10} {problem['sim']['duration_s']:g} s trial: CPU {statistics.median(cpu):.2f} s "
              f"(median of {args.trials}), wall {statistics.median(wall):.2f} s; random gaits walked "
              f"{', '.join(f'{m:.2f}' for m in metres)} m")
    trials = sum(c.budget for c in cells) * study.spec.trials
    hours = trials * statistics.fmean(costs) / 3600
    print(f"study: {len(cells)} runs, {sum(c.budget for c in cells)} evaluations, {trials} trials: about "
          f"{hours:.1f} CPU hours ({hours / 2:.1f} h of two free cores), held-out trials aside")


if __name__ == "__main__":
    main()
