"""One trial -> one fitness: ``evaluate(problem, params, seed) -> TrialResult``.

Locomotion: the world is rebuilt from scratch, the robot is spawned just above the
ground with perturbations drawn from ``seed``, settles while holding the controller's
initial posture, then runs ``sim.duration_s``. Fitness is the problem's objective
(``sim.objectives``) of what the trial recorded; the default, ``distance``, is the planar
distance of the core from its settled position. Unphysical behaviour (NaN, a joint faster than
``DEFAULTS.max_joint_speed_rad_s``, a core faster than ``max_core_speed_m_s`` or higher
than ``max_core_height_m``) stops the trial with ``DEFAULTS.penalty_fitness`` and
``metrics["unphysical"]`` naming the reason; it never raises.

Perturbations (uniform, drawn in this order from ``numpy.random.default_rng(seed)``):
initial heading +-heading_rad, ground friction x (1 +- friction_rel), initial joint
angles +-joint_angle_rad, mass of each module x (1 +- mass_rel), torque limit of each
servo x (1 +- torque_rel). Same problem + params + seed -> bit-identical result.

The ground (``sim.terrain``) is drawn from a stream of its own derived from ``seed``
(``sim.terrain.ground_rng``), so the draws above are the same on every ground.

Benchmark problems return -f(x) without pybullet (see ``sim.benchmarks``).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from modgait.sim import benchmarks
from modgait.sim.controllers import check_params, make_controller
from modgait.sim.defaults import DEFAULTS
from modgait.sim.episode_values import EpisodeOutcome, EpisodePlan
from modgait.sim.objectives import TrialRecord, fitness_of
from modgait.sim.problem import BenchmarkProblem, LocomotionProblem, ObjectiveSpec, parse_problem
from modgait.sim.terrain import FlatGround, Ground, draw_ground

log = logging.getLogger(__name__)

ProblemLike = dict[str, Any] | LocomotionProblem | BenchmarkProblem


@dataclass(frozen=True)
class TrialResult:
    fitness: float  # maximised, always finite
    metrics: dict[str, Any] = field(default_factory=dict)  # JSON-safe
    # a multi-objective problem's trial: every objective's value (the first is fitness)
    fitnesses: tuple[float, ...] | None = None


def draw_plan(problem: LocomotionProblem, seed: int) -> EpisodePlan:
    """The ``EpisodePlan`` of a trial: nominal values plus the seed's perturbations."""
    layout = problem.layout
    pert = problem.sim.perturbation
    rng = np.random.default_rng(int(seed))
    n_dofs, n_modules = layout.n_dofs, len(layout.modules)
    u = rng.uniform  # draw every value even when disabled, so the stream never shifts
    heading = u(-1.0, 1.0)
    friction = u(-1.0, 1.0)
    joints = u(-1.0, 1.0, n_dofs)
    masses = u(-1.0, 1.0, n_modules)
    torques = u(-1.0, 1.0, n_dofs)
    ground = draw_ground(problem.sim.terrain, seed)  # its own stream: the draws above stay put
    if not pert.enabled:  # nominal values (exactly: no -0.0 from scaling by zero)
        return EpisodePlan(
            layout,
            problem.sim,
            0.0,
            problem.sim.friction,
            np.zeros(n_dofs),
            np.ones(n_modules),
            np.ones(n_dofs),
            ground,
        )
    return EpisodePlan(
        layout=layout,
        settings=problem.sim,
        heading_rad=float(pert.heading_rad * heading),
        friction=float(problem.sim.friction * (1.0 + pert.friction_rel * friction)),
        joint_noise=pert.joint_angle_rad * joints,
        module_mass_factors=1.0 + pert.mass_rel * masses,
        torque_factors=1.0 + pert.torque_rel * torques,
        ground=ground,
    )


def evaluate(problem: ProblemLike, params: Sequence[float] | np.ndarray, seed: int) -> TrialResult:
    """Evaluate one trial. Raises ``ProblemError``/``ValueError`` only for invalid input
    (bad problem, wrong-length or non-finite params); simulation trouble is penalised."""
    prob = parse_problem(problem)
    if isinstance(prob, BenchmarkProblem):
        vec = check_params(np.asarray(params, dtype=float), prob.dimension)
        f = benchmarks.value(prob.function, vec)
        fitness = -f if math.isfinite(f) else -1e300
        return TrialResult(fitness, {"value": f if math.isfinite(f) else None})
    return _locomotion(prob, params, seed)


def _locomotion(
    prob: LocomotionProblem, params: Sequence[float] | np.ndarray, seed: int
) -> TrialResult:
    from modgait.sim.physics import PhysicsError, run_episode  # pybullet only when simulating

    wall0 = time.perf_counter()
    # validates params
    controller = make_controller(prob.controller, params, prob.layout, prob.controller_name)
    plan = draw_plan(prob, seed)
    try:
        out = run_episode(plan, controller)
    except PhysicsError as exc:  # never kill a worker over one trial: penalise and flag it
        log.error("trial seed=%s: pybullet failed: %s", seed, exc)
        out = EpisodeOutcome(unphysical=f"physics_error: {exc}"[:200])
    return result_from_outcome(out, plan, time.perf_counter() - wall0, seed, prob.objective,
                               objectives=prob.objectives)


def _module_mass_kg(kind: str) -> float:
    """Nominal mass of one module (the masses ``sim.physics.body`` gives its links)."""
    if kind == "core":
        return DEFAULTS.core_mass_kg
    if kind == "block":
        return DEFAULTS.block_mass_kg
    half = DEFAULTS.hinge_half_mass_kg if kind == "hinge" else DEFAULTS.vertebra_half_mass_kg
    return 2.0 * half


