"""modgait.local_workers: the `modgait worker` command line it starts is one the real CLI
parses, with the options its callers ask for (demo and notebook, the co-evolution tests,
bench/coevolve_utilisation.py)."""

from __future__ import annotations

from typing import Any

from modgait.cli.worker_cmd import worker
from modgait.local_workers import MODGAIT, worker_args


def _parsed(args: list[str]) -> dict[str, Any]:
    assert args[: len(MODGAIT) + 1] == [*MODGAIT, "worker"]
    return worker.make_context("worker", args[len(MODGAIT) + 1 :]).params


def test_the_default_is_what_demo_and_notebook_start() -> None:
    params = _parsed(worker_args("http://127.0.0.1:9", 3))
    assert (params["server"], params["procs"], params["wait_s"]) == ("http://127.0.0.1:9", 3, 2.0)
    assert (params["idle_exit_s"], params["status_s"], params["quiet"]) == (120.0, 30.0, False)
    assert params["batch"] == 2  # the worker's own default


def test_one_job_per_claim_a_short_wait_quiet_and_no_idle_exit() -> None:
    params = _parsed(worker_args("http://127.0.0.1:9", 2, batch=1, wait_s=0.5, idle_exit_s=None, quiet=True))
    assert (params["batch"], params["wait_s"], params["idle_exit_s"], params["quiet"]) == (1, 0.5, None, True)
