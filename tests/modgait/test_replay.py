"""`modgait replay`: a stored evaluation simulated again, as a GIF/MP4 headless and in
pybullet's GUI window on a display (an Xvfb server here), walking the stored fitness."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from modgait.protocol.client import ApiClient
from modgait.server.embedded import live_server
from modgait.sim.gaits import quadruped_cpg_walk
from PIL import Image

from modgait import sim
from modgait.cli import main

WORKER = "replay-host-1-0"
PROBLEM = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
           "sim": {"duration_s": 0.4}}


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A run with two evaluations whose trials were really simulated (0.4 s each)."""
    tmp = tmp_path_factory.mktemp("replay")
    with live_server(f"sqlite:///{tmp}/modgait.db") as url:
        client = ApiClient(url)
        created = client.create_run({"name": "replay-me", "problem": PROBLEM,
                                     "algorithm": {"name": "random", "options": {}},
                                     "budget": {"max_evaluations": 2}, "trials": 2, "seed": 5})
        walk = list(quadruped_cpg_walk())
        still = [0.0] * created["dimension"]
        client.post_evaluations(created["id"], 0, "g0", [walk, still])
        while jobs := client.claim_jobs(WORKER, 10, wait_s=0, run_id=created["id"])["jobs"]:
            for job in jobs:
                res = sim.evaluate(job["problem"], job["params"], job["seed"])
                client.post_result(job["job_id"], {"worker_id": WORKER, "lease_token": job["lease_token"], "fitness": res.fitness,
                                                   "metrics": {"distance": res.fitness}})
        evaluations = [client.get_evaluation(e["id"]) for e in client.iter_evaluations(created["id"])]
        yield {"url": url, "id": created["id"], "evaluations": evaluations,
               "best": client.best(created["id"])}
        client.close()


def _invoke(args: list[str], env: dict[str, str | None] | None = None) -> Any:
    return CliRunner().invoke(main, args, env={"DISPLAY": None, **(env or {})})


def _walked(output: str) -> float:
    match = re.search(r"walked (\S+?)\)?$", output, flags=re.M)
    assert match, output
    return float(match[1].rstrip(")"))


def test_headless_default_writes_a_video_of_the_best(run: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = _invoke(["replay", run["id"], "--server", run["url"]])
    assert result.exit_code == 0, result.output
    best = run["best"]
    expected = tmp_path / f"{run['id']}-{best['id']}.{'mp4' if sim.ffmpeg_path() else 'gif'}"
    assert expected.exists() and expected.stat().st_size > 0
    # the evaluation's fitness is the min of its trials: the replayed trial walks exactly that
    assert _walked(result.output) == pytest.approx(best["fitness"], abs=5e-5)  # printed with 4 digits


def test_gif_of_a_chosen_evaluation(run: dict[str, Any], tmp_path: Path) -> None:
    other = next(e for e in run["evaluations"] if e["id"] != run["best"]["id"])
    out = tmp_path / "still.gif"
    result = _invoke(["replay", run["id"], "--server", run["url"], "--evaluation", other["id"],
                      "--out", str(out), "--fps", "10", "--width", "64", "--height", "48"])
    assert result.exit_code == 0, result.output
    with Image.open(out) as im:
        assert im.format == "GIF" and im.size == (64, 48) and im.n_frames == 5  # 0.4 s at 10 fps
    # not live (no terminal): a progress line at every quarter of the trial, the last at 100 %
    progress = [line for line in result.stderr.splitlines() if line.startswith(f"filming {out}: ")]
    assert progress and progress[-1].startswith(f"filming {out}: 0.4 of 0.4 s simulated (100%)")
    trial_fitness = [t["fitness"] for t in other["trials"]]
    assert min(trial_fitness) == other["fitness"]
    assert _walked(result.output) == pytest.approx(other["fitness"], abs=5e-5)


@pytest.mark.skipif(sim.ffmpeg_path() is None, reason="no ffmpeg (apt-get install ffmpeg)")
def test_mp4(run: dict[str, Any], tmp_path: Path) -> None:
    out = tmp_path / "best.mp4"
    result = _invoke(["replay", run["id"], "--server", run["url"], "--out", str(out), "--fps", "20",
                      "--width", "64", "--height", "48"])
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[4:8] == b"ftyp", "an MP4 container"
    assert "9 frames" in result.output  # 0.4 s at 20 fps, plus the first
    assert f"filming {out}: 0.4 of 0.4 s simulated (100%)" in result.stderr  # the MP4 path reports too


def test_refusals(run: dict[str, Any], tmp_path: Path) -> None:
    result = _invoke(["replay", run["id"], "--server", run["url"], "--evaluation", "nope"])
    assert result.exit_code == 1 and "Traceback" not in result.output
    result = _invoke(["replay", run["id"], "--server", run["url"], "--out", str(tmp_path / "x.avi")])
    assert result.exit_code == 2 and ".mp4 or .gif" in result.output
    result = _invoke(["replay", run["id"], "--server", run["url"], "--gui", "--out", str(tmp_path / "x.gif")])
    assert result.exit_code == 2
    # --gui with no reachable display: a clear error, never pybullet ending the process
    result = _invoke(["replay", run["id"], "--server", run["url"], "--gui"], env={"DISPLAY": ":987"})
    assert result.exit_code == 1 and "could not open the pybullet window" in result.output


def test_display_set_but_unreachable_falls_back_to_a_file(run: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = _invoke(["replay", run["id"], "--server", run["url"], "--fps", "5"], env={"DISPLAY": ":987"})
    assert result.exit_code == 0, result.output
    assert "writing a video instead" in result.output
    assert list(tmp_path.glob(f"{run['id']}-*"))


@pytest.fixture
def xvfb() -> Iterator[str]:
    """A private X server (Xvfb) on a free display number."""
    exe = shutil.which("Xvfb")
    if not exe:
        pytest.skip("Xvfb is not installed (apt-get install xvfb): the GUI replay needs a display")
    for num in range(140, 200):
        if not Path(f"/tmp/.X11-unix/X{num}").exists() and not Path(f"/tmp/.X{num}-lock").exists():
            break
    proc = subprocess.Popen([exe, f":{num}", "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while not Path(f"/tmp/.X11-unix/X{num}").exists():
            assert proc.poll() is None, "Xvfb exited"
            assert time.monotonic() < deadline, "Xvfb did not start"
            time.sleep(0.1)
        yield f":{num}"
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.mark.slow
def test_gui_window_on_a_display(run: dict[str, Any], xvfb: str, tmp_path: Path) -> None:
    # a process of its own: pybullet allows one GUI per process, and this test process
    # already has a DIRECT client from other tests
    result = subprocess.run(
        [sys.executable, "-m", "modgait", "replay", run["id"],
         "--server", run["url"], "--no-hold", "--speed", "4"],
        env={**os.environ, "DISPLAY": xvfb}, capture_output=True, text=True, timeout=240, cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "replayed in the window" in result.stdout
    assert _walked(result.stdout) == pytest.approx(run["best"]["fitness"], abs=5e-5)
    assert not list(tmp_path.iterdir()), "the window replaces the file"
