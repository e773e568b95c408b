"""modgait.sim.replay: the GUI replay, played in this process's DIRECT client instead of a window
(the window calls are recorded), shows the terrain and follows the robot over it."""

from __future__ import annotations

import pybullet as pb
import pytest
from modgait.sim import replay
from modgait.sim.gaits import quadruped_cpg_walk
from modgait.sim.physics import engine

from modgait import sim

WALK = quadruped_cpg_walk()
GEOM_HEIGHTFIELD = 9


@pytest.fixture
def no_window(monkeypatch: pytest.MonkeyPatch) -> list[tuple[float, float, float]]:
    aims: list[tuple[float, float, float]] = []
    monkeypatch.setattr(replay, "display_problem", lambda: None)
    monkeypatch.setattr(engine, "connect_gui", engine.client)
    monkeypatch.setattr(engine, "hide_gui_panels", lambda: None)
    monkeypatch.setattr(engine, "disconnect", lambda: None)  # keep the world to look at it
    monkeypatch.setattr(engine, "point_gui_camera", lambda d, y, p, target: aims.append(target))
    return aims


def test_replay_draws_rough_ground_and_aims_above_it(no_window: list) -> None:
    problem = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
               "sim": {"duration_s": 0.5, "terrain": {"type": "rough", "height_m": 0.05, "size_m": 6.0}}}
    out = replay.replay_gui(problem, WALK, 3, speed=20.0)
    field = 1  # the plane, then the heightfield
    shapes = pb.getVisualShapeData(field, physicsClientId=engine.client())
    assert [s[2] for s in shapes] == [GEOM_HEIGHTFIELD]  # drawn, not the headless speck
    assert out["fitness"] == sim.evaluate(problem, WALK, 3).fitness  # the evaluated trial
    assert no_window and all(0.05 <= z <= 0.10 for _, _, z in no_window)  # 5 cm above 0-5 cm bumps


def test_replay_follows_the_robot_down_a_slope(no_window: list) -> None:
    problem = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
               "sim": {"duration_s": 1.0, "terrain": {"type": "slope", "angle_deg": 20.0}}}
    replay.replay_gui(problem, WALK, 1, speed=20.0)
    (x0, _, z0), (x1, _, z1) = no_window[0], no_window[-1]
    assert x1 != x0 and z1 - z0 == pytest.approx((x1 - x0) * 0.36397, abs=1e-6)  # tan 20 deg
