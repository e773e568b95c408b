"""Headless camera (pybullet's TinyRenderer) following a point."""

from __future__ import annotations

import numpy as np
from modgait.sim.physics import engine


def camera_frame(
    target: tuple[float, float, float],
    width: int = 320,
    height: int = 240,
    distance: float = 1.2,
    yaw_deg: float = 45.0,
    pitch_deg: float = -30.0,
) -> np.ndarray:
    """An RGB image (height, width, 3) uint8 looking at ``target``."""
    rgba = engine.camera_image_rgba(target, width, height, distance, yaw_deg, pitch_deg)
    img = np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))
    return img[:, :, :3].copy()
