"""Where a trial's wall time goes: `python bench/trial_profile.py [--duration 20] [--reps 5]`.

Quadruped, CPG controller, today's defaults (sim/defaults.py); the hand-made walk and a few
random vectors. Prints three views:

1. perf_counter accounting, no profiler: a trial's wall time split into the time inside
   ``stepSimulation`` (timed by wrapping the step function), building the world and the
   robot, and the rest (controller loop, servo commands, state reads, checks, metrics).
2. cProfile of the same trials, grouped by where the time is spent (own time of each
   function): stepping, world/robot setup calls, per-tick pybullet I/O, controller code,
   episode loop, trial bookkeeping (problem parsing, perturbations, metrics, path). The
   profiler inflates the Python parts, so read this view for the split among them.
3. Contact solving inside ``stepSimulation``: CPU seconds of the same trials with
   ``solver_iterations`` 50, 10 and 1 (``sim.solver_iterations``, pybullet's
   numSolverIterations); the solver's share is estimated from the slope (time per
   iteration). The gait changes slightly with the iterations (and so the contacts), so
   read it as an estimate.

Figures are medians / sums over the repetitions; on a shared machine compare ratios.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time
from collections.abc import Callable

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import modgait.sim.physics.episode as episode  # noqa: E402
from modgait.sim.controllers import make_controller  # noqa: E402
from modgait.sim.gaits import quadruped_cpg_walk  # noqa: E402
from modgait.sim.physics import engine, run_episode  # noqa: E402
from modgait.sim.trial import draw_plan  # noqa: E402

from modgait import sim  # noqa: E402

_FRESH_WORLD = episode.fresh_world
_SPAWN = episode._spawn


def patched(setup_acc: list[float] | None = None) -> None:
    """Wrap the episode's world reset and robot spawn to time them (None: unwrap)."""

    def fresh_world(*a: object, **k: object) -> object:
        t0 = time.perf_counter()
        plane = _FRESH_WORLD(*a, **k)
        if setup_acc is not None:
            setup_acc[0] += time.perf_counter() - t0
        return plane

    def spawn(*a: object, **k: object) -> object:
        t0 = time.perf_counter()
        out = _SPAWN(*a, **k)
        if setup_acc is not None:
            setup_acc[0] += time.perf_counter() - t0
        return out

    if setup_acc is None:
        episode.fresh_world, episode._spawn = _FRESH_WORLD, _SPAWN  # type: ignore[assignment]
        return
    episode.fresh_world = fresh_world  # type: ignore[assignment]
    episode._spawn = spawn  # type: ignore[assignment]


def problem(duration: float, **settings: float) -> sim.LocomotionProblem:
    return sim.parse_problem(
        {
            "kind": "locomotion",
            "robot": {"preset": "quadruped"},
            "controller": {"type": "cpg"},
            "sim": {"duration_s": duration, **settings},
        }
    )


def vectors(dimension: int, n: int) -> list[list[float]]:
    out = [quadruped_cpg_walk()]
    rng = np.random.default_rng(7)
    out += [rng.uniform(-1, 1, dimension).tolist() for _ in range(n - 1)]
    return out


def timed_stepper(acc: list[float]) -> Callable[[], None]:
    step = engine.step

    def timed() -> None:
        t0 = time.perf_counter()
        step()
        acc[0] += time.perf_counter() - t0

    return timed


def accounting(prob: sim.LocomotionProblem, xs: list[list[float]], reps: int) -> None:
    """View 1: no profiler; stepping is timed around each call (a ~0.1 us timer each)."""
    totals = {"trial": 0.0, "step": 0.0, "setup": 0.0}
    for rep in range(reps):
        for i, x in enumerate(xs):
            seed = 1000 * rep + i
            inside = [0.0]
            setup = [0.0]
            t0 = time.perf_counter()
            plan = draw_plan(prob, seed)
            ctrl = make_controller(prob.controller, x, prob.layout)
            patched(setup_acc=setup)
            out = run_episode(plan, ctrl, step_fn=timed_stepper(inside))
            sim.trial.result_from_outcome(out, plan, out.wall_time_s, seed)
            totals["trial"] += time.perf_counter() - t0
            totals["step"] += inside[0]
            totals["setup"] += setup[0]
    patched()
    n = reps * len(xs)
    t = totals["trial"]
    rest = t - totals["step"] - totals["setup"]
    print(f"1. perf_counter accounting over {n} trials (mean trial wall {t / n:.3f} s)")
    for name, v in (
        ("stepSimulation", totals["step"]),
        ("world reset + robot build", totals["setup"]),
        ("controller loop + bookkeeping (rest)", rest),
    ):
        print(f"   {name:<40}{v / n:>8.3f} s {100 * v / t:>6.1f} %")


