"""Load benchmark of the task server on loopback.

Starts a real ``modgait server`` (gunicorn, gthread) on a temporary SQLite file (and on
MongoDB when ``MODGAIT_TEST_MONGO_URI`` is set), posts a bounded number of jobs of a
``benchmark`` problem, and lets N concurrent fake workers claim, "simulate" (the sphere
function, microseconds) and post results until every job is done. Prints trials/s and the
p50/p99 claim latency for each N, checks every job was done exactly once, then times
``/history`` of a run with 100,000 evaluations bulk-inserted through the store.

    python bench/server_load.py                 # N = 1, 8, 64; 2000 jobs each; batch 16
    python bench/server_load.py --jobs 500 --workers 1 8 --batch 1 --results single
    python bench/server_load.py --clients real --workers 64 --work-ms 50 --history 0
    python bench/server_load.py --clients real --workers 8 --server-workers 1 2 4 --history 0

Results are posted both ways: one request per trial (``/jobs/{id}/result``, the contract's
endpoint) and one request per claimed batch (``/jobs/results``, the server's extension).

``--clients real`` drives the real worker loop instead (``worker.Worker``: its claim sizing,
outbox, batched results, heartbeat thread and ``ApiClient`` over ``requests``) with a
zero-cost evaluator (or ``--work-ms`` of sleep per trial); its claim latency is measured
over the claims that brought jobs (an empty claim is a long poll that waits on purpose).
``--server-workers 1 2 4`` repeats everything for each number of gunicorn processes on one
SQLite file. ``--server-session own`` starts the server in a session of its own, as a
deployed server runs: Linux then shares the CPU between it and the load generator as two
groups (autogroups) rather than thread by thread. ``--claim-span`` and ``--result-flush`` set the real workers' claim size (in
seconds of work) and the longest wait of a result.

Fake workers are spread over a few processes (``--client-procs``, threads inside each), so
the client side is not limited by one interpreter's GIL; on 2 cores they compete with the
server for CPU, so the figures are a lower bound for a server with cores of its own (real
workers are processes on other hosts). For the real clients the table also gives the p99
of the server's own time per claim and of its wait for the SQLite write lock, read from
each answer's ``Server-Timing`` header: the claim latency less these is the client's and
the network's part; "p99 after 2s" is the claim p99 without the claims of the round's first
2 s (the start-up, when every worker's first claims are small and come at once);
"peak/50ms" is the most claims sent within any 50 ms after those 2 s, with the mean per
50 ms in brackets (how much the workers' claims bunch; ``--claim-jitter`` spreads them).

``--pin-server CPU`` puts the server (every thread of its processes) on that CPU alone and
the load generator on the others (``sched_setaffinity``, Linux): a stand-in, on one
machine, for a server on a host of its own, whose CPU no worker takes.
"""

from __future__ import annotations

import argparse
import bisect
import http.client
import json
import math
import multiprocessing as mp
import os
import random
import statistics
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import requests

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from modgait.protocol.client import ApiClient, Retry  # noqa: E402
from modgait.server.store import open_store  # noqa: E402
from modgait.worker import Worker, WorkerConfig  # noqa: E402

from modgait.local_server import server_process  # noqa: E402

DIM = 10
STAGGER_S = 0.5
STARTUP_S = 2.0  # "claim p99 after start-up" leaves out the claims of a round's first 2 s
PEAK_WINDOW_S = 0.05  # "peak/50ms": the most claims sent within any 50 ms after start-up
_CPUS = os.sched_getaffinity(0)  # before --pin-server narrows this process' own
PROBLEM = {"kind": "benchmark", "function": "sphere", "dimension": DIM}


class LeanClient:
    """A keep-alive JSON client on ``http.client``: a load generator should spend its CPU
    on load, and ``requests`` costs several times more per call."""

    def __init__(self, url: str) -> None:
        parts = urlsplit(url)
        self.conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=60)

    def post(self, path: str, body: dict[str, Any]) -> tuple[int, Any]:
        data = json.dumps(body).encode()
        self.conn.request("POST", path, body=data, headers={"Content-Type": "application/json"})
        resp = self.conn.getresponse()
        return resp.status, json.loads(resp.read())


