"""Held-out scores of a co-evolution's elites: validated through the workers, stored in the
document and the dashboard's view, and resumed after a crash without validating again."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from click.testing import CliRunner
from modgait.protocol.client import ApiClient
from modgait.sim.robot.spec import ModuleSpec
from modgait.taskmanager.coevolution import held_out as held_out_module
from modgait.taskmanager.coevolution import restore
from modgait.taskmanager.coevolution.config import CoevolutionConfigError
from modgait.taskmanager.coevolution.driver import create_coevolution, read_document
from modgait.taskmanager.coevolution.elites import VIEW_ARTIFACT, archive_stats, body_key, elites

from modgait.cli import main

from .test_driver import CONFIG, PROBLEM, Crash, _driver

# one outer generation (3 bodies of 4 evaluations), then its best 2 elites validated
# (on a 10 x 10 grid, where the three bodies of seed 11 fall in three cells)
VALIDATED = CONFIG.model_copy(
    update={"budget": 12, "validate_top": 2, "loop_options": {**CONFIG.loop_options, "bins": [10, 10]}}
)


@pytest.mark.parametrize("server", ["sqlite"], indirect=True)
def test_the_best_elites_get_held_out_scores_and_a_crash_mid_validation_resumes(
    client, worker_processes, monkeypatch
) -> None:
    run_id = create_coevolution(client, PROBLEM, VALIDATED, seed=11, trials=1)["id"]
    validate_run = held_out_module.validate_run
    calls: list[str] = []

    def crash_on_the_second(client_: ApiClient, rid: str, **kw: Any) -> dict[str, Any]:
        calls.append(rid)
        if len(calls) == 2:
            raise Crash("task manager dies while validating the second elite")
        return validate_run(client_, rid, **kw)

    with worker_processes(n=2):
        monkeypatch.setattr(held_out_module, "validate_run", crash_on_the_second)
        with pytest.raises(Crash):
            _driver(client, run_id).drive()
        first = read_document(client, run_id)["held_out"]
        assert list(first) == [calls[0]] and client.get_run(run_id)["status"] == "running"
        monkeypatch.setattr(held_out_module, "validate_run", validate_run)
        result = _driver(client, run_id).drive()
        stored = read_document(client, run_id)["held_out"]
        # later, `modgait validate UMBRELLA --top 3` adds the third elite and keeps the first two
        more = CliRunner().invoke(main, ["validate", run_id, "--server", client.server, "--top", "3"])
        assert more.exit_code == 0, more.output

    assert result.status == "finished" and result.evaluations == 12  # no generation more
    document = read_document(client, run_id)
    assert len(elites(document)) == 3  # three bodies, three cells
    bodies = {e["run_id"]: e["body"] for e in elites(document)}
    for t in document["told"]:  # each told entry names its body: the elite it is
        assert t["body_key"] == body_key(ModuleSpec.model_validate(client.get_run(t["run_id"])["problem"]["robot"]["body"]))
        assert ModuleSpec.model_validate(bodies[t["run_id"]]) == ModuleSpec.model_validate(client.get_run(t["run_id"])["problem"]["robot"]["body"])
    top = elites(document)
    assert list(document["held_out"]) == [e["run_id"] for e in top]
    assert document["held_out"][calls[0]] == first[calls[0]]  # kept, not validated again
    assert {k: document["held_out"][k] for k in stored} == stored
    assert [line.split(":")[0] for line in more.output.splitlines() if line.startswith("elite")] == [
        f"elite {e['rank']} cell {tuple(e['cell'])}" for e in top
    ]
    for elite in top:
        held = elite["held_out"]
        assert held["status"] == "done" and held["trials"] == 3 and len(held["scores"]) == 3
        assert math.isfinite(held["score"]) and held["score"] == pytest.approx(sum(held["scores"]) / 3)
        (validation,) = client.validations(elite["run_id"])  # one validation, asked twice at most
        assert validation["id"] == held["validation_id"] and validation["vectors"][0]["score"] == held["score"]
    # the curve: one point per outer generation; its last is the final archive's
    loop = restore(document["loop"])
    assert [c["generation"] for c in document["curve"]] == [0]
    assert {k: document["curve"][-1][k] for k in archive_stats(loop)} == archive_stats(loop)

    # the dashboard's data for the archive grid: an artifact of the umbrella, read by the page
    data, content_type = client.get_artifact(run_id, VIEW_ARTIFACT)
    view = json.loads(data)
    assert content_type.startswith("application/json")
    assert view["grid"] == {"descriptors": ["limbs", "length_of_limbs"], "bins": [10, 10],
                            "ranges": [[0.0, 1.0], [0.0, 1.0]], "own": True}
    assert [(e["cell"], e["run_id"]) for e in view["elites"]] == [(e["cell"], e["run_id"]) for e in elites(document)]
    assert sorted(tuple(e["cell"]) for e in view["elites"]) == sorted(loop.elites)
    assert all(e["held_out"] is not None for e in view["elites"])
    assert all(e["modules"][0][3] == "core" for e in view["elites"])
    assert view["curve"] == document["curve"]


def test_held_out_trials_that_are_not_whole_evaluations_are_refused_before_anything_is_stored(
    client,
) -> None:
    config = CONFIG.model_copy(update={"validate_top": 1, "validate_trials": 4})
    with pytest.raises(CoevolutionConfigError, match=r"validate_trials: 4 held-out trials are not whole evaluations of 3"):
        create_coevolution(client, PROBLEM, config, seed=1, trials=3)
    assert client.list_runs()["runs"] == []


def test_validate_refuses_a_coevolution_that_has_not_ended(client) -> None:
    run_id = create_coevolution(client, PROBLEM, CONFIG, seed=1, trials=1)["id"]
    said = CliRunner().invoke(main, ["validate", run_id, "--server", client.server])
    assert said.exit_code == 1
    assert "is a co-evolution that is created: it validates its best elites itself when it ends" in said.output
    assert client.validations(run_id) == [] and len(client.list_runs()["runs"]) == 1
