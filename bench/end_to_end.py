"""What does the server path cost on top of the simulations?

Runs the same small, fixed-seed experiment twice:

  A. in-process: the optimiser loop evaluates each population with a local process pool
     (one process per worker, same trial seeds as the server derives), no HTTP at all;
  B. distributed: a `modgait server` (gunicorn, SQLite) + `modgait worker --procs N` +
     the task manager's RunDriver over loopback.

Both start warm (pool processes / workers have imported pybullet and simulated once) and
are timed from the first ask to the last tell. Prints both wall times, the ratio B/A and
whether both found the same best fitness (they must: trials are deterministic).

    python bench/end_to_end.py                      # 66 evaluations x 3 trials of 10 s, 2 procs
    python bench/end_to_end.py --repeat 2 --duration 20
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from modgait.client import ApiClient  # noqa: E402
from server.store.common import derive_seed  # noqa: E402
from server.testing import server_process  # noqa: E402
from taskmanager import RunDriver, run_spec  # noqa: E402
from taskmanager.optimisers import make_optimiser  # noqa: E402

MODGAIT = [sys.executable, "-c", "from modgait.cli import main; main()"]


def _warm(problem: dict[str, Any]) -> None:
    import sim

    short = {**problem, "sim": {**problem.get("sim", {}), "duration_s": 0.5}}
    sim.evaluate(short, [0.0] * sim.parse_problem(problem).dimension, 0)


def _trial(args: tuple[dict[str, Any], list[float], int]) -> float:
    import sim

    problem, params, seed = args
    return sim.evaluate(problem, params, seed).fitness


def in_process(
    problem: dict[str, Any], dimension: int, args: argparse.Namespace
) -> tuple[float, float]:
    """Path A: (wall seconds, best fitness)."""
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(args.procs, initializer=_warm, initargs=(problem,)) as pool:
        pool.map(_warm, [problem] * args.procs)  # wait until every process is up and warm
        started = time.perf_counter()
        opt = make_optimiser(args.algorithm, dimension, args.seed, {})
        done, best = 0, -math.inf
        while done < args.evaluations and not opt.done:
            vectors = opt.ask()
            batch = vectors[: args.evaluations - done]
            jobs = [
                (problem, [float(x) for x in v], derive_seed(args.seed, done + i, t))
                for i, v in enumerate(batch)
                for t in range(args.trials)
            ]
            trial_fitness = pool.map(_trial, jobs, chunksize=1)
            fitnesses = [
                min(trial_fitness[i * args.trials : (i + 1) * args.trials])
                for i in range(len(batch))
            ]
            done += len(batch)
            best = max(best, *fitnesses)
            if len(batch) == len(vectors):
                opt.tell(vectors, fitnesses)
        return time.perf_counter() - started, best


def distributed(
    problem: dict[str, Any], args: argparse.Namespace, tmp: Path
) -> tuple[float, float]:
    """Path B: (wall seconds, best fitness)."""
    store = f"sqlite:///{tmp / f'bench-{time.monotonic_ns()}.db'}"
    with server_process(store, log_path=str(tmp / "server.log")) as url:
        env = {**os.environ}
        env.pop("MODGAIT_TOKEN", None)
        with open(tmp / "workers.log", "ab") as log:
            workers = subprocess.Popen(
                [
                    *MODGAIT,
                    "worker",
                    "--server",
                    url,
                    "--procs",
                    str(args.procs),
                    "--wait",
                    "5",
                    "-q",
                ],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
            )
        try:
            client = ApiClient(url)
            # warm-up run: every worker process imports pybullet and simulates once
            short = {**problem, "sim": {**problem.get("sim", {}), "duration_s": 0.5}}
            warm = client.create_run(
                run_spec(
                    short, algorithm="random", max_evaluations=args.procs * 4, trials=1, seed=1
                )
            )
            RunDriver(client, warm["id"]).drive()
            run = client.create_run(
                run_spec(
                    problem,
                    algorithm=args.algorithm,
                    max_evaluations=args.evaluations,
                    trials=args.trials,
                    seed=args.seed,
                )
            )
            started = time.perf_counter()
            result = RunDriver(client, run["id"]).drive()
            wall = time.perf_counter() - started
        finally:
            workers.send_signal(signal.SIGTERM)
            workers.wait(timeout=30)
        return wall, float(result.best_fitness)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--evaluations", type=int, default=66)
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per trial")
    parser.add_argument("--procs", type=int, default=2)
    parser.add_argument("--algorithm", default="cma-es")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--repeat", type=int, default=1, help="A/B pairs (alternating order)")
    args = parser.parse_args()

    from sim.problem import parse_problem

    problem = parse_problem(
        {
            "kind": "locomotion",
            "robot": {"preset": "quadruped"},
            "controller": {"type": "cpg"},
            "sim": {"duration_s": args.duration},
        }
    ).model_dump(mode="json")
    dimension = parse_problem(problem).dimension
    print(
        f"experiment: quadruped/cpg, {args.algorithm}, {args.evaluations} evaluations x {args.trials} trials "
        f"of {args.duration:g} s, seed {args.seed}, {args.procs} processes"
    )
    ratios = []
    with tempfile.TemporaryDirectory(prefix="modgait-bench-") as tmp:
        for k in range(args.repeat):
            order = ("A", "B") if k % 2 == 0 else ("B", "A")
            res: dict[str, tuple[float, float]] = {}
            for path in order:
                res[path] = (
                    in_process(problem, dimension, args)
                    if path == "A"
                    else distributed(problem, args, Path(tmp))
                )
                print(
                    f"  {'A in-process ' if path == 'A' else 'B server+workers'}: {res[path][0]:7.2f} s   "
                    f"best fitness {res[path][1]:.6f}",
                    flush=True,
                )
            ratio = res["B"][0] / res["A"][0]
            ratios.append(ratio)
            same = np.isclose(res["A"][1], res["B"][1], rtol=0, atol=1e-12)
            print(
                f"  ratio B/A = {ratio:.3f}  (overhead {100 * (ratio - 1):+.1f}%), same best: {'yes' if same else 'NO'}"
            )
    if len(ratios) > 1:
        med = statistics.median(ratios)
        print(
            f"median ratio over {len(ratios)} pairs: {med:.3f} (overhead {100 * (med - 1):+.1f}%)"
        )


if __name__ == "__main__":
    main()
