"""GET /runs/{id}/failures: a run's failed trials' errors counted by their first line."""

from __future__ import annotations

import pytest
from modgait.protocol.wire import Failures


@pytest.fixture
def app_config(tmp_path):
    # one attempt per trial: an error fails the trial (and so its evaluation) at once
    return {"STORE_URL": f"sqlite:///{tmp_path}/modgait.db", "TESTING": True, "MAX_ATTEMPTS": 1}


def _fail_all(client, errors_of_trial) -> None:
    jobs = client.post("/api/v1/jobs/claim", json={"worker_id": "w-1-0", "max_jobs": 100}).json["jobs"]
    for job in jobs:
        ev = client.get(f"/api/v1/evaluations/{job['evaluation_id']}").json
        error = errors_of_trial(ev["index"], job["trial"])
        body = {"worker_id": "w-1-0", **({"error": error} if error else {"fitness": 1.0})}
        assert client.post(f"/api/v1/jobs/{job['job_id']}/result", json=body).json == {"accepted": True}


def test_errors_are_counted_by_their_first_line(client, make_run, post_evals):
    run = make_run(trials=2)
    ids = post_evals(run["id"], [[0.1, 0.0, 0.0]] * 4)
    zero = "ZeroDivisionError: division by zero\nsecond line differs {}"

    def error(index: int, trial: int) -> str | None:
        if index == 3:
            return "RuntimeError: boom" if trial == 0 else None
        return zero.format(trial)  # same first line, different rest: one message

    _fail_all(client, error)
    got = Failures.model_validate(client.get(f"/api/v1/runs/{run['id']}/failures").json).model_dump()
    assert got["failed"] == 4 and got["examined"] == 4
    assert got["errors"] == [
        {"message": "ZeroDivisionError: division by zero", "trials": 6, "evaluations": 3, "example_evaluation_id": ids[0]},
        {"message": "RuntimeError: boom", "trials": 1, "evaluations": 1, "example_evaluation_id": ids[3]},
    ]


def test_a_run_without_failures_and_an_unknown_run(client, make_run, error_of):
    run = make_run()
    assert client.get(f"/api/v1/runs/{run['id']}/failures").json == {"failed": 0, "examined": 0, "errors": []}
    error_of(client.get("/api/v1/runs/" + "0" * 32 + "/failures"), 404, "not_found")
