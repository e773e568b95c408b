"""The pybullet adapter: the only module that imports pybullet.

Everything the simulation asks of the engine goes through the small functions below, each
bound to this process's one client (``client()``), so the rest of ``sim`` speaks in its own
terms (worlds, bodies, servos, poses) and a change of engine or of pybullet's API touches
this file only. The calls are thin on purpose: the per-tick ones (servo commands, state
reads, ``step``) run thousands of times per trial.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import pybullet as pb

EngineError = pb.error  # what pybullet raises; sim.physics.episode turns it into PhysicsError
JOINT_FIXED: int = pb.JOINT_FIXED
JOINT_REVOLUTE: int = pb.JOINT_REVOLUTE

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

_client: int | None = None


# --- the client ----------------------------------------------------------------------


def client() -> int:
    """Connect once per process (DIRECT: headless, no GUI, no threads)."""
    global _client
    if _client is None or not pb.isConnected(_client):
        _client = pb.connect(pb.DIRECT)
    return _client


def _cid() -> int:
    # the per-call client: connected by client() at the latest when a world is reset; no
    # isConnected round trip per call (a closed GUI window then raises EngineError)
    return _client if _client is not None else client()


def connect_gui() -> int:
    """Make this process's client a GUI window (``modgait replay`` on a desktop) instead of
    DIRECT; the trials that follow draw in it. Must come before any other connection in
    the process. Raises RuntimeError when no window can be opened (no display, no OpenGL)."""
    global _client
    if _client is not None and pb.isConnected(_client):
        raise RuntimeError("a pybullet client is already connected in this process")
    cid = pb.connect(pb.GUI)
    if cid < 0:
        raise RuntimeError("pybullet could not open a GUI window (is DISPLAY set, with OpenGL?)")
    _client = cid
    return cid


def is_connected() -> bool:
    return _client is not None and bool(pb.isConnected(_client))


def disconnect() -> None:
    """Close this process's client (and its window, if any)."""
    global _client
    if is_connected():
        pb.disconnect(_client)
    _client = None


# --- world ---------------------------------------------------------------------------


def reset_world(timestep_s: float, gravity_m_s2: float, solver_iterations: int) -> None:
    """An empty world: no body, no contact or solver state left from before."""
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


def add_ground_plane(friction: float) -> int:
    cid = _cid()
    plane = pb.createMultiBody(
        0.0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid), physicsClientId=cid
    )
    pb.changeDynamics(plane, -1, lateralFriction=friction, restitution=0.0, physicsClientId=cid)
    return plane


def _hidden_visual() -> int:
    # a body without a visual shape gets one generated from its collision shape, which for
    # a heightfield costs more than the trial (~50 ms for 26k vertices): headless trials
    # give terrain this invisible speck instead
    return pb.createVisualShape(
        pb.GEOM_SPHERE, radius=1e-4, rgbaColor=[0.0, 0.0, 0.0, 0.0], physicsClientId=_cid()
    )


def _static_ground(shape: int, position: Vec3, friction: float, visual: int | None) -> int:
    cid = _cid()
    body = pb.createMultiBody(
        0.0,
        shape,
        _hidden_visual() if visual is None else visual,
        basePosition=list(position),
        physicsClientId=cid,
    )
    pb.changeDynamics(body, -1, lateralFriction=friction, restitution=0.0, physicsClientId=cid)
    return body


def add_tilted_plane(pitch_rad: float, friction: float) -> int:
    """An endless plane through the origin, turned by ``pitch_rad`` about the y axis
    (positive: rising along +x); the body is turned, not the shape's normal, so that its
    drawn checkerboard turns with it."""
    cid = _cid()
    shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
    body = pb.createMultiBody(
        0.0,
        shape,
        baseOrientation=pb.getQuaternionFromEuler((0.0, -pitch_rad, 0.0)),
        physicsClientId=cid,
    )
    pb.changeDynamics(body, -1, lateralFriction=friction, restitution=0.0, physicsClientId=cid)
    return body


