"""Differential fuzz of the store backends: SQLite and MongoDB (mongomock; a live server
with ``MODGAIT_TEST_MONGO_URI``) driven by one random sequence of store operations, and
compared after every step.

Both backends implement one contract (``server.store.base``, ``server.store.rules``,
``docs/api.md``), partly by separate code. Each seed of ``SEEDS`` drives both with the same
``STEPS`` operations (``random.Random(seed)``: deterministic, no flakiness; plus the clock
ticks ``next_ops`` puts before some), each sent to one of ``PROCESSES`` store objects on
the backend's database (server processes, each with its own caches): runs created,
batches posted (new, re-posted with their ``batch_key``, reused with other vectors, of
the wrong dimension, to closed runs), finished evaluations inserted, claims (by run, by
plugins, of a legacy pool, of an empty pool: a bare sweep of expired leases), heartbeats,
results one at a time and in batches (fitnesses, errors, duplicates, unknown jobs, late
results after a lease expired, results from workers that do not hold the job), run
status and generation patches, paged listings of runs and evaluations followed cursor by
cursor (and forged cursors), reads by id, exports in chunks, ``has_claimable``,
artifacts, the legacy API's runs, run numbers and results, and the clock moved on (to
just before, at and past a lease's end). ``max_attempts`` (1-3) and the share of error
results vary with the seed. After every step the two answers (a value, or the error's
class, code and message) must be equal, and after every step that may write so must the
whole state each store answers: every run, every evaluation with its trials, each run's
history, best and artifacts, the workers, and the ``has_claimable`` hints.

Normalisation: both stores read one fake clock, so times compare as they are; ids are
random uuids in production, and here both backends draw them from a counter of their own
(the ``new_id`` of each backend's modules is replaced), so they are equal too and orders
that break ties by id (runs listed newest first, a worker's ``current_job``) compare
exactly. Fitnesses are dyadic fractions, so sums and means are exact in both databases
whatever summation each uses.

A failure names the seed, the step, the first differing path and the operations that led
there. Left out, each because the backends differ there by design (docs/api.md says so):
clock steps of less than a second (``TICKS``) and two runs' batches posted at one instant
(``next_ops``). Not covered: concurrency (``test_concurrency.py``), the HTTP layer, a
crash between MongoDB's steps (``test_evaluations.py``, ``test_runs.py``), fitnesses near
the float limit (``test_evaluations.py``).
"""

from __future__ import annotations

import itertools
import os
import random
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
from modgait.server.store import Store, StoreError, TrialOutcome, open_store
from modgait.server.store.legacy import legacy_pool
from modgait.server.store.mongo import MongoStore

from tests.server.store.conftest import FakeClock, make_store, run_spec

SEEDS = tuple(range(12))
LIVE_SEEDS = SEEDS[:3]
STEPS = 120
LEASE_S = 10.0

WORKERS = ("labA-101-0", "labA-101-1", "labB-202-0")
PLUGIN = "controller:cpg"
# dyadic fractions: every sum and mean of a few of them is exact, in SQL and in Python
FITNESSES = (-1.5, 0.0, 0.25, 0.25, 1.0, 2.5)
VALUES = (-1.0, -0.5, 0.0, 0.5, 1.0)
# from just after a claim to well past two leases, in whole seconds: MongoDB sweeps expired
# leases at most once per min(1 s, lease / 4) per process (docs/api.md, docs/scale.md), so a
# lease that ends less than a second after a sweep is reclaimed by the next claim on SQLite
# and only by a claim up to a second later on MongoDB. Whole seconds leave that out.
TICKS = (1, 2, 5, int(LEASE_S) - 1, int(LEASE_S), int(LEASE_S) + 1, 2 * int(LEASE_S) + 3)
UNKNOWN = "f" * 32
STATUSES = ("created", "running", "finished", "cancelled", "failed")
EVAL_STATUSES = ("pending", "running", "done", "failed", "cancelled")


# ---------------------------------------------------------------- the stores
def _id_counter() -> Callable[[], str]:
    """Ids as the backends make them (32 hex digits), from a counter: two stores given the
    same operations make the same ids."""
    counter = itertools.count(1)
    return lambda: f"{next(counter):032x}"