def _group(file: str, func: str) -> str:
    if "stepSimulation" in func:
        return "pybullet stepSimulation"
    if file == "~":  # C built-ins
        setup = (
            "resetSimulation",
            "createMultiBody",
            "createCollisionShape",
            "createVisualShape",
            "setCollisionFilter",
            "changeDynamics",
            "setPhysicsEngineParameter",
            "setGravity",
            "resetJointState",
            "resetBasePositionAndOrientation",
            "getAABB",
        )
        if "pybullet" in func and any(s in func for s in setup):
            return "pybullet world/robot setup"
        if "pybullet" in func:
            return "pybullet per-tick I/O (servo commands, state reads)"
        return "other built-ins (numpy, math, ...)"
    norm = file.replace(os.sep, "/")
    if "/sim/controllers/" in norm:
        return "controller (CPG integration)"
    if norm.endswith("/sim/physics/engine.py"):
        return "engine adapter wrappers (sim/physics/engine.py)"
    if "/sim/physics/" in norm:
        return "episode loop, servo wrapper, checks (Python)"
    if "/sim/" in norm:
        return "trial bookkeeping (parse, plan, metrics, path)"
    if "numpy" in norm:
        return "other built-ins (numpy, math, ...)"
    return "other Python (pydantic, ...)"


def profiled(prob: sim.LocomotionProblem, xs: list[list[float]], reps: int) -> None:
    """View 2: cProfile, own time grouped."""
    prof = cProfile.Profile()
    prof.enable()
    for rep in range(reps):
        for i, x in enumerate(xs):
            sim.evaluate(prob, x, 1000 * rep + i)
    prof.disable()
    stats = pstats.Stats(prof)
    groups: dict[str, float] = {}
    for (file, _line, func), (_cc, _nc, tt, _ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        g = _group(file, func)
        groups[g] = groups.get(g, 0.0) + tt
    total = sum(groups.values())
    n = reps * len(xs)
    print(f"2. cProfile own time over {n} trials (profiled total {total:.2f} s)")
    for g, v in sorted(groups.items(), key=lambda kv: -kv[1]):
        print(f"   {g:<52}{v / n:>8.3f} s {100 * v / total:>6.1f} %")


def solver_share(duration: float, xs: list[list[float]], reps: int) -> None:
    """View 3: CPU seconds of whole trials with fewer solver iterations, the iteration
    counts interleaved per trial so machine load hits them alike; everything but the
    solver is the same work, so the differences are solver time."""
    counts = (50, 10, 1)
    probs = {k: problem(duration, solver_iterations=k) for k in counts}
    cpu = dict.fromkeys(counts, 0.0)
    for rep in range(reps):
        for i, x in enumerate(xs):
            for k in counts:
                c0 = time.process_time()
                sim.evaluate(probs[k], x, 1000 * rep + i)
                cpu[k] += time.process_time() - c0
    n = reps * len(xs)
    print(f"3. CPU s per trial vs solver iterations ({n} trials each, interleaved)")
    for k in counts:
        print(f"   {k:>3} iterations: {cpu[k] / n:.3f} s ({cpu[50] / cpu[k]:.2f}x of 50)")
    print(
        f"   -> solver iterations 2-50 are ~{100 * (cpu[50] - cpu[1]) / cpu[50]:.0f} % of a trial "
        f"at 50, ~{100 * (cpu[10] - cpu[1]) / cpu[10]:.0f} % at 10 (pybullet stops early once "
        "the solution converges, so the cost is not linear in the count)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="run time of a trial (s)")
    ap.add_argument("--vectors", type=int, default=4, help="walk + random vectors")
    ap.add_argument("--reps", type=int, default=3, help="repetitions (different seeds)")
    args = ap.parse_args()
    prob = problem(args.duration)
    xs = vectors(prob.dimension, args.vectors)
    s = prob.sim
    print(
        f"quadruped + cpg, {args.duration:g} s trials, timestep 1/{1 / s.timestep_s:g} s, "
        f"control {s.control_hz:g} Hz, {len(xs)} vectors x {args.reps} reps"
    )
    sim.evaluate(prob, xs[0], 0)  # warm up imports and the client
    accounting(prob, xs, args.reps)
    profiled(prob, xs, args.reps)
    solver_share(args.duration, xs, args.reps)


if __name__ == "__main__":
    main()
