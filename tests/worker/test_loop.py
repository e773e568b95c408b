"""The worker loop against an in-memory fake of the client: results always delivered,
server outages survived with results kept, trial errors reported, quotas and stops obeyed.
(The loop over real HTTP is covered in test_worker_live.py and tests/e2e.)"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import pytest
from modgait.protocol.client import ApiError, Retry, ServerUnavailable
from modgait.protocol.wire import ResultsRequest
from modgait.worker import Shutdown, Worker, WorkerConfig
from modgait.worker.heartbeat import heartbeat_interval

QUICK = Retry(attempts=1, base_s=0.01, max_s=0.05)


@dataclass
class Trial:
    fitness: float
    metrics: dict[str, Any] = field(default_factory=dict)


class FakeServer:
    """Just enough of the jobs API, shared by all fake clients of one test."""

    def __init__(self, jobs: int, *, lease_s: float = 30.0) -> None:
        self.lock = threading.Lock()
        self.pending = [
            {
                "job_id": f"j{i}",
                "run_id": "r",
                "evaluation_id": f"e{i}",
                "trial": 0,
                "seed": i,
                "params": [i / 100],
                "problem": {"kind": "benchmark"},
                "attempt": 1,
                "lease_expires_at": None,
                "lease_token": f"secret{i}",
            }
            for i in range(jobs)
        ]
        self.results: dict[str, dict[str, Any]] = {}
        self.posts: list[str] = []
        self.beats: list[str] = []
        self.away = False  # every call raises ServerUnavailable
        self.claims = 0
        self.advertised: list[str] | None = None  # the plugins of the last claim
        self.reject_results: set[str] = set()
        self.result_errors = 0  # the next this many result posts answer 500
        self.broken_results: set[str] = set()  # results of these jobs always answer 500
        self.too_large: set[str] = set()  # these jobs' results answer 413 unless slimmed
        self.objectives: dict[str, int] = {}  # job -> its run's objectives, when several
        self.requests = 0  # result requests
        self.exits: list[tuple[str, int]] = []  # (worker id, results posted by then) per exit said

    def client(self) -> FakeClient:
        return FakeClient(self)


class FakeClient:
    server = "fake://"

    def __init__(self, srv: FakeServer) -> None:
        self.srv = srv

    def _check(self) -> None:
        if self.srv.away:
            raise ServerUnavailable(0, "unreachable", "fake server is away")

    def claim_jobs(self, worker_id, max_jobs=1, wait_s=20.0, run_id=None, host=None, plugins=None):
        self._check()
        with self.srv.lock:
            self.srv.claims += 1
            self.srv.advertised = plugins
            got, self.srv.pending = self.srv.pending[:max_jobs], self.srv.pending[max_jobs:]
        if not got:
            time.sleep(min(wait_s, 0.01))
        return {"jobs": got, "retry_after_s": None}

    def heartbeat(self, job_id, worker_id, lease_token):
        self._check()
        if lease_token != f"secret{job_id[1:]}":
            raise ApiError(409, "lease_lost", "not this lease's secret")
        self.srv.beats.append(job_id)
        return {"lease_expires_at": None}

    def post_results(self, worker_id, items):
        """As the server does: strict JSON and the wire model first (400), then each item."""
        self._check()
        self.srv.requests += 1
        try:
            json.dumps(items, allow_nan=False)
            ResultsRequest.model_validate({"worker_id": worker_id, "results": items})
        except (TypeError, ValueError) as exc:
            raise ApiError(400, "invalid_body", str(exc)[:200]) from None
        ids = [item["job_id"] for item in items]
        if any(j in self.srv.too_large and "metrics_dropped" not in (i.get("metrics") or {}) for j, i in zip(ids, items, strict=True)):
            raise ApiError(413, "payload_too_large", "request body too large")
        if self.srv.result_errors or self.srv.broken_results & set(ids):
            self.srv.result_errors = max(0, self.srv.result_errors - 1)
            raise ApiError(500, "internal_error", "the server failed")
        outcomes = []
        for job_id, item in zip(ids, items, strict=True):
            if job_id in self.srv.reject_results or item["lease_token"] != f"secret{job_id[1:]}":
                outcomes.append({"job_id": job_id, "accepted": False,
                                 "error": {"code": "lease_lost", "message": "job belongs to another worker"}})  # fmt: skip
                continue
            width = self.srv.objectives.get(job_id, 0)
            if "error" not in item and len(item.get("fitnesses") or []) != width:
                outcomes.append({"job_id": job_id, "accepted": False, "error": {
                    "code": "invalid_fitnesses", "message": f"fitnesses: the run of job {job_id!r} has {width} objectives"}})
                continue
            self.srv.posts.append(job_id)
            accepted = job_id not in self.srv.results
            if accepted:
                self.srv.results[job_id] = {"worker_id": worker_id,
                                            **{k: v for k, v in item.items() if k not in ("job_id", "lease_token")}}
            outcomes.append({"job_id": job_id, "accepted": accepted, "error": None})
        return outcomes

    def worker_exit(self, worker_id):
        self._check()
        self.srv.exits.append((worker_id, len(self.srv.results)))
        return {"worker_id": worker_id, "alive": False}

    def close(self):
        pass


def make_worker(srv: FakeServer, evaluate, **cfg) -> Worker:
    config = WorkerConfig(**{"wait_s": 0.01, "backoff": QUICK, "final_flush_s": 0.5, **cfg})
    return Worker(srv.client, "host-1-0", config, evaluate=evaluate)


def sphere(problem, params, seed):
    return Trial(-sum(x * x for x in params), {"seed": seed})


def test_every_job_done_once_with_result_body():
    srv = FakeServer(7)
    stats = make_worker(srv, sphere, batch=3, max_jobs=7).work()
    assert stats.done == 7 and stats.failed == 0 and stats.unsent == 0
    assert sorted(srv.results) == sorted(f"j{i}" for i in range(7))
    body = srv.results["j5"]
    assert body["worker_id"] == "host-1-0"
    assert body["fitness"] == pytest.approx(-0.0025)
    assert body["metrics"] == {"seed": 5}
    assert body["wall_time_s"] >= 0
    assert len(srv.posts) == 7  # nothing posted twice


def test_trial_that_raises_is_posted_as_error_and_worker_goes_on():
    srv = FakeServer(4)

    def flaky(problem, params, seed):
        if seed == 1:
            raise RuntimeError("robot exploded")
        if seed == 2:
            return Trial(math.nan)
        return Trial(1.0)

    stats = make_worker(srv, flaky, max_jobs=4).work()
    assert (stats.done, stats.failed) == (3, 1) and stats.unsent == 0
    assert "RuntimeError: robot exploded" in srv.results["j1"]["error"]
    # sim never returns a NaN fitness; were an evaluator to, the server refuses it and the
    # trial is recorded as failed, saying why, rather than left to its lease
    assert "the server refused this trial's result: 400" in srv.results["j2"]["error"]
    assert "fitness" not in srv.results["j1"]
    assert srv.results["j3"]["fitness"] == 1.0


def test_results_kept_while_server_away_and_posted_when_back():
    srv = FakeServer(3)
    calls = []

    def evaluate_then_outage(problem, params, seed):
        calls.append(seed)
        if seed == 0:
            srv.away = True  # the server goes away while the first trial runs
            threading.Timer(0.3, lambda: setattr(srv, "away", False)).start()
        return Trial(float(seed))

    stats = make_worker(srv, evaluate_then_outage, batch=1, max_batch=1, max_jobs=3, final_flush_s=10.0).work()
    assert stats.unsent == 0
    assert calls == [0, 1, 2]  # no trial simulated twice
    assert sorted(srv.results) == ["j0", "j1", "j2"]
    assert srv.claims >= 3


def test_unsent_results_survive_a_stop_during_outage_until_final_flush():
    srv = FakeServer(1)

    def evaluate(problem, params, seed):
        srv.away = True
        threading.Timer(0.2, lambda: setattr(srv, "away", False)).start()
        return Trial(3.0)

    stats = make_worker(srv, evaluate, max_jobs=1, final_flush_s=5.0).work()
    assert stats.done == 1 and stats.unsent == 0
    assert srv.results["j0"]["fitness"] == 3.0


def test_result_that_can_never_be_delivered_is_dropped_not_retried_forever(caplog):
    srv = FakeServer(2)
    srv.reject_results.add("j0")
    with caplog.at_level(logging.WARNING, logger="modgait.worker.outbox"):
        stats = make_worker(srv, sphere, max_jobs=2).work()
    assert stats.unsent == 0
    assert list(srv.results) == ["j1"]
    # the line says why, with the server's code (what a script or an operator greps for)
    (line,) = [r.getMessage() for r in caplog.records if "dropped" in r.getMessage()]
    assert line.startswith("result of job j0 ") and line.endswith("dropped: job belongs to another worker (lease_lost)")


def test_result_refused_as_too_large_is_stored_without_its_metrics():
    """The fitness is what matters: a 413 (e.g. an enormous metrics dict) costs the
    metrics, not the trial (which would otherwise fail only after its leases expire)."""
    srv = FakeServer(2)
    srv.too_large.add("j0")
    stats = make_worker(srv, sphere, max_jobs=2).work()
    assert stats.unsent == 0 and sorted(srv.results) == ["j0", "j1"]
    assert srv.results["j0"]["fitness"] == 0.0 and "413" in srv.results["j0"]["metrics"]["metrics_dropped"]
    assert srv.results["j1"]["metrics"] == {"seed": 1}


def test_result_whose_fitnesses_do_not_fit_its_run_is_sent_once_more_as_an_error(caplog):
    """The server keeps the lease of a result it refuses for its fitnesses: the worker
    records the trial as a failed attempt naming why (retried elsewhere), once, instead of
    retrying the same values or leaving the job to its lease."""
    srv = FakeServer(2)
    srv.objectives["j0"] = 2  # the evaluator gives one value; the run wants two
    with caplog.at_level(logging.WARNING, logger="modgait.worker.outbox"):
        stats = make_worker(srv, sphere, max_jobs=2).work()
    assert stats.unsent == 0 and sorted(srv.results) == ["j0", "j1"]
    assert srv.results["j0"]["error"].startswith("the server refused this trial's result: invalid_fitnesses: fitnesses: ")
    assert srv.results["j1"]["fitness"] == -0.0001 and srv.posts.count("j0") == 1
    (line,) = [r.getMessage() for r in caplog.records if "refused" in r.getMessage()]
    assert line.startswith("result of job j0 (run r evaluation e0 trial 0) refused (fitnesses: ") and "as an error" in line


def test_result_answered_with_a_server_error_is_kept_and_posted_later():
    # a 5xx is the server's trouble, not the result's: the worker keeps the result and
    # goes on instead of exiting and losing it
    srv = FakeServer(2)
    srv.result_errors = 3
    stats = make_worker(srv, sphere, batch=1, max_jobs=2, final_flush_s=10.0).work()
    assert stats.unsent == 0 and stats.done == 2
    assert sorted(srv.results) == ["j0", "j1"]


def test_result_the_server_keeps_failing_on_does_not_hold_up_the_others():
    srv = FakeServer(3)
    srv.broken_results.add("j0")
    stats = make_worker(srv, sphere, batch=1, max_jobs=3, final_flush_s=0.3).work()
    assert sorted(srv.results) == ["j1", "j2"]
    assert stats.unsent == 1  # kept to the end, reported as not delivered


def test_max_jobs_limits_claims():
    srv = FakeServer(10)
    stats = make_worker(srv, sphere, batch=4, max_jobs=5).work()
    assert stats.done == 5
    assert len(srv.results) == 5
    assert len(srv.pending) == 5  # never claimed more than it would run


def test_a_stopping_worker_says_so_after_its_last_results():
    srv = FakeServer(6)
    stats = make_worker(srv, sphere, batch=4, max_jobs=6).work()
    assert stats.done == 6 and srv.exits == [("host-1-0", 6)]  # after every result was delivered
    gone = FakeServer(0)
    gone.away = True
    make_worker(gone, sphere, idle_exit_s=0.0).work()  # saying it exits to nobody is no error
    assert gone.exits == []


def test_warm_shutdown_finishes_current_job():
    srv = FakeServer(5)
    shutdown = Shutdown()
    worker = Worker(
        srv.client,
        "h-1-0",
        WorkerConfig(wait_s=0.01, batch=2, backoff=QUICK),
        evaluate=None,
        shutdown=shutdown,
    )

    def slow(problem, params, seed):
        if seed == 0:
            shutdown.request("test")  # as the first SIGTERM would, mid-trial
        return Trial(1.0)

    worker.evaluate = slow
    stats = worker.work()
    # the claimed batch (j0, j1) is finished and delivered, nothing more is claimed
    assert stats.done == 2
    assert list(srv.results) == ["j0", "j1"]
    assert len(srv.pending) == 3


def test_heartbeats_sent_while_simulating():
    srv = FakeServer(1)
    srv.pending[0]["lease_expires_at"] = "2000-01-01T00:00:00Z"  # implausible -> default
    seen: dict[str, float] = {}

    def slow(problem, params, seed):
        # simulate until the lease has been extended twice (bounded): however slow the
        # machine, the heartbeat thread must do it while the main thread is busy here
        started = time.monotonic()
        while srv.beats.count("j0") < 2 and time.monotonic() - started < 30:
            time.sleep(0.01)
        seen["busy_s"] = time.monotonic() - started
        seen["beats"] = srv.beats.count("j0")
        return Trial(1.0)

    import modgait.worker.heartbeat as hb

    old = hb.DEFAULT_INTERVAL_S
    hb.DEFAULT_INTERVAL_S = 0.2
    try:
        make_worker(srv, slow, max_jobs=1).work()
    finally:
        hb.DEFAULT_INTERVAL_S = old
    assert seen["beats"] >= 2
    # paced by the interval, not a busy loop: a slower machine only makes fewer beats
    assert seen["beats"] <= seen["busy_s"] / 0.2 + 1
    assert srv.beats.count("j0") <= seen["beats"] + 1  # released with the trial


def test_heartbeat_interval_from_lease():
    from datetime import UTC, datetime, timedelta

    now = datetime(2024, 1, 1, tzinfo=UTC)
    assert heartbeat_interval((now + timedelta(seconds=30)).isoformat(), now) == 10.0
    assert heartbeat_interval((now + timedelta(seconds=1.5)).isoformat(), now) == 0.5
    assert heartbeat_interval((now + timedelta(seconds=600)).isoformat(), now) == 15.0
    assert heartbeat_interval("2024-01-01T00:00:03Z", now) == 1.0
    assert heartbeat_interval("garbage", now) == 10.0
    assert heartbeat_interval(None, now) == 10.0


def test_result_the_server_refuses_for_its_metrics_keeps_its_fitness():
    # the worker does not re-check what sim guarantees (JSON-safe metrics); if an evaluator
    # breaks it, the server's refusal costs the metrics, not the fitness
    srv = FakeServer(2)
    stats = make_worker(srv, lambda p, x, s: Trial(1.0, {"ok": [1, 2], "bad": math.inf}), max_jobs=2).work()
    assert stats.done == 2 and stats.unsent == 0
    assert srv.results["j0"]["fitness"] == 1.0
    assert "400" in srv.results["j0"]["metrics"]["metrics_dropped"]


def test_results_are_posted_in_batches_and_claims_grow_with_fast_trials():
    srv = FakeServer(40)
    stats = make_worker(srv, sphere, max_jobs=40, max_batch=16, result_flush_s=60.0).work()
    assert stats.done == 40 and sorted(srv.results) == sorted(f"j{i}" for i in range(40))
    assert srv.requests < 40 / 2  # many results per request, not one each
    assert srv.claims < 40 / 2  # fast trials: claims of up to 16, not 2


def test_a_slow_trial_result_is_posted_at_once():
    srv = FakeServer(2)
    posted_before_second: list[int] = []

    def slow(problem, params, seed):
        if seed == 1:
            posted_before_second.append(len(srv.results))
        time.sleep(0.05)
        return Trial(1.0)

    make_worker(srv, slow, batch=2, max_jobs=2, result_flush_s=0.01).work()
    assert posted_before_second == [1]  # the first result did not wait for the second trial


def test_the_evaluator_prepares_each_run_problem_once():
    srv = FakeServer(6)
    for job in srv.pending[3:]:
        job["run_id"] = "r2"
    prepared: list[str] = []

    class Evaluator:
        def prepare(self, problem):
            prepared.append("p")
            return ("prepared", problem["kind"])

        def __call__(self, problem, params, seed):
            assert problem == ("prepared", "benchmark")
            return Trial(1.0)

    stats = make_worker(srv, Evaluator(), max_jobs=6).work()
    assert stats.done == 6 and len(prepared) == 2  # once per run, not once per trial


def test_sim_wall_time_is_not_stored_twice():
    srv = FakeServer(1)
    make_worker(srv, lambda p, x, s: Trial(1.0, {"wall_time_s": 0.1, "distance": 1.0}), max_jobs=1).work()
    body = srv.results["j0"]
    assert body["metrics"] == {"distance": 1.0} and body["wall_time_s"] >= 0


@pytest.fixture
def usr1():
    """Worker signal handlers on SIGUSR1, so tests can signal this process safely."""
    import signal

    previous = signal.getsignal(signal.SIGUSR1)
    shutdown = Shutdown()
    shutdown.install((signal.SIGUSR1,))
    yield shutdown
    signal.signal(signal.SIGUSR1, previous)


def test_second_signal_abandons_current_job(usr1):
    import os
    import signal

    srv = FakeServer(3)

    def evaluate(problem, params, seed):
        os.kill(os.getpid(), signal.SIGUSR1)  # first: warm, the trial goes on
        time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGUSR1)  # second: cold, raised right here
        time.sleep(30)
        raise AssertionError("cold shutdown did not interrupt the trial")

    worker = Worker(
        srv.client,
        "h-1-0",
        WorkerConfig(wait_s=0.01, backoff=QUICK),
        evaluate=evaluate,
        shutdown=usr1,
    )
    started = time.monotonic()
    stats = worker.work()
    assert time.monotonic() - started < 10  # far below the 30 s the trial would have taken
    assert stats.done == 0 and not srv.results  # abandoned, nothing half-baked posted


def test_first_signal_lets_the_claim_in_flight_answer_and_runs_what_it_brought(usr1):
    import os
    import signal

    srv = FakeServer(2)
    client = srv.client()
    real_claim = client.claim_jobs

    def slow_claim(*a, **kw):
        os.kill(os.getpid(), signal.SIGUSR1)  # the first signal, while this long poll is in flight
        time.sleep(0.05)
        return real_claim(*a, **kw)

    client.claim_jobs = slow_claim
    worker = Worker(
        lambda: client,
        "h-1-0",
        WorkerConfig(wait_s=20, batch=2, backoff=QUICK),
        evaluate=sphere,
        shutdown=usr1,
    )
    stats = worker.work()
    # the server handed out j0 and j1 to this claim: they must not be stranded
    assert stats.done == 2 and sorted(srv.results) == ["j0", "j1"]
    assert srv.claims == 1


def test_second_signal_during_a_claim_exits_at_once(usr1):
    import os
    import signal

    srv = FakeServer(0)
    client = srv.client()

    def blocking_claim(*a, **kw):
        os.kill(os.getpid(), signal.SIGUSR1)  # warm: the claim in flight is waited for
        os.kill(os.getpid(), signal.SIGUSR1)  # cold: raised right here
        time.sleep(30)
        raise AssertionError("the second signal did not interrupt the claim")

    client.claim_jobs = blocking_claim
    worker = Worker(
        lambda: client,
        "h-1-0",
        WorkerConfig(wait_s=20, backoff=QUICK),
        evaluate=sphere,
        shutdown=usr1,
    )
    started = time.monotonic()
    worker.work()
    assert time.monotonic() - started < 10  # far below the 30 s the claim would have taken


def _claims_until(worker: Worker, n: int, answer: dict[str, Any]) -> list[float]:
    """Make the worker's claims answer `answer` at once; stop it after `n` claims."""
    calls: list[float] = []

    def claim(*a, **kw):
        calls.append(time.monotonic())
        if len(calls) >= n:
            worker.shutdown.request("test: enough claims")
        return dict(answer)

    worker._client.claim_jobs = claim
    return calls


