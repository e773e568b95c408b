"""The physics adapter: the only package that touches pybullet, and within it only
``sim.physics.engine`` imports it.

``run_episode(plan, controller)`` simulates one trial (``EpisodePlan`` in,
``EpisodeOutcome`` out: pure values in ``sim.episode_values``); ``camera_frame`` renders a
view for GIFs; ``bare_stepping_time`` is the speed baseline.
"""

from modgait.sim.physics.camera import camera_frame
from modgait.sim.physics.episode import PhysicsError, bare_stepping_time, run_episode

__all__ = [
    "PhysicsError",
    "bare_stepping_time",
    "camera_frame",
    "run_episode",
]