def add_heightfield(
    heights: list[float], n_x: int, n_y: int, cell_m: float, z_mid: float, friction: float, visible: bool
) -> int:
    """A heightfield of ``n_x`` by ``n_y`` vertices ``cell_m`` apart, centred on the origin
    in x and y; ``heights[ix + iy * n_x]`` is the vertex's z in the world and ``z_mid`` the
    middle of their range (bullet centres a field on its height range: this lifts it back)."""
    cid = _cid()
    shape = pb.createCollisionShape(
        pb.GEOM_HEIGHTFIELD,
        meshScale=[cell_m, cell_m, 1.0],
        heightfieldData=heights,
        numHeightfieldRows=n_x,
        numHeightfieldColumns=n_y,
        physicsClientId=cid,
    )
    body = _static_ground(shape, (0.0, 0.0, z_mid), friction, -1 if visible else None)
    if visible:
        pb.changeVisualShape(body, -1, rgbaColor=[0.62, 0.56, 0.45, 1.0], physicsClientId=cid)
    return body


# pybullet's createCollisionShapeArray takes at most this many shapes (MAX_COMPOUND_COLLISION_SHAPES)
_MAX_COMPOUND = 16


def add_boxes(
    half_extents: Sequence[Vec3],
    centres: Sequence[Vec3],
    friction: float,
    colours: Sequence[Sequence[float]] | None,
) -> list[int]:
    """Static axis-aligned boxes (a staircase), grouped into bodies of up to 16 boxes;
    ``colours`` (RGBA per box) gives them a drawn shape."""
    cid = _cid()
    bodies = []
    for start in range(0, len(centres), _MAX_COMPOUND):
        part = slice(start, start + _MAX_COMPOUND)
        halves = [list(h) for h in half_extents[part]]
        where = [list(c) for c in centres[part]]
        shape = pb.createCollisionShapeArray(
            [pb.GEOM_BOX] * len(where),
            halfExtents=halves,
            collisionFramePositions=where,
            physicsClientId=cid,
        )
        visual = None
        if colours is not None:
            visual = pb.createVisualShapeArray(
                [pb.GEOM_BOX] * len(where),
                halfExtents=halves,
                visualFramePositions=where,
                rgbaColors=[list(c) for c in colours[part]],
                physicsClientId=cid,
            )
        bodies.append(_static_ground(shape, (0.0, 0.0, 0.0), friction, visual))
    return bodies


def step() -> None:
    pb.stepSimulation(physicsClientId=_cid())


def stepper() -> Callable[[], Any]:
    """``step`` bound to this process's client: one C call per physics step and no Python
    frame around it (an episode calls it ~5,000 times)."""
    return functools.partial(pb.stepSimulation, physicsClientId=_cid())


# --- building bodies -----------------------------------------------------------------


def box_shape(half_extents: Sequence[float], offset: Vec3 = (0.0, 0.0, 0.0)) -> int:
    return pb.createCollisionShape(
        pb.GEOM_BOX,
        halfExtents=list(half_extents),
        collisionFramePosition=offset,
        physicsClientId=_cid(),
    )


def sphere_shape(radius: float) -> int:
    return pb.createCollisionShape(pb.GEOM_SPHERE, radius=radius, physicsClientId=_cid())


def box_visual(half_extents: Sequence[float], rgba: Sequence[float], offset: Vec3) -> int:
    return pb.createVisualShape(
        pb.GEOM_BOX,
        halfExtents=list(half_extents),
        rgbaColor=list(rgba),
        visualFramePosition=offset,
        physicsClientId=_cid(),
    )


def create_multibody(self_collision: bool, **kwargs: Any) -> int:
    """pybullet's createMultiBody (base* and link* keyword arguments as pybullet names them)."""
    flags = pb.URDF_USE_SELF_COLLISION if self_collision else 0
    return pb.createMultiBody(flags=flags, physicsClientId=_cid(), **kwargs)


