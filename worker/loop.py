"""The worker loop of one process (after rq's `Worker.work()`): claim, simulate while
heartbeating, report, repeat.

    while not stopping:
        post the results still waiting
        claim a batch of jobs (long poll), about a second's work
        for each job: simulate it (leases heartbeated meanwhile), queue its result, and post
            the queue when its oldest result has waited long enough

A server that goes away is waited for with exponential backoff and jitter; results
computed meanwhile wait in the outbox and are posted when it is back. A trial that raises
is reported as an error and the loop goes on.
"""

from __future__ import annotations

import logging
import os
import random
import re
import socket
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from modgait.protocol.aggregates import prunes
from modgait.protocol.client import ApiClient, ApiError, Retry, ServerUnavailable
from modgait.protocol.wire import MAX_ERROR_CHARS  # the server refuses longer error texts
from modgait.sim.plugins import runnable as runnable_plugins
from modgait.worker.heartbeat import Heartbeater
from modgait.worker.outbox import Outbox
from modgait.worker.shutdown import ColdShutdown, Shutdown

log = logging.getLogger(__name__)

# An empty answer sooner than this (a claim with --wait 0, or the last moments before
# --idle-exit) is followed by a pause, so an idle worker never claims in a tight loop.
MIN_EMPTY_CLAIM_S = 0.25
PROBLEMS_KEPT = 8  # parsed problems of the most recent runs


class TrialResultLike(Protocol):
    fitness: float
    metrics: dict[str, Any]


Evaluate = Callable[[dict[str, Any], Sequence[float], int], TrialResultLike]


class FatalWorkerError(RuntimeError):
    """The server refuses this worker for good (bad token, bad request): retrying is pointless."""


@dataclass(frozen=True)
class WorkerConfig:
    """Settings of one worker process.

    Attributes:
        batch: the fewest jobs claimed per request; small, so that slow trials spread over
            all workers. Fast trials are claimed by as many as take about `claim_span_s`
            (at most `max_batch`), so that one claim is not one request per trial.
        max_batch: the most jobs claimed per request.
        claim_span_s: how much work (in trial time) one claim asks for.
        claim_jitter: each claim asks for `claim_span_s` times a factor drawn uniformly from
            [1 - claim_jitter, 1 + claim_jitter]. Workers with equal trial times that start
            together (a cluster's array job) otherwise claim in step, once per span, all
            at the same moment; a random span lets their claims drift apart (bench/
            server_load.py: 64 workers at 50 ms a trial, claim p99 about halved by 0.3).
            Only fast trials feel it: a claim of a slow trial's `batch` is not resized.
        result_flush_s: the longest a finished result waits to be posted with later ones
            (results are posted in one request per batch; the queue is always posted
            before claiming, and at once after a trial that took longer than this).
        wait_s: long-poll wait of a claim (server caps it at 30 s); also the longest a warm
            shutdown of an idle worker takes.
        run_id: only take jobs of this run.
        max_jobs: exit after this many trials (None: no limit).
        idle_exit_s: exit after this long without any job (None: never).
        status_interval_s: period of the status log line.
        backoff: waits while the server is away (attempts are ignored: retried forever).
        final_flush_s: how long a stopping worker keeps trying to deliver unsent results.
    """

    batch: int = 2
    max_batch: int = 64
    claim_span_s: float = 1.0
    claim_jitter: float = 0.3
    result_flush_s: float = 0.5
    wait_s: float = 10.0
    run_id: str | None = None
    max_jobs: int | None = None
    idle_exit_s: float | None = None
    status_interval_s: float = 60.0
    backoff: Retry = Retry(attempts=1, base_s=1.0, max_s=30.0)
    final_flush_s: float = 30.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.claim_jitter < 1.0:
            raise ValueError(f"claim_jitter must be in [0, 1), not {self.claim_jitter}")


@dataclass
class WorkerStats:
    done: int = 0
    failed: int = 0
    lost_leases: int = 0
    skipped: int = 0  # held trials of evaluations pruned by another of their trials
    unsent: int = 0
    started: float = field(default_factory=time.monotonic)


class SimEvaluator:
    """``sim.evaluate``; ``prepare`` is ``sim.parse_problem``, which the worker runs once per
    run (every job carries its run's problem as JSON, and parsing it, placing the robot,
    on each trial would be wasted work)."""

    def prepare(self, problem: dict[str, Any]) -> Any:
        from modgait import sim  # imported here: pybullet loads only in processes that simulate

        return sim.parse_problem(problem)

    def __call__(self, problem: Any, params: Sequence[float], seed: int) -> TrialResultLike:
        from modgait import sim

        return sim.evaluate(problem, params, seed)


