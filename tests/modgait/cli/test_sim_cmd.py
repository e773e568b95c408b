"""`modgait simulate` / `modgait robots` and the shared problem options."""

from __future__ import annotations

import json

import click
import pytest
from click.testing import CliRunner

from modgait.cli.problem_options import problem_from_options, problem_options, split_problem_options
from modgait.cli.sim_cmd import robots, simulate


def test_simulate_prints_trials_and_min(tmp_path) -> None:
    res = CliRunner().invoke(
        simulate,
        [
            "--robot",
            "quadruped",
            "--controller",
            "cpg",
            "--params",
            "random",
            "--seed",
            "1",
            "--trials",
            "2",
            "--duration",
            "1",
        ],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["dimension"] == 12 and len(out["params"]) == 12
    assert [t["seed"] for t in out["trials"]] == [1, 2]
    fits = [t["fitness"] for t in out["trials"]]
    assert out["fitness"] == out["aggregate"]["min"] == min(fits)
    assert "path" not in out["trials"][0]["metrics"]
    assert out["problem"]["sim"]["duration_s"] == 1.0
    # the same vector again from a file gives the same trial results
    (tmp_path / "x.json").write_text(json.dumps(out["params"]))
    again = CliRunner().invoke(
        simulate,
        ["--params", f"@{tmp_path / 'x.json'}", "--trials", "1", "--duration", "1", "--with-path"],
    )
    first = json.loads(again.stdout)["trials"][0]
    assert first["fitness"] == out["trials"][0]["fitness"] and first["metrics"]["path"]


def test_simulate_benchmark_and_bad_params() -> None:
    res = CliRunner().invoke(
        simulate,
        ["--function", "sphere", "--dimension", "3", "--params", "[0, 0, 0]", "--trials", "1"],
    )
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["fitness"] == 0.0
    bad = CliRunner().invoke(
        simulate, ["--function", "sphere", "--dimension", "3", "--params", "[0, 0]"]
    )
    assert bad.exit_code == 2 and "needs 3 values, got 2" in bad.output
    bad = CliRunner().invoke(simulate, ["--params", "[0, 1"])
    assert bad.exit_code == 2 and "JSON" in bad.output
    bad = CliRunner().invoke(simulate, ["--robot", "octopus"])
    assert bad.exit_code == 2 and "unknown preset" in bad.output


def test_robots_lists_dimensions() -> None:
    res = CliRunner().invoke(robots, ["--json"])
    assert res.exit_code == 0
    rows = {r["preset"]: r for r in json.loads(res.stdout)}
    assert rows["quadruped"]["dimension"] == {"cpg": 12, "fourier": 20, "lsm": 20}
    assert rows["quadruped"]["dofs"] == 4
    assert set(rows) >= {"snake", "cross", "hexapod", "snake (vertebra)"}
    table = CliRunner().invoke(robots, [])
    assert "quadruped" in table.output and "fourier" in table.output


def _options(args: list[str]) -> dict:
    @click.command()
    @problem_options
    @click.option("--seed", type=int, default=1)
    def cmd(seed: int, **kw: object) -> None:
        problem_kw, rest = split_problem_options(kw)
        assert rest == {}
        click.echo(json.dumps(problem_from_options(**problem_kw)))

    res = CliRunner().invoke(cmd, args)
    if res.exit_code != 0:
        raise click.UsageError(res.output)
    return json.loads(res.stdout)


def test_problem_options_build_problems(tmp_path) -> None:
    p = _options(
        [
            "--robot",
            "snake",
            "--segments",
            "6",
            "--joint",
            "vertebra",
            "--controller",
            "fourier",
            "--harmonics",
            "3",
            "--duration",
            "5",
            "--control-hz",
            "30",
            "--servo",
            "pid",
            "--no-perturbation",
        ]
    )
    assert p["robot"] == {"preset": "snake", "segments": 6, "joint": "vertebra"}
    assert p["controller"]["harmonics"] == 3
    assert (
        p["sim"]["duration_s"] == 5.0
        and p["sim"]["control_hz"] == 30.0
        and p["sim"]["servo"] == "pid"
    )
    assert p["sim"]["perturbation"]["enabled"] is False
    assert _options(["--function", "rosenbrock", "--dimension", "7"]) == {
        "kind": "benchmark",
        "function": "rosenbrock",
        "dimension": 7,
    }
    tree = {
        "type": "core",
        "children": {"front": {"type": "hinge", "children": {"front": {"type": "block"}}}},
    }
    (tmp_path / "robot.json").write_text(json.dumps(tree))
    p = _options(
        ["--robot", f"@{tmp_path / 'robot.json'}", "--controller", "lsm", "--neurons", "7"]
    )
    assert p["robot"]["body"]["type"] == "core" and p["controller"]["neurons"] == 7
    whole = {"kind": "benchmark", "function": "sphere", "dimension": 2}
    assert _options(["--problem", json.dumps(whole), "--robot", "snake"]) == whole
    cpg = _options(["--freq-range", "0.2,2"])["controller"]
    assert (cpg["freq_min_hz"], cpg["freq_max_hz"]) == (0.2, 2.0)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--robot", "quadruped", "--segments", "3"], "snake preset only"),
        (["--controller", "cpg", "--harmonics", "3"], "does not apply to the cpg controller"),
        (["--control-hz", "1000"], "control_hz"),
        (["--problem", '{"kind": "benchmark"}'], "function"),
        (["--controller", "fourier", "--freq-range", "1,2"], "does not apply to the fourier"),
        (["--freq-range", "2"], "MIN,MAX"),
        (["--freq-range", "3,2"], "freq_min_hz must be smaller"),
        (["--terrain-option", "height_m=0.03"], "needs --terrain"),
        (["--terrain", "rough", "--terrain-option", "height_m=-1"], "sim.terrain.height_m"),
        (["--terrain", "slope", "--terrain-option", "angle_deg=60"], "sim.terrain.angle_deg"),
        (["--terrain", "flat", "--terrain-option", "angle_deg=5"], "sim.terrain.angle_deg: Extra inputs"),
        (["--terrain", "hills"], "hills"),
    ],
)
def test_problem_options_errors(args: list[str], message: str) -> None:
    with pytest.raises(click.UsageError, match=message):
        _options(args)


