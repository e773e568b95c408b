"""One trial in pybullet: build, settle, run the controller, watch for blow-ups.

The loop runs the controller at the control rate (not every physics step): per control
tick it sends the targets to the servos, steps the physics the 2-3 steps of the period,
then reads all joint states and the core pose in one call each. Open-loop controllers are
evaluated for the whole run before the loop. That keeps the Python overhead a small
fraction of ``stepSimulation`` itself (see bench/sim_speed.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from modgait.sim.controllers.base import Controller
from modgait.sim.defaults import DEFAULTS
from modgait.sim.episode_values import EpisodeOutcome, EpisodePlan
from modgait.sim.physics import engine
from modgait.sim.physics.body import BuiltRobot, build_robot
from modgait.sim.physics.ground import rest_on_ground
from modgait.sim.physics.servos import Servos, make_servos
from modgait.sim.physics.world import fresh_world
from modgait.sim.robot.layout import RobotLayout

FrameHook = Callable[[float, tuple[float, float, float]], None]


def _tick_boundaries(n_ticks: int, ratio: float) -> list[int]:
    """Physics step index at which each control tick starts (ratio = steps per tick)."""
    return [int(math.floor(k * ratio + 1e-9)) for k in range(n_ticks + 1)]


def _spawn(
    plan: EpisodePlan, controller: Controller, visual: bool, ground_bodies: list[int]
) -> tuple[BuiltRobot, np.ndarray]:
    layout = plan.layout
    link_modules = _link_modules(layout)
    factors = np.concatenate(
        [[plan.module_mass_factors[0]], plan.module_mass_factors[link_modules]]
    )
    orn = engine.quaternion_from_yaw(plan.heading_rad)
    built = build_robot(layout, (0.0, 0.0, 1.0), orn, factors, visual=visual)
    lower, upper = layout.joint_ranges()
    q_hold = controller.initial_targets()
    q0 = np.clip(q_hold + plan.joint_noise, lower, upper)
    for j, q in zip(built.joint_indices, q0, strict=True):
        engine.reset_joint(built.body, j, float(q))
    # start just above the ground: lowest point of any part at the clearance height
    rest_on_ground(built.body, built.n_links, plan.ground, ground_bodies)
    return built, q_hold


def _link_modules(layout: RobotLayout) -> np.ndarray:
    """Module index of every link (base excluded), in the order body.py creates them."""
    out: list[int] = []
    for m in layout.modules[1:]:
        n = {"block": 1, "hinge": 2, "vertebra": 3}[m.type]
        out += [m.index] * n
    return np.array(out, dtype=int)


class PhysicsError(RuntimeError):
    """pybullet itself failed during a trial (translated at this adapter's edge)."""


def run_episode(
    plan: EpisodePlan,
    controller: Controller,
    frame_hook: FrameHook | None = None,
    frame_interval_s: float = 0.1,
    step_fn: Callable[[], None] | None = None,
) -> EpisodeOutcome:
    """Simulate one trial. ``frame_hook(t, core_position)`` is called every
    ``frame_interval_s`` of run time (rendering); ``step_fn`` replaces
    ``stepSimulation`` (the speed benchmark wraps it with a timer). Raises
    ``PhysicsError`` if pybullet reports an error."""
    try:
        return _run_episode(plan, controller, frame_hook, frame_interval_s, step_fn)
    except engine.EngineError as exc:
        raise PhysicsError(str(exc)) from exc


def _run_episode(
    plan: EpisodePlan,
    controller: Controller,
    frame_hook: FrameHook | None,
    frame_interval_s: float,
    step_fn: Callable[[], None] | None,
) -> EpisodeOutcome:
    # Kept whole (over 60 lines) on purpose: the per-step calls are bound to locals once and
    # the loop body runs 4,800 times a 20 s trial; split into calls it costs time (docs/sim.md, Speed).
    wall0 = time.perf_counter()
    s = plan.settings
    dt = s.timestep_s
    visual = frame_hook is not None
    ground = fresh_world(dt, s.gravity_m_s2, plan.friction, s.solver_iterations, plan.ground, visual)
    built, q_hold = _spawn(plan, controller, visual, ground)
    body, joints = built.body, built.joint_indices
    servos = make_servos(built, plan.layout, plan)
    out = EpisodeOutcome()
    ratio = 1.0 / (s.control_hz * dt)
    n = len(joints)
    step = step_fn or engine.stepper()

    steps = _settle(out, plan, servos, q_hold, ratio, step)
    pos, _ = engine.base_pose(body)
    x0, y0 = pos[0], pos[1]
    out.start_xy = (x0, y0)
    out.path = [[0.0, 0.0, 0.0]]
    run_steps = int(round(s.duration_s / dt))
    n_ticks = max(1, int(math.ceil(run_steps / ratio - 1e-9)))
    bounds = [min(b, run_steps) for b in _tick_boundaries(n_ticks, ratio)]
    counts = [bounds[k + 1] - bounds[k] for k in range(n_ticks)]
    periods = np.array(counts, dtype=float) * dt
    # open-loop controllers are evaluated for the whole run at once (same numbers as
    # stepping them tick by tick); feedback controllers step inside the loop
    # (as lists of floats, what the servos send pybullet: one conversion for the whole run)
    planned = None if controller.uses_feedback else controller.plan_targets(periods).tolist()
    stride = max(1, math.ceil(n_ticks / (DEFAULTS.path_points - 2)))
    frame_every = max(1, int(round(frame_interval_s * s.control_hz)))
    if frame_hook is not None:
        frame_hook(0.0, pos)
    max_joint, max_core, max_height = (
        DEFAULTS.max_joint_speed_rad_s,
        DEFAULTS.max_core_speed_m_s,
        DEFAULTS.max_core_height_m,
    )
    energy, max_qd = 0.0, 0.0
    work, peak_power, speed_ticks, torque_ticks, ticks = 0.0, 0.0, 0, 0, 0
    q, qd = np.zeros(n), np.zeros(n)
    prev = pos
    done_steps = 0
    read_joints, read_pose = engine.state_readers(body, joints)
    # the per-tick calls as locals; a servo without per-step work has no before_step call
    command, tick_stats, observe = servos.command, servos.tick_stats, servos.observe
    before_step = servos.before_step if servos.steps_work else None
    reads_q = servos.pid or controller.uses_feedback  # (the envelope servo reads observe's states)
    last_tick = n_ticks - 1
    for k in range(n_ticks if out.unphysical is None else 0):
        n_steps = counts[k]
        if n_steps <= 0:
            continue
        period = n_steps * dt
        targets = planned[k] if planned is not None else controller.step(period, qd)
        command(targets, q, qd, period)
        if before_step is None:
            for _ in range(n_steps):
                step()
        else:
            for _ in range(n_steps):
                before_step()
                step()
        done_steps = bounds[k + 1]
        states = read_joints()
        pos, _ = read_pose()
        # plain floats: for a handful of joints this beats numpy's per-call overhead
        tick_energy, tick_work, tick_peak, tick_qd, at_speed, at_torque = tick_stats(states)
        energy += tick_energy * period
        core_speed = math.dist(pos, prev) / period
        prev = pos
        if not math.isfinite(tick_energy + tick_qd + core_speed + pos[2]):
            out.unphysical = "nan"
        elif tick_qd > max_joint:
            out.unphysical = "joint_speed"
        elif core_speed > max_core:
            out.unphysical = "core_speed"
        elif pos[2] > max_height:
            out.unphysical = "exploded"
        if out.unphysical:
            break
        if tick_qd > max_qd:
            max_qd = tick_qd
        observe(states)
        work += tick_work * period
        if tick_peak > peak_power:
            peak_power = tick_peak
        speed_ticks += at_speed
        torque_ticks += at_torque
        ticks += 1
        if reads_q:
            q = np.array([st[0] for st in states])
            qd = np.array([st[1] for st in states])
        if (k + 1) % stride == 0 or k == last_tick:
            out.path.append(
                [round(done_steps * dt, 4), round(pos[0] - x0, 5), round(pos[1] - y0, 5)]
            )
        if frame_hook is not None and (k + 1) % frame_every == 0:
            frame_hook(done_steps * dt, pos)
    pos, orn = engine.base_pose(body)
    rot = engine.rotation_matrix(orn)
    out.end_xyz = (pos[0], pos[1], pos[2])
    out.end_yaw = math.atan2(rot[3], rot[0])
    out.flipped = rot[8] < 0.0  # core's up axis points down
    out.final_height_m = pos[2]
    out.sim_time_s = done_steps * dt
    out.steps = steps + done_steps
    out.energy_j = energy
    out.max_joint_speed = max_qd
    run_time = done_steps * dt
    out.joint_power_peak_w = peak_power
    out.joint_power_mean_w = work / (run_time * n) if run_time > 0.0 and n else 0.0
    out.speed_limit_frac = speed_ticks / ticks if ticks else 0.0
    out.torque_limit_frac = torque_ticks / ticks if ticks else 0.0
    out.wall_time_s = time.perf_counter() - wall0
    return out


def _settle(
    out: EpisodeOutcome,
    plan: EpisodePlan,
    servos: Servos,
    q_hold: np.ndarray,
    ratio: float,
    step: Callable[[], None],
) -> int:
    """Hold the initial posture until the core is at rest (at least settle_min_s, at most
    settle_max_s). Returns the physics steps taken; flags blow-ups in ``out``."""
    s = plan.settings
    dt = s.timestep_s
    body = servos.body
    n = len(servos.joints)
    settle_ticks = int(s.settle_max_s * s.control_hz)
    bounds = _tick_boundaries(settle_ticks, ratio)
    states = engine.joint_states(body, servos.joints)
    servos.command(q_hold, np.array([st[0] for st in states]), np.zeros(n), 1.0 / s.control_hz)
    steps = 0
    for k in range(settle_ticks):
        for _ in range(bounds[k + 1] - bounds[k]):
            servos.before_step()
            step()
        steps = bounds[k + 1]
        lin, ang = engine.base_velocity(body)
        speed, spin = math.hypot(*lin), math.hypot(*ang)
        if servos.needs_state:
            states = engine.joint_states(body, servos.joints)
            servos.observe(states)
            q = np.array([st[0] for st in states])
            qd = np.array([st[1] for st in states])
            servos.command(q_hold, q, qd, (bounds[k + 1] - bounds[k]) * dt)
        if not math.isfinite(speed + spin) or speed > DEFAULTS.max_core_speed_m_s:
            out.unphysical = "nan" if not math.isfinite(speed + spin) else "core_speed"
            break
        if (
            steps * dt >= DEFAULTS.settle_min_s
            and speed < DEFAULTS.settle_speed_m_s
            and spin < 10 * DEFAULTS.settle_speed_m_s
        ):
            out.settled = True
            break
    out.settle_time_s = steps * dt
    return steps


def bare_stepping_time(plan: EpisodePlan, controller: Controller, n_steps: int) -> float:
    """Wall time of ``n_steps`` bare stepSimulation calls on the same freshly built robot
    (servos holding the initial posture); the baseline of bench/sim_speed.py."""
    s = plan.settings
    ground = fresh_world(s.timestep_s, s.gravity_m_s2, plan.friction, s.solver_iterations, plan.ground)
    built, q_hold = _spawn(plan, controller, False, ground)
    servos = make_servos(built, plan.layout, plan)
    servos.command(q_hold, np.zeros(len(q_hold)), np.zeros(len(q_hold)), 0.01)
    step = engine.step
    t0 = time.perf_counter()
    for _ in range(n_steps):
        step()
    return time.perf_counter() - t0
