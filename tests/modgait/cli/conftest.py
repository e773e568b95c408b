"""Shared by the CLI tests: Ctrl-C helpers, a server with a run whose every evaluation failed."""

from __future__ import annotations

from collections.abc import Callable

import pytest


class _Drops:
    """Raises in its finaliser, as a Ctrl-C handler does when the signal lands in one
    (importlib's module-lock callback, for one): Python drops the exception."""

    def __init__(self, exc: BaseException) -> None:
        self.exc = exc

    def __del__(self) -> None:
        raise self.exc


@pytest.fixture
def drop_in_finaliser() -> Callable[[BaseException], None]:
    """Raise `exc` where Python drops it: inside a finaliser, run at once."""

    def drop(exc: BaseException) -> None:
        _Drops(exc)  # collected at once

    return drop


@pytest.fixture(scope="module")
def failed_run(tmp_path_factory: pytest.TempPathFactory):
    """A live server with a finished CPG run of 3 evaluations x 2 trials whose every trial
    failed (an objective raising ZeroDivisionError; one a RuntimeError), posted by hand:
    no simulation. Yields (server URL, run id)."""
    from modgait.protocol.client import ApiClient
    from modgait.server.embedded import live_server

    tmp = tmp_path_factory.mktemp("failed")
    with live_server(f"sqlite:///{tmp}/modgait.db", config={"MAX_ATTEMPTS": 1}) as url:
        client = ApiClient(url)
        run = client.create_run({
            "problem": {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}},
            "algorithm": {"name": "random", "options": {}}, "trials": 2, "seed": 1,
        })  # fmt: skip
        client.post_evaluations(run["id"], 0, "g0", [[0.5] * run["dimension"]] * 3)
        for job in client.claim_jobs("cli-host-1-0", 10, wait_s=0, run_id=run["id"])["jobs"]:
            ev = client.get_evaluation(job["evaluation_id"])
            error = "RuntimeError: boom" if (ev["index"], job["trial"]) == (2, 1) else "ZeroDivisionError: division by zero"
            client.post_result(job["job_id"], {"worker_id": "cli-host-1-0", "error": error})
        client.patch_run(run["id"], status="finished")
        yield url, run["id"]
        client.close()