def _worker_thread(url: str, name: str, batch: int, batched_results: bool, work_s: float, out: list[Any]) -> None:
    client = LeanClient(url)
    latencies, done, ats = [], [], []
    # workers do not start in the same millisecond in real life: spread the first claims
    time.sleep(random.Random(name).uniform(0, STAGGER_S))
    first, last = time.monotonic(), time.monotonic()
    empty_in_a_row = 0
    while empty_in_a_row < 3:
        t0, at = time.perf_counter(), time.monotonic()
        status, body = client.post("/api/v1/jobs/claim", {"worker_id": name, "max_jobs": batch, "wait_s": 0})
        latencies.append(time.perf_counter() - t0)
        ats.append(at)
        jobs = body["jobs"] if status == 200 else []
        if not jobs:
            empty_in_a_row += 1
            time.sleep(0.05)
            continue
        last = time.monotonic()
        empty_in_a_row = 0
        results = [{"job_id": job["job_id"], "lease_token": job["lease_token"], "fitness": -sum(x * x for x in job["params"])}
                   for job in jobs]
        if work_s:
            time.sleep(work_s * len(jobs))  # stands for simulating the trials elsewhere
        if batched_results:
            status, body = client.post("/api/v1/jobs/results", {"worker_id": name, "results": results})
            done += [o["job_id"] for o in body["results"] if o["accepted"]] if status == 200 else []
            last = time.monotonic()
            continue
        for item in results:
            post = {"worker_id": name, "lease_token": item["lease_token"], "fitness": item["fitness"]}
            status, body = client.post(f"/api/v1/jobs/{item['job_id']}/result", post)
            if status == 200 and body["accepted"]:
                done.append(item["job_id"])
        last = time.monotonic()
    out.append((latencies, done, first, last, [], ats))


def _client_process(
    target: Any, url: str, proc_index: int, threads: int, extra: tuple[Any, ...], start: Any, queue: Any
) -> None:
    """One client process: ``threads`` threads of ``target(url, name, *extra, out)``, started
    together when ``start`` is set; their records go to ``queue``."""
    out: list[Any] = []
    start.wait()
    pool = [threading.Thread(target=target, args=(url, f"bench-{proc_index}-{i}", *extra, out)) for i in range(threads)]
    for t in pool:
        t.start()
    for t in pool:
        t.join()
    queue.put(out)


class _Trial:
    __slots__ = ("fitness", "metrics")

    def __init__(self, fitness: float) -> None:
        self.fitness = fitness
        self.metrics: dict[str, Any] = {}


def server_timing(value: str) -> dict[str, float]:
    """The server's ``Server-Timing`` header as seconds by name (app, lockwait, lock)."""
    out = {}
    for part in value.split(","):
        name, _, dur = part.strip().partition(";dur=")
        if dur:
            out[name] = float(dur) / 1000
    return out


class TimedClient(ApiClient):
    """The real client, recording when claims answer with jobs and which results landed."""

    def __init__(self, url: str, record: dict[str, Any]) -> None:
        super().__init__(url, retry=Retry(attempts=8, base_s=0.05, max_s=1.0))
        self.record = record

    def request(self, *args: Any, **kwargs: Any) -> Any:
        resp = super().request(*args, **kwargs)
        self._timing = resp.headers.get("Server-Timing", "")
        return resp

    def claim_jobs(self, *args: Any, **kwargs: Any) -> dict[str, Any]:
        t0, at = time.perf_counter(), time.monotonic()
        answer = super().claim_jobs(*args, **kwargs)
        if answer["jobs"]:
            self.record["latencies"].append(time.perf_counter() - t0)
            self.record["at"].append(at)
            self.record["server"].append(server_timing(self._timing))
            self.record["first"] = min(self.record["first"], time.monotonic())
        return answer

    def post_results(self, worker_id: str, results: Any) -> list[dict[str, Any]]:
        outcomes = super().post_results(worker_id, results)
        self.record["done"] += [o["job_id"] for o in outcomes if o["accepted"]]
        self.record["last"] = time.monotonic()
        return outcomes


