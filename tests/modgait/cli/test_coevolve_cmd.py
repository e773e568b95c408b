"""`modgait coevolve`: bad input refused naming the option before anything is stored; a
tiny body-GA co-evolution through the command; `modgait resume` recognises an umbrella run
and `modgait runs show` prints its outer loop."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from click.testing import CliRunner
from modgait.protocol.client import ApiClient
from modgait.server.embedded import live_server

from modgait.cli import main

# 0.3 s trials, one trial per evaluation, bodies of at most 3 joints, CMA-ES population 4
TINY = [
    "--duration",
    "0.3",
    "--settle",
    "0",
    "--trials",
    "1",
    "--seed",
    "3",
    "--inner-option",
    "popsize=4",
    "--loop-option",
    "max_modules=6",
    "--loop-option",
    "max_dofs=3",
]
MAP_ELITES = [*TINY, "--loop-option", "initial_size=3"]


@pytest.fixture
def server(tmp_path) -> Iterator[str]:
    with live_server(f"sqlite:///{tmp_path}/modgait.db") as url:
        yield url


def _runs(url: str) -> list[dict]:
    with ApiClient(url) as client:
        return client.list_runs()["runs"]


def _coevolve(server: str, args: list[str]) -> object:
    return CliRunner().invoke(main, ["coevolve", "--server", server, *args])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            "--budget 12 --inner-budget 3",
            "Invalid value for --inner-budget: inner_budget: 3 is smaller than one CMA-ES generation",
        ),
        (
            "--budget 11 --inner-budget 4",
            "Invalid value for --budget: budget: 11 evaluations do not cover",
        ),
        (
            "--budget 12 --inner-budget 4 --loop-option ranges=[[0.5,0.5],[0,1]]",
            "Invalid value for --loop-option: loop options: ranges[0]: [0.5, 0.5] is empty",
        ),
        (
            "--budget 12 --inner-budget 4 --loop body-ga --loop-option initial_size=3",
            "Invalid value for --loop-option: loop options: initial_size: Extra inputs",
        ),
        (
            "--budget 12 --inner-budget 4 --function sphere",
            "co-evolution needs a locomotion problem",
        ),
        (
            "--budget 12 --inner-budget 4 --inner-option x0=[0]",
            "inner_options.x0: set by the driver",
        ),
    ],
)
def test_bad_input_is_refused_naming_the_option_and_nothing_is_stored(
    server, args, message
) -> None:
    result = _coevolve(server, [*MAP_ELITES, *args.split()])
    assert result.exit_code == 2, result.output
    assert message in " ".join(result.output.split())
    assert _runs(server) == []


def test_a_tiny_coevolution_through_the_command_then_resume_recognises_it(server, tmp_path) -> None:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("MODGAIT_TOKEN", None)
    workers = subprocess.Popen(
        [sys.executable, "-m", "modgait", "worker", "--server", server]
        + ["--procs", "2", "--batch", "1", "--wait", "0.5", "-q"],
        env=env,
    )
    try:
        # the body GA's first generation of 3 bodies (3 x 4 evaluations); its next would overrun.
        # Then the best 2 are validated on held-out trials and the best one's gait rendered.
        args = "--loop body-ga --loop-option population_size=3 --loop-option elitism=1 --validate-top 2"
        result = _coevolve(
            server,
            [*TINY, *args.split(), "--budget", "16", "--inner-budget", "4", "--name", "tiny"],
        )
    finally:
        workers.send_signal(signal.SIGTERM)
        workers.wait(timeout=20)
    assert result.exit_code == 0, result.output
    umbrella = next(r for r in _runs(server) if r["name"] == "tiny")
    done = f"co-evolution {umbrella['id']} finished (budget): 1 generations, 12 evaluations"
    assert done in result.output
    assert len(_runs(server)) == 1 + 3 + 2  # the umbrella, its body runs, 2 validation runs
    again = CliRunner().invoke(main, ["resume", umbrella["id"], "--server", server])
    assert again.exit_code == 0, again.output
    assert f"resuming co-evolution {umbrella['id']} (tiny), status finished" in again.output
    assert done in again.output
    assert len(_runs(server)) == 1 + 3 + 2  # nothing evaluated again
    shown = CliRunner().invoke(main, ["runs", "show", umbrella["id"], "--server", server])
    assert shown.exit_code == 0, shown.output
    assert "co-evolution body-ga: 12/16 evaluations, 4 per body, lamarckian false" in shown.output
    assert "outer gen" in shown.output and "best body run " in shown.output
    # the umbrella has no evaluations of its own: it says so and names its best body run
    # instead of "no evaluation done yet" and counts of 0
    best_run = max(  # of the body runs, not of the validation runs of their best elites
        (r for r in _runs(server) if r["name"].startswith(f"{umbrella['id']}/") and not r.get("validates")),
        key=lambda r: r["best"]["fitness"],
    )
    assert "no evaluation done yet" not in shown.output and "done 0" not in shown.output
    assert "co-evolution umbrella run: no evaluations of its own, 12 in its 3 finished body runs" in shown.output
    assert f"(best body run {best_run['id']}: modgait runs show {best_run['id']})" in shown.output
    # coverage and QD-score of the outer generation; the 2 validated elites' held-out scores
    assert "coverage" in shown.output and "QD-score" in shown.output
    held = [line for line in shown.output.splitlines() if line.strip().startswith("held-out    elite")]
    assert len(held) == 2 and "held-out    elite 1 cell" in held[0] and f"(body run {best_run['id']})" in held[0]
    assert "on 3 trials" in held[0] and "held-out -" not in held[0]
    assert "elite 1 cell" in result.output  # the command prints them when it ends
    assert "held-out elite 1 (body run" in result.output and "held-out elite 2 (body run" in result.output
    # the best body's gait was rendered to its body run's best.gif at the end
    with ApiClient(server) as client:
        assert "best.gif" in {a["name"] for a in client.list_artifacts(best_run["id"])}
    as_json = CliRunner().invoke(main, ["runs", "show", umbrella["id"], "--server", server, "--json"])
    assert as_json.exit_code == 0, as_json.output
    document = json.loads(as_json.output)["coevolution"]
    assert document["format"] == "modgait-coevolution" and len(document["told"]) == 3
    _check_export(server, umbrella["id"], best_run, tmp_path / "bodies")

    # render and replay of the umbrella film its best body run's best evaluation, saying so
    said = (
        f"run {umbrella['id']} is a co-evolution umbrella run (no evaluations of its own): "
        f"using its best body run {best_run['id']}"
    )
    for command in ("render", "replay"):
        out = tmp_path / f"{command}.gif"
        filmed = CliRunner().invoke(
            main,
            [command, umbrella["id"], "--server", server, "--out", str(out)]
            + ["--width", "32", "--height", "24", "--fps", "5"],
        )
        assert filmed.exit_code == 0, filmed.output
        assert said in " ".join(filmed.output.split())
        assert f"evaluation {best_run['best']['evaluation_id']} of run {best_run['id']}" in filmed.output
        assert out.stat().st_size > 0


def _check_export(server: str, umbrella_id: str, best_run: dict, out: Path) -> None:
    """`runs export UMBRELLA`: a folder per elite whose files parse, whose URDF loads in
    pybullet with one revolute joint per DoF and whose brain is the body run's best."""
    import pybullet as pb
    from modgait.sim.problem import parse_problem

    result = CliRunner().invoke(main, ["runs", "export", umbrella_id, "--server", server, "--out", str(out)])
    assert result.exit_code == 0, result.output
    index = json.loads((out / "coevolution.json").read_text())
    assert index["format"] == "modgait-coevolution-export" and index["run_id"] == umbrella_id
    assert f"wrote {out}: {len(index['elites'])} elites" in result.output
    assert [e["folder"] for e in index["elites"]] == [f"elite-{k:03d}" for k in range(1, len(index["elites"]) + 1)]
    assert index["elites"][0]["run_id"] == best_run["id"]
    assert [e["held_out"] is not None for e in index["elites"]][:2] == [True, True]
    cid = pb.connect(pb.DIRECT)
    try:
        for entry in index["elites"]:
            folder = out / entry["folder"]
            body = json.loads((folder / "body.json").read_text())
            problem = json.loads((folder / "problem.json").read_text())
            assert problem["robot"] == {"body": body}
            layout = parse_problem(problem).layout
            robot = pb.loadURDF(str(folder / "robot.urdf"), physicsClientId=cid)
            joints = [pb.getJointInfo(robot, j, physicsClientId=cid)[2] for j in range(pb.getNumJoints(robot, physicsClientId=cid))]
            assert joints.count(pb.JOINT_REVOLUTE) == layout.n_dofs == entry["dofs"]
            brain = json.loads((folder / "brain.json").read_text())
            assert [p["name"] for p in brain["parameters"]] == [p.name for p in parse_problem(problem).parameters]
            assert [p["value"] for p in brain["parameters"]] == brain["params"]
            assert json.loads((folder / "params.json").read_text()) == brain["params"]
            scores = json.loads((folder / "scores.json").read_text())
            assert scores["training"]["fitness"] == entry["fitness"] and scores["run_id"] == entry["run_id"]
            assert (scores["held_out"] or {}).get("score") == entry["held_out"]
    finally:
        pb.disconnect(physicsClientId=cid)
    with ApiClient(server) as client:
        best = client.best(best_run["id"])
    assert json.loads((out / "elite-001" / "brain.json").read_text())["params"] == best["params"]
    again = CliRunner().invoke(main, ["runs", "export", umbrella_id, "--server", server, "--out", str(out)])
    assert again.exit_code == 1 and "exists: give a new folder as --out" in again.output
    per = CliRunner().invoke(main, ["runs", "export", umbrella_id, "--server", server, "--per", "trial"])
    assert per.exit_code == 2 and "its export is a folder of bodies, without --per" in " ".join(per.output.split())
