"""Render one trial to an animated GIF (pybullet's TinyRenderer, headless; Pillow writes it).

The camera follows the core (smoothed, so the picture does not shake with every step)
from a fixed bearing. The trial is simulated exactly as ``sim.evaluate`` does it (same
perturbations for the same seed), so the GIF shows the gait that earned the fitness.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from sim.controllers import make_controller
from sim.problem import BenchmarkProblem, LocomotionProblem, ProblemError, parse_problem
from sim.trial import ProblemLike, draw_plan, result_from_outcome

log = logging.getLogger(__name__)


def render_gif(
    problem: ProblemLike,
    params: Sequence[float] | np.ndarray,
    seed: int,
    out_path: str | Path,
    *,
    width: int = 320,
    height: int = 240,
    fps: float = 10.0,
    duration_s: float | None = None,
    distance_m: float = 1.2,
    yaw_deg: float = 45.0,
    pitch_deg: float = -30.0,
) -> dict[str, Any]:
    """Simulate one trial and write it to ``out_path`` as a looping GIF.

    ``duration_s`` overrides the problem's run time (the settle phase is not shown).
    Returns ``{"path": str, "frames": int, "fitness": float, "metrics": {...}}``.
    """
    from sim.physics import camera_frame, run_episode

    prob = parse_problem(problem)
    if isinstance(prob, BenchmarkProblem):
        raise ProblemError(
            "a benchmark problem has no robot to render", [{"loc": "kind", "msg": "benchmark"}]
        )
    if duration_s is not None:
        data = prob.model_dump(mode="json")
        data["sim"]["duration_s"] = float(duration_s)
        prob = parse_problem(data)
    assert isinstance(prob, LocomotionProblem)
    if not (16 <= width <= 1280 and 16 <= height <= 960):
        raise ValueError("width must be 16..1280 and height 16..960 pixels")
    if not 1.0 <= fps <= 50.0:
        raise ValueError("fps must be between 1 and 50")
    wall0 = time.perf_counter()
    controller = make_controller(prob.controller, params, prob.layout)
    plan = draw_plan(prob, seed)
    frames: list[Image.Image] = []
    focus: list[float] = []

    def hook(t: float, pos: tuple[float, float, float]) -> None:
        if not frames:  # pybullet draws the ground plane as a checkerboard already
            focus[:] = [pos[0], pos[1]]
        # exponential smoothing of the camera target (time constant ~0.5 s)
        focus[0] += 0.2 * (pos[0] - focus[0])
        focus[1] += 0.2 * (pos[1] - focus[1])
        img = camera_frame(
            (focus[0], focus[1], pos[2]), width, height, distance_m, yaw_deg, pitch_deg
        )
        frames.append(Image.fromarray(img).quantize(colors=128, method=Image.Quantize.MEDIANCUT))

    out = run_episode(plan, controller, frame_hook=hook, frame_interval_s=1.0 / fps)
    result = result_from_outcome(out, plan, time.perf_counter() - wall0, seed)
    path = Path(out_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(
        path,
        save_all=True,
        append_images=frames[1:],
        duration=int(round(1000.0 / fps)),
        loop=0,
        optimize=False,
    )
    log.info("rendered %d frames to %s in %.1fs", len(frames), path, time.perf_counter() - wall0)
    return {
        "path": str(path),
        "frames": len(frames),
        "fitness": result.fitness,
        "metrics": result.metrics,
    }