def attempts_of(seed: int) -> int:
    """The stores' ``max_attempts`` for a seed: 1, 2 or 3 (a first error or expiry fails the
    trial; or the trial is handed back once or twice first)."""
    return (2, 3, 2, 1)[seed % 4]


# a backend as several server processes: store objects on one database, each with its own
# caches (SQLite's run constants; MongoDB's problems and sweep throttle)
Processes = list[Store]
PROCESSES = 2


@pytest.fixture
def pair(tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[..., tuple[Processes, Processes, FakeClock]]]:
    """``pair(max_attempts, other)``: SQLite and ``other`` (``mongomock``, or ``mongo``: the
    live MongoDB of the contract suite), each as ``PROCESSES`` store objects on one
    database, all on one fake clock; each backend's ids come from one counter."""
    cleanups: list[Callable[[], None]] = []

    def make(max_attempts: int, other: str = "mongomock") -> tuple[Processes, Processes, FakeClock]:
        sqlite_ids, mongo_ids = _id_counter(), _id_counter()
        for module in ("modgait.server.store.sqlite.base", "modgait.server.store.sqlite.evaluations"):
            monkeypatch.setattr(f"{module}.new_id", sqlite_ids)
        for module in ("modgait.server.store.mongo.base", "modgait.server.store.mongo.evaluations"):
            monkeypatch.setattr(f"{module}.new_id", mongo_ids)
        # lease secrets too: both backends hand out the same ones for the same claims
        monkeypatch.setattr("modgait.server.store.sqlite.jobs.new_lease_token", _id_counter())
        monkeypatch.setattr("modgait.server.store.mongo.jobs.new_lease_token", _id_counter())
        clock = FakeClock()
        kwargs: dict[str, Any] = {"lease_s": LEASE_S, "max_attempts": max_attempts, "clock": clock}
        first, cleanup = make_store(other, tmp_path, **kwargs)
        cleanups.append(cleanup)
        assert isinstance(first, MongoStore)
        # the other processes share the first one's client (mongomock keeps its data there)
        mongo: Processes = [first, *(MongoStore(first._client, first._mdb.name, url=first.url, **kwargs)
                                     for _ in range(PROCESSES - 1))]  # fmt: skip
        sqlite: Processes = [open_store(f"sqlite:///{tmp_path}/{uuid.uuid4().hex[:12]}.db", **kwargs)]
        sqlite += [open_store(sqlite[0].url, **kwargs) for _ in range(PROCESSES - 1)]
        cleanups.extend(store.close for store in sqlite)
        return sqlite, mongo, clock

    yield make
    for cleanup in cleanups:
        cleanup()


# -------------------------------------------------------- the operations
Op = tuple[str, dict[str, Any]]


def _outcome(spec: dict[str, Any]) -> TrialOutcome:
    return TrialOutcome(**spec)


def _pages(fetch: Callable[[str | None], tuple[list[dict[str, Any]], str | None]]) -> list[Any]:
    """Every page of a listing, following its cursors (bounded: a cursor that never ends
    is a divergence too, shown as the last page)."""
    pages, cursor = [], None
    for _ in range(60):
        items, cursor = fetch(cursor)
        pages.append({"items": items, "next_cursor": cursor})
        if cursor is None:
            break
    return pages


def _legacy_result(store: Any, evaluation_id: str, outcome: dict[str, Any]) -> None:
    store.legacy_post_result(evaluation_id, _outcome(outcome))


