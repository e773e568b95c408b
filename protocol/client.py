"""HTTP client of the modgait v1 API (docs/api.md), used by workers, task
managers, the command line and the tests.

One `ApiClient` wraps one `requests.Session` (connection reuse), sends the bearer token,
applies timeouts, and retries with exponential backoff and jitter when the server cannot be
reached or answers 503 (store unreachable). Every non-2xx answer becomes an `ApiError`
carrying the HTTP status and the protocol's error `code` and `message`; a server that stays
unreachable after the retries raises `ServerUnavailable`, a subclass, so callers that must
keep going (workers) can catch exactly that and back off further.

Requests that are not idempotent (creating a run, claiming jobs) are retried only when the
request certainly never reached the server (connection refused), never after a read timeout.

An `ApiClient` is not thread-safe (neither is `requests.Session`); give each thread its own.
"""

from __future__ import annotations

import json as json_module  # `json` is a keyword argument of ApiClient.request
import logging
import os
import random
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import requests

__all__ = [
    "DEFAULT_SERVER",
    "ApiClient",
    "ApiError",
    "MissingExtra",
    "optional_import",
    "Retry",
    "ServerUnavailable",
]

log = logging.getLogger(__name__)

DEFAULT_SERVER = "http://127.0.0.1:8642"

# Answers of a proxy in front of the server when the server itself cannot be reached.
_GATEWAY_ERRORS = frozenset({502, 504})

# Seconds added to a long poll's own wait before the client gives up on the answer.
_LONG_POLL_SLACK_S = 15.0


class ApiError(Exception):
    """The server answered with an error, or could not be reached.

    Attributes:
        status: HTTP status code (0 when there was no HTTP answer at all).
        code: the protocol's snake_case error code, e.g. ``"not_found"``, ``"lease_lost"``.
        message: a human sentence.
        details: the error's ``details`` field, if any.
    """

    def __init__(self, status: int, code: str, message: str, details: Any = None) -> None:
        super().__init__(f"{status} {code}: {message}")
        self.status = status
        self.code = code
        self.message = message
        self.details = details


class ServerUnavailable(ApiError):
    """The server could not be reached, or kept answering 503 (or a proxy in front of it
    502/504), after all retries."""


@dataclass(frozen=True)
class Retry:
    """Retry policy: up to `attempts` tries in all, sleeping `base_s * 2**k` (capped at
    `max_s`) between them, with full jitter so that many workers do not return in step."""

    attempts: int = 4
    base_s: float = 0.5
    max_s: float = 10.0

    def delay(self, attempt: int, rng: random.Random | None = None) -> float:
        """Sleep before retry number `attempt` (0-based): uniform in [d/2, d]."""
        ceiling = min(self.max_s, self.base_s * (2**attempt))
        return (rng or random).uniform(ceiling / 2, ceiling)


NO_RETRY = Retry(attempts=1)


