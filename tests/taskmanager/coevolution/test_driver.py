"""Co-evolution on the service: body runs through a live server and real workers, the
umbrella's document, resume to the identical archive, cancel, and refused configurations."""

from __future__ import annotations

import re
import threading
import time
from typing import Any

import pytest
from modgait.protocol.client import ApiClient
from modgait.taskmanager.coevolution import restore
from modgait.taskmanager.coevolution.config import CoevolutionConfig, CoevolutionConfigError
from modgait.taskmanager.coevolution.driver import (
    CoevolutionDriver,
    OuterReport,
    create_coevolution,
    read_document,
)
from modgait.taskmanager.driver import RunStopped

from ..conftest import FAST_RETRY

# 0.3 s trials without a settle phase: each trial is a fraction of a second of pybullet
PROBLEM: dict[str, Any] = {
    "kind": "locomotion",
    "robot": {"preset": "quadruped"},
    "controller": {"type": "cpg"},
    "sim": {"duration_s": 0.3, "settle_max_s": 0.0},
}
# 3 random bodies, then 2 children per generation; small bodies; one CMA-ES generation of 4
CONFIG = CoevolutionConfig(
    loop="map-elites",
    loop_options={
        "initial_size": 3,
        "batch_size": 2,
        "bins": [4, 4],
        "max_modules": 6,
        "max_dofs": 3,
    },
    budget=20,
    inner_budget=4,
    inner_options={"popsize": 4},
    lamarckian=True,
)


class Crash(RuntimeError):
    pass


def _coevolve(client: ApiClient, **kw: Any) -> str:
    return create_coevolution(client, PROBLEM, CONFIG, seed=11, trials=1, **kw)["id"]


def _driver(client: ApiClient, run_id: str, **kw: Any) -> CoevolutionDriver:
    return CoevolutionDriver(
        client,
        run_id,
        client_factory=lambda: ApiClient(client.server, retry=FAST_RETRY),
        wait_s=0.5,
        **kw,
    )


# on SQLite only, to keep the suite short; the cancel test below drives the umbrella, its
# document and its body runs through the MongoDB store as well
@pytest.mark.parametrize("server", ["sqlite"], indirect=True)
def test_coevolution_runs_every_body_as_a_run_and_resumes_to_the_identical_archive(
    client, worker_processes
) -> None:
    with worker_processes(n=2):
        whole = _coevolve(client, name="whole")
        body_reports: list[Any] = []  # the bodies' own generations, as they are told (progress)
        result = _driver(client, whole, on_body_generation=body_reports.append).drive()

        crashed = _coevolve(client, name="crashed")

        def crash_after_first(report: OuterReport) -> None:
            raise Crash(f"task manager dies after generation {report.generation}")

        with pytest.raises(Crash):
            _driver(client, crashed, on_generation=crash_after_first).drive()
        assert read_document(client, crashed)["loop"]["generation"] == 1
        resumed = _driver(client, crashed).drive()

    # 3 + 2 bodies of 4 evaluations: the budget of 20, then no generation fits
    assert (result.status, result.generations, result.evaluations) == ("finished", 2, 20)
    assert sum(r.size for r in body_reports) == 20 and len({r.run_id for r in body_reports}) == 5
    assert result.stop == "budget"
    document = read_document(client, whole)
    told = [(t["generation"], t["index"]) for t in document["told"]]
    assert told == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1)]
    for told in document["told"]:
        body_run = client.get_run(told["run_id"])
        assert body_run["name"] == f"{whole}/g{told['generation']}/b{told['index']}"
        assert body_run["status"] == "finished" and body_run["counts"]["done"] == 4
        evaluations = list(client.iter_evaluations(told["run_id"]))
        assert len(evaluations) == 4 and all(len(e["trials"]) == 1 for e in evaluations)
        assert told["fitness"] == max(e["fitness"] for e in evaluations)
    assert (
        client.get_run(whole)["status"] == "finished" and client.get_run(whole)["generation"] == 2
    )
    loop = restore(document["loop"])
    assert loop.best is not None and loop.best.fitness == result.best_fitness
    # Lamarckian children start from their parent's brain: the x0 is stored with the run
    child = client.get_run(document["told"][3]["run_id"])
    assert len(child["algorithm"]["options"]["x0"]) == child["dimension"]

    assert resumed.status == "finished" and resumed.evaluations == 20
    assert read_document(client, crashed)["loop"] == document["loop"]  # the identical archive
    assert [t["fitness"] for t in read_document(client, crashed)["told"]] == [
        t["fitness"] for t in document["told"]
    ]


