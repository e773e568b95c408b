"""Worker threads against a live server with short leases: heartbeats keep a slow trial's
lease, a worker whose lease was lost goes on, results land with the protocol's fields."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import pytest
from modgait.protocol.client import ApiClient, Retry
from modgait.server.embedded import live_server
from modgait.worker import Worker, WorkerConfig
from modgait.worker.heartbeat import Heartbeater

FAST = Retry(attempts=3, base_s=0.05, max_s=0.2)
SPHERE = {"kind": "benchmark", "function": "sphere", "dimension": 2}


@dataclass
class Trial:
    fitness: float
    metrics: dict = field(default_factory=dict)


@pytest.fixture
def server(tmp_path):
    with live_server(
        f"sqlite:///{tmp_path}/m.db", config={"LEASE_S": 0.6, "MAX_ATTEMPTS": 3}
    ) as url:
        yield url


def start(url, worker_id, evaluate, **cfg):
    w = Worker(
        lambda: ApiClient(url, retry=FAST),
        worker_id,
        WorkerConfig(**{"wait_s": 0.2, "batch": 1, "final_flush_s": 2.0, **cfg}),
        evaluate=evaluate,
    )
    t = threading.Thread(target=w.work, daemon=True)
    t.start()
    return w, t


def one_evaluation(client, trials=1):
    run = client.create_run(
        {
            "problem": SPHERE,
            "algorithm": {"name": "random"},
            "budget": {"max_evaluations": 1},
            "trials": trials,
            "seed": 1,
        }
    )
    (eid,) = client.post_evaluations(run["id"], 0, "g0", [[0.5, -0.5]])
    return eid


def wait_done(client, eid, timeout_s=15):
    answer = client.wait_evaluations([eid], timeout_s)
    assert not answer["pending"], "evaluation not finished in time"
    return answer["done"][0]


def test_heartbeats_keep_the_lease_of_a_slow_trial(server):
    client = ApiClient(server, retry=FAST)
    eid = one_evaluation(client)

    def slow(problem, params, seed):
        time.sleep(2.0)  # over three lease lengths
        return Trial(1.5, {"path": [[0.0, 0.0, 0.0], [1.0, 0.1, 0.0]]})

    slow_worker, t1 = start(server, "host-9-0", slow)
    time.sleep(0.3)  # the slow worker holds the only job; now a rival that would take it over
    rival, t2 = start(server, "host-9-1", lambda p, x, s: Trial(-7.0))
    ev = wait_done(client, eid)
    for w in (slow_worker, rival):
        w.shutdown.request("test over")
    t1.join(5)
    t2.join(5)
    (trial,) = ev["trials"]
    assert trial["attempts"] == 1 and trial["worker_id"] == "host-9-0"
    assert ev["fitness"] == 1.5
    assert trial["metrics"]["path"] == [[0.0, 0.0, 0.0], [1.0, 0.1, 0.0]]  # passed through as is
    assert trial["wall_time_s"] >= 2.0
    assert rival.stats.done == 0


def test_lease_lost_result_is_dropped_and_worker_goes_on(server, monkeypatch):
    client = ApiClient(server, retry=FAST)
    eid = one_evaluation(client)
    monkeypatch.setattr(Heartbeater, "hold", lambda self, job: None)  # this worker never heartbeats

    def slow(problem, params, seed):
        time.sleep(1.5)
        return Trial(1.0)

    lazy, t1 = start(server, "host-8-0", slow)
    time.sleep(0.3)
    rival, t2 = start(server, "host-8-1", lambda p, x, s: Trial(2.0))
    ev = wait_done(client, eid)
    # the lazy worker's late result is sent and refused; it goes on working (it is then
    # stopped, not left to idle out)
    deadline = time.monotonic() + 15
    while not (lazy.stats.done == 1 and len(lazy.outbox) == 0) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert t1.is_alive() and t2.is_alive()
    for w in (lazy, rival):
        w.shutdown.request("test over")
    t1.join(10)
    t2.join(10)
    assert not t1.is_alive() and not t2.is_alive()
    (trial,) = ev["trials"]
    assert trial["worker_id"] == "host-8-1" and trial["fitness"] == 2.0 and trial["attempts"] == 2
    assert lazy.stats.done == 1 and lazy.stats.unsent == 0  # dropped after 409, not retried forever
    assert client.get_evaluation(eid)["fitness"] == 2.0  # the late result changed nothing


def test_worker_registry_sees_the_worker(server):
    client = ApiClient(server, retry=FAST)
    eid = one_evaluation(client, trials=3)
    w, t = start(server, "labpc-42-0", lambda p, x, s: Trial(float(s % 7)), batch=2)
    wait_done(client, eid)
    w.shutdown.request("test over")
    t.join(5)
    (entry,) = [x for x in client.list_workers() if x["worker_id"] == "labpc-42-0"]
    assert entry["jobs_done"] == 3 and entry["jobs_failed"] == 0
    # it stopped cleanly and said so: not listed as alive for the next two lease periods
    assert not entry["alive"] and entry["exited_at"] is not None


def test_result_with_metrics_over_the_limit_is_stored_at_the_first_attempt(server):
    """Metrics over the server's 1 MB limit are refused (400); the worker sends the
    result again without them, so the fitness lands at once instead of the trial failing
    after its leases expire."""
    from modgait.protocol.wire import MAX_METRICS_BYTES

    client = ApiClient(server, retry=FAST)
    eid = one_evaluation(client)
    huge = {"blob": "x" * (MAX_METRICS_BYTES + 10)}
    w, t = start(server, "host-7-0", lambda p, x, s: Trial(0.75, huge), idle_exit_s=1.0)
    ev = wait_done(client, eid)
    w.shutdown.request("test over")
    t.join(5)
    (trial,) = ev["trials"]
    assert ev["status"] == "done" and ev["fitness"] == 0.75 and trial["attempts"] == 1
    assert "metrics_dropped" in trial["metrics"] and "blob" not in trial["metrics"]