OPS: dict[str, Callable[..., Any]] = {
    "create_run": lambda s, spec: s.create_run(spec),
    "add": lambda s, run_id, generation, params, batch_key: s.add_evaluations(
        run_id, generation=generation, params=params, batch_key=batch_key
    ),
    "insert_finished": lambda s, run_id, rows: s.insert_finished_evaluations(run_id, rows),
    "claim": lambda s, worker, **kw: s.claim(worker, **kw),
    "heartbeat": lambda s, job_id, worker, token: s.heartbeat(job_id, worker, token),
    "result": lambda s, job_id, worker, token, outcome: s.post_result(job_id, worker, token, _outcome(outcome)),
    "results": lambda s, worker, items: s.post_results(worker, [(j, t, _outcome(o)) for j, t, o in items]),
    "patch": lambda s, run_id, **kw: s.update_run(run_id, **kw),
    "get_run": lambda s, run_id: s.get_run(run_id),
    "list_runs": lambda s, status, limit: _pages(lambda c: s.list_runs(status=status, limit=limit, cursor=c)),
    "list_runs_cursor": lambda s, cursor: s.list_runs(cursor=cursor),
    "list_evals": lambda s, run_id, limit, **kw: _pages(
        lambda c: s.list_evaluations(run_id, limit=limit, cursor=c, **kw)
    ),
    "list_evals_cursor": lambda s, run_id, sort, cursor: s.list_evaluations(run_id, sort=sort, cursor=cursor),
    "get_evals": lambda s, ids, with_metrics: s.get_evaluations(ids, with_metrics=with_metrics),
    "statuses": lambda s, ids: s.evaluation_statuses(ids),
    "export": lambda s, run_id, chunk: list(s.iter_evaluations(run_id, chunk=chunk)),
    "claimable": lambda s, **kw: s.has_claimable(**kw),
    "best": lambda s, run_id: s.best_evaluation(run_id),
    "history": lambda s, run_id: s.history(run_id),
    "put_artifact": lambda s, run_id, name, data: s.put_artifact(run_id, name, "text/plain", data),
    "get_artifact": lambda s, run_id, name: s.get_artifact(run_id, name),
    "legacy_run": lambda s, problem, number, dimension: s.legacy_run(problem, number, dimension),
    "legacy_next": lambda s, problem: s.legacy_next_run_num(problem),
    "legacy_result": _legacy_result,
}


# operations that only read: the state after them is the state before (compared already)
READS = frozenset({"get_run", "list_runs", "list_runs_cursor", "list_evals", "list_evals_cursor", "get_evals",
                   "statuses", "export", "claimable", "best", "history", "get_artifact"})


def answer(store: Store, op: Op) -> Any:
    """What ``store`` answers to ``op``: ``("ok", value)``, ``("error", class, code,
    message)`` for the store's errors, or ``("crash", class, message)`` for any other
    exception (a bug even when both backends crash alike)."""
    name, args = op
    try:
        return ("ok", OPS[name](store, **args))
    except StoreError as exc:
        return ("error", type(exc).__name__, getattr(exc, "code", None), str(exc))
    except Exception as exc:
        return ("crash", type(exc).__name__, str(exc))


def state(store: Store, before: dict[str, Any] | None = None) -> dict[str, Any]:
    """Everything a client can read of the store, in one comparable structure. A run's
    history and best are functions of its evaluations and its record: when neither changed
    since ``before`` (this store's previous state) they are taken from there (mongomock's
    aggregations are most of the cost of a step)."""
    runs, _ = store.list_runs(limit=1000)
    out: dict[str, Any] = {
        "runs": runs, "workers": store.list_workers(),
        "claimable": [store.has_claimable(), store.has_claimable(plugins=[])],  # others: the claimable op
    }  # fmt: skip
    old_runs = {run["id"]: run for run in before["runs"]} if before else {}
    for run in runs:
        rid = run["id"]
        evaluations = list(store.iter_evaluations(rid))
        if before is not None and old_runs.get(rid) == run and before[rid]["evaluations"] == evaluations:
            derived = {key: before[rid][key] for key in ("history", "best")}
        else:
            derived = {"history": store.history(rid), "best": store.best_evaluation(rid)}
        out[rid] = {"evaluations": evaluations, **derived, "artifacts": store.list_artifacts(rid)}
    return out


