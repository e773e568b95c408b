"""The task-manager side commands through click against a live server: optimise, resume,
runs, runs show, runs cancel, render (server and local forms)."""

from __future__ import annotations

import json
import re

import pytest
from click.testing import CliRunner
from modgait.protocol.client import Retry
from modgait.taskmanager import RunDriver, run_spec, run_to_end

from modgait.cli import main
from modgait.cli.optimise_cmd import parse_key_values

SPHERE = ["--function", "sphere", "--dimension", "3", "--trials", "1"]


def invoke(*args: str):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_parse_key_values():
    assert parse_key_values(("popsize=8", "start=random", "sigma0=0.3", "x=[1, 2]")) == {
        "popsize": 8,
        "start": "random",
        "sigma0": 0.3,
        "x": [1, 2],
    }
    with pytest.raises(Exception, match="key=value"):
        parse_key_values(("novalue",))


def test_optimise_then_runs_and_show(workers, server, client):
    with workers():
        out = invoke(
            "optimise",
            "--server",
            server,
            *SPHERE,
            "-a",
            "cma-es",
            "--budget",
            "21",
            "--seed",
            "4",
            "--name",
            "cli-test",
        )
    assert out.exit_code == 0, out.output
    run_id = re.search(r"created run (\w+)", out.output).group(1)
    assert f"run {run_id} finished: 3 generations, 21 evaluations" in out.output
    assert client.get_run(run_id)["status"] == "finished"

    listing = invoke("runs", "--server", server)
    assert listing.exit_code == 0
    (row,) = [line for line in listing.output.splitlines() if line.startswith(run_id)]
    assert "cli-test" in row and "finished" in row and "sphere-3" in row and "21/21" in row

    show = invoke("runs", "show", run_id, "--server", server)
    assert show.exit_code == 0, show.output
    best = client.best(run_id)
    assert f"best        {best['fitness']:.4g}" in show.output
    history_rows = [line for line in show.output.splitlines() if re.match(r"\s*\d+\s+7\s", line)]
    assert len(history_rows) == 3  # one line per generation, 7 evaluations each

    as_json = json.loads(invoke("runs", "show", run_id, "--server", server, "--json").output)
    assert as_json["run"]["id"] == run_id and len(as_json["history"]) == 3

    assert run_id not in invoke("runs", "--server", server, "--status", "running").output


def test_bad_algorithm_option_refused_before_a_run_exists(server, client):
    out = CliRunner().invoke(main, ["optimise", "--server", server, *SPHERE, "-o", "bogus=1"])
    assert out.exit_code == 2 and "bogus" in out.output
    assert list(client.iter_runs()) == []


def test_optimise_with_a_recipe_stores_what_it_resolved_to(workers, server, client):
    with workers():
        out = invoke("optimise", "--server", server, *SPHERE, "--recipe", "cma-es-two-descents",
                     "-o", "maxfevals=14", "--budget", "21", "--seed", "4", "--no-render")
    assert out.exit_code == 0, out.output
    run = client.get_run(re.search(r"created run (\w+)", out.output).group(1))
    assert run["name"] == "benchmark-recipe-cma-es-two-descents"  # the recipe, for the record
    options = run["algorithm"]["options"]
    assert run["algorithm"]["name"] == "cma-es"
    assert (options["maxfevals"], options["max_restarts"], options["incpopsize"]) == (14, 1, 1.0)
    assert run["budget"]["max_evaluations"] == 21 and run["status"] == "finished"


def test_recipe_for_another_controller_refused_before_a_run_exists(server, client):
    out = CliRunner().invoke(main, ["optimise", "--server", server, *SPHERE, "--recipe", "fast-gait"])
    assert out.exit_code == 2 and "sets cpg controller options" in out.output
    out = CliRunner().invoke(main, ["optimise", "--server", server, "--controller", "fourier",
                                    "--recipe", "fast-gait"])
    assert out.exit_code == 2 and "fourier controller" in out.output
    assert list(client.iter_runs()) == []


def test_resume_of_finished_run_reuses_everything(workers, server, client):
    run = client.create_run(
        run_spec(
            {"kind": "benchmark", "function": "sphere", "dimension": 2},
            algorithm="random",
            options={"batch_size": 4},
            max_evaluations=8,
            trials=1,
            seed=3,
        )
    )
    with workers():
        RunDriver(client, run["id"], wait_s=2).drive()
    out = invoke("resume", run["id"], "--server", server)
    assert out.exit_code == 0, out.output
    assert f"run {run['id']} was already finished (generation 1, 8 evaluations, best fitness " in out.output
    assert "nothing left to run" in out.output and "0 generations" not in out.output


def test_cancel_and_unknown_run(server, client):
    run = client.create_run(
        run_spec(
            {"kind": "benchmark", "function": "sphere", "dimension": 2},
            algorithm="random",
            max_evaluations=8,
            trials=1,
        )
    )
    out = invoke("runs", "cancel", run["id"], "--server", server)
    assert out.exit_code == 0 and "cancelled" in out.output
    missing = CliRunner().invoke(main, ["runs", "show", "doesnotexist", "--server", server])
    assert (
        missing.exit_code == 1
        and "HTTP 404" in missing.output
        and "Traceback" not in missing.output
    )


def test_unreachable_server_is_a_clear_error(monkeypatch):
    # the client's retries are all made, only without their seconds of backoff
    pauses: list[int] = []
    monkeypatch.setattr(Retry, "delay", lambda self, attempt, rng=None: pauses.append(attempt) or 0.0)
    out = CliRunner().invoke(
        main, ["runs", "--server", "http://127.0.0.1:9"]
    )  # nothing listens on 9
    assert out.exit_code == 1 and "cannot reach http://127.0.0.1:9" in out.output
    assert "Traceback" not in out.output
    assert pauses == list(range(Retry().attempts - 1)), "it gave up only after the retries"