def test_busy_server_retry_after_is_honoured():
    srv = FakeServer(0)
    worker = Worker(srv.client, "h-1-0", WorkerConfig(wait_s=0.0, backoff=QUICK), evaluate=sphere)
    calls = _claims_until(worker, 4, {"jobs": [], "retry_after_s": 0.2})
    worker.work()
    gaps = [b - a for a, b in zip(calls, calls[1:], strict=False)]
    assert len(calls) == 4 and min(gaps) >= 0.2 * 0.99, gaps  # never sooner than the server asked


def test_claims_answered_at_once_without_jobs_are_paced_not_a_busy_loop():
    # --wait 0: the server answers every claim at once; the worker must not hammer it
    from modgait.worker.loop import MIN_EMPTY_CLAIM_S

    srv = FakeServer(0)
    worker = Worker(srv.client, "h-1-0", WorkerConfig(wait_s=0.0, backoff=QUICK), evaluate=sphere)
    calls = _claims_until(worker, 4, {"jobs": [], "retry_after_s": None})
    worker.work()
    gaps = [b - a for a, b in zip(calls, calls[1:], strict=False)]
    assert len(calls) == 4 and min(gaps) >= MIN_EMPTY_CLAIM_S * 0.99, gaps


def test_idle_worker_exits_after_idle_exit_s():
    srv = FakeServer(0)
    started = time.monotonic()
    stats = make_worker(srv, sphere, idle_exit_s=0.3).work()
    assert stats.done == 0 and time.monotonic() - started >= 0.3
    assert srv.claims >= 1