def disable_link_collisions(body: int, link: int) -> None:
    pb.setCollisionFilterGroupMask(body, link, 0, 0, physicsClientId=_cid())


def disable_pair_collision(body: int, link_a: int, link_b: int) -> None:
    pb.setCollisionFilterPair(body, body, link_a, link_b, enableCollision=0, physicsClientId=_cid())


def set_joint_limits(body: int, link: int, lower: float, upper: float) -> None:
    pb.changeDynamics(
        body, link, jointLowerLimit=lower, jointUpperLimit=upper, physicsClientId=_cid()
    )


def reset_joint(body: int, joint: int, angle: float) -> None:
    pb.resetJointState(body, joint, angle, physicsClientId=_cid())


def link_boxes(body: int, n_links: int) -> list[tuple[Vec3, Vec3]]:
    """(lower, upper) corners of the bounding box of the base (-1) and every link."""
    cid = _cid()
    return [pb.getAABB(body, link, physicsClientId=cid) for link in range(-1, n_links)]


def closest_distance(body: int, other: int, max_distance: float) -> float | None:
    """Smallest distance between two bodies' shapes (negative: they overlap), or None when
    they are farther apart than ``max_distance``."""
    points = pb.getClosestPoints(body, other, max_distance, physicsClientId=_cid())
    return min(p[8] for p in points) if points else None


def reset_base_pose(body: int, position: Vec3, orientation: Quat) -> None:
    pb.resetBasePositionAndOrientation(body, position, orientation, physicsClientId=_cid())


# --- per-tick state and servos -------------------------------------------------------


def base_pose(body: int) -> tuple[Vec3, Quat]:
    return pb.getBasePositionAndOrientation(body, physicsClientId=_cid())


def base_velocity(body: int) -> tuple[Vec3, Vec3]:
    return pb.getBaseVelocity(body, physicsClientId=_cid())


def joint_states(body: int, joints: Sequence[int]) -> list[tuple[Any, ...]]:
    """Per joint (angle, speed, reaction forces, applied motor torque)."""
    return pb.getJointStates(body, joints, physicsClientId=_cid())


def state_readers(
    body: int, joints: Sequence[int]
) -> tuple[Callable[[], list[tuple[Any, ...]]], Callable[[], tuple[Vec3, Quat]]]:
    """``joint_states`` and ``base_pose`` of one body as bound C calls (read every tick)."""
    cid = _cid()
    return (
        functools.partial(pb.getJointStates, body, list(joints), physicsClientId=cid),
        functools.partial(pb.getBasePositionAndOrientation, body, physicsClientId=cid),
    )


# The per-tick calls below pass pybullet every argument by position: a keyword argument
# costs a dict per call (and functools.partial with stored keywords merges one), which for
# these calls is more than the call itself (a POSITION_CONTROL command of four joints: about
# 30 us with keywords, 10 us without, on the 2-core study machine). The values are the ones
# the keyword forms passed, and pybullet ignores the arrays a mode does not use (targets in
# TORQUE_CONTROL, target positions and position gains in VELOCITY_CONTROL), so every motor
# command is the same as before, bit for bit.


def position_servos(
    body: int,
    joints: Sequence[int],
    forces: Sequence[float],
    position_gain: float,
    velocity_gain: float,
    max_velocity: float,
) -> Callable[[Sequence[float]], None]:
    """pybullet's torque- and speed-limited POSITION_CONTROL motors of the joints, with their
    forces and the gains: ``command(targets)`` sends every joint its target angle (one
    setJointMotorControl2 per joint: only the per-joint call takes the top speed; target
    speed 0, pybullet's default)."""
    cid = _cid()
    mode, send = pb.POSITION_CONTROL, pb.setJointMotorControl2
    motors = list(zip(list(joints), [float(f) for f in forces], strict=True))

    def command(targets: Sequence[float]) -> None:
        for (joint, force), target in zip(motors, targets, strict=True):
            send(body, joint, mode, target, 0.0, force, position_gain, velocity_gain, max_velocity, cid)

    return command


