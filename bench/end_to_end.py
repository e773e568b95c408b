"""What does the server path cost on top of the simulations?

Runs the same small, fixed-seed experiment twice:

  A. in-process: the optimiser loop evaluates each population with a local process pool
     (one process per worker, same trial seeds as the server derives), no HTTP at all;
  B. distributed: a `modgait server` (gunicorn, SQLite) + `modgait worker --procs N` +
     the task manager's RunDriver over loopback.

Both start warm (pool processes / workers have imported pybullet and simulated once) and
are measured from the first ask to the last tell: wall time, and CPU time summed over every
process taking part (pool processes or server + worker processes, plus this one; read from
/proc). The CPU ratio B/A is what the server path costs on top of the simulations and
barely moves when other jobs load the machine; the wall ratio is what a user waits, and is
only meaningful on an otherwise idle machine. Also checks that both found the same best
fitness (they must: trials are deterministic).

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

from modgait.protocol.aggregates import aggregate_groups  # noqa: E402
from modgait.protocol.client import ApiClient  # noqa: E402
from modgait.protocol.seeds import derive_seed  # noqa: E402
from modgait.taskmanager import RunDriver, run_spec  # noqa: E402
from modgait.taskmanager.asktell import BudgetLoop  # noqa: E402
from modgait.taskmanager.optimisers import make_optimiser  # noqa: E402

from modgait.local_server import server_process  # noqa: E402

MODGAIT = [sys.executable, "-c", "from modgait.cli import main; main()"]


def _descendants(pid: int) -> list[int]:
    kids_file = Path(f"/proc/{pid}/task/{pid}/children")
    try:
        kids = [int(k) for k in kids_file.read_text().split()]
    except OSError:
        return [pid]
    return [pid] + [d for k in kids for d in _descendants(k)]


def cpu_seconds(pids: list[int]) -> dict[int, float]:
    """user + system CPU seconds so far of each live process."""
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[int, float] = {}
    for pid in pids:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        out[pid] = (int(fields[11]) + int(fields[12])) / tick
    return out


def cpu_used(before: dict[int, float], pids: list[int]) -> float:
    after = cpu_seconds(pids)
    return sum(after[p] - before.get(p, 0.0) for p in after)


def _warm(problem: dict[str, Any]) -> None:
    from modgait import sim

    short = {**problem, "sim": {**problem.get("sim", {}), "duration_s": 0.5}}
    sim.evaluate(short, [0.0] * sim.parse_problem(problem).dimension, 0)


def _trial(args: tuple[dict[str, Any], list[float], int]) -> float:
    from modgait import sim

    problem, params, seed = args
    return sim.evaluate(problem, params, seed).fitness


def in_process(
    problem: dict[str, Any], dimension: int, args: argparse.Namespace
) -> tuple[float, float]:
    """Path A: (wall seconds, best fitness)."""
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(args.procs, initializer=_warm, initargs=(problem,)) as pool:
        pool.map(_warm, [problem] * args.procs)  # wait until every process is up and warm
        pids = [os.getpid(), *(p.pid for p in pool._pool)]  # type: ignore[attr-defined]
        cpu0 = cpu_seconds(pids)
        started = time.perf_counter()
        # driven as the task manager drives path B (taskmanager.asktell): same asks and tells
        loop = BudgetLoop(make_optimiser(args.algorithm, dimension, args.seed, {}),
                          max_evaluations=args.evaluations)
        best = -math.inf
        while (batch := loop.ask()) is not None:
            jobs = [
                (problem, v.tolist(), derive_seed(args.seed, batch.start + i, t))
                for i, v in enumerate(batch.vectors)
                for t in range(args.trials)
            ]
            trial_fitness = pool.map(_trial, jobs, chunksize=1)
            fitnesses = aggregate_groups("min", trial_fitness, args.trials)  # the server's rule
            best = max(best, *fitnesses)
            loop.tell(fitnesses)
        return time.perf_counter() - started, cpu_used(cpu0, pids), best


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
            pids = [os.getpid(), *_descendants(url.proc.pid), *_descendants(workers.pid)]
            cpu0 = cpu_seconds(pids)
            started = time.perf_counter()
            result = RunDriver(client, run["id"]).drive()
            wall = time.perf_counter() - started
            cpu = cpu_used(cpu0, pids)
        finally:
            workers.send_signal(signal.SIGTERM)
            workers.wait(timeout=30)
        return wall, cpu, float(result.best_fitness)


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

    from modgait.sim.problem import parse_problem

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
    walls, cpus = [], []
    with tempfile.TemporaryDirectory(prefix="modgait-bench-") as tmp:
        for k in range(args.repeat):
            order = ("A", "B") if k % 2 == 0 else ("B", "A")
            res: dict[str, tuple[float, float, float]] = {}
            for path in order:
                if path == "A":
                    res[path] = in_process(problem, dimension, args)
                else:
                    res[path] = distributed(problem, args, Path(tmp))
                label = "A in-process     " if path == "A" else "B server+workers "
                wall, cpu, best = res[path]
                print(
                    f"  {label}: wall {wall:7.2f} s  cpu {cpu:7.2f} s  best fitness {best:.6f}",
                    flush=True,
                )
            walls.append(res["B"][0] / res["A"][0])
            cpus.append(res["B"][1] / res["A"][1])
            same = np.isclose(res["A"][2], res["B"][2], rtol=0, atol=1e-12)
            print(
                f"  ratio B/A: cpu {cpus[-1]:.3f} ({100 * (cpus[-1] - 1):+.1f}%), "
                f"wall {walls[-1]:.3f} ({100 * (walls[-1] - 1):+.1f}%), same best: {'yes' if same else 'NO'}"
            )
    if args.repeat > 1:
        cpu, wall = statistics.median(cpus), statistics.median(walls)
        print(
            f"median over {args.repeat} pairs: cpu ratio {cpu:.3f} ({100 * (cpu - 1):+.1f}%), "
            f"wall ratio {wall:.3f} ({100 * (wall - 1):+.1f}%)"
        )
    print(f"load average now: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
