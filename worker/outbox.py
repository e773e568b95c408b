"""Results computed but not yet delivered to the server.

A worker never throws away a result it could still deliver: when the server is away the
result waits here (in memory, in order) and is posted on the next flush. Results travel in
batches (``POST /jobs/results``, one request and one store transaction for many), and each
item's outcome comes back on its own.

Retrying is the client's job (connection errors, 503) and the worker loop's (backing off
while the server is away); the outbox only decides what happens to a result the server
answered about. A request whose body the server refuses (400: e.g. metrics the server does
not accept; 413: too large) is not retried as it was: the batch is split until the refused
result is alone, then that result goes down one step, without its metrics and finally as an
error naming the refusal, so the trial is recorded (as failed at worst) instead of hanging
until its lease ends. A result whose ``fitnesses`` do not fit its run (an item answered
``invalid_fitnesses``: nothing stored, the lease kept) is sent again once, at once, as an
error naming the refusal: a failed attempt the server retries elsewhere.
"""

from __future__ import annotations

import logging
import time
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Any

from modgait.protocol.client import ApiClient, ApiError, ServerUnavailable
from modgait.protocol.wire import INVALID_FITNESSES, MAX_ERROR_CHARS, MAX_JOBS_PER_CLAIM

log = logging.getLogger(__name__)

# Answers about the request body itself rather than the server's state.
_BODY_REFUSED = {400, 413}


@dataclass
class _Item:
    body: dict[str, Any]  # job_id + lease_token + fitness/metrics/wall_time_s, or job_id + lease_token + error
    label: str
    added: float
    refusals: int = 0  # how many times the server refused this result's body


@dataclass
class FlushReport:
    posted: int = 0
    dropped: int = 0
    server_away: bool = False


def degrade(body: dict[str, Any], refusals: int, reason: str) -> dict[str, Any] | None:
    """The next smaller form of a refused result: without metrics, then as an error that
    says why; None when even that was refused."""
    if refusals == 1 and body.get("metrics"):
        return {k: v for k, v in body.items() if k != "metrics"} | {
            "metrics": {"metrics_dropped": f"the server refused the full result ({reason})"}
        }
    if "error" not in body:
        return as_error(body, reason)
    return None


def as_error(body: dict[str, Any], reason: str) -> dict[str, Any]:
    """A refused result as an error naming the refusal: a failed attempt of the trial."""
    error = f"the server refused this trial's result: {reason}"[:MAX_ERROR_CHARS]
    return {"job_id": body["job_id"], "lease_token": body["lease_token"], "error": error}