def first_difference(a: Any, b: Any, path: str = "") -> tuple[str, Any, Any] | None:
    """The first path at which ``a`` and ``b`` differ, with both values there (None: equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            if key not in a or key not in b:
                return f"{path}[{key!r}]", a.get(key, "<missing>"), b.get(key, "<missing>")
            found = first_difference(a[key], b[key], f"{path}[{key!r}]")
            if found:
                return found
        return None
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            found = first_difference(x, y, f"{path}[{i}]")
            if found:
                return found
        if len(a) != len(b):
            return f"{path} (length {len(a)} vs {len(b)})", a, b
        return None
    if type(a) is not type(b) or a != b:
        return path or "(top)", a, b
    return None


# ---------------------------------------------------------------- the model
LEGACY_PROBLEMS = ("sphere", "rastrigin")


@dataclass
class Model:
    """What the stores hold, as both answered it (the answers, and the state read after
    each step), for the generator to pick plausible arguments from."""

    error_rate: float  # of the results posted: the rest are fitnesses
    runs: dict[str, dict[str, Any]] = field(default_factory=dict)  # id -> dimension, status, batch keys
    evals: list[str] = field(default_factory=list)
    jobs: dict[str, tuple[str, str | None]] = field(default_factory=dict)  # id -> status, worker_id
    posted_now: set[str] = field(default_factory=set)  # runs posted to since the clock last moved
    artifacts: set[tuple[str, str]] = field(default_factory=set)  # (run id, name) put
    last_claim: list[str] = field(default_factory=list)  # the jobs of the last claim that got any
    tokens: dict[str, str] = field(default_factory=dict)  # job id -> the secret of its last lease
    busy_runs: list[str] = field(default_factory=list)  # runs with running trials

    def learn(self, op: Op, result: Any) -> None:
        name, args = op
        if name == "tick":
            self.posted_now.clear()
        elif name == "add":
            self.posted_now.add(args["run_id"])
        if result[0] != "ok":
            return
        value = result[1]
        if name == "create_run":
            self.runs[value["id"]] = {"dimension": value["dimension"], "status": value["status"], "keys": {}, "pool": None}
        elif name == "legacy_run" and value not in self.runs:
            self.runs[value] = {"dimension": args["dimension"], "status": "created", "keys": {},
                                "pool": legacy_pool(args["problem"])}  # fmt: skip
        elif name == "claim" and value:
            self.last_claim = [job["job_id"] for job in value]
            self.tokens.update((job["job_id"], job["lease_token"]) for job in value)
        elif name == "put_artifact":
            self.artifacts.add((args["run_id"], args["name"]))
        elif name == "add" and args["batch_key"] is not None:
            self.runs[args["run_id"]]["keys"].setdefault(args["batch_key"], args["params"])

    def observe(self, state: dict[str, Any]) -> None:
        self.evals, self.jobs, self.busy_runs = [], {}, []
        for run in state["runs"]:
            self.runs[run["id"]]["status"] = run["status"]
            for ev in state[run["id"]]["evaluations"]:
                self.evals.append(ev["id"])
                self.jobs.update((t["job_id"], (t["status"], t["worker_id"])) for t in ev["trials"])
            if run["counts"]["running"]:
                self.busy_runs.append(run["id"])

    def open_runs(self, legacy: bool | None = None) -> list[str]:
        """Created or running runs (only legacy ones, or only others, when ``legacy`` says)."""
        return sorted(rid for rid, run in self.runs.items()
                      if run["status"] in ("created", "running") and legacy in (None, run["pool"] is not None))  # fmt: skip


def _vector(rng: random.Random, dimension: int) -> list[float]:
    return [rng.choice(VALUES) for _ in range(dimension)]


def _outcome_spec(rng: random.Random, m: Model) -> dict[str, Any]:
    if rng.random() < m.error_rate:
        return {"error": rng.choice(("diverged", "pybullet crashed"))}
    spec: dict[str, Any] = {"fitness": rng.choice(FITNESSES)}
    if rng.random() < 0.5:
        spec["metrics"] = {"distance": rng.choice(FITNESSES), "path": [[0, 0, 0]]}
    if rng.random() < 0.5:
        spec["wall_time_s"] = rng.choice((0.5, 1.25))
    return spec


def _pick_run(rng: random.Random, m: Model, unknown: float = 0.03, open_: float = 0.0) -> str:
    """A run (open, with probability ``open_``, when there is one), or an unknown id."""
    if not m.runs or rng.random() < unknown:
        return UNKNOWN
    if m.open_runs() and rng.random() < open_:
        return rng.choice(m.open_runs())
    return rng.choice(sorted(m.runs))


def _pick_job(rng: random.Random, m: Model) -> str:
    """Mostly a running job (held, or its lease expired); also finished ones (duplicates),
    pending ones (never claimed, or handed back) and unknown ones."""
    by_status: dict[str, list[str]] = {}
    for job_id, (status, _) in m.jobs.items():
        by_status.setdefault("finished" if status in ("done", "failed", "cancelled") else status, []).append(job_id)
    last = [job for job in m.last_claim if m.jobs.get(job, ("",))[0] == "running"]
    if last and rng.random() < 0.4:  # the jobs of one claim, in any order: siblings of an evaluation
        return rng.choice(last)
    r = rng.random()
    for kind, below in (("unknown", 0.04), ("running", 0.7), ("finished", 0.86), ("pending", 1.0)):
        if r < below and (kind == "unknown" or by_status.get(kind)):
            return f"{UNKNOWN}-0" if kind == "unknown" else rng.choice(by_status[kind])
    return rng.choice(sorted(m.jobs)) if m.jobs else f"{UNKNOWN}-0"


def _worker_for(rng: random.Random, m: Model, job_id: str) -> str:
    """Mostly the worker the job names (its holder), else any."""
    holder = m.jobs.get(job_id, ("", None))[1]
    return holder if holder is not None and rng.random() < 0.8 else rng.choice(WORKERS)


def _token_for(rng: random.Random, m: Model, job_id: str) -> str:
    """Mostly the secret of the job's last lease (which may be over), else a forged one."""
    token = m.tokens.get(job_id)
    return token if token is not None and rng.random() < 0.9 else "forged-secret"