class Worker:
    """One worker process' loop.

    Args:
        make_client: builds a fresh `ApiClient` (the heartbeat thread gets its own).
        worker_id: unique name, ``host-pid-slot``.
        config: see `WorkerConfig`.
        evaluate: trial function, ``sim.evaluate`` by default.
        shutdown: stop state shared with the signal handlers.
        should_stop: extra stop condition checked between jobs (e.g. parent process gone).
    """

    def __init__(
        self,
        make_client: Callable[[], ApiClient],
        worker_id: str,
        config: WorkerConfig | None = None,
        *,
        evaluate: Evaluate | None = None,
        shutdown: Shutdown | None = None,
        should_stop: Callable[[], str | None] | None = None,
        host: str | None = None,
    ) -> None:
        self.make_client = make_client
        self.worker_id = worker_id
        self.config = config or WorkerConfig()
        self.evaluate = evaluate or SimEvaluator()
        self.shutdown = shutdown or Shutdown()
        self.should_stop = should_stop
        self.host = host or _host_name()
        # the controllers and objectives that load here: a claim gets only jobs of runs
        # whose plugins this host has (a mixed fleet of lab machines)
        self.plugins = runnable_plugins()
        self.stats = WorkerStats()
        self.outbox = Outbox()
        # a run's problem never changes: parsed once per run (the last few runs kept)
        self._problems: OrderedDict[str, Any] = OrderedDict()
        self._trial_s: float | None = None  # moving average of trial wall times
        self._last_wall = 0.0
        self._client = make_client()
        self._heartbeat = Heartbeater(make_client, worker_id)
        self._rng = random.Random(f"{worker_id}-{os.getpid()}")
        self._away_since: float | None = None
        self._failures = 0
        self._last_job = time.monotonic()
        self._last_status = time.monotonic()
        self._current = "idle"

    # -- the loop ---------------------------------------------------------------------

    def work(self) -> WorkerStats:
        """Run until stopped, the job quota is reached or the idle limit passes."""
        log.info("worker %s started on %s", self.worker_id, self._client.server)
        self._heartbeat.start()
        try:
            while not self._stopping():
                self._deliver()
                # Jobs already claimed are finished even after a warm shutdown request:
                # abandoning them would leave them leased to nobody until the lease ends.
                pruned: set[str] = set()  # evaluations this claim's own results prune
                for job in self._claim():
                    if job.get("evaluation_id") in pruned:
                        self._skip(job)
                        continue
                    if self._perform(job):
                        pruned.add(str(job.get("evaluation_id")))
                        self._deliver()  # at once: the server cancels its queued trials on it
                    elif self._results_due():
                        self._deliver()
                self._status_line()
        except ColdShutdown:
            log.warning("worker %s: stopped while %s", self.worker_id, self._current)
        finally:
            self._heartbeat.stop()
            self._final_flush()
            self._say_exit()
            self._client.close()
        self.stats.unsent = len(self.outbox)
        log.info(
            "worker %s stopped: %d done, %d failed, %d unsent",
            self.worker_id,
            self.stats.done,
            self.stats.failed,
            self.stats.unsent,
        )
        return self.stats

    def _stopping(self) -> bool:
        if self.shutdown.requested.is_set():
            return True
        quota = self.config.max_jobs
        if quota is not None and self.stats.done + self.stats.failed >= quota:
            log.info("worker %s: reached --max-jobs %d", self.worker_id, quota)
            self.shutdown.request("max jobs reached")
            return True
        idle = self.config.idle_exit_s
        if idle is not None and time.monotonic() - self._last_job > idle:
            self.shutdown.request(f"idle for {idle:g}s")
            return True
        if self.should_stop is not None and (reason := self.should_stop()):
            self.shutdown.request(reason)
            return True
        return False

    # -- claiming ---------------------------------------------------------------------

    def _claim_size(self) -> int:
        """About `claim_span_s` of work at the trial times seen so far, within
        [batch, max_batch]; `batch` until a trial has been timed."""
        cfg = self.config
        if not self._trial_s:
            return cfg.batch
        span = cfg.claim_span_s
        if cfg.claim_jitter:
            span *= 1.0 + self._rng.uniform(-cfg.claim_jitter, cfg.claim_jitter)
        return max(cfg.batch, min(cfg.max_batch, int(span / self._trial_s)))

    def _claim(self) -> list[dict[str, Any]]:
        want = self._claim_size()
        if self.config.max_jobs is not None:
            want = min(want, self.config.max_jobs - self.stats.done - self.stats.failed)
        wait_s = self.config.wait_s
        if self.shutdown.requested.is_set():
            return []
        if self.config.idle_exit_s is not None:
            wait_s = max(
                0.0, min(wait_s, self.config.idle_exit_s - (time.monotonic() - self._last_job))
            )
        self._current = "waiting for jobs"
        self.shutdown.claiming = True
        asked = time.monotonic()
        try:
            answer = self._client.claim_jobs(
                self.worker_id, want, wait_s, self.config.run_id, host=self.host, plugins=self.plugins
            )
        except ServerUnavailable as err:
            self.shutdown.claiming = False
            self._server_away(err)
            return []
        except ApiError as err:
            self.shutdown.claiming = False
            if err.status in (400, 401, 403, 404):
                raise FatalWorkerError(f"server refuses this worker: {err}") from err
            self._server_away(err)
            return []
        finally:
            self.shutdown.claiming = False
        self._server_back()
        jobs = answer["jobs"]
        retry_after = answer.get("retry_after_s")
        if not jobs and retry_after:
            # A busy server answered at once instead of holding the poll: come back later
            # rather than hammering it.
            self._pause(min(float(retry_after), 30.0) * self._rng.uniform(1.0, 1.5), "server busy")
        elif not jobs and (took := time.monotonic() - asked) < MIN_EMPTY_CLAIM_S:
            self._pause((MIN_EMPTY_CLAIM_S - took) * self._rng.uniform(1.0, 1.5), "no jobs")
        for job in jobs:
            self._heartbeat.hold(job)
            log.info(
                "claimed job %s: run %s evaluation %s trial %s attempt %s",
                job["job_id"],
                job.get("run_id"),
                job.get("evaluation_id"),
                job.get("trial"),
                job.get("attempt"),
            )
        if jobs:
            self._last_job = time.monotonic()
        return jobs

    def _server_away(self, err: ApiError) -> None:
        if self._away_since is None:
            self._away_since = time.monotonic()
            log.warning("worker %s: server away (%s), retrying with backoff", self.worker_id, err)
        pause = self.config.backoff.delay(min(self._failures, 16), self._rng)
        self._failures += 1
        self._pause(pause, "waiting for the server")

    def _pause(self, seconds: float, why: str) -> None:
        """Sleep, but wake up at once for a shutdown."""
        self._current = why
        self.shutdown.requested.wait(seconds)

    def _server_back(self) -> None:
        if self._away_since is not None:
            log.info(
                "worker %s: server back after %.1fs",
                self.worker_id,
                time.monotonic() - self._away_since,
            )
        self._away_since = None
        self._failures = 0

    # -- running one trial ------------------------------------------------------------

    def _skip(self, job: dict[str, Any]) -> None:
        """A held trial of an evaluation that an earlier trial of this claim prunes: the
        server cancels it when that result arrives (``rules.cancelled_with``), so it is not
        simulated and no result is sent. (Should that result be refused, its lease lost, the
        skipped trial's lease, no longer heartbeaten, expires and the trial is handed out again.)"""
        self._heartbeat.release(job["job_id"])
        self.stats.skipped += 1
        log.info("job %s (run %s evaluation %s trial %s) skipped: its evaluation is pruned", job["job_id"],
                 job.get("run_id"), job.get("evaluation_id"), job.get("trial"))

    def _perform(self, job: dict[str, Any]) -> bool:
        """Simulate a job and queue its result. Returns True when the trial scored below its
        evaluation's ``prune_below``, which prunes the evaluation."""
        job_id = job["job_id"]
        label = f"(run {job.get('run_id')} evaluation {job.get('evaluation_id')} trial {job.get('trial')})"
        self._current = f"simulating job {job_id}"
        started = time.perf_counter()
        try:
            body = self._simulate(job)
        finally:
            if self._heartbeat.release(job_id):
                self.stats.lost_leases += 1
            self._current = "idle"
        wall = time.perf_counter() - started
        self._last_wall = wall
        self._trial_s = wall if self._trial_s is None else 0.8 * self._trial_s + 0.2 * wall
        if "error" in body:
            self.stats.failed += 1
            log.warning("job %s %s raised after %.2fs: %s", job_id, label, wall, body["error"])
        else:
            body["wall_time_s"] = round(wall, 6)  # the one wall-time figure of a trial
            self.stats.done += 1
            log.info("job %s %s: fitness %.6g in %.2fs", job_id, label, body["fitness"], wall)
        self._last_job = time.monotonic()
        self.outbox.add(job, body, label)
        return "fitness" in body and prunes(body["fitness"], job.get("prune_below"))

    def _problem_of(self, job: dict[str, Any]) -> Any:
        """The job's problem, prepared by the evaluator once per run."""
        run_id = str(job.get("run_id"))
        problem = self._problems.get(run_id)
        if problem is None:
            prepare = getattr(self.evaluate, "prepare", None)
            problem = prepare(job["problem"]) if prepare is not None else job["problem"]
            self._problems[run_id] = problem
            if len(self._problems) > PROBLEMS_KEPT:
                self._problems.popitem(last=False)
        else:
            self._problems.move_to_end(run_id)
        return problem

    def _simulate(self, job: dict[str, Any]) -> dict[str, Any]:
        """Result body for a job; a trial that raises becomes an error body.

        The fitness and metrics are sent as the evaluator returns them: ``sim`` guarantees
        a finite fitness and JSON-safe metrics, and the server checks every result it
        receives (one it refuses is sent again smaller, see ``worker.outbox``)."""
        try:
            result = self.evaluate(self._problem_of(job), job["params"], int(job["seed"]))
        except Exception as exc:  # any failure of a trial is reported, never kills the worker
            detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
            log.debug("traceback of job %s:\n%s", job["job_id"], traceback.format_exc())
            return {"error": detail[:MAX_ERROR_CHARS]}
        metrics = dict(result.metrics or {})
        # sim times its own trials too; the job's wall_time_s (set by _perform, which also
        # counts the worker's part) is the figure kept, so the copy in the metrics goes
        metrics.pop("wall_time_s", None)
        fitnesses = getattr(result, "fitnesses", None)  # a multi-objective problem's trial
        if fitnesses is not None:
            return {"fitness": result.fitness, "fitnesses": list(fitnesses), "metrics": metrics}
        return {"fitness": result.fitness, "metrics": metrics}

    # -- delivering results -----------------------------------------------------------

    def _results_due(self) -> bool:
        """Post now, or let the result wait for the next ones (one request for many)?"""
        flush_s = self.config.result_flush_s
        return (
            len(self.outbox) >= self.outbox.batch
            or self.outbox.oldest_age() >= flush_s
            or self._last_wall >= flush_s  # the next trial will likely take as long
        )

    def _deliver(self) -> None:
        if not len(self.outbox):
            return
        try:
            report = self.outbox.flush(self._client, self.worker_id)
        except ApiError as err:
            raise FatalWorkerError(f"server refuses results: {err}") from err
        if report.server_away:
            self._server_away(ServerUnavailable(0, "unreachable", "results could not be posted"))
        else:
            self._server_back()

    def _final_flush(self) -> None:
        if not len(self.outbox):
            return
        # After a cold shutdown the user wants out: one quick try. Otherwise keep trying
        # for a while, since these results cost simulation time.
        deadline = 2.0 if self.shutdown.signals >= 2 else self.config.final_flush_s
        try:
            emptied = self.outbox.flush_until(self._client, self.worker_id, deadline)
        except (ApiError, ColdShutdown) as err:
            log.error(
                "worker %s: giving up on %d unsent result(s): %s",
                self.worker_id,
                len(self.outbox),
                err,
            )
            return
        if not emptied:
            log.error(
                "worker %s: server unreachable, %d result(s) could not be delivered",
                self.worker_id,
                len(self.outbox),
            )

    def _say_exit(self) -> None:
        """Tell the server this worker stops, so the workers page stops listing it as alive
        (otherwise it would for two lease periods). Best effort: one quick try."""
        try:
            self._client.worker_exit(self.worker_id)
        except (ApiError, ColdShutdown) as err:  # never seen here (404), the server away, Ctrl-C again
            log.debug("worker %s: could not say it exits: %s", self.worker_id, err)

    def _status_line(self) -> None:
        now = time.monotonic()
        if now - self._last_status < self.config.status_interval_s:
            return
        self._last_status = now
        up = now - self.stats.started
        log.info(
            "status %s: %d done, %d failed, %d skipped, %d unsent, %d leases lost, up %.0fs, %s",
            self.worker_id,
            self.stats.done,
            self.stats.failed,
            self.stats.skipped,
            len(self.outbox),
            self.stats.lost_leases,
            up,
            "server away" if self._away_since is not None else "server ok",
        )


def _host_name() -> str:
    """This machine's name as the protocol allows it (``[A-Za-z0-9._:-]``)."""
    name = re.sub(r"[^A-Za-z0-9._:-]", "-", socket.gethostname())[:128]
    return name or "host"
