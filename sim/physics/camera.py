"""Headless camera (pybullet's TinyRenderer) following a point."""

from __future__ import annotations

import numpy as np
import pybullet as pb


def camera_frame(
    target: tuple[float, float, float],
    width: int = 320,
    height: int = 240,
    distance: float = 1.2,
    yaw_deg: float = 45.0,
    pitch_deg: float = -30.0,
) -> np.ndarray:
    """An RGB image (height, width, 3) uint8 looking at ``target``."""
    view = pb.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=[target[0], target[1], 0.05],
        distance=distance,
        yaw=yaw_deg,
        pitch=pitch_deg,
        roll=0.0,
        upAxisIndex=2,
    )
    proj = pb.computeProjectionMatrixFOV(fov=50.0, aspect=width / height, nearVal=0.05, farVal=20.0)
    _, _, rgba, _, _ = pb.getCameraImage(
        width, height, view, proj, renderer=pb.ER_TINY_RENDERER, shadow=1
    )
    img = np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))
    return img[:, :, :3].copy()