def _lease(rng: random.Random, m: Model) -> dict[str, str]:
    """A job, a worker and a lease secret for a heartbeat or a result."""
    job = _pick_job(rng, m)
    return {"job_id": job, "worker": _worker_for(rng, m, job), "token": _token_for(rng, m, job)}


def _add(rng: random.Random, m: Model) -> Op:
    v1 = m.open_runs(legacy=False)
    run_id = rng.choice(v1) if v1 and rng.random() < 0.7 else _pick_run(rng, m, open_=0.5)
    run = m.runs.get(run_id, {"dimension": 2, "keys": {}})
    dimension = run["dimension"] + (1 if rng.random() < 0.05 else 0)  # sometimes the wrong one
    params = [_vector(rng, dimension) for _ in range(rng.choice((1, 1, 2, 3)))]
    r, batch_key = rng.random(), None
    if r < 0.3 and run["keys"]:  # a re-post: the same vectors, or (rarely) others
        batch_key = rng.choice(sorted(run["keys"]))
        if rng.random() < 0.8:
            params = run["keys"][batch_key]
    elif r < 0.7:
        batch_key = f"g{rng.randrange(1000)}"
    return "add", {"run_id": run_id, "generation": rng.randrange(3), "params": params, "batch_key": batch_key}


def _insert_finished(rng: random.Random, m: Model) -> Op:
    run_id = _pick_run(rng, m)
    dimension = m.runs.get(run_id, {"dimension": 2})["dimension"] + (1 if rng.random() < 0.05 else 0)
    rows = [(rng.randrange(3), _vector(rng, dimension), rng.choice(FITNESSES)) for _ in range(rng.randint(1, 3))]
    return "insert_finished", {"run_id": run_id, "rows": rows}


def _claim(rng: random.Random, m: Model) -> Op:
    args: dict[str, Any] = {"worker": rng.choice(WORKERS), "max_jobs": rng.choice((1, 2, 2, 3, 5))}
    r = rng.random()
    if r < 0.2:
        args["run_id"] = _pick_run(rng, m, open_=0.8)
    elif r < 0.35:  # the legacy API's workers claim per problem: mostly one with open runs
        open_pools = sorted({m.runs[rid]["pool"] for rid in m.open_runs(legacy=True)})
        args["pool"] = rng.choice(open_pools or [legacy_pool(p) for p in LEGACY_PROBLEMS])
    if rng.random() < 0.3:
        args["plugins"] = rng.choice(([], [PLUGIN], [PLUGIN, "objective:distance"]))
    if rng.random() < 0.2:
        args["host"] = rng.choice(("labA", "other-host"))
    return "claim", args