def test_render_run_and_local(workers, server, client, tmp_path):
    problem = {
        "kind": "locomotion",
        "robot": {"preset": "quadruped"},
        "controller": {"type": "cpg"},
        "sim": {"duration_s": 0.5},
    }
    run = client.create_run(
        run_spec(
            problem,
            algorithm="random",
            options={"batch_size": 2},
            max_evaluations=2,
            trials=1,
            seed=9,
        )
    )
    with workers(n=1):  # one simulating thread at a time
        RunDriver(client, run["id"], wait_s=2).drive()
    gif = tmp_path / "run.gif"
    out = invoke(
        "render",
        run["id"],
        "--server",
        server,
        "--out",
        str(gif),
        "--upload",
        "--width",
        "64",
        "--height",
        "48",
    )
    assert out.exit_code == 0, out.output
    assert gif.read_bytes()[:3] == b"GIF"
    data, ctype = client.get_artifact(run["id"], "best.gif")
    assert data == gif.read_bytes() and ctype == "image/gif"

    local = tmp_path / "local.gif"
    out = invoke(
        "render",
        "--robot",
        "quadruped",
        "--duration",
        "0.5",
        "--params",
        "zeros",
        "--out",
        str(local),
        "--width",
        "64",
        "--height",
        "48",
    )
    assert out.exit_code == 0, out.output
    assert local.read_bytes()[:3] == b"GIF"
    assert f"rendering {local}: 0.5 of 0.5 s simulated (100%)" in out.stderr  # progress, on stderr

    bench = CliRunner().invoke(main, ["render", "--function", "sphere", "--params", "zeros"])
    assert bench.exit_code != 0 and "benchmark" in bench.output


def test_optimise_validate_then_validate_and_show_read_the_stored_scores(workers, server, client):
    with workers():
        out = invoke("optimise", "--server", server, *SPHERE, "-a", "random", "--budget", "6", "--seed", "2",
                     "--no-render", "--validate", "3")
    assert out.exit_code == 0, out.output
    run_id = re.search(r"created run (\w+)", out.output).group(1)
    (made,) = client.validations(run_id)
    best = client.best(run_id)
    # a benchmark ignores the trial seed: each held-out trial, and so the score, is the best's fitness
    assert made["status"] == "done" and made["vectors"][0]["score"] == best["fitness"] and made["trials"] == 3
    assert "validating the best vector on 3 held-out trials" in out.output and made["id"] in out.output
    again = invoke("validate", run_id, "--server", server, "--trials", "3", "--json")  # no workers: nothing to do
    assert again.exit_code == 0 and json.loads(again.output) == made
    show = invoke("runs", "show", run_id, "--server", server)
    assert f"held-out    {best['fitness']:.4g} (best vector, 3 trials; validation {made['id']}, done, top 1)" in show.output
    assert json.loads(invoke("runs", "show", run_id, "--server", server, "--json").output)["validations"] == [made]
    linked = invoke("runs", "show", made["id"], "--server", server)
    assert f"validates   run {run_id}" in linked.output
    export = invoke("runs", "export", run_id, "--server", server, "--per", "held-out", "--format", "jsonl", "--out", "-")
    rows = [json.loads(line) for line in export.output.splitlines()]
    vector = made["vectors"][0]
    # one trial per evaluation (--trials 1): three held-out evaluations of trial 0
    assert [(r["trial"], r["seed"], r["fitness"]) for r in rows] == list(zip([0, 0, 0], vector["trial_seeds"], vector["trials"],
                                                                                strict=True))
    assert [r["held_out_evaluation_id"] for r in rows] == vector["evaluations"]
    assert {(r["validation_id"], r["evaluation_id"], r["held_out_score"]) for r in rows} == {
        (made["id"], best["id"], vector["score"])}


def test_validate_refuses_what_cannot_be_validated(server, client):
    run = client.create_run(run_spec({"kind": "benchmark", "function": "sphere", "dimension": 3}, algorithm="random",
                                     max_evaluations=4, trials=2))
    open_run = CliRunner().invoke(main, ["validate", run["id"], "--server", server])
    assert open_run.exit_code == 1 and "validate it once it has ended" in open_run.output
    bad = CliRunner().invoke(main, ["optimise", "--server", server, *SPHERE, "--trials", "2", "--validate", "3"])
    assert bad.exit_code == 2 and "not whole evaluations of 2 trials" in bad.output


def test_validate_on_a_patched_problem(workers, server, client):
    run = client.create_run(run_spec({"kind": "benchmark", "function": "sphere", "dimension": 3}, algorithm="random",
                                     max_evaluations=2, trials=1))
    with workers():
        run_to_end(client, run["id"], render=False)
        out = invoke("validate", run["id"], "--server", server, "--problem-patch", '{"function": "rastrigin"}')
    assert out.exit_code == 0, out.output
    (made,) = client.validations(run["id"])
    assert made["problem_patch"] == {"function": "rastrigin"} and made["status"] == "done"
    assert 'problem patched with {"function": "rastrigin"}' in out.output
    assert client.get_run(made["id"])["problem"]["function"] == "rastrigin"
    bad = CliRunner().invoke(main, ["validate", run["id"], "--server", server, "--problem-patch", "[1]"])
    assert bad.exit_code == 2 and "give a JSON object" in bad.output
    wide = CliRunner().invoke(main, ["validate", run["id"], "--server", server, "--problem-patch", '{"dimension": 4}'])
    assert wide.exit_code == 1 and "dimension from 3 to 4" in wide.output
