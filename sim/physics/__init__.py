"""The physics adapter: the only place that imports pybullet.

``run_episode(plan, controller)`` simulates one trial; ``camera_frame`` renders a view
for GIFs; ``bare_stepping_time`` is the speed baseline.
"""

from sim.physics.camera import camera_frame
from sim.physics.episode import (
    EpisodeOutcome,
    EpisodePlan,
    PhysicsError,
    bare_stepping_time,
    run_episode,
)

__all__ = [
    "EpisodeOutcome",
    "EpisodePlan",
    "PhysicsError",
    "bare_stepping_time",
    "camera_frame",
    "run_episode",
]
