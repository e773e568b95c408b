"""`modgait runs show`: a run's parameters under their names, and why its evaluations failed."""

from __future__ import annotations

from typing import Any

from click.testing import CliRunner

from modgait.cli import main


def test_show_says_why_every_evaluation_failed(failed_run) -> None:
    url, run_id = failed_run
    out = CliRunner().invoke(main, ["runs", "show", run_id, "--server", url])
    assert out.exit_code == 0, out.output
    lines = out.output.splitlines()
    (first,) = [line for line in lines if line.startswith("  failures")]
    assert "every evaluation failed (3): ZeroDivisionError: division by zero (5 trials of 3 evaluations" in first
    assert any("also: RuntimeError: boom (1 trials of 1 evaluations" in line for line in lines)
    assert "no evaluation succeeded: see failures" in out.output


def test_show_names_the_best_parameters(failed_run) -> None:
    from modgait.protocol.client import ApiClient

    url, _ = failed_run
    client = ApiClient(url)
    run = client.create_run({"problem": {"kind": "locomotion", "robot": {"preset": "quadruped"},
                                         "controller": {"type": "cpg"}}, "trials": 1})
    client.post_evaluations(run["id"], 0, "g0", [[0.25] * 12])
    (job,) = client.claim_jobs("cli-host-1-0", 10, wait_s=0, run_id=run["id"])["jobs"]
    client.post_result(job["job_id"], {"worker_id": "cli-host-1-0", "lease_token": job["lease_token"], "fitness": 1.5})
    out = CliRunner().invoke(main, ["runs", "show", run["id"], "--server", url])
    assert out.exit_code == 0, out.output
    assert "failures" not in out.output
    rows = [line.split() for line in out.output.splitlines() if line.startswith("    ")]
    assert rows[0] == ["frequency", "+0.2500", "Hz"]
    assert rows[1] == ["amplitude.core/left/right#0", "+0.2500", "rad"]
    assert [r[0] for r in rows] == [p["name"] for p in run["parameters"]]


def test_the_list_marks_a_run_whose_every_evaluation_failed(failed_run) -> None:
    url, run_id = failed_run
    out = CliRunner().invoke(main, ["runs", "--server", url])
    assert out.exit_code == 0, out.output
    (row,) = [line for line in out.output.splitlines() if line.startswith(run_id)]
    assert "- (all failed)" in row


def test_show_lists_a_multi_objective_runs_front(failed_run) -> None:
    import json

    from modgait.protocol.client import ApiClient

    url, _ = failed_run
    client = ApiClient(url)
    problem = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
               "objectives": [{"name": "distance"}, {"name": "energy"}]}
    run = client.create_run({"problem": problem, "trials": 1, "algorithm": {"name": "optuna-nsga2"}})
    values = [[1.0, -2.0], [2.0, -4.0], [0.5, -3.0]]  # the third is dominated by the first
    ids = client.post_evaluations(run["id"], 0, "g0", [[0.1 * k] * 12 for k in range(3)])
    for job in client.claim_jobs("cli-host-1-0", 10, wait_s=0, run_id=run["id"])["jobs"]:
        v = values[ids.index(job["evaluation_id"])]
        client.post_result(job["job_id"], {"worker_id": "cli-host-1-0", "lease_token": job["lease_token"],
                                           "fitness": v[0], "fitnesses": v})
    out = CliRunner().invoke(main, ["runs", "show", run["id"], "--server", url])
    assert out.exit_code == 0, out.output
    assert "  front       2 of 3 done evaluations are non-dominated (distance (m), energy (J); each maximised)" in out.output
    members = [line.split() for line in out.output.splitlines() if line.strip().endswith((ids[0], ids[1], ids[2]))]
    assert [(m[0], m[-1]) for m in members] == [("1", ids[1]), ("0", ids[0])]  # best first objective first
    as_json = json.loads(CliRunner().invoke(main, ["runs", "show", run["id"], "--server", url, "--json"]).output)
    assert as_json["front"]["front_size"] == 2


def _finish(client: Any, run_id: str, fitnesses: list[float]) -> None:
    """Post one evaluation per fitness to `run_id` and their results by hand (no simulation)."""
    client.post_evaluations(run_id, 0, "g0", [[0.1] * 3] * len(fitnesses))
    jobs = client.claim_jobs("cli-host-1-0", 10, wait_s=0, run_id=run_id)["jobs"]
    for job, fitness in zip(jobs, fitnesses, strict=True):
        client.post_result(job["job_id"], {"worker_id": "cli-host-1-0", "lease_token": job["lease_token"], "fitness": fitness})


def test_the_list_shows_an_umbrella_runs_progress_from_its_body_runs(tmp_path) -> None:
    import json

    from modgait.protocol.client import ApiClient
    from modgait.server.embedded import live_server

    sphere = {"kind": "benchmark", "function": "sphere", "dimension": 3}
    with live_server(f"sqlite:///{tmp_path}/modgait.db") as url, ApiClient(url) as client:
        spec = {"problem": sphere, "trials": 1, "budget": {"max_evaluations": 20}}
        umbrella = client.create_run({**spec, "name": "coevolve"})
        plain = client.create_run({**spec, "name": "plain"})  # no evaluations yet either: no umbrella
        told = [client.create_run({**spec, "name": f"{umbrella['id']}/g0/b{k}"}) for k in range(2)]
        driven = client.create_run({**spec, "name": f"{umbrella['id']}/g1/b0"})
        _finish(client, driven["id"], [-0.5, -0.25, -0.75])  # 3 of the generation being driven
        document = {"format": "modgait-coevolution", "version": 1, "config": {"loop": "map-elites"}, "evaluations": 8,
                    "told": [{"generation": 0, "index": k, "run_id": r["id"], "fitness": f, "evaluations": 4}
                             for k, (r, f) in enumerate(zip(told, [-0.4, -0.2], strict=True))],
                    "pending": {"generation": 1, "runs": [driven["id"]]}}
        client.put_artifact(umbrella["id"], "coevolution.json", json.dumps(document).encode(), "application/json")
        out = CliRunner().invoke(main, ["runs", "--server", url])
    assert out.exit_code == 0, out.output
    rows = {line.split()[0]: line.split() for line in out.output.splitlines()[1:]}
    # 8 evaluations of the told body runs and 3 done in the one being driven, of the 20;
    # its best is its best told body's
    assert rows[umbrella["id"]][4:6] == ["co-evolution", "map-elites"]
    assert rows[umbrella["id"]][-4:-1] == ["0", "11/20", "-0.2"]
    assert rows[plain["id"]][4:] == ["cma-es", "0", "0/20", "-", rows[plain["id"]][-1]]
    assert rows[driven["id"]][4:7] == ["cma-es", "0", "3/20"]
