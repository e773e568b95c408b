"""sim.render_gif writes an animated GIF of a trial."""

from __future__ import annotations

import numpy as np
import pytest
from modgait.sim.gaits import quadruped_cpg_walk
from PIL import Image

from modgait import sim

WALK = quadruped_cpg_walk()  # docs/sim.md: the hand-made walk, for the default CPG


def test_render_gif(tmp_path) -> None:
    prob = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    out = tmp_path / "sub" / "gait.gif"
    seen: list[tuple[float, float]] = []
    info = sim.render_gif(prob, WALK, 1, out, width=64, height=48, fps=10, duration_s=0.6,
                          progress=lambda t, total: seen.append((t, total)))
    assert info["frames"] == 7 and out.exists()
    # one progress call per frame, simulated time rising to the run time
    assert len(seen) == 7 and {total for _, total in seen} == {0.6}
    assert [t for t, _ in seen] == sorted(t for t, _ in seen) and seen[-1][0] == pytest.approx(0.6)
    with Image.open(out) as im:
        assert im.format == "GIF" and im.size == (64, 48) and im.n_frames == 7
        first = im.convert("RGB").getextrema()
    assert any(hi - lo > 30 for lo, hi in first)  # not a blank picture
    # the rendered trial is the evaluated trial
    same = sim.evaluate({**prob, "sim": {"duration_s": 0.6}}, WALK, 1)
    assert info["fitness"] == same.fitness


def test_render_refuses_benchmarks_and_bad_sizes(tmp_path) -> None:
    with pytest.raises(sim.ProblemError):
        sim.render_gif(
            {"kind": "benchmark", "function": "sphere", "dimension": 2},
            [0, 0],
            1,
            tmp_path / "x.gif",
        )
    with pytest.raises(ValueError, match="width"):
        sim.render_gif(
            {"kind": "locomotion", "robot": {"preset": "snake"}, "controller": {"type": "cpg"}},
            [0.0] * 12,
            1,
            tmp_path / "x.gif",
            width=5000,
        )


@pytest.mark.skipif(sim.ffmpeg_path() is None, reason="no ffmpeg (apt-get install ffmpeg)")
def test_render_mp4_is_the_evaluated_trial(tmp_path) -> None:
    import json
    import shutil
    import subprocess

    prob = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    out = tmp_path / "gait.mp4"
    info = sim.render_mp4(prob, WALK, 1, out, width=96, height=71, fps=20, duration_s=0.6)
    assert info["frames"] == 13 and out.stat().st_size > 0  # frame 0 and one per 1/20 s
    assert info["fitness"] == sim.evaluate({**prob, "sim": {"duration_s": 0.6}}, WALK, 1).fitness
    probe = shutil.which("ffprobe")
    if probe:  # the file is a real video of those frames (odd height padded to even)
        meta = json.loads(subprocess.run(
            [probe, "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
             "stream=width,height,nb_read_frames", "-of", "json", str(out)],
            capture_output=True, text=True, timeout=60, check=True).stdout)["streams"][0]
        assert (meta["width"], meta["height"], int(meta["nb_read_frames"])) == (96, 72, 13)


def test_render_mp4_without_ffmpeg_says_so(tmp_path, monkeypatch) -> None:
    import modgait.sim.render as render

    monkeypatch.setattr(render, "ffmpeg_path", lambda: None)
    with pytest.raises(FileNotFoundError, match="ffmpeg"):
        render.render_mp4({"kind": "locomotion", "robot": {"preset": "quadruped"},
                           "controller": {"type": "cpg"}}, WALK, 1, tmp_path / "x.mp4")


@pytest.mark.parametrize(
    "terrain",
    [{"type": "rough", "height_m": 0.05}, {"type": "slope", "angle_deg": 20.0}, {"type": "steps", "height_m": 0.05}],
    ids=["rough", "slope", "steps"],
)
def test_render_draws_the_terrain_of_the_evaluated_trial(tmp_path, terrain: dict) -> None:
    """The picture shows the ground (not flat pybullet's checkerboard) and the trial is sim.evaluate's."""
    def prob(ground: object) -> dict:
        return {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
                "sim": {"duration_s": 0.3, "terrain": ground}}

    frames = {}
    for name, ground in (("flat", "flat"), ("terrain", terrain)):
        info = sim.render_gif(prob(ground), WALK, 2, tmp_path / f"{name}.gif", width=96, height=72, duration_s=0.3)
        with Image.open(info["path"]) as im:
            frames[name] = np.asarray(im.convert("L"), dtype=int)
        if name == "terrain":
            assert info["fitness"] == sim.evaluate(prob(terrain), WALK, 2).fitness
    changed = np.abs(frames["flat"] - frames["terrain"]) > 24
    assert changed.mean() > 0.2  # a fifth of the picture at least: the ground
