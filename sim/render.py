"""Render one trial to an animated GIF (pybullet's TinyRenderer, headless; Pillow writes it)
or an MP4 (the same frames piped to ffmpeg, when there is one).

The camera follows the core (smoothed, so the picture does not shake with every step)
from a fixed bearing. The trial is simulated exactly as ``sim.evaluate`` does it (same
perturbations for the same seed), so the GIF shows the gait that earned the fitness.
"""

from __future__ import annotations

import logging
import shutil
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from modgait.sim.controllers import make_controller
from modgait.sim.problem import BenchmarkProblem, LocomotionProblem, ProblemError, parse_problem
from modgait.sim.terrain import Ground
from modgait.sim.trial import ProblemLike, draw_plan, result_from_outcome
from PIL import Image

log = logging.getLogger(__name__)

# progress(t, duration_s): simulated seconds filmed so far, of the trial's run time
Progress = Callable[[float, float], None]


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
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Simulate one trial and write it to ``out_path`` as a looping GIF.

    ``duration_s`` overrides the problem's run time (the settle phase is not shown).
    ``progress(t, duration_s)`` is called after every frame (simulated seconds done, of).
    Returns ``{"path": str, "frames": int, "fitness": float, "metrics": {...}}``.
    """
    if not (16 <= width <= 1280 and 16 <= height <= 960):  # a GIF holds every frame in memory
        raise ValueError("width must be 16..1280 and height 16..960 pixels")
    if not 1.0 <= fps <= 50.0:  # GIF frame delays are in 1/100 s
        raise ValueError("fps must be between 1 and 50")
    frames: list[Image.Image] = []

    def keep(img: np.ndarray) -> None:
        frames.append(Image.fromarray(img).quantize(colors=128, method=Image.Quantize.MEDIANCUT))

    wall0 = time.perf_counter()
    result = _film(problem, params, seed, keep, width, height, fps, duration_s,
                   (distance_m, yaw_deg, pitch_deg), progress)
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


def ffmpeg_path() -> str | None:
    """An ffmpeg executable: on PATH, or the one the imageio-ffmpeg package ships."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg  # type: ignore[import-not-found]

        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except Exception:  # not installed, or its binary is missing
        return None


def _ffmpeg_command(exe: str, path: Path, width: int, height: int, fps: float) -> list[str]:
    """ffmpeg reading raw RGB frames on stdin and writing an MP4 (libx264 where it has it)."""
    codec = ["-c:v", "libx264", "-pix_fmt", "yuv420p"] if _has_encoder(exe, "libx264") else [
        "-c:v", "mpeg4", "-q:v", "3", "-pix_fmt", "yuv420p"]
    return [
        exe, "-hide_banner", "-loglevel", "error", "-y",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", f"{fps:g}", "-i", "-",
        "-an", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2",  # yuv420p needs even sizes
        *codec, "-movflags", "+faststart", str(path),
    ]


def render_mp4(
    problem: ProblemLike,
    params: Sequence[float] | np.ndarray,
    seed: int,
    out_path: str | Path,
    *,
    width: int = 640,
    height: int = 480,
    fps: float = 30.0,
    duration_s: float | None = None,
    distance_m: float = 1.2,
    yaw_deg: float = 45.0,
    pitch_deg: float = -30.0,
    ffmpeg: str | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Simulate one trial and write it as an H.264 MP4 (MPEG-4 part 2 where this ffmpeg has
    no libx264), frames piped to ffmpeg as they are rendered. ``progress`` and the return
    as for render_gif.

    Raises:
        FileNotFoundError: no ffmpeg (see ffmpeg_path).
    """
    exe = ffmpeg or ffmpeg_path()
    if exe is None:
        raise FileNotFoundError("ffmpeg is needed for MP4 (apt-get install ffmpeg, or pip install imageio-ffmpeg)")
    path = Path(out_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    proc = subprocess.Popen(_ffmpeg_command(exe, path, width, height, fps), stdin=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    assert proc.stdin is not None
    count = 0

    def send(img: np.ndarray) -> None:
        nonlocal count
        assert proc.stdin is not None
        proc.stdin.write(np.ascontiguousarray(img, dtype=np.uint8).tobytes())
        count += 1

    try:
        result = _film(problem, params, seed, send, width, height, fps, duration_s,
                       (distance_m, yaw_deg, pitch_deg), progress)
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    finally:
        if proc.stdin and not proc.stdin.closed:
            proc.stdin.close()
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if proc.wait() != 0:
        raise RuntimeError(f"ffmpeg failed ({proc.returncode}): {err.strip()[:500]}")
    log.info("rendered %d frames to %s in %.1fs", count, path, time.perf_counter() - wall0)
    return {"path": str(path), "frames": count, "fitness": result.fitness, "metrics": result.metrics}


def _has_encoder(exe: str, name: str) -> bool:
    try:
        out = subprocess.run([exe, "-hide_banner", "-encoders"], capture_output=True, text=True,
                             timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return False
    return any(line.split()[1:2] == [name] for line in out.splitlines() if line.strip())


def _film(
    problem: ProblemLike,
    params: Sequence[float] | np.ndarray,
    seed: int,
    on_frame: Callable[[np.ndarray], None],
    width: int,
    height: int,
    fps: float,
    duration_s: float | None,
    camera: tuple[float, float, float],
    progress: Progress | None = None,
) -> Any:
    """Simulate one trial exactly as sim.evaluate does, handing every frame (RGB array) to
    ``on_frame`` (then ``progress(t, duration)``); returns the trial's result."""
    from modgait.sim.physics import camera_frame, run_episode

    prob = _locomotion(problem, duration_s)
    if not (16 <= width <= 1920 and 16 <= height <= 1080):
        raise ValueError("width must be 16..1920 and height 16..1080 pixels")
    if not 1.0 <= fps <= 60.0:
        raise ValueError("fps must be between 1 and 60")
    distance_m, yaw_deg, pitch_deg = camera
    total = float(prob.sim.duration_s)
    wall0 = time.perf_counter()
    controller = make_controller(prob.controller, params, prob.layout, prob.controller_name)
    plan = draw_plan(prob, seed)
    focus: list[float] = []

    def hook(t: float, pos: tuple[float, float, float]) -> None:
        # the camera looks 5 cm above the ground under the core (the terrain's height there)
        aim = (pos[0], pos[1], camera_height(plan.ground, pos))
        if not focus:  # pybullet draws the ground plane as a checkerboard already
            focus[:] = aim
        # exponential smoothing of the camera target (time constant ~0.5 s at 10 fps)
        for i in range(3):
            focus[i] += 0.2 * (aim[i] - focus[i])
        on_frame(camera_frame((focus[0], focus[1], focus[2]), width, height, distance_m, yaw_deg, pitch_deg))
        if progress is not None:
            progress(t, total)

    out = run_episode(plan, controller, frame_hook=hook, frame_interval_s=1.0 / fps)
    return result_from_outcome(out, plan, time.perf_counter() - wall0, seed, prob.objective)


def camera_height(ground: Ground, pos: tuple[float, float, float]) -> float:
    """Where a camera following the robot aims: 5 cm above the ground under the core."""
    return ground.height_at(pos[0], pos[1]) + 0.05


def _locomotion(problem: ProblemLike, duration_s: float | None) -> LocomotionProblem:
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
    return prob
