"""Speed of one locomotion trial: `python bench/sim_speed.py [--duration 20] [--trials 6]`.

For the quadruped with each controller it prints:
- simulated seconds per wall second (settle + run) and wall time of one trial;
- trials per second in 1 and in 2 processes;
- overhead: a full trial's wall time divided by (a) bare ``stepSimulation`` of the same
  freshly built robot for the same number of steps, servos holding the initial posture,
  and (b) the time spent inside ``stepSimulation`` during the trial itself. (b) is the
  fair measure of controller + bookkeeping cost: (a) differs in how many contacts the
  resting robot has (a robot lying flat has more contacts than one walking).
Figures are medians over repetitions; on a shared machine compare ratios, not absolutes.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from modgait.sim.controllers import make_controller  # noqa: E402
from modgait.sim.gaits import quadruped_cpg_walk  # noqa: E402
from modgait.sim.trial import draw_plan  # noqa: E402

from modgait import sim  # noqa: E402
from modgait.offline import TrialPool  # noqa: E402

WALK = quadruped_cpg_walk()  # docs/sim.md: the hand-made walk, for the default CPG


def problem(controller: str, duration: float) -> dict:
    return {
        "kind": "locomotion",
        "robot": {"preset": "quadruped"},
        "controller": {"type": controller},
        "sim": {"duration_s": duration},
    }


def params_for(controller: str, dimension: int, k: int) -> list[float]:
    if controller == "cpg" and k == 0:
        return WALK
    return np.random.default_rng(100 + k).uniform(-1, 1, dimension).tolist()


def _batch(args: tuple[str, float, int, int]) -> int:
    controller, duration, start, count = args
    prob = sim.parse_problem(problem(controller, duration))
    for k in range(start, start + count):
        sim.evaluate(prob, params_for(controller, prob.dimension, k), k)
    return count


def overheads(controller: str, duration: float, reps: int) -> dict[str, float]:
    from modgait.sim.physics import bare_stepping_time, engine, run_episode

    prob = sim.parse_problem(problem(controller, duration))
    walls, sims, ratio_bare, ratio_inside = [], [], [], []
    for k in range(reps):
        x = params_for(controller, prob.dimension, k)
        plan = draw_plan(prob, k)
        inside = [0.0]

        def timed_step(acc: list[float] = inside) -> None:
            t0 = time.perf_counter()
            engine.step()
            acc[0] += time.perf_counter() - t0

        t0 = time.perf_counter()
        out = run_episode(plan, make_controller(prob.controller, x, prob.layout))
        wall = time.perf_counter() - t0
        out_timed = run_episode(
            plan, make_controller(prob.controller, x, prob.layout), step_fn=timed_step
        )
        wall_timed = out_timed.wall_time_s
        bare = bare_stepping_time(plan, make_controller(prob.controller, x, prob.layout), out.steps)
        walls.append(wall)
        sims.append(out.steps * prob.sim.timestep_s / wall)
        ratio_bare.append(wall / bare)
        ratio_inside.append(wall_timed / inside[0])
    return {
        "wall": statistics.median(walls),
        "sim_per_wall": statistics.median(sims),
        "ratio_bare": statistics.median(ratio_bare),
        "ratio_inside": statistics.median(ratio_inside),
    }


def throughput(controller: str, duration: float, trials: int, procs: int) -> float:
    if procs == 1:
        t0 = time.perf_counter()
        _batch((controller, duration, 0, trials))
        return trials / (time.perf_counter() - t0)
    per = trials // procs
    with TrialPool(procs) as pool:  # the product's local pool (modgait.offline), as every study uses it
        pool.map([(controller, duration, 0, 1)] * procs, task=_batch)  # warm up imports/clients
        t0 = time.perf_counter()
        done = sum(pool.map([(controller, duration, i * per, per) for i in range(procs)], task=_batch))
        return done / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="run time of a trial (s)")
    ap.add_argument("--trials", type=int, default=6, help="trials per throughput measurement")
    ap.add_argument("--reps", type=int, default=3, help="repetitions of the overhead measurement")
    args = ap.parse_args()
    print(
        f"quadruped, {args.duration:g} s trials, timestep 1/240 s, control 100 Hz, cpus={os.cpu_count()}"
    )
    print(
        f"{'controller':<11}{'trial wall s':>13}{'sim s/wall s':>14}{'trials/s 1p':>13}{'trials/s 2p':>13}"
        f"{'full/bare':>11}{'full/inside':>13}"
    )
    for controller in ("cpg", "fourier", "lsm"):
        o = overheads(controller, args.duration, args.reps)
        t1 = throughput(controller, args.duration, args.trials, 1)
        t2 = throughput(controller, args.duration, 2 * args.trials, 2)
        print(
            f"{controller:<11}{o['wall']:>13.3f}{o['sim_per_wall']:>14.1f}{t1:>13.2f}{t2:>13.2f}"
            f"{o['ratio_bare']:>11.2f}{o['ratio_inside']:>13.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
