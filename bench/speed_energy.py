"""Speed against energy on a quadruped: a short NSGA-II run of two objectives (distance and
energy, -J) on an embedded server with local workers, then its Pareto front: its size, its
fastest and its most economical gait, and the run's wall time.

    python bench/speed_energy.py                        # 48 evaluations of 3 x 5 s trials
    python bench/speed_energy.py --budget 96 --duration 10 --procs 2
"""

from __future__ import annotations

import argparse
import tempfile
import time

from modgait.protocol.client import ApiClient

from modgait.notebook import optimise


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=48)
    parser.add_argument("--population", type=int, default=8)
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--procs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    problem = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
               "sim": {"duration_s": args.duration}, "objectives": [{"name": "distance"}, {"name": "energy"}]}
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="modgait-bench-") as folder:
        result = optimise(problem, algorithm="optuna-nsga2", options={"population_size": args.population},
                          budget=args.budget, trials=args.trials, seed=args.seed, procs=args.procs, data_dir=folder,
                          keep=True, progress=False)
        with result, ApiClient(result.url) as client:
            front = client.front(result.run_id)
    wall = time.monotonic() - started
    members = sorted((p for p in front["points"] if p["front"]), key=lambda p: -p["fitnesses"][0])
    print(f"{result.evaluations} evaluations of {args.trials} x {args.duration:g} s trials, {args.procs} worker "
          f"processes, seed {args.seed}: {wall:.0f} s wall")
    print(f"front: {front['front_size']} of {front['evaluations']} evaluations non-dominated (min of {args.trials} "
          "trials per objective)")
    for p in members:
        print(f"  evaluation {p['index']:>3} (generation {p['generation']}): distance {p['fitnesses'][0]:7.3f} m   "
              f"energy {-p['fitnesses'][1]:8.2f} J   {p['fitnesses'][0] / max(1e-9, -p['fitnesses'][1]):.4f} m/J")


if __name__ == "__main__":
    main()
