"""sim.render_gif writes an animated GIF of a trial."""

from __future__ import annotations

import pytest
from PIL import Image

import sim
from sim.gaits import quadruped_cpg_walk

WALK = quadruped_cpg_walk()  # docs/sim.md: the hand-made walk, for the default CPG


def test_render_gif(tmp_path) -> None:
    prob = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    out = tmp_path / "sub" / "gait.gif"
    info = sim.render_gif(prob, WALK, 1, out, width=64, height=48, fps=10, duration_s=0.6)
    assert info["frames"] == 7 and out.exists()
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