def trial_record(out: EpisodeOutcome, plan: EpisodePlan) -> TrialRecord:
    """What an objective sees of a trial (``sim.objectives.TrialRecord``)."""
    dx = out.end_xyz[0] - out.start_xy[0]
    dy = out.end_xyz[1] - out.start_xy[1]
    layout = plan.layout
    mass = sum(
        _module_mass_kg(m.type) * float(f)
        for m, f in zip(layout.modules, plan.module_mass_factors, strict=True)
    )
    return TrialRecord(
        displacement=(dx, dy),
        distance=math.hypot(dx, dy),
        path=tuple(tuple(p) for p in out.path),
        heading_rad=out.end_yaw,
        initial_heading_rad=plan.heading_rad,
        energy_j=out.energy_j,
        max_joint_speed_rad_s=out.max_joint_speed,
        flipped=bool(out.flipped),
        final_height_m=out.final_height_m,
        settled=bool(out.settled),
        sim_time_s=out.sim_time_s,
        duration_s=plan.settings.duration_s,
        mass_kg=mass,
        gravity_m_s2=plan.settings.gravity_m_s2,
        n_dofs=layout.n_dofs,
        outcome=out,
    )


def result_from_outcome(
    out: EpisodeOutcome,
    plan: EpisodePlan,
    wall_s: float,
    seed: int,
    objective: ObjectiveSpec | None = None,
    *,
    objectives: Sequence[ObjectiveSpec] | None = None,
) -> TrialResult:
    """``objectives`` (a multi-objective problem's, the first being ``objective``): the
    result carries each one's value as ``fitnesses``, each penalised on its own terms."""
    objective = objective or ObjectiveSpec()
    record = trial_record(out, plan)
    distance = record.distance
    finite = all(
        math.isfinite(v) for v in (distance, out.energy_j, out.max_joint_speed, out.end_yaw)
    )
    unphysical = out.unphysical or (None if finite else "nan")
    values, invalid = [], []
    for spec in objectives or (objective,):
        value = DEFAULTS.penalty_fitness
        if not unphysical:
            value = fitness_of(spec.name, spec.validated_options, record)
            if not math.isfinite(value):  # a plugin's bad value must not reach the optimiser
                invalid.append(f"objective {spec.name!r} gave {value!r}")
                log.warning("trial seed=%s: %s: penalised", seed, invalid[-1])
                value = DEFAULTS.penalty_fitness
        values.append(float(value))
    fitness = values[0]
    if unphysical:
        log.warning(
            "trial seed=%s unphysical=%s at t=%.2fs: penalised", seed, unphysical, out.sim_time_s
        )

    metrics = _metrics(out, plan, record, wall_s, finite, unphysical)
    metrics["objective"] = objective.name
    if invalid:
        metrics["objective_invalid"] = "; ".join(invalid)
    if not isinstance(plan.ground, FlatGround):  # flat trials' metrics stay as they were
        metrics["left_terrain"] = _left_terrain(out, plan.ground)
        if metrics["left_terrain"]:
            log.warning("trial seed=%s: the core left the terrain's field (flat beyond it)", seed)
    return TrialResult(float(fitness), metrics, tuple(values) if objectives else None)


def _num(v: float, nd: int = 6) -> float | None:
    return round(float(v), nd) if math.isfinite(v) else None


def _metrics(out: EpisodeOutcome, plan: EpisodePlan, record: TrialRecord, wall_s: float, finite: bool,
             unphysical: str | None) -> dict[str, Any]:
    """A trial's JSON-safe metrics (docs/sim.md): every scalar the episode measured."""
    (dx, dy), distance = record.displacement, record.distance
    return {
        "distance": _num(distance) if finite else None,
        "displacement": [_num(dx), _num(dy)],
        "heading_rad": _num(out.end_yaw),
        "initial_heading_rad": _num(plan.heading_rad),
        "travel_direction_rad": _num(math.atan2(dy, dx)) if distance > 1e-9 else None,
        "energy_j": _num(out.energy_j),
        "max_joint_speed_rad_s": _num(out.max_joint_speed),
        "joint_power_peak_w": _num(out.joint_power_peak_w),
        "joint_power_mean_w": _num(out.joint_power_mean_w),
        "speed_limit_frac": _num(out.speed_limit_frac),
        "torque_limit_frac": _num(out.torque_limit_frac),
        "flipped": bool(out.flipped),
        "final_height_m": _num(out.final_height_m),
        "settled": bool(out.settled),
        "settle_time_s": _num(out.settle_time_s),
        "sim_time_s": _num(out.sim_time_s),
        "sim_steps": int(out.steps),
        "wall_time_s": round(wall_s, 4),
        "unphysical": unphysical,
        "friction": _num(plan.friction),
        "path": [p for p in out.path if all(math.isfinite(v) for v in p)][: DEFAULTS.path_points],
    }


def _left_terrain(out: EpisodeOutcome, ground: Ground) -> bool:
    """Whether the core's track (path points, relative to the settled position) left the
    built terrain: the rest of that trial walked on flat ground."""
    x0, y0 = out.start_xy
    return not all(ground.covers(x0 + p[1], y0 + p[2]) for p in out.path if all(map(math.isfinite, p)))


def evaluate_many(
    problem: ProblemLike, params: Sequence[float] | np.ndarray, seeds: Sequence[int]
) -> list[TrialResult]:
    """One trial per seed, in order (same process, each from a fresh world)."""
    prob = parse_problem(problem)
    return [evaluate(prob, params, s) for s in seeds]