def test_terrain_options() -> None:
    assert _options([])["sim"]["terrain"] == "flat"
    assert _options(["--terrain", "flat"])["sim"]["terrain"] == "flat"
    rough = _options(["--terrain", "rough", "--terrain-option", "height_m=0.05", "--terrain-option", "cell_m=0.25"])
    assert rough["sim"]["terrain"] == {"type": "rough", "height_m": 0.05, "cell_m": 0.25, "size_m": 24.0}
    slope = _options(["--terrain", "slope", "--terrain-option", "angle_deg=12"])
    assert slope["sim"]["terrain"] == {"type": "slope", "angle_deg": 12.0}


def test_simulate_on_rough_ground() -> None:
    args = ["--params", "random", "--trials", "1", "--duration", "1", "--terrain", "rough"]
    res = CliRunner().invoke(simulate, args)
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["problem"]["sim"]["terrain"]["type"] == "rough" and out["trials"][0]["metrics"]["settled"]


def test_problem_from_options_ignores_other_keywords() -> None:
    p = problem_from_options(robot="cross", controller="fourier", seed=3, out="x.gif")
    assert p["robot"] == {"preset": "cross"} and p["controller"]["type"] == "fourier"


def test_robots_export_writes_a_urdf_pybullet_loads(tmp_path) -> None:
    import pybullet as pb
    from modgait.sim.problem import parse_problem

    out = tmp_path / "snake.urdf"
    res = CliRunner().invoke(robots, ["export", "snake", "--segments", "3", "--joint", "vertebra", "--urdf", str(out)])
    assert res.exit_code == 0, res.output
    layout = parse_problem(
        {"kind": "locomotion", "robot": {"preset": "snake", "segments": 3, "joint": "vertebra"},
         "controller": {"type": "cpg"}}
    ).layout
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(out), physicsClientId=cid)
        joints = [pb.getJointInfo(body, j, physicsClientId=cid)[2] for j in range(pb.getNumJoints(body, physicsClientId=cid))]
    finally:
        pb.disconnect(cid)
    assert joints.count(pb.JOINT_REVOLUTE) == layout.n_dofs == 6  # 3 vertebrae x 2 axes
    assert f"{layout.n_dofs} revolute joints" in res.stderr


def test_robots_export_refuses_an_unknown_body(tmp_path) -> None:
    res = CliRunner().invoke(robots, ["export", "octopus", "--urdf", str(tmp_path / "x.urdf")])
    assert res.exit_code == 2 and "unknown preset" in res.output
    assert not (tmp_path / "x.urdf").exists()
    res = CliRunner().invoke(robots, ["export", "quadruped", "--urdf", "-"])
    assert res.exit_code == 0 and res.stdout.startswith("<?xml")


# -- a stored trial simulated again (--run) ------------------------------------------------

