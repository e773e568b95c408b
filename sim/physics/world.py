"""The process-wide client and a clean world per trial.

One client per process (DIRECT, or a GUI window for ``modgait replay``; see
``sim.physics.engine``) is reused across trials, but every trial starts with a reset and
rebuilds the plane and the robot from scratch, so no hidden contact or solver state
survives from one trial to the next (the report's "jumping bug").
"""

from __future__ import annotations

from modgait.sim.defaults import DEFAULTS
from modgait.sim.physics import engine
from modgait.sim.physics.engine import client, connect_gui, disconnect

__all__ = ["client", "connect_gui", "disconnect", "fresh_world"]


def fresh_world(
    timestep_s: float,
    gravity_m_s2: float,
    friction: float,
    solver_iterations: int = DEFAULTS.solver_iterations,
) -> int:
    """Reset to an empty world with a flat ground plane; returns the plane's body id."""
    engine.reset_world(timestep_s, gravity_m_s2, solver_iterations)
    # pybullet multiplies the two bodies' frictions: robot links get 1, the ground mu
    return engine.add_ground_plane(friction)
