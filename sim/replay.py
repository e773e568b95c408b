"""Replay one trial in pybullet's GUI window, in real time, the camera following the robot.

The trial is simulated exactly as ``sim.evaluate`` does it (same plan for the same seed),
so the window shows the gait that earned the stored fitness; only the pacing (sleeping to
keep simulated time in step with the wall clock) and the camera are added.
"""

from __future__ import annotations

import logging
import os
import re
import socket
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from modgait.sim.controllers import make_controller
from modgait.sim.render import _locomotion, camera_height
from modgait.sim.trial import ProblemLike, draw_plan, result_from_outcome

log = logging.getLogger(__name__)

FRAME_S = 1.0 / 60.0  # camera updates and pacing checks per simulated second: 60


def display_problem(display: str | None = None) -> str | None:
    """Why no X window can be opened (None: one can). pybullet's GUI ends the whole
    process when it cannot reach the X server, so this is checked before connecting:
    the display's socket must accept a connection. Only Linux/BSD desktops use X here."""
    if not sys.platform.startswith(("linux", "freebsd", "openbsd")):
        return None  # macOS and Windows windows need no DISPLAY
    display = os.environ.get("DISPLAY") if display is None else display
    if not display:
        return "DISPLAY is not set (no desktop session)"
    match = re.fullmatch(r"(?P<host>[^:]*):(?P<num>\d+)(?:\.\d+)?", display)
    if not match:
        return f"DISPLAY={display!r} is not an X display name"
    host, num = match["host"], int(match["num"])
    try:
        if host in ("", "unix"):
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
                sock.settimeout(2.0)
                sock.connect(f"/tmp/.X11-unix/X{num}")
        else:
            socket.create_connection((host, 6000 + num), timeout=2.0).close()
    except OSError as exc:
        return f"cannot reach the X server of DISPLAY={display} ({exc.strerror or exc})"
    return None


def replay_gui(
    problem: ProblemLike,
    params: Sequence[float] | np.ndarray,
    seed: int,
    *,
    speed: float = 1.0,
    duration_s: float | None = None,
    hold: Callable[[], bool] | None = None,
    distance_m: float = 1.2,
    yaw_deg: float = 45.0,
    pitch_deg: float = -30.0,
) -> dict[str, Any]:
    """Open a GUI window and play the trial at ``speed`` x real time.

    ``hold`` is polled (every 0.1 s) after the trial ends while the window stays open:
    return False to close it (None: close at once). Closing the window ends the replay
    early. Returns ``{"fitness", "metrics", "sim_time_s", "closed_by_user"}``.

    Raises:
        RuntimeError: no window could be opened (see sim.physics.engine.connect_gui).
    """
    from modgait.sim.physics import engine, run_episode

    if not 0.05 <= speed <= 20.0:
        raise ValueError("speed must be between 0.05 and 20")
    prob = _locomotion(problem, duration_s)
    problem_text = display_problem()
    if problem_text is not None:
        raise RuntimeError(f"no window: {problem_text}")
    engine.connect_gui()
    try:
        engine.hide_gui_panels()
        controller = make_controller(prob.controller, params, prob.layout, prob.controller_name)
        plan = draw_plan(prob, seed)
        wall0 = time.perf_counter()
        hook = _real_time_hook(plan, speed, (distance_m, yaw_deg, pitch_deg))
        try:
            out = run_episode(plan, controller, frame_hook=hook, frame_interval_s=FRAME_S)
        except _WindowClosed:
            return _closed()
        except engine.EngineError:  # the window closed between our check and pybullet's next call
            if not engine.is_connected():
                return _closed()
            raise
        result = result_from_outcome(out, plan, time.perf_counter() - wall0, seed, prob.objective)
        while hold is not None and engine.is_connected() and hold():
            time.sleep(0.1)
        closed = not engine.is_connected()
        return {
            "fitness": result.fitness,
            "metrics": result.metrics,
            "sim_time_s": result.metrics.get("sim_time_s"),
            "closed_by_user": closed,
        }
    finally:
        engine.disconnect()


class _WindowClosed(Exception):
    """The user closed the GUI window mid-trial."""


def _closed() -> dict[str, Any]:
    return {"fitness": None, "metrics": {}, "sim_time_s": None, "closed_by_user": True}


def _real_time_hook(plan: Any, speed: float, view: tuple[float, float, float]) -> Callable[..., None]:
    """The frame hook that follows the robot with the camera and sleeps the trial down to
    ``speed`` x real time; raises _WindowClosed once the window is gone."""
    from modgait.sim.physics import engine

    start: list[float] = []

    def hook(t: float, pos: tuple[float, float, float]) -> None:
        if not engine.is_connected():
            raise _WindowClosed
        if not start:
            start.append(time.perf_counter() - t / speed)
        engine.point_gui_camera(*view, (pos[0], pos[1], camera_height(plan.ground, pos)))
        ahead = start[0] + t / speed - time.perf_counter()
        if ahead > 0:
            time.sleep(ahead)

    return hook