def _results(rng: random.Random, m: Model) -> Op:
    jobs = [_pick_job(rng, m) for _ in range(rng.randint(1, 5))]
    if rng.random() < 0.3:
        jobs.append(jobs[0])  # the same job twice in one batch
    worker = _worker_for(rng, m, jobs[0])
    return "results", {"worker": worker, "items": [(job, _token_for(rng, m, job), _outcome_spec(rng, m)) for job in jobs]}


def _patch(rng: random.Random, m: Model) -> Op:
    """A status and/or generation; half the time of a run with trials running (closing one
    cancels them under their workers)."""
    busy = m.busy_runs and rng.random() < 0.5
    args: dict[str, Any] = {"run_id": rng.choice(m.busy_runs) if busy else _pick_run(rng, m, open_=0.6)}
    if rng.random() < 0.85:
        args["status"] = rng.choices(STATUSES, weights=(1, 5, 1, 2, 1))[0]
    if rng.random() < 0.4:
        args["generation"] = rng.randrange(5)
    return "patch", args


def _spec(rng: random.Random) -> dict[str, Any]:
    return run_spec(
        name=f"fuzz-{rng.randrange(100)}", dimension=rng.choice((1, 2)), trials=rng.choice((1, 2, 3, 3)),
        aggregate=rng.choice(("min", "max", "mean", "median")), seed=rng.randrange(100),
        requires=[PLUGIN] if rng.random() < 0.25 else [],
    )  # fmt: skip


def _some_evals(rng: random.Random, m: Model) -> list[str]:
    ids = rng.sample(m.evals, min(len(m.evals), rng.randint(1, 4))) if m.evals else []
    if rng.random() < 0.1 or not ids:
        ids.append(UNKNOWN)
    return ids


def next_ops(rng: random.Random, m: Model) -> list[Op]:
    """The next operation, after a tick of the clock when it needs one:

    * before a batch for a run other than those posted to at this instant, always: two
      runs' batches posted at one instant are left out, because the order in which a claim
      takes their jobs is the backend's (SQLite: the order of the posts; MongoDB: by index
      in the run, (created_at, idx, trial); docs/api.md). Otherwise "oldest first" is one
      order on both;
    * before half the heartbeats, as a worker's come some time into a trial (a heartbeat at
      the instant of the claim shows nothing of what it records)."""
    op = next_op(rng, m)
    if op[0] == "add" and m.posted_now - {op[1]["run_id"]}:
        return [("tick", {"seconds": 1}), op]
    if op[0] == "heartbeat" and rng.random() < 0.5:  # as workers do: some time into a trial
        return [("tick", {"seconds": rng.choice((1, 2, 5))}), op]
    return [op]


