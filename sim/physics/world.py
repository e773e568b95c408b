"""The process-wide client and a clean world per trial.

One client per process (DIRECT, or a GUI window for ``modgait replay``; see
``sim.physics.engine``) is reused across trials, but every trial starts with a reset and
rebuilds the ground and the robot from scratch, so no hidden contact or solver state
survives from one trial to the next (the report's "jumping bug").
"""

from __future__ import annotations

from modgait.sim.defaults import DEFAULTS
from modgait.sim.physics import engine
from modgait.sim.physics.engine import client, connect_gui, disconnect
from modgait.sim.physics.ground import build_ground
from modgait.sim.terrain import FlatGround, Ground

__all__ = ["client", "connect_gui", "disconnect", "fresh_world"]

FLAT = FlatGround()  # the default ground


def fresh_world(
    timestep_s: float,
    gravity_m_s2: float,
    friction: float,
    solver_iterations: int = DEFAULTS.solver_iterations,
    ground: Ground = FLAT,
    visible: bool = False,
) -> list[int]:
    """Reset to an empty world with this ground (``sim.terrain``; default the flat plane);
    returns the ground's body ids. ``visible``: give the terrain its drawn shape."""
    engine.reset_world(timestep_s, gravity_m_s2, solver_iterations)
    return build_ground(ground, friction, visible)
