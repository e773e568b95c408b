"""The process-wide pybullet client and a clean world per trial.

One DIRECT client per process is reused across trials, but every trial starts with
``resetSimulation`` and rebuilds the plane and the robot from scratch, so no hidden
contact or solver state survives from one trial to the next (the report's "jumping bug").
"""

from __future__ import annotations

import pybullet as pb

from sim.defaults import DEFAULTS

_client: int | None = None


def client() -> int:
    """Connect once per process (DIRECT: headless, no GUI, no threads)."""
    global _client
    if _client is None or not pb.isConnected(_client):
        _client = pb.connect(pb.DIRECT)
    return _client


def connect_gui() -> int:
    """Make this process's client a GUI window (``modgait replay`` on a desktop) instead of
    DIRECT; the trials that follow draw in it. Must come before any other connection:
    the robot builder draws in pybullet's default client. Raises RuntimeError when no
    window can be opened (no display, no OpenGL)."""
    global _client
    if _client is not None and pb.isConnected(_client):
        raise RuntimeError("a pybullet client is already connected in this process")
    cid = pb.connect(pb.GUI)
    if cid < 0:
        raise RuntimeError("pybullet could not open a GUI window (is DISPLAY set, with OpenGL?)")
    _client = cid
    return cid


def disconnect() -> None:
    """Close this process's client (and its window, if any)."""
    global _client
    if _client is not None and pb.isConnected(_client):
        pb.disconnect(_client)
    _client = None


def fresh_world(
    timestep_s: float,
    gravity_m_s2: float,
    friction: float,
    solver_iterations: int = DEFAULTS.solver_iterations,
) -> int:
    """Reset to an empty world with a flat ground plane; returns the plane's body id."""
    cid = client()
    pb.resetSimulation(physicsClientId=cid)
    pb.setPhysicsEngineParameter(
        fixedTimeStep=timestep_s,
        numSubSteps=0,
        numSolverIterations=solver_iterations,
        deterministicOverlappingPairs=1,
        physicsClientId=cid,
    )
    pb.setGravity(0.0, 0.0, -gravity_m_s2, physicsClientId=cid)
    plane = pb.createMultiBody(
        0.0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid), physicsClientId=cid
    )
    # pybullet multiplies the two bodies' frictions: robot links get 1, the ground mu
    pb.changeDynamics(plane, -1, lateralFriction=friction, restitution=0.0, physicsClientId=cid)
    return plane


def step() -> None:
    pb.stepSimulation()
