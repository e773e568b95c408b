"""Processes dying mid-run: workers, all workers, the task manager, the server.

Each test disturbs the fixed-seed run of conftest.RUN_ARGS and then demands exactly the
result of the undisturbed `reference` run: same evaluations, same trial fitnesses, same
best, nothing lost or stored twice. Each also checks that its fault really happened while
work was in flight (otherwise it would prove nothing).
"""

from __future__ import annotations

import random
import signal
import time
from typing import Any

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]


def running_trials(c: Any, run_id: str) -> list[tuple[str, int, str]]:
    """(evaluation id, trial, worker id) of every trial leased right now."""
    page = c.try_get(f"/runs/{run_id}/evaluations", status="running", limit=100) or {"evaluations": []}
    return [
        (ev["id"], t["trial"], t["worker_id"])
        for ev in page["evaluations"]
        for t in ev["trials"]
        if t["status"] == "running"
    ]


def freeze_while_holding_jobs(c: Any, run_id: str, proc: Any, tries: int = 200) -> list[tuple[str, int, str]]:
    """SIGSTOP `proc` at a moment when it holds leased, unfinished trials, and return them.

    Trials take ~30 ms, so stopping at a random moment usually lands mid-trial; when it
    lands between two claims the process is let go again and caught a little later."""
    rng = random.Random(1)
    for _ in range(tries):
        proc.signal(signal.SIGSTOP)
        held = running_trials(c, run_id)
        if held:
            return held
        proc.signal(signal.SIGCONT)
        time.sleep(rng.uniform(0.01, 0.08))
    raise AssertionError(f"never caught {proc.name} holding a job")


def test_worker_killed_mid_trial_is_redone_by_another(cluster: Any, reference: Any) -> None:
    c = cluster
    c.start_server()
    tm = c.start_optimise()
    run_id = c.wait_run_id()
    c.wait_until(lambda: (c.counts(run_id) or {}).get("pending"), 30, "first generation posted", proc=tm)
    victim = c.start_worker()
    c.wait_until(lambda: running_trials(c, run_id), 30, "the victim claiming", proc=victim, poll_s=0.01)
    held = freeze_while_holding_jobs(c, run_id, victim)
    victim.kill()  # SIGKILL in the middle of its trial(s): no result, no goodbye
    assert victim.popen.returncode == -signal.SIGKILL
    c.start_worker()
    c.finish(tm)

    snap = c.snapshot(run_id)
    snap.assert_same_as(reference)
    by_key = {(ev["id"], t["trial"]): t for ev in snap.evaluations for t in ev["trials"]}
    for evaluation_id, trial, victim_id in held:
        redone = by_key[(evaluation_id, trial)]
        assert redone["worker_id"] != victim_id, "the killed worker cannot have finished it"
        assert redone["attempts"] >= 2, "the lease expired and the trial was claimed again"


def test_all_workers_killed_then_new_ones_started(cluster: Any, reference: Any) -> None:
    c = cluster
    c.start_server()
    first = [c.start_worker(), c.start_worker()]
    tm = c.start_optimise()
    run_id = c.wait_run_id()
    # mid-run: the first generation is done and later ones are in flight
    c.wait_until(lambda: (c.counts(run_id) or {}).get("done", 0) >= 10, 60, "10 evaluations done", proc=tm, poll_s=0.01)
    for proc in first:
        proc.kill()
    counts = c.counts(run_id)
    assert counts["done"] < 24, f"the run finished before the kill: {counts}"
    old_workers = {w["worker_id"] for w in c.get("/workers")["workers"]}
    # nobody works for longer than a lease: every lease the dead held expires
    time.sleep(c.lease_s + 1.0)
    assert tm.alive(), "the task manager waits for workers, it does not give up"
    assert c.counts(run_id)["done"] == counts["done"]
    c.start_worker()
    c.start_worker()
    c.finish(tm)

    snap = c.snapshot(run_id)
    snap.assert_same_as(reference)
    done_by = {t["worker_id"] for t in snap.trials()}
    assert done_by & old_workers and done_by - old_workers, "work was done before and after the kill"


def test_task_manager_killed_mid_generation_then_resumed(cluster: Any, reference: Any) -> None:
    c = cluster
    c.start_server()
    c.start_worker()
    tm = c.start_optimise()
    run_id = c.wait_run_id()

    def mid_generation() -> bool:
        run = c.try_get(f"/runs/{run_id}")
        if run is None or run["generation"] < 1:
            return False
        counts = run["counts"]
        return counts["done"] >= 8 and counts["pending"] + counts["running"] > 0

    c.wait_until(mid_generation, 60, "a later generation in flight", proc=tm, poll_s=0.01)
    tm.kill()
    assert tm.popen.returncode == -signal.SIGKILL
    killed = c.counts(run_id)
    assert killed["done"] < 24, killed
    # the workers finish the generation the dead task manager posted; nobody posts more
    c.wait_until(lambda: c.counts(run_id)["pending"] + c.counts(run_id)["running"] == 0, 30, "orphaned generation done")
    stalled = c.counts(run_id)["done"]
    assert c.get(f"/runs/{run_id}")["status"] == "running"

    resumed = c.start_resume(run_id)
    c.finish(resumed)
    snap = c.snapshot(run_id)
    snap.assert_same_as(reference)  # 24 evaluations: none evaluated twice because of the restart
    assert 0 < stalled < 24


def test_server_killed_and_restarted_on_the_same_file(cluster: Any, reference: Any) -> None:
    c = cluster
    server = c.start_server()
    workers = [c.start_worker(), c.start_worker()]
    tm = c.start_optimise()
    run_id = c.wait_run_id()
    c.wait_until(lambda: (c.counts(run_id) or {}).get("done", 0) >= 6, 60, "6 evaluations done", proc=tm, poll_s=0.01)
    server.kill()  # gunicorn master and its worker at once, mid-request for some clients
    assert not c.healthy()
    time.sleep(2.5)  # longer than a lease: leases held at the crash expire while it is down
    for proc in [*workers, tm]:
        assert proc.alive(), f"{proc.name} gave up while the server was down\n{proc.output()[-2000:]}"
    c.start_server()
    c.finish(tm)

    snap = c.snapshot(run_id)
    snap.assert_same_as(reference)
    for proc in workers:
        assert proc.alive(), f"{proc.name} did not ride out the restart\n{proc.output()[-3000:]}"
