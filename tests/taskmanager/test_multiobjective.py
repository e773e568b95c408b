"""A tiny NSGA-II run end to end: an embedded server, a local worker process simulating
1 s quadruped trials of two objectives (distance, energy), the task manager's driver.
Its front is non-dominated, and a run interrupted after its second generation resumes to
exactly the uninterrupted run's history."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from modgait.protocol.client import ApiClient
from modgait.protocol.pareto import dominates
from modgait.server.embedded import live_server
from modgait.taskmanager import RunDriver, run_spec

from modgait import local_workers

pytest.importorskip("optuna")

PROBLEM = {
    "kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
    "sim": {"duration_s": 1.0}, "objectives": [{"name": "distance"}, {"name": "energy"}],
}  # fmt: skip
SPEC = run_spec(PROBLEM, algorithm="optuna-nsga2", options={"population_size": 4}, max_evaluations=12, trials=1,
                seed=21)


class Killed(Exception):
    """Stands in for the task manager dying."""


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ApiClient]:
    folder: Path = tmp_path_factory.mktemp("multiobjective")
    with live_server(f"sqlite:///{folder}/modgait.db") as url:
        workers = local_workers.start_workers(url, 1, folder / "workers.log", idle_exit_s=60)
        try:
            with ApiClient(url) as api:
                yield api
        finally:
            local_workers.stop_workers(workers)


def _history(client: ApiClient, run_id: str) -> list[tuple[int, list[float], list[float]]]:
    return [(ev["generation"], ev["params"], ev["fitnesses"])
            for ev in client.iter_evaluations(run_id, sort="index", fields="summary")]


@pytest.fixture(scope="module")
def reference(client: ApiClient) -> dict:
    run = client.create_run(SPEC)
    result = RunDriver(client, run["id"], wait_s=5).drive()
    assert result.status == "finished" and result.evaluations == 12
    return client.get_run(run["id"])


def test_every_evaluation_has_both_objectives_and_the_front_is_non_dominated(client: ApiClient, reference: dict) -> None:
    history = _history(client, reference["id"])
    assert [g for g, _, _ in history] == [0] * 4 + [1] * 4 + [2] * 4
    assert all(len(values) == 2 and values[1] < 0 for _, _, values in history)  # energy is -J
    front = client.front(reference["id"])
    on, off = ([p["fitnesses"] for p in front["points"] if p["front"] is flag] for flag in (True, False))
    assert front["front_size"] == len(on) >= 1 and len(on) + len(off) == 12
    assert not any(dominates(a, b) for a in on + off for b in on)  # nothing dominates a front member
    assert all(any(dominates(a, b) for a in on) for b in off)  # and every other point is dominated
    # the run's best follows the first objective
    assert reference["best"]["fitness"] == max(values[0] for _, _, values in history)


def test_an_interrupted_run_resumes_to_the_same_history(client: ApiClient, reference: dict) -> None:
    run = client.create_run(SPEC)
    told = {"generations": 0}

    def die_after_two(report: object) -> None:
        told["generations"] += 1
        if told["generations"] == 2:
            raise Killed

    with pytest.raises(Killed):
        RunDriver(client, run["id"], wait_s=5, on_generation=die_after_two).drive()
    assert len(_history(client, run["id"])) == 8
    resumed = RunDriver(client, run["id"], wait_s=5).drive()
    assert resumed.status == "finished" and resumed.reused_evaluations == 8 and resumed.posted_evaluations == 4
    assert _history(client, run["id"]) == _history(client, reference["id"])


def test_held_out_validation_scores_each_objective(client: ApiClient, reference: dict) -> None:
    from modgait.taskmanager.validation import validate_run

    from modgait.cli.validate_cmd import validation_lines

    done = validate_run(client, reference["id"], top=1, trials=2, wait_s=5)
    (vector,) = done["vectors"]
    assert done["status"] == "done" and vector["evaluation_id"] == reference["best"]["evaluation_id"]
    assert len(vector["fitnesses"]) == len(vector["objective_scores"]) == 2
    assert vector["objective_scores"][0] == vector["score"] and vector["objective_scores"][1] < 0  # -J
    assert "objective 1 (training -> held-out)" in "\n".join(validation_lines(done))
    assert "energy (training -> held-out)" in "\n".join(validation_lines(done, ["distance", "energy"]))


def test_runs_export_has_each_objectives_columns(client: ApiClient, reference: dict) -> None:
    import csv
    import io

    from click.testing import CliRunner

    from modgait.cli import main

    def export(per: str) -> list[dict[str, str]]:
        out = CliRunner().invoke(main, ["runs", "export", reference["id"], "--server", client.server, "--per", per,
                                        "--format", "csv", "--out", "-"])
        assert out.exit_code == 0, out.output
        return list(csv.DictReader(io.StringIO(out.output)))

    evaluations = export("evaluation")
    assert len(evaluations) == 12 and all(r["fitness"] == r["fitness.distance"] for r in evaluations)
    assert all(float(r["fitness.energy"]) < 0 for r in evaluations)
    trials = export("trial")
    assert all(float(r["fitness.energy"]) == float(r["evaluation_fitness.energy"]) for r in trials)  # one trial each
    validate = CliRunner().invoke(main, ["validate", reference["id"], "--server", client.server, "--trials", "2"])
    assert validate.exit_code == 0 and "energy (training -> held-out)" in validate.output, validate.output
    held_out = export("held-out")
    assert held_out and all(r["held_out_score.distance"] == r["held_out_score"] for r in held_out)
    assert all(float(r["training_fitness.energy"]) < 0 and float(r["held_out_score.energy"]) < 0 for r in held_out)


def test_optimise_says_how_large_the_front_is(client: ApiClient) -> None:
    from click.testing import CliRunner

    from modgait.cli import main

    out = CliRunner().invoke(main, ["optimise", "--server", client.server, "--objectives", "distance,energy",
                                    "--algorithm", "optuna-nsga2", "--option", "population_size=2", "--budget", "2",
                                    "--trials", "1", "--duration", "1", "--seed", "3", "--quiet"])
    assert out.exit_code == 0, out.output
    (line,) = [x for x in out.output.splitlines() if x.startswith("  front: ")]
    assert line.endswith("of 2 evaluations non-dominated (distance, energy; best above: distance)")