class ApiClient:
    """Client of one modgait server.

    Args:
        server: base URL, e.g. ``http://10.0.0.5:8642`` (default `$MODGAIT_SERVER`).
        token: bearer token (default `$MODGAIT_TOKEN`); None sends no Authorization header.
        timeout_s: read timeout for ordinary requests (long polls add their own wait).
        connect_timeout_s: TCP connect timeout.
        retry: policy for connection errors and 503 answers.
    """

    def __init__(
        self,
        server: str | None = None,
        token: str | None = None,
        *,
        timeout_s: float = 30.0,
        connect_timeout_s: float = 5.0,
        retry: Retry | None = None,
    ) -> None:
        server = server or os.environ.get("MODGAIT_SERVER") or DEFAULT_SERVER
        if not server.startswith(("http://", "https://")):
            server = "http://" + server
        self.server = server.rstrip("/")
        self.base = self.server + "/api/v1"
        token = token if token is not None else os.environ.get("MODGAIT_TOKEN")
        self.timeout_s = timeout_s
        self.connect_timeout_s = connect_timeout_s
        self.retry = retry or Retry()
        self._token = token
        self._session = requests.Session()
        self._session.headers["Accept"] = "application/json"
        self._session.headers["User-Agent"] = "modgait-client"
        if token:
            self._session.headers["Authorization"] = f"Bearer {token}"

    # -- plumbing ---------------------------------------------------------------------

    def close(self) -> None:
        self._session.close()

    def clone(self) -> ApiClient:
        """A new client to the same server with the same token, timeouts and retry policy,
        e.g. for another thread (a requests session is not to be shared between threads)."""
        return ApiClient(
            self.server,
            self._token or "",
            timeout_s=self.timeout_s,
            connect_timeout_s=self.connect_timeout_s,
            retry=self.retry,
        )

    def __enter__(self) -> ApiClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"ApiClient({self.server!r})"

    def request(
        self,
        method: str,
        path: str,
        *,
        json: Any = None,
        params: dict[str, Any] | None = None,
        data: bytes | None = None,
        headers: dict[str, str] | None = None,
        idempotent: bool = True,
        read_timeout_s: float | None = None,
        retry: Retry | None = None,
        stream: bool = False,
    ) -> requests.Response:
        """Send one request to `/api/v1{path}` and return the 2xx response.

        Raises:
            ApiError: the server answered 4xx/5xx (other than a 503 that retries cured).
            ServerUnavailable: no answer (or only 503s, or a proxy's 502/504) after the retries.
        """
        policy = retry or self.retry
        url = self.base + path
        if params:
            params = {k: v for k, v in params.items() if v is not None}
        timeout = (self.connect_timeout_s, read_timeout_s or self.timeout_s)
        send = {"json": json, "params": params, "data": data, "headers": headers, "timeout": timeout,
                "stream": stream}
        last: ApiError | None = None
        for attempt in range(policy.attempts):
            if attempt:
                pause = policy.delay(attempt - 1)
                log.debug("retrying %s %s in %.2fs (%s)", method, path, pause, last)
                time.sleep(pause)
            resp, last = self._attempt(method, url, send, idempotent)
            if resp is not None:
                return resp
        assert last is not None
        raise last

    def _attempt(self, method: str, url: str, send: dict[str, Any],
                 idempotent: bool) -> tuple[requests.Response | None, ServerUnavailable | None]:
        """One try: ``(the 2xx response, None)``, or ``(None, the outage)`` when another try
        may cure it; raises what no retry can."""
        try:
            resp = self._session.request(method, url, **send)
        except (requests.ConnectionError, requests.exceptions.ChunkedEncodingError) as exc:
            # A refused connection never reached the server, so even a non-idempotent
            # request is safe to repeat; a connection dropped mid-answer is not. (An
            # answer cut off mid-body, a server killed while sending it, is the latter.)
            refused = isinstance(exc, requests.ConnectionError) and _is_refused(exc)
            last = ServerUnavailable(0, "unreachable", f"cannot reach {self.server}: {_short(exc)}")
            if idempotent or refused:
                return None, last
            raise last from exc
        except requests.Timeout as exc:
            last = ServerUnavailable(0, "timeout", f"{self.server} did not answer in time")
            if idempotent:
                return None, last
            raise last from exc
        if resp.status_code == 503:
            err = _error_from(resp)
            return None, ServerUnavailable(err.status, err.code, err.message, err.details)
        if resp.status_code in _GATEWAY_ERRORS:
            # a reverse proxy (TLS in front, docs/deploy.md) whose server is away: the same
            # outage as no answer at all; after a 504 the request may have run, so only
            # idempotent requests are repeated
            err = _error_from(resp)
            last = ServerUnavailable(err.status, err.code, err.message, err.details)
            if idempotent:
                return None, last
            raise last
        if resp.status_code >= 400:
            raise _error_from(resp)
        return resp, None

    def _json(self, method: str, path: str, **kw: Any) -> Any:
        resp = self.request(method, path, **kw)
        try:
            return resp.json()
        except ValueError as exc:
            raise ApiError(resp.status_code, "bad_response", f"{path}: answer is not JSON") from exc

    def _pages(self, path: str, key: str, params: dict[str, Any]) -> Iterator[dict[str, Any]]:
        cursor = None
        while True:
            page = self._json("GET", path, params={**params, "cursor": cursor})
            yield from page[key]
            cursor = page.get("next_cursor")
            if not cursor:
                return

    # -- health -----------------------------------------------------------------------

    def health(self) -> dict[str, Any]:
        return self._json("GET", "/health")

    # -- runs -------------------------------------------------------------------------

    def create_run(self, spec: dict[str, Any]) -> dict[str, Any]:
        """POST /runs with a run spec (name, problem, algorithm, budget, trials, aggregate, seed)."""
        return self._json("POST", "/runs", json=spec, idempotent=False)

    def list_runs(
        self, status: str | None = None, limit: int = 100, cursor: str | None = None,
        tag: str | None = None, archived: bool = False,
    ) -> dict[str, Any]:
        """A page of runs, newest first; archived runs only with ``archived=True``."""
        return self._json(
            "GET", "/runs", params={"status": status, "limit": limit, "cursor": cursor, "tag": tag,
                                    "archived": "true" if archived else None},
        )

    def iter_runs(
        self, status: str | None = None, page_size: int = 100, tag: str | None = None, archived: bool = False
    ) -> Iterator[dict[str, Any]]:
        """Every run, newest first; archived runs only with ``archived=True``."""
        return self._pages("/runs", "runs", {"status": status, "limit": page_size, "tag": tag,
                                             "archived": "true" if archived else None})

    def get_run(self, run_id: str) -> dict[str, Any]:
        return self._json("GET", f"/runs/{_seg(run_id)}")

    def patch_run(
        self, run_id: str, *, status: str | None = None, generation: int | None = None,
        tags: Sequence[str] | None = None, note: str | None = None, archived: bool | None = None,
    ) -> dict[str, Any]:
        """PATCH what is given: ``tags`` replace the run's, ``note=""`` clears it."""
        given = {"status": status, "generation": generation, "tags": None if tags is None else list(tags),
                 "note": note, "archived": archived}
        return self._json("PATCH", f"/runs/{_seg(run_id)}", json={k: v for k, v in given.items() if v is not None})

    def delete_run(self, run_id: str) -> list[str]:
        """Delete a closed run for good (with its evaluations, artifacts and validations);
        returns the ids of the runs removed."""
        return self._json("DELETE", f"/runs/{_seg(run_id)}", params={"confirm": run_id}, idempotent=False)["deleted"]

    def importance(self, run_id: str) -> dict[str, Any]:
        """The run's parameter importance (fANOVA): ``{"method", "evaluations", "done",
        "seed", "parameters": [{"name", "unit", "index", "importance"}]}``, most important
        first; ApiError 409 ``too_few_evaluations`` while it has too few done evaluations."""
        return self._json("GET", f"/runs/{_seg(run_id)}/importance")

    def history(self, run_id: str) -> list[dict[str, Any]]:
        return self._json("GET", f"/runs/{_seg(run_id)}/history")["generations"]

    def failures(self, run_id: str) -> dict[str, Any]:
        """Why the run's evaluations failed: ``{"failed", "examined", "errors": [{"message",
        "trials", "evaluations", "example_evaluation_id"}]}`` (docs/api.md)."""
        return self._json("GET", f"/runs/{_seg(run_id)}/failures")

    def front(self, run_id: str) -> dict[str, Any]:
        """A multi-objective run's Pareto front: ``{"objectives", "evaluations", "front_size",
        "points": [{"evaluation_id", "index", "generation", "fitnesses", "front"}]}``
        (docs/api.md); ``ApiError`` 409 ``single_objective`` for a run of one objective."""
        return self._json("GET", f"/runs/{_seg(run_id)}/front")

    def best(self, run_id: str) -> dict[str, Any] | None:
        """The run's best evaluation, or None while none is done (the run must exist:
        ApiError 404 otherwise)."""
        resp = self.request("GET", f"/runs/{_seg(run_id)}/best")
        if resp.status_code == 204:
            return None
        try:
            return resp.json()
        except ValueError as exc:
            raise ApiError(resp.status_code, "bad_response", f"/runs/{run_id}/best: answer is not JSON") from exc

    def export(self, run_id: str, fmt: str = "jsonl") -> Iterator[bytes]:
        """Stream every evaluation of a run as CSV or JSON lines, chunk by chunk."""
        resp = self.request(
            "GET", f"/runs/{_seg(run_id)}/export", params={"format": fmt}, stream=True
        )
        try:
            yield from resp.iter_content(chunk_size=65536)
        finally:
            resp.close()

    def iter_export(self, run_id: str) -> Iterator[dict[str, Any]]:
        """Every evaluation of a run (with its trials' metrics), parsed line by line from
        the streamed JSON-lines export, so a large run is never held whole."""
        resp = self.request(
            "GET", f"/runs/{_seg(run_id)}/export", params={"format": "jsonl"}, stream=True
        )
        try:
            for line in resp.iter_lines(chunk_size=65536):
                if line.strip():
                    yield json_module.loads(line)
        finally:
            resp.close()

    def dataframe(self, run_id: str, per: str = "evaluation") -> Any:
        """A run's results as a pandas DataFrame (needs the optional extra:
        ``pip install 'modgait[data]'``).

        ``per="evaluation"``: one row per evaluation (fitness, each trial's fitness and
        seed, the parameters under their names: ``run["parameters"]``), the columns of
        the server's CSV export.
        ``per="trial"``: one row per trial with every scalar metric the worker recorded
        (``m_distance``, ``m_energy_j``, ...), the columns of ``modgait runs export``.
        ``per="held-out"``: one row per held-out trial of the run's validations (``validate``).
        See protocol/tables.py for the columns.
        """
        from modgait.protocol import tables

        if per not in ("evaluation", "trial", "held-out"):
            raise ValueError(f"per must be 'evaluation', 'trial' or 'held-out', not {per!r}")
        pd = optional_import("pandas")
        if per == "held-out":
            objectives = tables.run_objective_names(self.get_run(run_id))
            return pd.DataFrame(list(tables.held_out_rows(self.validations(run_id), objectives)),
                                columns=tables.held_out_columns(objectives))
        run = self.get_run(run_id)
        evaluations = self.iter_export(run_id) if per == "trial" else self.iter_evaluations(run_id, fields="summary")
        columns, rows = tables.run_table(run, evaluations, per)
        return pd.DataFrame(rows, columns=columns)

    def validate(self, run_id: str, top: int = 1, trials: int | None = None,
                 problem_patch: dict[str, Any] | None = None) -> dict[str, Any]:
        """POST /runs/{id}/validations: re-evaluate the closed run's best `top` vectors on
        `trials` held-out trials each (default three evaluations' worth), through the workers,
        on the run's problem with `problem_patch` merged in (e.g. other ground; default none).
        Idempotent: the same (top, trials, problem) again returns that validation. Returns the Validation."""
        body: dict[str, Any] = {"top": int(top)}
        if trials is not None:
            body["trials"] = int(trials)
        if problem_patch:
            body["problem_patch"] = problem_patch
        return self._json("POST", f"/runs/{_seg(run_id)}/validations", json=body)

    def validations(self, run_id: str) -> list[dict[str, Any]]:
        """The run's validations, oldest first, with their held-out trials and scores."""
        return self._json("GET", f"/runs/{_seg(run_id)}/validations")["validations"]

    # -- evaluations ------------------------------------------------------------------

    def post_evaluations(
        self, run_id: str, generation: int, batch_key: str, params: Sequence[Sequence[float]],
        prune_below: float | None = None,
    ) -> list[str]:
        """Post one batch of parameter vectors; idempotent per `batch_key`. Returns the ids.
        With `prune_below` (runs with aggregate min), an evaluation is pruned once one of its
        trials scores below it (docs/api.md, "Pruning")."""
        body: dict[str, Any] = {
            "generation": generation,
            "batch_key": batch_key,
            "params": [[float(x) for x in vec] for vec in params],
        }
        if prune_below is not None:
            body["prune_below"] = float(prune_below)
        return self._json("POST", f"/runs/{_seg(run_id)}/evaluations", json=body)["ids"]

    def list_evaluations(
        self,
        run_id: str,
        *,
        generation: int | None = None,
        status: str | None = None,
        sort: str | None = None,
        limit: int = 100,
        cursor: str | None = None,
        fields: str | None = None,
    ) -> dict[str, Any]:
        """One page of a run's evaluations; ``fields="summary"`` leaves out trial metrics."""
        params = {
            "generation": generation,
            "status": status,
            "sort": sort,
            "limit": limit,
            "cursor": cursor,
            "fields": fields,
        }
        return self._json("GET", f"/runs/{_seg(run_id)}/evaluations", params=params)

    def iter_evaluations(
        self,
        run_id: str,
        *,
        generation: int | None = None,
        status: str | None = None,
        sort: str | None = "index",
        page_size: int = 1000,
        fields: str | None = None,
    ) -> Iterator[dict[str, Any]]:
        params = {
            "generation": generation,
            "status": status,
            "sort": sort,
            "limit": page_size,
            "fields": fields,
        }
        return self._pages(f"/runs/{_seg(run_id)}/evaluations", "evaluations", params)

    def get_evaluation(self, evaluation_id: str) -> dict[str, Any]:
        return self._json("GET", f"/evaluations/{_seg(evaluation_id)}")

    def wait_evaluations(
        self, ids: Sequence[str], timeout_s: float = 30.0, fields: str | None = None
    ) -> dict[str, Any]:
        """Long poll: returns ``{"done": [Evaluation], "pending": [id]}`` as soon as all are
        done, at the latest after `timeout_s` (the server caps it at 60).
        ``fields="summary"`` leaves out trial metrics."""
        timeout_s = max(0.0, min(60.0, timeout_s))
        body: dict[str, Any] = {"ids": list(ids), "timeout_s": timeout_s}
        if fields is not None:
            body["fields"] = fields
        return self._json(
            "POST",
            "/evaluations/wait",
            json=body,
            read_timeout_s=timeout_s + _LONG_POLL_SLACK_S,
        )

    # -- jobs (worker side) -----------------------------------------------------------

    def claim_jobs(
        self,
        worker_id: str,
        max_jobs: int = 1,
        wait_s: float = 20.0,
        run_id: str | None = None,
        host: str | None = None,
        plugins: list[str] | None = None,
    ) -> dict[str, Any]:
        """Long poll for up to `max_jobs` jobs (wait capped at 30 s); with `plugins` (the
        "kind:name" plugins this worker can run) only jobs of runs it can run.

        Returns ``{"jobs": [Job], "retry_after_s": float | None}``; ``retry_after_s`` is set
        when a busy server answered early and asks the worker to wait before claiming again.
        """
        wait_s = max(0.0, min(30.0, float(wait_s)))
        body: dict[str, Any] = {"worker_id": worker_id, "max_jobs": int(max_jobs), "wait_s": wait_s}
        if run_id is not None:
            body["run_id"] = run_id
        if host is not None:
            body["host"] = host
        if plugins is not None:
            body["plugins"] = list(plugins)
        # Not idempotent: a repeated claim whose first answer was lost would strand jobs
        # until their lease expires, so only refused connections are retried here.
        answer = self._json(
            "POST",
            "/jobs/claim",
            json=body,
            idempotent=False,
            read_timeout_s=wait_s + _LONG_POLL_SLACK_S,
        )
        return {
            "jobs": list(answer.get("jobs") or []),
            "retry_after_s": answer.get("retry_after_s"),
        }

    def heartbeat(self, job_id: str, worker_id: str, lease_token: str) -> dict[str, Any]:
        """Extend a job's lease (``lease_token``: the secret its claim's Job carries).
        Raises ApiError 409 when the lease was lost."""
        body = {"worker_id": worker_id, "lease_token": lease_token}
        return self._json("POST", f"/jobs/{_seg(job_id)}/heartbeat", json=body)

    def post_result(self, job_id: str, body: dict[str, Any]) -> bool:
        """Post a job's result body (`worker_id` + `lease_token` + `fitness`/`metrics`/
        `wall_time_s`, or `worker_id` + `lease_token` + `error`). Idempotent on the server;
        returns whether it was accepted. Raises ApiError 400 `invalid_fitnesses` when the
        body's `fitnesses` do not fit the job's run (nothing stored, the lease kept)."""
        return bool(self._json("POST", f"/jobs/{_seg(job_id)}/result", json=body)["accepted"])

    def post_results(self, worker_id: str, results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
        """Post several results in one request (`/jobs/results`; each item is `job_id` plus
        the fields of `post_result`'s body without `worker_id`, its `lease_token` included). Idempotent on the server.
        Returns each item's outcome: ``{"job_id", "accepted", "error": None | {"code",
        "message"}}`` (`not_found` or `lease_lost` for a result that can never be stored;
        `invalid_fitnesses` for one whose `fitnesses` do not fit its run: nothing of it is
        stored and its lease is kept, so it may be posted again corrected)."""
        body = {"worker_id": worker_id, "results": list(results)}
        return self._json("POST", "/jobs/results", json=body)["results"]

    def worker_exit(self, worker_id: str) -> dict[str, Any]:
        """Tell the server this worker stops (it is then no longer listed as alive). One
        try with a short timeout: a stopping worker does not wait for an absent server."""
        resp = self.request("POST", "/workers/exit", json={"worker_id": worker_id}, retry=NO_RETRY, read_timeout_s=5.0)
        return resp.json()

    def list_workers(self) -> list[dict[str, Any]]:
        """Every worker, following the pages of `/workers`."""
        workers, cursor = [], None
        while True:
            page = self._json("GET", "/workers", params={"cursor": cursor} if cursor else None)
            workers += page["workers"]
            cursor = page.get("next_cursor")
            if not cursor:
                return workers

    def workers_overview(self) -> dict[str, Any]:
        """``{"workers": [...], "waiting": [...]}``: the workers, and the runs whose work
        waits because no live worker has their plugins."""
        return self._json("GET", "/workers")

    # -- artifacts --------------------------------------------------------------------

    def put_artifact(
        self, run_id: str, name: str, data: bytes, content_type: str
    ) -> dict[str, Any]:
        resp = self.request(
            "PUT",
            f"/runs/{_seg(run_id)}/artifacts/{_seg(name)}",
            data=data,
            headers={"Content-Type": content_type},
            read_timeout_s=max(self.timeout_s, 120.0),
        )
        try:
            return resp.json()
        except ValueError:
            return {}

    def get_artifact(self, run_id: str, name: str) -> tuple[bytes, str]:
        """Returns (bytes, content type)."""
        resp = self.request("GET", f"/runs/{_seg(run_id)}/artifacts/{_seg(name)}")
        return resp.content, resp.headers.get("Content-Type", "application/octet-stream")

    def list_artifacts(self, run_id: str) -> list[dict[str, Any]]:
        return self._json("GET", f"/runs/{_seg(run_id)}/artifacts")["artifacts"]


class MissingExtra(ImportError):
    """An optional dependency (pandas, pyarrow) is not installed."""


def optional_import(module: str) -> Any:
    """Import an optional dependency, or say which extra installs it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtra(
            f"{module} is not installed; it comes with modgait's data extra: "
            f"pip install 'modgait[data]' (or pip install {module})"
        ) from exc


def _seg(value: str) -> str:
    """Quote one path segment so an id can never change which endpoint is hit."""
    return requests.utils.quote(str(value), safe="")


def _is_refused(exc: requests.ConnectionError) -> bool:
    """True when the request certainly never reached the server."""
    if isinstance(exc, requests.ConnectTimeout):
        return True
    # urllib3 reports the errno only inside its message, not as a typed cause.
    text = str(exc)
    return "Connection refused" in text or "Errno 111" in text or "Failed to resolve" in text


def _short(exc: BaseException) -> str:
    text = str(exc)
    return text if len(text) <= 200 else text[:197] + "..."


def _error_from(resp: requests.Response) -> ApiError:
    """Turn an error answer into an ApiError, tolerating bodies that are not the protocol's."""
    code, message, details = _default_code(resp.status_code), resp.reason or "error", None
    try:
        body = resp.json()
    except ValueError:
        body = None
    if isinstance(body, dict) and isinstance(body.get("error"), dict):
        err = body["error"]
        code = str(err.get("code") or code)
        message = str(err.get("message") or message)
        details = err.get("details")
    elif resp.text:
        message = _short(resp.text.strip())
    return ApiError(resp.status_code, code, message, details)


def _default_code(status: int) -> str:
    return {
        400: "bad_request",
        401: "unauthorized",
        404: "not_found",
        409: "conflict",
        413: "too_large",
        503: "unavailable",
    }.get(status, "http_error")