SHORT_WALK = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
              "sim": {"duration_s": 1.0}}


@pytest.fixture(scope="module")
def stored_run(tmp_path_factory):
    """A live server whose run has two evaluations of three trials and a third pruned after
    its first trial, simulated by a worker (the real ``Worker`` loop, in a thread): (url, run id)."""
    import threading

    from modgait.protocol.client import ApiClient
    from modgait.server.embedded import live_server
    from modgait.taskmanager import run_spec
    from modgait.worker import Worker, WorkerConfig

    db = tmp_path_factory.mktemp("stored") / "modgait.db"
    with live_server(f"sqlite:///{db}") as url, ApiClient(url) as client:
        run = client.create_run(run_spec(SHORT_WALK, algorithm="random", max_evaluations=2, trials=3, seed=11))
        ids = client.post_evaluations(run["id"], 0, "g0", [[0.3] * 12, [-0.2, 0.5] * 6])
        ids += client.post_evaluations(run["id"], 1, "g1", [[0.1] * 12], prune_below=1e6)  # below it at once
        worker = Worker(lambda: ApiClient(url), "test-sim-0", WorkerConfig(wait_s=0.5, batch=2, final_flush_s=2.0))
        thread = threading.Thread(target=worker.work, daemon=True)
        thread.start()
        try:
            pending = ids
            while pending:
                pending = client.wait_evaluations(pending, 20.0, fields="summary")["pending"]
        finally:
            worker.shutdown.request("test over")
            thread.join(timeout=10)
        yield url, run["id"]


