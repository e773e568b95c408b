"""Speed of one locomotion trial: `python bench/sim_speed.py [--duration 20] [--trials 6]`.

For the quadruped with each controller and each servo (``position``, the idealised motor of
the stored runs, and ``envelope``, the real servo of new runs; ``--servos`` picks) it prints:
- simulated seconds per wall second (settle + run) and wall time of one trial;
- trials per second in 1 and in 2 processes;
- overhead: a full trial's wall time divided by (a) bare ``stepSimulation`` of the same
  freshly built robot for the same number of steps, servos holding the initial posture,
  and (b) the time spent inside ``stepSimulation`` during the trial itself. (b) is the
  fair measure of controller + bookkeeping cost: (a) differs in how many contacts the
  resting robot has (a robot lying flat has more contacts than one walking).
- the envelope servo's trial cost over the idealised one's (same controller, trial seeds
  and parameters): CPU seconds of the two run back to back per repetition, the order
  alternating, which other jobs on a shared machine disturb far less than wall time
  (``cpu env/pos``; ``steps env/pos`` is the same ratio of the CPU time inside
  ``stepSimulation``: what a gait's contacts cost, not the servo's own code).
- what a trial costs outside ``stepSimulation``, measured directly: CPU milliseconds of the same
  trial with a physics step that does nothing (``outside_cost``), steadier than ``full/inside``
  on a busy machine.
Then the default CPG walk's trial on rough ground (``sim.terrain`` rough: its defaults, and
with 0.1 m cells) against the same trial on flat ground, alternated in one run (issue 31:
at most 1.5x at the defaults).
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


ROUGH = {
    "rough": {"type": "rough"},  # sim.terrain's defaults: 3 cm bumps, 0.2 m cells, a 24 m field
    "fine-rough": {"type": "rough", "cell_m": 0.1},  # a vertex per module: rougher, dearer
}
SERVOS = ("position", "envelope")


def problem(controller: str, duration: float, servo: str = "position", terrain: object = "flat") -> dict:
    return {
        "kind": "locomotion",
        "robot": {"preset": "quadruped"},
        "controller": {"type": controller},
        "sim": {"duration_s": duration, "servo": servo, "terrain": terrain},
    }


def params_for(controller: str, dimension: int, k: int) -> list[float]:
    if controller == "cpg" and k == 0:
        return WALK
    return np.random.default_rng(100 + k).uniform(-1, 1, dimension).tolist()


def _batch(args: tuple[str, float, int, int, str]) -> int:
    controller, duration, start, count, servo = args
    prob = sim.parse_problem(problem(controller, duration, servo))
    for k in range(start, start + count):
        sim.evaluate(prob, params_for(controller, prob.dimension, k), k)
    return count


def overheads(controller: str, duration: float, reps: int, servo: str) -> dict[str, float]:
    from modgait.sim.physics import bare_stepping_time, engine, run_episode

    prob = sim.parse_problem(problem(controller, duration, servo))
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


def outside_cost(controller: str, duration: float, reps: int, servo: str) -> float:
    """CPU seconds of a trial whose physics step does nothing (the robot never moves): the
    world build, the settle and every tick's controller, servo commands, state reads, checks
    and metrics, i.e. what a trial costs outside ``stepSimulation``. The minimum over
    ``reps`` trials: other jobs only ever add to it."""
    from modgait.sim.physics import run_episode

    prob = sim.parse_problem(problem(controller, duration, servo))
    best = float("inf")
    for k in range(reps):
        x = params_for(controller, prob.dimension, k)
        plan, ctrl = draw_plan(prob, k), make_controller(prob.controller, x, prob.layout)
        c0 = time.process_time()
        run_episode(plan, ctrl, step_fn=lambda: None)
        best = min(best, time.process_time() - c0)
    return best


def terrain_cost(duration: float, reps: int) -> dict[str, dict[str, float]]:
    """Median wall and CPU time of the CPG walk's trial on flat ground and on each rough
    ground, alternated trial by trial on the same seeds (a busy moment of the machine hits
    all; CPU time, this process's own, is the steadier figure on a shared machine), and
    each rough ground's median ratio to flat in both."""
    grounds = {"flat": "flat", **ROUGH}
    probs = {name: sim.parse_problem(problem("cpg", duration, terrain=t)) for name, t in grounds.items()}
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in grounds}
    for k in range(reps):
        for name, prob in probs.items():
            w0, c0 = time.perf_counter(), time.process_time()
            sim.evaluate(prob, WALK, k)
            times[name].append((time.perf_counter() - w0, time.process_time() - c0))
    out = {}
    for name in ROUGH:
        pairs = list(zip(times["flat"], times[name], strict=True))
        out[name] = {
            "flat": statistics.median(w for w, _ in times["flat"]),
            "rough": statistics.median(w for w, _ in times[name]),
            "wall_ratio": statistics.median(r[0] / f[0] for f, r in pairs),
            "cpu_ratio": statistics.median(r[1] / f[1] for f, r in pairs),
        }
    return out