class Outbox:
    """Results waiting for delivery, oldest first.

    Args:
        batch: the most results posted in one request.
    """

    def __init__(self, batch: int = MAX_JOBS_PER_CLAIM) -> None:
        self._items: OrderedDict[str, _Item] = OrderedDict()
        self.batch = max(1, min(batch, MAX_JOBS_PER_CLAIM))

    def __len__(self) -> int:
        return len(self._items)

    def add(self, job: dict[str, Any], body: dict[str, Any], label: str = "") -> None:
        """Queue ``body`` (the trial's outcome) as the result of ``job``, with the secret of
        its lease, without which the server refuses it."""
        item = {"job_id": job["job_id"], "lease_token": job["lease_token"], **body}
        self._items[job["job_id"]] = _Item(item, label, time.monotonic())

    def oldest_age(self) -> float:
        """Seconds the oldest waiting result has waited (0 when empty)."""
        if not self._items:
            return 0.0
        return time.monotonic() - next(iter(self._items.values())).added

    def flush(self, client: ApiClient, worker_id: str) -> FlushReport:
        """Post every waiting result; stops at the first sign that the server is away.

        A request the server fails on (5xx) or whose body it refuses (400/413) is split in
        halves until the result at fault is alone: a server error on one result keeps it
        for later without holding up the others, a refused one goes down a step (`degrade`).

        Raises:
            ApiError: an answer that is about this worker rather than a result (401/403:
                e.g. a changed token); the results are kept and the caller decides.
        """
        report = FlushReport()
        ids = list(self._items)
        todo = deque(ids[i : i + self.batch] for i in range(0, len(ids), self.batch))
        while todo:
            chunk = [job_id for job_id in todo.popleft() if job_id in self._items]
            if not chunk:
                continue
            try:
                outcomes = client.post_results(worker_id, [self._items[j].body for j in chunk])
            except ServerUnavailable as err:
                log.warning("server away, %d result(s) kept for later: %s", len(self._items), err.message)
                report.server_away = True
                return report
            except ApiError as err:
                if err.status < 500 and err.status not in _BODY_REFUSED:
                    raise
                if len(chunk) > 1:
                    half = len(chunk) // 2
                    todo.extendleft([chunk[half:], chunk[:half]])
                elif err.status >= 500:
                    # the server failed on this one (a bug, an overloaded proxy): it may well
                    # take it later, so keep it, post the others, and back off as if away
                    log.warning("server error on the result of job %s, kept: %s", chunk[0], err)
                    report.server_away = True
                else:
                    self._refused(chunk[0], err, report)
                    todo.appendleft(chunk)  # its smaller form, at once
                continue
            again = [outcome["job_id"] for outcome in outcomes if self._settled(outcome, report)]
            if again:
                todo.appendleft(again)  # their error form, at once
        return report

    def _settled(self, outcome: dict[str, Any], report: FlushReport) -> bool:
        """Take the server's answer about one result. True when the result is to be posted
        again at once in another form (its fitnesses did not fit its run)."""
        job_id = outcome["job_id"]
        error = outcome.get("error") or {}
        if error.get("code") == INVALID_FITNESSES and job_id in self._items and "error" not in self._items[job_id].body:
            # the simulation gave values the run does not take (a plugin's objectives are
            # not the run's): the lease is still ours, so record the trial as a failed
            # attempt naming why, once, rather than leaving it to its lease or retrying it
            item = self._items[job_id]
            log.warning("result of job %s %s refused (%s): sending it as an error", job_id, item.label,
                        error.get("message"))
            item.body = as_error(item.body, f"{error.get('code')}: {error.get('message')}")
            return True
        item = self._items.pop(job_id, None)
        if item is None:
            return False
        if outcome.get("error"):
            # not_found / lease_lost: this result can never be stored (the job went to
            # another worker after the lease expired, or is gone)
            error = outcome["error"]
            log.warning("result of job %s %s dropped: %s (%s)", job_id, item.label, error.get("message"), error.get("code"))
            report.dropped += 1
            return False
        body = item.body
        kind = "error" if "error" in body else f"fitness {body.get('fitness'):.6g}"
        accepted = "" if outcome.get("accepted") else " (not accepted: already done)"
        log.info("posted job %s %s: %s%s", job_id, item.label, kind, accepted)
        report.posted += 1
        return False

    def _refused(self, job_id: str, err: ApiError, report: FlushReport) -> None:
        item = self._items[job_id]
        item.refusals += 1
        smaller = degrade(item.body, item.refusals, f"{err.status} {err.message}")
        if smaller is None:
            log.error("result of job %s %s dropped: the server refuses it (%s)", job_id, item.label, err)
            del self._items[job_id]
            report.dropped += 1
            return
        what = "without metrics" if "metrics" in smaller else "as an error"
        log.warning("result of job %s %s refused (%s): sending it %s", job_id, item.label, err, what)
        item.body = smaller

    def flush_until(self, client: ApiClient, worker_id: str, deadline_s: float, pause_s: float = 1.0) -> bool:
        """Keep flushing until empty or `deadline_s` seconds passed; True when empty."""
        end = time.monotonic() + deadline_s
        while self._items:
            if not self.flush(client, worker_id).server_away or not self._items:
                continue
            if time.monotonic() + pause_s > end:
                break
            time.sleep(pause_s)
        return not self._items
