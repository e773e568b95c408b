"""How busy does a co-evolution keep the workers?

Starts an in-process server (SQLite in a temporary directory) and `modgait worker --procs N
--batch 1`, runs a small MAP-Elites co-evolution (`taskmanager.coevolution.driver`: every
body an ordinary CMA-ES run, all bodies of a generation driven at once) and prints, per
outer generation, each worker's busy share: the time it held a job (the union of its
trials' [started_at, finished_at] from the stored evaluations) over the generation's
window (from the generation's first job start to its last job's end). The issue's target is
at least 90 % busy during a generation.

    python bench/coevolve_utilisation.py                     # 2 workers, 8 bodies, 1 s trials
    python bench/coevolve_utilisation.py --workers 4 --bodies 16 --duration 2
"""

from __future__ import annotations

import argparse
import tempfile
import time
from datetime import datetime
from typing import Any

from modgait.protocol.client import ApiClient
from modgait.server.embedded import live_server
from modgait.taskmanager.coevolution.config import CoevolutionConfig
from modgait.taskmanager.coevolution.driver import (
    CoevolutionDriver,
    create_coevolution,
    read_document,
)

from modgait.experiment.aggregate import busy_seconds
from modgait.local_workers import start_workers, stop_workers


def _seconds(stamp: str) -> float:
    return datetime.fromisoformat(stamp).timestamp()


def generation_utilisation(client: ApiClient, run_ids: list[str]) -> dict[str, Any]:
    """Window and per-worker busy share of one outer generation's body runs."""
    held: dict[str, list[tuple[float, float]]] = {}
    for rid in run_ids:
        for ev in client.iter_evaluations(rid, fields="summary"):
            for trial in ev["trials"]:
                if trial["started_at"] and trial["finished_at"] and trial["worker_id"]:
                    span = (_seconds(trial["started_at"]), _seconds(trial["finished_at"]))
                    held.setdefault(trial["worker_id"], []).append(span)
    spans = [s for v in held.values() for s in v]
    start, end = min(a for a, _ in spans), max(b for _, b in spans)
    busy = {w: busy_seconds(v) / (end - start) for w, v in sorted(held.items())}
    return {"window_s": end - start, "busy": busy, "jobs": len(spans)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--bodies", type=int, default=8, help="bodies per outer generation")
    parser.add_argument("--generations", type=int, default=2, help="outer generations")
    parser.add_argument("--popsize", type=int, default=6, help="CMA-ES population of each body run")
    parser.add_argument(
        "--inner-generations", type=int, default=2, help="CMA-ES generations per body"
    )
    parser.add_argument("--trials", type=int, default=3, help="trials per evaluation")
    parser.add_argument("--duration", type=float, default=1.0, help="trial length in seconds")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    inner_budget = args.popsize * args.inner_generations
    config = CoevolutionConfig(
        loop="map-elites",
        loop_options={
            "initial_size": args.bodies,
            "batch_size": args.bodies,
            "max_modules": 12,
            "max_dofs": 8,
        },
        budget=args.bodies * inner_budget * args.generations,
        inner_budget=inner_budget,
        inner_options={"popsize": args.popsize},
        lamarckian=True,
    )
    problem = {
        "kind": "locomotion",
        "robot": {"preset": "quadruped"},
        "controller": {"type": "cpg"},
        "sim": {"duration_s": args.duration},
    }
    with tempfile.TemporaryDirectory() as tmp, live_server(f"sqlite:///{tmp}/modgait.db") as url:
        workers = start_workers(url, args.workers, batch=1, wait_s=1, quiet=True)
        try:
            with ApiClient(url) as client:
                run = create_coevolution(
                    client, problem, config, seed=args.seed, trials=args.trials
                )
                started = time.monotonic()
                result = CoevolutionDriver(client, run["id"], wait_s=2.0).drive()
                wall = time.monotonic() - started
                told = read_document(client, run["id"])["told"]
                print(
                    f"{args.workers} workers, {args.bodies} bodies x {args.generations} generations, "
                    f"CMA-ES {args.popsize} x {args.inner_generations}, {args.trials} trials of "
                    f"{args.duration:g} s: {result.evaluations} evaluations in {wall:.0f} s"
                )
                for g in range(result.generations):
                    ids = [t["run_id"] for t in told if t["generation"] == g]
                    u = generation_utilisation(client, ids)
                    shares = "  ".join(f"{w} {b:.1%}" for w, b in u["busy"].items())
                    mean = sum(u["busy"].values()) / args.workers
                    print(
                        f"  generation {g}: {u['jobs']} jobs in {u['window_s']:.1f} s, busy {mean:.1%} "
                        f"(per worker: {shares})"
                    )
        finally:
            stop_workers(workers)


if __name__ == "__main__":
    main()