def test_a_cancelled_coevolution_cancels_its_open_body_runs_and_starts_no_more(client) -> None:
    run_id = _coevolve(client)
    failure: list[BaseException] = []

    def drive() -> None:
        try:
            _driver(client, run_id).drive()
        except BaseException as exc:  # noqa: BLE001 - checked below
            failure.append(exc)

    thread = threading.Thread(target=drive)
    thread.start()  # no workers: generation 0's body runs stay open
    pending = _wait_for(lambda: read_document(client, run_id)["pending"])
    client.patch_run(run_id, status="cancelled")
    thread.join(timeout=30)
    assert not thread.is_alive()
    assert len(failure) == 1 and isinstance(failure[0], RunStopped)
    assert "cancelled by someone else" in str(failure[0])
    assert {client.get_run(r)["status"] for r in pending["runs"]} == {"cancelled"}
    assert len(client.list_runs()["runs"]) == 1 + 3  # the umbrella and generation 0's bodies


def test_body_runs_created_before_a_crash_are_found_by_name_not_created_again(
    client, monkeypatch
) -> None:
    from modgait.taskmanager.coevolution import driver as driver_module

    run_id = _coevolve(client)
    store = driver_module._put_document

    def crash_before_storing_pending(client_: Any, rid: str, document: dict[str, Any]) -> None:
        if document["pending"] is not None:
            raise Crash("task manager dies after creating the body runs")
        store(client_, rid, document)

    monkeypatch.setattr(driver_module, "_put_document", crash_before_storing_pending)
    with pytest.raises(Crash):
        _driver(client, run_id).drive()
    monkeypatch.setattr(driver_module, "_put_document", store)
    created = {r["id"] for r in client.list_runs()["runs"] if r["id"] != run_id}
    assert len(created) == 3 and read_document(client, run_id)["pending"] is None

    thread = threading.Thread(target=_stopped_drive(client, run_id))
    thread.start()  # no workers: the resumed generation's runs stay open until cancelled
    pending = _wait_for(lambda: read_document(client, run_id)["pending"])
    client.patch_run(run_id, status="cancelled")
    thread.join(timeout=30)
    assert set(pending["runs"]) == created
    assert len(client.list_runs()["runs"]) == 1 + 3


def _stopped_drive(client: ApiClient, run_id: str) -> Any:
    def drive() -> None:
        with pytest.raises(RunStopped):
            _driver(client, run_id).drive()

    return drive


def _wait_for(predicate: Any, timeout_s: float = 20.0) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if value := predicate():
            return value
        time.sleep(0.05)
    raise AssertionError("timed out")


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (
            {"inner_budget": 3},
            "inner_budget: 3 is smaller than one CMA-ES generation (4 evaluations",
        ),
        (
            {"inner_options": {}, "inner_budget": 8},
            "inner_budget: 8 is smaller than one CMA-ES generation (10 evaluations, pycma's default for the largest body's 9",
        ),
        ({"loop_options": {"ranges": [[0.5, 0.5], [0, 1]]}}, "ranges[0]: [0.5, 0.5] is empty"),
        ({"budget": 11}, "budget: 11 evaluations do not cover the first generation"),
        ({"inner_options": {"popsize": 4, "x0": [0.0]}}, "inner_options.x0: set by the driver"),
    ],
)
def test_bad_configurations_are_refused_before_anything_is_stored(client, change, field) -> None:
    config = CONFIG.model_copy(update=change)
    with pytest.raises(CoevolutionConfigError, match=re.escape(field)):
        create_coevolution(client, PROBLEM, config, seed=1)
    assert client.list_runs()["runs"] == []


def test_a_robot_that_cannot_be_built_is_refused_naming_the_robot(client) -> None:
    problem = {**PROBLEM, "robot": {"body": {"type": "block"}}}
    with pytest.raises(CoevolutionConfigError, match="problem: invalid problem: robot"):
        create_coevolution(client, problem, CONFIG, seed=1)
    assert client.list_runs()["runs"] == []