def servo_cost(controller: str, duration: float, reps: int) -> dict[str, float]:
    """CPU seconds of a trial (and inside its stepSimulation) with the envelope servo over
    the idealised one, the two run back to back on the same vector and trial seed."""
    from modgait.sim.physics import engine, run_episode

    cpu = {servo: 0.0 for servo in SERVOS}
    inside = {servo: 0.0 for servo in SERVOS}
    for k in range(reps):
        for servo in SERVOS if k % 2 == 0 else SERVOS[::-1]:
            prob = sim.parse_problem(problem(controller, duration, servo))
            x = params_for(controller, prob.dimension, k)

            def timed_step(servo: str = servo) -> None:
                t0 = time.process_time()
                engine.step()
                inside[servo] += time.process_time() - t0

            c0 = time.process_time()
            run_episode(draw_plan(prob, k), make_controller(prob.controller, x, prob.layout), step_fn=timed_step)
            cpu[servo] += time.process_time() - c0
    return {"cpu": cpu["envelope"] / cpu["position"], "steps": inside["envelope"] / inside["position"]}


def throughput(controller: str, duration: float, trials: int, procs: int, servo: str) -> float:
    if procs == 1:
        t0 = time.perf_counter()
        _batch((controller, duration, 0, trials, servo))
        return trials / (time.perf_counter() - t0)
    per = trials // procs
    with TrialPool(procs) as pool:  # the product's local pool (modgait.offline), as every study uses it
        pool.map([(controller, duration, 0, 1, servo)] * procs, task=_batch)  # warm up imports/clients
        t0 = time.perf_counter()
        done = sum(pool.map([(controller, duration, i * per, per, servo) for i in range(procs)], task=_batch))
        return done / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="run time of a trial (s)")
    ap.add_argument("--trials", type=int, default=6, help="trials per throughput measurement")
    ap.add_argument("--reps", type=int, default=3, help="repetitions of the overhead measurement")
    ap.add_argument("--servos", default=",".join(SERVOS), help="comma list of servo models to time")
    ap.add_argument("--no-throughput", action="store_true", help="skip the 1- and 2-process throughput")
    ap.add_argument("--cost-reps", type=int, default=6, help="repetitions of the envelope/position CPU ratio")
    args = ap.parse_args()
    servos = [s for s in args.servos.split(",") if s]
    print(
        f"quadruped, {args.duration:g} s trials, timestep 1/240 s, control 100 Hz, cpus={os.cpu_count()}"
    )
    print(
        f"{'controller':<11}{'servo':<10}{'trial wall s':>13}{'sim s/wall s':>14}{'trials/s 1p':>13}"
        f"{'trials/s 2p':>13}{'full/bare':>11}{'full/inside':>13}{'wall/position':>15}"
    )
    for controller in ("cpg", "fourier", "lsm"):
        walls: dict[str, float] = {}
        for servo in servos:
            o = overheads(controller, args.duration, args.reps, servo)
            walls[servo] = o["wall"]
            if args.no_throughput:
                t1 = t2 = float("nan")
            else:
                t1 = throughput(controller, args.duration, args.trials, 1, servo)
                t2 = throughput(controller, args.duration, 2 * args.trials, 2, servo)
            versus = f"{o['wall'] / walls['position']:>15.2f}" if "position" in walls else f"{'':>15}"
            print(
                f"{controller:<11}{servo:<10}{o['wall']:>13.3f}{o['sim_per_wall']:>14.1f}{t1:>13.2f}{t2:>13.2f}"
                f"{o['ratio_bare']:>11.2f}{o['ratio_inside']:>13.2f}{versus}",
                flush=True,
            )
        outside = {servo: outside_cost(controller, args.duration, 2 * args.reps, servo) for servo in servos}
        print(f"{controller:<11}outside stepSimulation (a trial with the step skipped, CPU ms, min of "
              f"{2 * args.reps}): " + ", ".join(f"{servo} {1e3 * t:.1f}" for servo, t in outside.items()), flush=True)
        if set(SERVOS) <= set(servos) and args.cost_reps > 0:
            c = servo_cost(controller, args.duration, args.cost_reps)
            print(f"{controller:<11}envelope over position, side by side: cpu env/pos {c['cpu']:.2f}, "
                  f"steps env/pos {c['steps']:.2f}", flush=True)
    for name, cost in terrain_cost(args.duration, 3 * args.reps).items():
        print(
            f"cpg walk, flat vs {name} ground {ROUGH[name]}: trial wall s {cost['flat']:.3f} flat, "
            f"{cost['rough']:.3f} {name}; {name}/flat {cost['wall_ratio']:.2f} in wall time, "
            f"{cost['cpu_ratio']:.2f} in CPU time (medians of {3 * args.reps} trials each, alternated)"
        )

if __name__ == "__main__":
    main()