def next_op(rng: random.Random, m: Model) -> Op:
    """One operation, chosen by weight among those that make sense now."""
    if not m.runs:
        return "create_run", {"spec": _spec(rng)}
    makers: list[tuple[int, Callable[[], Op]]] = [
        # a new run while fewer than two are open, a few more besides (each run costs every
        # state read a few queries)
        (6 if len(m.open_runs(legacy=False)) < 2 and len(m.runs) < 12 else 1 if len(m.runs) < 6 else 0,
         lambda: ("create_run", {"spec": _spec(rng)})),
        # fewer posts while many trials wait: a short queue hands a trial back to work soon
        (6 if sum(status == "pending" for status, _ in m.jobs.values()) < 8 else 2, lambda: _add(rng, m)),
        (1, lambda: _insert_finished(rng, m)),
        (14, lambda: _claim(rng, m)),
        (4, lambda: ("heartbeat", _lease(rng, m))),
        (16, lambda: ("result", {**_lease(rng, m), "outcome": _outcome_spec(rng, m)})),
        (6, lambda: _results(rng, m)),
        (9, lambda: ("tick", {"seconds": rng.choice(TICKS)})),
        # a claim of an empty pool: only the sweep of expired leases it starts with
        (2, lambda: ("claim", {"worker": rng.choice(WORKERS), "pool": "nobody-posts-here"})),
        (5, lambda: _patch(rng, m)),
        (1, lambda: ("get_run", {"run_id": _pick_run(rng, m, unknown=0.2)})),
        (1, lambda: ("list_runs", {"status": rng.choice((None, None, *STATUSES)), "limit": rng.randint(1, 3)})),
        (1, lambda: ("list_runs_cursor", {"cursor": rng.choice(("nonsense", f"1e400~{UNKNOWN}", f"-5~{UNKNOWN}"))})),
        (2, lambda: ("list_evals", {
            "run_id": _pick_run(rng, m), "limit": rng.randint(1, 4), "sort": rng.choice(("index", "fitness", "-fitness")),
            "generation": rng.choice((None, None, 0, 1)), "status": rng.choice((None, None, *EVAL_STATUSES)),
            "with_metrics": rng.random() < 0.5})),
        (1, lambda: ("list_evals_cursor", {"run_id": _pick_run(rng, m), "sort": rng.choice(("index", "fitness", "-fitness")),
                                           "cursor": rng.choice(("n~1", "0.25~0", "1e400~2", "-1e400~0", "x~1"))})),
        (1, lambda: ("get_evals", {"ids": _some_evals(rng, m), "with_metrics": rng.random() < 0.5})),
        (1, lambda: ("statuses", {"ids": _some_evals(rng, m)})),
        (1, lambda: ("export", {"run_id": _pick_run(rng, m, unknown=0.1), "chunk": rng.randint(1, 4)})),
        (1, lambda: ("claimable", {"run_id": _pick_run(rng, m, open_=0.5), "plugins": rng.choice((None, [], [PLUGIN]))})),
        (1, lambda: ("claimable", {"pool": legacy_pool(rng.choice(LEGACY_PROBLEMS))})),
        (1, lambda: ("best", {"run_id": _pick_run(rng, m, unknown=0.2)})),
        (1, lambda: ("history", {"run_id": _pick_run(rng, m, unknown=0.2)})),
        (1, lambda: ("put_artifact", {"run_id": _pick_run(rng, m), "name": rng.choice(("best.gif", "log")),
                                      "data": bytes(rng.randrange(256) for _ in range(rng.randrange(8)))})),
        (1, lambda: ("get_artifact", dict(zip(("run_id", "name"), rng.choice(
            [*sorted(m.artifacts), (_pick_run(rng, m), "log")]), strict=True)))),
        (1, lambda: ("legacy_run", {"problem": rng.choice(LEGACY_PROBLEMS), "number": rng.randrange(3),
                                    "dimension": 2})),
        (1, lambda: ("legacy_next", {"problem": rng.choice(LEGACY_PROBLEMS)})),
        (2, lambda: ("legacy_result", {"evaluation_id": rng.choice([*m.evals[-6:], UNKNOWN]),
                                       "outcome": _outcome_spec(rng, m)})),
    ]  # fmt: skip
    weights = [w for w, _ in makers]
    return rng.choices([make for _, make in makers], weights=weights)[0]()


# ------------------------------------------------------------------ the test
def _describe(op: Op) -> str:
    name, args = op
    return f"{name}({', '.join(f'{k}={v!r}' for k, v in args.items())})"


def outcome_kinds(op: Op, result: Any) -> set[str]:
    """What kinds of answer ``result`` is, e.g. ``claim:jobs``, ``result:lease_lost`` (a
    batch of results: those of its items)."""
    name = op[0]
    if result[0] != "ok":
        return {f"{name}:{result[2] or result[1]}"}
    value = result[1]
    if name == "claim":
        return {"claim:again" if any(job["attempt"] > 1 for job in value) else "claim:jobs" if value else "claim:none"}
    if name == "result":
        return {f"result:{'accepted' if value else 'duplicate'}"}
    if name == "results":
        return {f"result:{'accepted' if o['accepted'] else o['error']['code'] if o['error'] else 'duplicate'}"
                for o in value}  # fmt: skip
    if name == "add":
        return {f"add:{'created' if value[1] else 'reposted'}"}
    return {name}


# what every seed must reach (one kind of each line), or the fuzz has lost its teeth: a
# generator that never gets a job claimed, a result accepted, a duplicate answered or a
# lease lost compares little
EVERY_SEED = (
    {"add:created"}, {"claim:jobs", "claim:again"}, {"result:accepted"}, {"result:duplicate"},
    {"result:lease_lost", "heartbeat:lease_lost"},
)