def _real_worker_thread(url: str, name: str, work_s: float, tuning: dict[str, float], out: list[Any]) -> None:
    record: dict[str, Any] = {"latencies": [], "at": [], "done": [], "first": math.inf, "last": 0.0, "server": []}

    def evaluate(problem: Any, params: Any, seed: int) -> _Trial:
        if work_s:
            time.sleep(work_s)  # stands for simulating the trial
        return _Trial(-sum(x * x for x in params))

    time.sleep(random.Random(name).uniform(0, STAGGER_S))
    config = WorkerConfig(wait_s=2.0, idle_exit_s=1.5, status_interval_s=1e9, final_flush_s=10.0, **tuning)
    Worker(lambda: TimedClient(url, record), name, config, evaluate=evaluate, host="bench").work()
    out.append((record["latencies"], record["done"], record["first"], record["last"], record["server"], record["at"]))


def load_round(
    url: str, n_workers: int, jobs: int, batch: int, procs: int, batched: bool, work_s: float = 0.0,
    real: bool = False, tuning: dict[str, float] | None = None,
) -> dict[str, Any]:
    """Post ``jobs`` trials, run ``n_workers`` fake (or real) workers until all are done."""
    api = f"{url}/api/v1"
    run = requests.post(f"{api}/runs", json={"problem": PROBLEM, "trials": 1, "name": f"load-{n_workers}"}, timeout=30).json()
    params = [[((i * 7 + d) % 19) / 10 - 0.9 for d in range(DIM)] for i in range(jobs)]
    for start in range(0, jobs, 1000):
        resp = requests.post(f"{api}/runs/{run['id']}/evaluations", json={"params": params[start : start + 1000]}, timeout=60)
        resp.raise_for_status()
    procs = max(1, min(procs, n_workers))
    per = [n_workers // procs + (1 if i < n_workers % procs else 0) for i in range(procs)]
    ctx = mp.get_context("fork")
    start_evt, queue = ctx.Event(), ctx.Queue()
    if real:
        target, extra = _real_worker_thread, (work_s, tuning or {})
    else:
        target, extra = _worker_thread, (batch, batched, work_s)
    children = [ctx.Process(target=_client_process, args=(target, url, i, per[i], extra, start_evt, queue))
                for i in range(procs)]
    for child in children:
        child.start()
    start_evt.set()
    parts = [queue.get(timeout=600) for _ in children]
    for child in children:
        child.join(timeout=60)
    threads = [item for part in parts for item in part if item[1]]  # workers that got jobs
    latencies = [lat for lats, *_ in threads for lat in lats]
    done = [job for _, ids, *_ in threads for job in ids]
    # where the claims' time went on the server (real clients read the Server-Timing header)
    server = [t for thread in threads for t in thread[4]]
    # from the first claim to the last result: the empty claims at the end are not work
    wall = max(t[3] for t in threads) - min(t[2] for t in threads)
    counts = Counter(done)
    run_after = requests.get(f"{api}/runs/{run['id']}", timeout=30).json()
    # the claims after the start-up (every worker's first, small claims come in its first second)
    t_first = min(t[2] for t in threads)
    steady = [lat for thread in threads for lat, at in zip(thread[0], thread[5], strict=True) if at - t_first >= STARTUP_S]
    latencies.sort()
    # how much the claims bunch: against the mean per window, the busiest window after start-up
    steady_at = sorted(at for thread in threads for at in thread[5] if at - t_first >= STARTUP_S)
    peak = max((bisect.bisect_left(steady_at, at + PEAK_WINDOW_S) - i for i, at in enumerate(steady_at)), default=0)
    span = steady_at[-1] - steady_at[0] if len(steady_at) > 1 else 0.0
    mean_per_window = len(steady_at) * PEAK_WINDOW_S / span if span else 0.0

    def p99(values: list[float]) -> float | None:
        return 1000 * sorted(values)[min(len(values) - 1, int(0.99 * len(values)))] if values else None

    return {
        "workers": n_workers,
        "trials": len(done),
        "exactly_once": len(counts) == jobs and set(counts.values()) == {1} and run_after["counts"]["done"] == jobs,
        "trials_per_s": len(done) / wall,
        "claim_p50_ms": 1000 * statistics.median(latencies),
        "claim_p99_ms": p99(latencies),
        "claims": len(latencies),
        "steady_p99_ms": p99(steady),
        "claims_peak": peak,
        "claims_mean_per_window": mean_per_window,
        "server_p99_ms": p99([t.get("app", 0.0) for t in server]),
        "lockwait_p99_ms": p99([t.get("lockwait", 0.0) for t in server]),
        "commit_p99_ms": p99([t.get("commit", 0.0) for t in server]),
    }


def history_latency(url: str, store_url: str, n: int, generations: int) -> dict[str, Any]:
    api = f"{url}/api/v1"
    run = requests.post(f"{api}/runs", json={"problem": PROBLEM, "name": f"history-{n}"}, timeout=30).json()
    store = open_store(store_url)
    per_gen = n // generations
    t0 = time.perf_counter()
    rows = (
        (g, [((i * 13 + d) % 17) / 10 - 0.8 for d in range(DIM)], -((i * 7919) % 1000) / 100.0)
        for g in range(generations)
        for i in range(per_gen)
    )
    store.insert_finished_evaluations(run["id"], rows)
    insert_s = time.perf_counter() - t0
    store.close()
    timings = []
    for _ in range(5):
        t0 = time.perf_counter()
        resp = requests.get(f"{api}/runs/{run['id']}/history", timeout=60)
        timings.append(time.perf_counter() - t0)
        assert resp.status_code == 200 and len(resp.json()["generations"]) == generations
    t0 = time.perf_counter()
    requests.get(f"{api}/runs/{run['id']}/evaluations?sort=-fitness&limit=20", timeout=60).raise_for_status()
    top_s = time.perf_counter() - t0
    return {"evaluations": per_gen * generations, "generations": generations, "insert_s": insert_s,
            "history_median_ms": 1000 * statistics.median(timings), "history_max_ms": 1000 * max(timings),
            "top20_ms": 1000 * top_s}  # fmt: skip


def _tuning(args: argparse.Namespace) -> dict[str, float]:
    """WorkerConfig settings of the real workers given on the command line."""
    names = {"claim_span": "claim_span_s", "claim_jitter": "claim_jitter", "result_flush": "result_flush_s"}
    return {field: getattr(args, arg) for arg, field in names.items() if getattr(args, arg) is not None}


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}ms"