def test_claims_advertise_the_plugins_this_host_can_run():
    srv = FakeServer(2)
    make_worker(srv, sphere, max_jobs=2).work()
    assert srv.advertised is not None
    assert {"controller:cpg", "controller:fourier", "controller:lsm", "objective:distance", "objective:directed"} <= set(srv.advertised)
    assert all(p.split(":")[0] in ("controller", "objective") for p in srv.advertised)


def _claim_sizes(jitter: float, n: int = 200) -> set[int]:
    worker = make_worker(FakeServer(0), sphere, max_batch=1000, claim_span_s=1.0, claim_jitter=jitter)
    worker._trial_s = 0.01  # timed: a claim asks for about 100 trials
    return {worker._claim_size() for _ in range(n)}


def test_claim_sizes_are_spread_so_equal_workers_do_not_claim_in_step():
    assert _claim_sizes(0.0) == {100}
    spread = _claim_sizes(0.3)
    assert len(spread) > 10 and min(spread) >= 70 and max(spread) <= 130
    # a slow trial's claim stays at the configured minimum, jitter or not
    worker = make_worker(FakeServer(0), sphere, batch=2, claim_jitter=0.3)
    worker._trial_s = 20.0
    assert {worker._claim_size() for _ in range(50)} == {2}


def test_claim_jitter_outside_its_range_is_refused():
    with pytest.raises(ValueError, match="claim_jitter"):
        WorkerConfig(claim_jitter=1.0)