def missing(kinds: set[str]) -> list[set[str]]:
    """The lines of ``EVERY_SEED`` that ``kinds`` reach none of."""
    return [need for need in EVERY_SEED if not need & kinds]


def play(seed: int, sqlite: Processes, mongo: Processes, clock: FakeClock, steps: int = STEPS) -> set[str]:
    """``steps`` operations of ``seed``, each sent to one process (the same on both).
    Returns the kinds of answers seen (``outcome_kinds``)."""
    rng = random.Random(seed)
    kinds: set[str] = set()
    m = Model(error_rate=rng.choice((0.2, 0.35, 0.5)))
    trace: list[str] = []

    def fail(step: int, what: str, diff: tuple[str, Any, Any]) -> None:
        path, a, b = diff
        recent = "\n".join(trace[-25:])
        pytest.fail(
            f"backends diverge: seed={seed} step={step} ({what}); rerun with"
            f" pytest {os.path.relpath(__file__)} -k 'agree and [{seed}]'\n"
            f"first difference at {path}:\n  sqlite:    {a!r}\n  mongomock: {b!r}\n"
            f"the operations up to it (last 25 of {len(trace)}; pN: the process):\n{recent}",
            pytrace=False,
        )

    start = clock.now
    held: tuple[dict[str, Any] | None, dict[str, Any] | None] = (None, None)  # each store's last state
    ops = (op for _ in range(steps) for op in next_ops(rng, m))
    for step, op in enumerate(ops):
        if op[0] == "tick":
            trace.append(f"  {step:3d} t+{clock.now - start:g}: {_describe(op)}")
            clock.advance(op[1]["seconds"])
            m.learn(op, ("ok", None))
            continue
        proc = rng.randrange(len(sqlite))
        trace.append(f"  {step:3d} t+{clock.now - start:g} p{proc}: {_describe(op)}")
        a, b = answer(sqlite[proc], op), answer(mongo[proc], op)
        diff = first_difference(a, b)
        if diff:
            fail(step, f"the answers to {op[0]}", diff)
        if a[0] == "crash":
            fail(step, f"both crashed on {op[0]}", ("(the answers)", a, b))
        kinds |= outcome_kinds(op, a)
        m.learn(op, a)
        if op[0] in READS:
            continue
        held = state(sqlite[proc], held[0]), state(mongo[proc], held[1])
        diff = first_difference(*held)
        if diff:
            fail(step, f"the state after {op[0]}", diff)
        m.observe(held[0])
    return kinds


@pytest.mark.parametrize("seed", SEEDS)
def test_sqlite_and_mongomock_agree(seed: int, pair: Callable[..., tuple[Processes, Processes, FakeClock]]) -> None:
    kinds = play(seed, *pair(attempts_of(seed), "mongomock"))
    assert not missing(kinds), f"seed {seed} never reached any of {missing(kinds)}"


@pytest.mark.parametrize("seed", LIVE_SEEDS)
def test_sqlite_and_live_mongodb_agree(seed: int, pair: Callable[..., tuple[Processes, Processes, FakeClock]]) -> None:
    """With ``MODGAIT_TEST_MONGO_URI`` (skipped without, as the contract suite): a live
    server's round trips make a step ~10x dearer, so fewer seeds."""
    kinds = play(seed, *pair(attempts_of(seed), "mongo"))
    assert not missing(kinds), f"seed {seed} never reached any of {missing(kinds)}"


def test_a_divergence_is_caught(pair: Callable[..., tuple[Processes, Processes, FakeClock]], monkeypatch: pytest.MonkeyPatch) -> None:
    """The comparison can fail: MongoDB made to forget the trials a worker finished (its
    ``jobs_done``) diverges at the first accepted result, and the fuzz says where."""
    from modgait.server.store.mongo.jobs import MongoJobs

    touch = MongoJobs._touch_worker
    monkeypatch.setattr(MongoJobs, "_touch_worker", lambda self, worker_id, now, *, done=0, **kw: touch(self, worker_id, now, **kw))
    with pytest.raises(pytest.fail.Exception, match=r"seed=0 step=\d+ .*\n.*\['jobs_done'\]"):
        play(0, *pair(attempts_of(0), "mongomock"))
