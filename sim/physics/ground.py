"""The ground of a trial in the engine: builds a ``sim.terrain`` ground and puts a robot
down on it.

Flat ground is pybullet's plane at z = 0, as always. Rough ground is a heightfield over
that plane (flat beyond the field), a slope a tilted endless plane, steps a staircase of
boxes. ``visible`` gives the terrain its drawn shape (GIF, MP4, GUI); headless trials skip
it, because pybullet would otherwise mesh a heightfield for drawing on every trial.
"""

from __future__ import annotations

from modgait.sim.defaults import DEFAULTS
from modgait.sim.physics import engine
from modgait.sim.terrain import Box, FlatGround, Ground, RoughGround, SlopeGround, StepsGround

# a staircase's treads and side walls reach this far below its lowest tread and beyond its ends
_BELOW_M = 1.0
_BEYOND_M = 1000.0
_TREAD_SHADES = ((0.75, 0.72, 0.66, 1.0), (0.58, 0.55, 0.50, 1.0))


def build_ground(ground: Ground, friction: float, visible: bool) -> list[int]:
    """The bodies of ``ground`` in the current world (all static, with this friction)."""
    if isinstance(ground, SlopeGround):
        return [engine.add_tilted_plane(ground.angle_rad, friction)]  # z = x tan(angle)
    if isinstance(ground, StepsGround):
        return _staircase(ground, friction, visible)  # it covers the plane: no plane under it
    # pybullet multiplies the two bodies' frictions (the robot's links keep its default 0.5)
    plane = engine.add_ground_plane(friction)
    if isinstance(ground, FlatGround):
        return [plane]
    if isinstance(ground, RoughGround):
        h = ground.heights
        z_mid = 0.5 * (float(h.min()) + float(h.max()))
        # heights[iy, ix] flattened row by row is pybullet's ix + iy * n_x order
        field = engine.add_heightfield(
            h.ravel().tolist(), h.shape[1], h.shape[0], ground.cell_m, z_mid, friction, visible
        )
        return [plane, field]
    raise TypeError(f"not a ground: {ground!r}")


def _staircase(ground: StepsGround, friction: float, visible: bool) -> list[int]:
    bottom = ground.first * ground.height_m - _BELOW_M
    half_y = _BEYOND_M
    halves, centres = [], []
    for k in range(ground.first, ground.last + 1):
        x0 = ground.offset_m + k * ground.depth_m
        x1 = x0 + ground.depth_m
        if k == ground.first:
            x0 -= _BEYOND_M
        if k == ground.last:
            x1 += _BEYOND_M
        top = k * ground.height_m
        halves.append((0.5 * (x1 - x0), half_y, 0.5 * (top - bottom)))
        centres.append((0.5 * (x0 + x1), 0.0, 0.5 * (top + bottom)))
    # alternate shades, so that every tread shows in a picture
    colours = [_TREAD_SHADES[k % 2] for k in range(len(centres))] if visible else None
    return engine.add_boxes(halves, centres, friction, colours)


def rest_on_ground(body: int, n_links: int, ground: Ground, ground_bodies: list[int]) -> None:
    """Move the robot (built anywhere above) straight down until its lowest part is
    ``DEFAULTS.spawn_clearance_m`` above the ground under it.

    Each part's bounding box is lifted clear of the highest ground under its footprint
    (flat ground: the lowest part at the clearance height, as it always was); on rough
    ground that can leave a part over a dip, so the robot is then lowered by the gap the
    engine measures to the ground, never into it."""
    clearance = DEFAULTS.spawn_clearance_m
    lift = max(
        ground.max_height(Box(lo[0], hi[0], lo[1], hi[1])) - lo[2]
        for lo, hi in engine.link_boxes(body, n_links)
    )
    pos, orn = engine.base_pose(body)
    engine.reset_base_pose(body, (pos[0], pos[1], pos[2] + lift + clearance), orn)
    if not isinstance(ground, RoughGround):
        return  # the footprint's highest point is where the robot touches down
    for _ in range(4):  # each pass closes the gap to the nearest point of the ground
        reach = 2.0 * float(ground.heights.max()) + clearance
        gaps = [engine.closest_distance(body, g, reach) for g in ground_bodies]
        gap = min((d for d in gaps if d is not None), default=None)
        if gap is None or gap <= 2.0 * clearance:
            return
        pos, orn = engine.base_pose(body)
        engine.reset_base_pose(body, (pos[0], pos[1], pos[2] - (gap - clearance)), orn)