def motors_off(body: int, joints: Sequence[int]) -> None:
    """Switch pybullet's default velocity motors off (before driving joints by torque)."""
    pb.setJointMotorControlArray(
        body, joints, pb.VELOCITY_CONTROL, forces=[0.0] * len(joints), physicsClientId=_cid()
    )


def velocity_motors(
    body: int, joints: Sequence[int], velocities: Sequence[float], forces: Sequence[float]
) -> None:
    """pybullet's VELOCITY_CONTROL motors: each joint is driven toward its target speed with
    at most its force, as an implicit constraint solved with the contacts in every step
    (the targets and forces stay until the next call)."""
    velocity_commander(body, joints)(velocities, forces)


def velocity_commander(
    body: int, joints: Sequence[int]
) -> Callable[[Sequence[float], Sequence[float]], None]:
    """``velocity_motors`` of these joints as a call ``command(velocities, forces)`` (sent
    every control tick), with pybullet's default velocity gain 1.0 spelt out."""
    cid, mode, send = _cid(), pb.VELOCITY_CONTROL, pb.setJointMotorControlArray
    joints = list(joints)
    unused, gains = [0.0] * len(joints), [1.0] * len(joints)

    def command(velocities: Sequence[float], forces: Sequence[float]) -> None:
        send(body, joints, mode, unused, velocities, forces, unused, gains, cid)

    return command


def torque_applier(body: int, joints: Sequence[int], torques: list[float]) -> Callable[[], Any]:
    """A call that applies ``torques`` to the joints for the next step, like ``apply_torques``;
    the list is read at every call, so its owner updates it in place between calls (one C
    call, no Python frame: it runs before every physics step)."""
    unused = [0.0] * len(joints)
    return functools.partial(
        pb.setJointMotorControlArray, body, list(joints), pb.TORQUE_CONTROL, unused, unused, torques,
        unused, unused, _cid(),
    )


def apply_torques(body: int, joints: Sequence[int], torques: Sequence[float]) -> None:
    """Torques for the next step only (pybullet clears TORQUE_CONTROL after every step)."""
    pb.setJointMotorControlArray(
        body, joints, pb.TORQUE_CONTROL, forces=list(torques), physicsClientId=_cid()
    )


# --- maths pybullet does for us ------------------------------------------------------


def quaternion_from_yaw(yaw_rad: float) -> Quat:
    return pb.getQuaternionFromEuler((0.0, 0.0, yaw_rad))


def rotation_matrix(orientation: Quat) -> tuple[float, ...]:
    """Row-major 3x3 rotation matrix of a quaternion."""
    return pb.getMatrixFromQuaternion(orientation)


# --- pictures ------------------------------------------------------------------------


def camera_image_rgba(
    target: Vec3,
    width: int,
    height: int,
    distance: float,
    yaw_deg: float,
    pitch_deg: float,
) -> Any:
    """TinyRenderer image (flat RGBA values) of a camera looking at ``target``."""
    view = pb.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=list(target),
        distance=distance,
        yaw=yaw_deg,
        pitch=pitch_deg,
        roll=0.0,
        upAxisIndex=2,
    )
    proj = pb.computeProjectionMatrixFOV(fov=50.0, aspect=width / height, nearVal=0.05, farVal=20.0)
    _, _, rgba, _, _ = pb.getCameraImage(
        width, height, view, proj, renderer=pb.ER_TINY_RENDERER, shadow=1, physicsClientId=_cid()
    )
    return rgba


def hide_gui_panels() -> None:
    pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=_cid())


def point_gui_camera(distance: float, yaw_deg: float, pitch_deg: float, target: Vec3) -> None:
    pb.resetDebugVisualizerCamera(distance, yaw_deg, pitch_deg, list(target), physicsClientId=_cid())