def _process_tree(pid: int) -> list[int]:
    """``pid`` and its descendants (gunicorn's master and the workers it forked)."""
    tree, todo = [], [pid]
    while todo:
        p = todo.pop()
        tree.append(p)
        for task in Path(f"/proc/{p}/task").iterdir():
            todo += [int(c) for c in (task / "children").read_text().split()]
    return tree


def pin_server(pid: int, cpus: set[int]) -> None:
    """Put every thread of the server's processes on ``cpus``, and this load generator (and
    the client processes it forks later) on the other CPUs: a server on cores of its own, as
    on a host of its own, so the load generator's threads no longer take its CPU time."""
    for proc in _process_tree(pid):
        for task in Path(f"/proc/{proc}/task").iterdir():
            os.sched_setaffinity(int(task.name), cpus)
    os.sched_setaffinity(0, _CPUS - cpus)


def bench_store(label: str, store_url: str, args: argparse.Namespace, server_procs: int) -> None:
    extra = ["--log-level", "warning"]
    with server_process(store_url, workers=server_procs, threads=args.threads, extra_args=extra,
                        new_session=args.server_session == "own") as url:
        if args.pin_server is not None:
            assert url.proc is not None
            pin_server(url.proc.pid, {args.pin_server})
        print(f"\n== {label}: gunicorn {server_procs} process(es) x {args.threads} threads, "
              f"{args.jobs} jobs per round, {args.work_ms:g} ms of work per trial ==")  # fmt: skip
        print(f"{'client':>9} {'results':>8} {'workers':>8} {'trials':>7} {'trials/s':>9} {'claim p50':>10} "
              f"{'claim p99':>10} {'claims':>7}  once {'server p99':>11} {'lock wait p99':>14} {'commit p99':>11} {'p99 after 2s':>13} {'peak/50ms':>10}")  # fmt: skip
        rounds = [(c, m) for c in args.clients for m in (["batch"] if c == "real" else args.results)]
        for client, mode in rounds:
            for n in args.workers:
                r = load_round(url, n, args.jobs, args.batch, args.client_procs, mode == "batch", args.work_ms / 1000,
                               real=client == "real", tuning=_tuning(args))  # fmt: skip
                what = "worker" if client == "real" else f"synth/{args.batch}"
                print(f"{what:>9} {mode:>8} {r['workers']:>8} {r['trials']:>7} {r['trials_per_s']:>9.0f} "
                      f"{r['claim_p50_ms']:>8.1f}ms {r['claim_p99_ms']:>8.1f}ms {r['claims']:>7}  "
                      f"{'yes' if r['exactly_once'] else 'NO':>4} {_ms(r['server_p99_ms']):>11} {_ms(r['lockwait_p99_ms']):>14} {_ms(r.get('commit_p99_ms')):>11} {_ms(r['steady_p99_ms']):>13} {r['claims_peak']:>4} ({r['claims_mean_per_window']:.1f})")  # fmt: skip
                sys.stdout.flush()
        if args.history:
            h = history_latency(url, store_url, args.history, args.generations)
            print(f"history of a run with {h['evaluations']} evaluations in {h['generations']} generations: "
                  f"median {h['history_median_ms']:.0f} ms, max {h['history_max_ms']:.0f} ms "
                  f"(bulk insert {h['insert_s']:.1f} s; top-20 by fitness {h['top20_ms']:.0f} ms)")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 8, 64], help="fake worker counts")
    parser.add_argument("--jobs", type=int, default=2000, help="jobs per round")
    parser.add_argument("--batch", type=int, default=16, help="max_jobs per claim")
    parser.add_argument("--results", nargs="+", choices=["single", "batch"], default=["single", "batch"],
                        help="post results one per request (the contract's /result) or per claim (/jobs/results)")
    parser.add_argument("--work-ms", type=float, default=0.0,
                        help="sleep per trial, standing for the simulation (0: saturate the server)")
    parser.add_argument("--server-workers", type=int, nargs="+", default=[2],
                        help="gunicorn processes (several: one server, on a fresh SQLite file, each)")
    parser.add_argument("--clients", nargs="+", choices=["synthetic", "real"], default=["synthetic", "real"],
                        help="the lean synthetic client, or the real worker loop (worker.Worker)")
    parser.add_argument("--threads", type=int, default=128, help="threads per gunicorn process")
    parser.add_argument("--claim-span", type=float, default=None,
                        help="real workers: seconds of work per claim (WorkerConfig.claim_span_s)")
    parser.add_argument("--claim-jitter", type=float, default=None,
                        help="real workers: relative spread of each claim's span (WorkerConfig.claim_jitter)")
    parser.add_argument("--result-flush", type=float, default=None,
                        help="real workers: longest wait of a result (WorkerConfig.result_flush_s)")
    parser.add_argument("--client-procs", type=int, default=4, help="processes the fake workers are spread over")
    parser.add_argument("--server-session", choices=["shared", "own"], default="shared",
                        help="own: the server in a session of its own, as deployed, so Linux schedules it as one "
                             "group against the load generator's (shared: thread by thread among its threads)")
    parser.add_argument("--pin-server", type=int, default=None, metavar="CPU",
                        help="run the server on this CPU alone and the load generator on the others "
                             "(Linux; a stand-in for a server host of its own)")
    parser.add_argument("--history", type=int, default=100_000, help="evaluations of the history run (0: skip)")
    parser.add_argument("--generations", type=int, default=1000)
    args = parser.parse_args()
    for procs in args.server_workers:
        with tempfile.TemporaryDirectory(prefix="modgait-bench-") as tmp:
            bench_store("SQLite", f"sqlite:///{tmp}/bench.db", args, procs)
    mongo = os.environ.get("MODGAIT_TEST_MONGO_URI")
    if mongo:
        db = f"modgait_bench_{os.getpid()}"
        bench_store("MongoDB", f"{mongo.rstrip('/')}/{db}", args, args.server_workers[0])
        import pymongo

        pymongo.MongoClient(mongo).drop_database(db)
    else:
        print("\n(MongoDB skipped: set MODGAIT_TEST_MONGO_URI to include it)")


if __name__ == "__main__":
    main()