def test_a_stored_trial_is_simulated_again_bit_for_bit(stored_run) -> None:
    from modgait.protocol.client import ApiClient

    url, run_id = stored_run
    with ApiClient(url) as client:
        ev = next(e for e in client.iter_evaluations(run_id) if e["index"] == 1)
    res = CliRunner().invoke(simulate, ["--server", url, "--run", run_id, "--evaluation", "1", "--trial", "2"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    (trial,) = out["trials"]
    stored = next(t for t in ev["trials"] if t["trial"] == 2)
    assert trial["seed"] == stored["seed"] and trial["fitness"] == stored["fitness"] and out["same"] is True
    assert out["params"] == ev["params"] and out["problem"]["sim"]["duration_s"] == 1.0
    whole = json.loads(CliRunner().invoke(simulate, ["--server", url, "--run", run_id, "--evaluation", "1"]).stdout)
    assert [t["fitness"] for t in whole["trials"]] == [t["fitness"] for t in ev["trials"]]
    assert whole["fitness"] == ev["fitness"] and whole["same"] is True  # the run's aggregate, as the server


def test_a_pruned_evaluation_is_simulated_whole_and_its_trials_that_ran_compared(stored_run) -> None:
    url, run_id = stored_run
    res = CliRunner().invoke(simulate, ["--server", url, "--run", run_id, "--evaluation", "2"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    stored = out["stored"]
    assert stored["status"] == "pruned" and stored["fitness"] is None
    assert [t["status"] for t in stored["trials"]] == ["done", "cancelled", "cancelled"]
    assert out["trials"][0]["fitness"] == stored["trials"][0]["fitness"] == stored["upper_bound"]
    assert out["fitness"] == min(t["fitness"] for t in out["trials"]) <= stored["upper_bound"]  # the full score
    assert out["same"] is True


def test_the_stored_trial_options_are_checked(stored_run) -> None:
    url, run_id = stored_run
    alone = CliRunner().invoke(simulate, ["--evaluation", "1"])
    assert alone.exit_code == 2 and "need --run" in alone.output
    clash = CliRunner().invoke(simulate, ["--server", url, "--run", run_id, "--evaluation", "0", "--robot", "snake"])
    assert clash.exit_code == 2 and "--robot" in clash.output
    missing = CliRunner().invoke(simulate, ["--server", url, "--run", run_id, "--evaluation", "7"])
    assert missing.exit_code == 2 and "no evaluation 7" in missing.output
    trial = CliRunner().invoke(simulate, ["--server", url, "--run", run_id, "--evaluation", "0", "--trial", "3"])
    assert trial.exit_code == 2 and "3 trials per evaluation" in trial.output
    unknown = CliRunner().invoke(simulate, ["--server", url, "--run", "nope", "--evaluation", "0"])
    assert unknown.exit_code == 1 and "Traceback" not in unknown.output


def test_a_trial_that_does_not_repeat_fails_the_command(stored_run, monkeypatch) -> None:
    from modgait import offline

    url, run_id = stored_run
    monkeypatch.setattr(offline, "derive_seed", lambda s, i, t: s + i + t)  # not the workers' seeds
    res = CliRunner().invoke(simulate, ["--server", url, "--run", run_id, "--evaluation", "0", "--trial", "1"])
    assert res.exit_code == 1 and json.loads(res.stdout)["same"] is False and "differs" in res.stderr


SHORT_TWO = {**SHORT_WALK, "objectives": [{"name": "distance"}, {"name": "energy"}]}


@pytest.fixture(scope="module")
def stored_multi(tmp_path_factory):
    """A live server whose run of two objectives has one evaluation of two trials,
    simulated by a worker (the real ``Worker`` loop, in a thread): (url, run id)."""
    import threading

    from modgait.protocol.client import ApiClient
    from modgait.server.embedded import live_server
    from modgait.taskmanager import run_spec
    from modgait.worker import Worker, WorkerConfig

    db = tmp_path_factory.mktemp("multi") / "modgait.db"
    with live_server(f"sqlite:///{db}") as url, ApiClient(url) as client:
        run = client.create_run(run_spec(SHORT_TWO, algorithm="optuna-nsga2", max_evaluations=1, trials=2, seed=5))
        pending = client.post_evaluations(run["id"], 0, "g0", [[0.3] * 12])
        worker = Worker(lambda: ApiClient(url), "test-multi-0", WorkerConfig(wait_s=0.5, batch=2, final_flush_s=2.0))
        thread = threading.Thread(target=worker.work, daemon=True)
        thread.start()
        try:
            while pending:
                pending = client.wait_evaluations(pending, 20.0, fields="summary")["pending"]
        finally:
            worker.shutdown.request("test over")
            thread.join(timeout=10)
        yield url, run["id"]


def test_a_multi_objective_trial_is_compared_on_every_objective(stored_multi, monkeypatch) -> None:
    import dataclasses

    from modgait import sim

    url, run_id = stored_multi
    res = CliRunner().invoke(simulate, ["--server", url, "--run", run_id, "--evaluation", "0"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["stored"]["objectives"] == ["distance", "energy"]
    assert [t["fitnesses"] for t in out["trials"]] == [t["fitnesses"] for t in out["stored"]["trials"]]
    assert out["same"] is True and out["differs"] == []
    # energy alone no longer repeats (another physics, say): the first objective still does
    evaluate = sim.evaluate

    def other_energy(problem, params, seed):
        got = evaluate(problem, params, seed)
        return dataclasses.replace(got, fitnesses=(got.fitnesses[0], got.fitnesses[1] - 1.0))

    monkeypatch.setattr(sim, "evaluate", other_energy)
    res = CliRunner().invoke(simulate, ["--server", url, "--run", run_id, "--evaluation", "0", "--trial", "1"])
    assert res.exit_code == 1
    out = json.loads(res.stdout)
    (differs,) = out["differs"]
    assert out["same"] is False and out["trials"][0]["fitness"] == out["stored"]["trials"][0]["fitness"]
    assert (differs["trial"], differs["objective"]) == (1, "energy")
    assert differs["simulated"] == differs["stored"] - 1.0
    assert "trial 1 energy: stored " in res.stderr


def test_differences_name_the_trial_and_objective_that_do_not_repeat() -> None:
    from modgait.cli.sim_cmd import differences

    stored = {"status": "done", "objectives": ["distance", "energy"], "trials": [
        {"trial": 0, "seed": 3, "fitness": 1.0, "fitnesses": [1.0, -2.0], "status": "done"},
        {"trial": 1, "seed": 4, "fitness": 1.5, "fitnesses": [1.5, -3.0], "status": "done"}]}
    here = [{"trial": 0, "seed": 3, "fitness": 1.0, "fitnesses": [1.0, -2.0]},
            {"trial": 1, "seed": 4, "fitness": 1.5, "fitnesses": [1.5, -3.5]}]
    assert differences(stored, here) == [{"trial": 1, "seed": 4, "objective": "energy", "stored": -3.0, "simulated": -3.5}]
    assert differences(stored, here[:1])[0] == {"trial": 1, "seed": 4, "objective": "distance", "stored": 1.5, "simulated": None}
    single = {"status": "done", "trials": [{"trial": 0, "seed": 3, "fitness": 1.0, "status": "done"}]}
    assert differences(single, [{"trial": 0, "seed": 3, "fitness": 1.0}]) == []
    assert differences(single, [{"trial": 0, "seed": 3, "fitness": 0.5}])[0]["objective"] == "fitness"
