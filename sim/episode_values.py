"""The pure values of one episode: what the physics adapter is given (``EpisodePlan``) and
what it hands back (``EpisodeOutcome``). No pybullet here, so ``sim.trial`` can build and
read them, and type them, without importing the engine.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from modgait.sim.problem import SimSettings
from modgait.sim.robot.layout import RobotLayout
from modgait.sim.terrain import FlatGround, Ground


@dataclass(frozen=True)
class EpisodePlan:
    """Everything a trial needs besides the controller (perturbations already drawn)."""

    layout: RobotLayout
    settings: SimSettings
    heading_rad: float
    friction: float
    joint_noise: np.ndarray  # added to the initial joint angles (rad), per DoF
    module_mass_factors: np.ndarray  # per module (all links of a module share it)
    torque_factors: np.ndarray  # per DoF
    ground: Ground = field(default_factory=FlatGround)  # drawn from the trial seed (sim.terrain)


@dataclass
class EpisodeOutcome:
    start_xy: tuple[float, float] = (0.0, 0.0)
    end_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    end_yaw: float = 0.0
    flipped: bool = False
    settled: bool = False
    settle_time_s: float = 0.0
    sim_time_s: float = 0.0
    steps: int = 0
    energy_j: float = 0.0
    max_joint_speed: float = 0.0
    unphysical: str | None = None
    path: list[list[float]] = field(default_factory=list)
    wall_time_s: float = 0.0
    final_height_m: float = 0.0
    # the joints' positive mechanical power tau * w (W): its peak over ticks and joints, and
    # its mean per joint over the run; shares of run ticks with a joint within 2 % of the
    # servo's top speed and with a joint within 2 % of its torque bound (sim.physics.servos)
    joint_power_peak_w: float = 0.0
    joint_power_mean_w: float = 0.0
    speed_limit_frac: float = 0.0
    torque_limit_frac: float = 0.0
