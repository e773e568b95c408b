"""Physical and numerical defaults of the simulation, in one place (SI units).

Every number a robot or a trial needs and that a problem JSON does not set comes from
``DEFAULTS`` below. The values follow small hobby-grade modular robots: 0.1 m cubes,
hobby servos of about 1.5 N·m, rubber-ish feet on a wooden floor (friction 0.9).
``docs/sim.md`` repeats this table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class PhysicalDefaults:
    # geometry: every module occupies one cell of a cubic grid of this pitch
    module_size_m: float = 0.1
    # hinge/vertebra halves are slimmer than a cube so a bent joint does not rub its parent
    joint_width_m: float = 0.08
    # masses (a servo is ~55 g, a cube with battery/electronics a few hundred grams)
    core_mass_kg: float = 0.30
    block_mass_kg: float = 0.15
    hinge_half_mass_kg: float = 0.06
    vertebra_half_mass_kg: float = 0.09
    # hobby servo: +-90 deg, 1.5 N·m; a vertebra bends less but is stronger (report ch. 2.3)
    hinge_range_rad: float = math.pi / 2
    hinge_torque_nm: float = 1.5
    vertebra_range_rad: float = math.pi / 4
    vertebra_torque_nm: float = 2.5
    # position servo gains of pybullet's POSITION_CONTROL (unitless, per step)
    servo_position_gain: float = 0.3
    servo_velocity_gain: float = 1.0
    # top speed of the servo (a hobby servo turns 60 deg in ~0.15 s)
    servo_max_speed_rad_s: float = 7.0
    # the servo with a torque-speed envelope (``servo: "envelope"``, the default of new
    # problems), after a Dynamixel XL430-W250-T at 12 V (ROBOTIS e-Manual: stall torque
    # 1.5 N·m, no-load speed 61 rpm). Its stall torque is the module's torque above
    # (hinge_torque_nm, vertebra_torque_nm); no stronger or faster than the position servo.
    envelope_servo_model: str = "Dynamixel XL430-W250-T at 12 V"
    envelope_no_load_speed_rad_s: float = 61.0 * 2.0 * math.pi / 60.0  # 6.39 rad/s
    # its position loop: speed demand = gain x position error, in 1/s (72/s is the position
    # servo's gain of 0.3 per step at 1/240 s: a firmware-like stiffness, not a soft PID)
    envelope_position_gain_per_s: float = 72.0
    # the envelope is evaluated this share of the no-load speed above the motor's target
    # speed, so that the iterative solver's residue stays inside it
    envelope_margin: float = 0.02
    # the smallest lead of the motor's target speed over the joint's speed (share of the
    # no-load speed): a stalled joint gets 1 - margin - lead of its stall torque
    envelope_min_lead: float = 0.01
    # optional PID servo (report ch. 3.1), run at the control rate:
    # torque = kp*e + ki*int(e) - kd*qd (derivative on the measured speed), torque-limited
    pid_kp: float = 2.0
    pid_ki: float = 0.5
    pid_kd: float = 0.05
    # contact and world
    friction: float = 0.9
    gravity_m_s2: float = 9.81
    # numerics
    timestep_s: float = 1.0 / 240.0
    # contact/constraint solver iterations per step (pybullet's numSolverIterations; its own
    # default is 50): 10 ranks gaits the same at ~1.2x the speed (docs/sim.md, bench/physics_settings.py)
    solver_iterations: int = 10
    control_hz: float = 100.0
    duration_s: float = 20.0
    settle_max_s: float = 1.5
    settle_min_s: float = 0.25
    # the robot is considered at rest when the core moves slower than this
    settle_speed_m_s: float = 0.01
    spawn_clearance_m: float = 0.005
    # unphysical-behaviour guards: the servos top out at 7 rad/s, impacts add a little;
    # far above that (or a core faster than a sprinter) means the solver blew up
    max_joint_speed_rad_s: float = 40.0
    max_core_speed_m_s: float = 8.0
    max_core_height_m: float = 3.0
    penalty_fitness: float = -1.0
    # size limits that keep a trial fast and the JSON small
    max_modules: int = 40
    max_dofs: int = 24
    path_points: int = 200


DEFAULTS = PhysicalDefaults()


@dataclass(frozen=True)
class PerturbationDefaults:
    """Spread of the per-trial perturbations drawn from the trial seed (uniform +-value)."""

    heading_rad: float = math.pi  # initial yaw: any direction
    friction_rel: float = 0.10  # ground friction x (1 +- 10 %)
    joint_angle_rad: float = 0.05  # initial joint angles
    mass_rel: float = 0.05  # every module's mass x (1 +- 5 %)
    torque_rel: float = 0.05  # every servo's torque limit x (1 +- 5 %)


PERTURBATION = PerturbationDefaults()