def test_held_trials_of_an_evaluation_its_own_trial_pruned_are_skipped(caplog):
    """Two evaluations of three trials held in one claim, in the server's order for a pruning
    batch (trial by trial): e0's first trial is below its prune_below, so its other two are
    not simulated (the server cancels them on that result); e1's all run."""
    srv = FakeServer(0)
    srv.pending = [
        {"job_id": f"j{3 * e + t}", "run_id": "r", "evaluation_id": f"e{e}", "trial": t, "seed": 3 * e + t,
         "params": [0.9 if e == 0 else 0.1], "problem": {"kind": "benchmark"}, "attempt": 1, "lease_expires_at": None,
         "lease_token": f"secret{3 * e + t}", "prune_below": -0.5}
        for t in range(3) for e in range(2)
    ]
    simulated: list[int] = []

    def evaluate(problem, params, seed):
        simulated.append(seed)
        return sphere(problem, params, seed)

    with caplog.at_level(logging.INFO, logger="modgait.worker.loop"):
        stats = make_worker(srv, evaluate, batch=6, idle_exit_s=0.3).work()  # one claim of all six
    assert sorted(simulated) == [0, 3, 4, 5]  # e0's trial 0, then all of e1
    assert (stats.done, stats.skipped) == (4, 2)
    assert sorted(srv.results) == ["j0", "j3", "j4", "j5"]
    assert "skipped: its evaluation is pruned" in caplog.text
