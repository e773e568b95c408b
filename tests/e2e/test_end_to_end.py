"""End to end, as a user runs it: a gunicorn server, one `modgait worker --procs 2`
(2 worker processes) and `modgait optimise` / `modgait resume`, all real processes over
loopback. Small budgets; the locomotion trials last 1 s of simulated time."""

from __future__ import annotations

import re
import signal
import time

import pytest

pytestmark = pytest.mark.e2e

BENCH = ["--function", "rosenbrock", "--dimension", "4", "--trials", "2"]


CREATED_RUN = re.compile(r"created run ([A-Za-z0-9_-]+)")


def run_id_from(output: str) -> str:
    match = CREATED_RUN.search(output)
    assert match, output
    return match.group(1)


def wait_run_id(procs, log: str) -> str:
    """The id of the run a task manager started in the background announces in its log."""
    return procs.wait_for(lambda: CREATED_RUN.search(procs.log(log)), 30, "run").group(1)


def evaluations(client, run_id):
    return list(client.iter_evaluations(run_id, sort="index"))


def assert_complete(client, run_id, count, trials):
    run = client.get_run(run_id)
    assert run["status"] == "finished"
    assert run["counts"] == {"pending": 0, "running": 0, "done": count, "failed": 0}
    evs = evaluations(client, run_id)
    assert len(evs) == count
    for ev in evs:
        assert ev["status"] == "done" and ev["fitness"] is not None
        assert [t["trial"] for t in ev["trials"]] == list(range(trials))
        assert all(t["status"] == "done" and t["fitness"] is not None for t in ev["trials"])
        assert ev["fitness"] == min(t["fitness"] for t in ev["trials"])
    return evs


def test_benchmark_run_end_to_end(procs, server, client):
    procs.workers(server, 2)
    out = procs.run(
        "optimise",
        "--server",
        server,
        *BENCH,
        "-a",
        "cma-es",
        "--budget",
        "40",
        "--seed",
        "7",
        log="tm.log",
        timeout=90,
    )
    assert out.returncode == 0, out.stdout
    run_id = run_id_from(out.stdout)
    evs = assert_complete(client, run_id, 40, 2)
    assert "best fitness" in out.stdout and "gen   0" in out.stdout
    workers = {t["worker_id"] for ev in evs for t in ev["trials"]}
    assert len(workers) == 2  # both worker processes took part
    assert all(re.fullmatch(r"[A-Za-z0-9-]+-\d+-[01]", w) for w in workers)
    assert client.list_artifacts(run_id) == []  # benchmarks are not rendered


def test_locomotion_run_with_gait_rendering(procs, server, client, tmp_path):
    procs.workers(server, 2)
    gif = tmp_path / "best.gif"
    out = procs.run(
        "optimise",
        "--server",
        server,
        "--robot",
        "quadruped",
        "--controller",
        "cpg",
        "--duration",
        "1",
        "-a",
        "random",
        "-o",
        "batch_size=4",
        "-o",
        "prune=false",  # every evaluation complete: assert_complete checks each trial
        "--budget",
        "8",
        "--trials",
        "2",
        "--seed",
        "3",
        "--gif",
        str(gif),
        log="tm.log",
        timeout=150,
    )
    assert out.returncode == 0, out.stdout
    run_id = run_id_from(out.stdout)
    evs = assert_complete(client, run_id, 8, 2)
    path = evs[0]["trials"][0]["metrics"]["path"]  # the core's ground track came through
    assert 2 <= len(path) <= 200 and all(len(p) == 3 for p in path)
    data, ctype = client.get_artifact(run_id, "best.gif")
    assert ctype == "image/gif" and data[:6] in (b"GIF89a", b"GIF87a")
    assert gif.read_bytes() == data


def test_killed_task_manager_resumes_to_the_same_result(procs, server, client):
    spec = [*BENCH, "-a", "ga", "-o", "population_size=8", "--budget", "64", "--seed", "21"]
    workers = procs.workers(server, 2)
    ref = procs.run("optimise", "--server", server, *spec, log="ref.log", timeout=90)
    assert ref.returncode == 0, ref.stdout
    reference = run_id_from(ref.stdout)
    workers.send_signal(signal.SIGTERM)
    assert workers.wait(timeout=20) == 0

    # 1: killed while waiting for generation 0 (no workers yet)
    tm = procs.start("optimise", "--server", server, *spec, log="tm1.log")
    run_id = wait_run_id(procs, "tm1.log")
    procs.wait_for(
        lambda: client.get_run(run_id)["counts"]["pending"] == 8, 30, "generation 0 posted"
    )
    tm.kill()
    tm.wait(timeout=10)
    # 2: resumed with workers, killed again after a few generations
    procs.workers(server, 2, log="workers2.log")
    tm = procs.start("resume", run_id, "--server", server, log="tm2.log")
    procs.wait_for(lambda: client.get_run(run_id)["generation"] >= 3, 60, "generation 3")
    tm.kill()
    tm.wait(timeout=10)
    # 3: resumed to the end
    out = procs.run("resume", run_id, "--server", server, log="tm3.log", timeout=90)
    assert out.returncode == 0, out.stdout

    a = assert_complete(client, reference, 64, 2)
    b = assert_complete(client, run_id, 64, 2)
    assert [e["params"] for e in a] == [e["params"] for e in b]
    assert [e["fitness"] for e in a] == [e["fitness"] for e in b]
    assert client.get_run(run_id)["best"]["fitness"] == client.get_run(reference)["best"]["fitness"]
    # every vector simulated once: one attempt per trial, 64 evaluations for a budget of 64
    assert all(t["attempts"] == 1 for ev in b for t in ev["trials"])
    assert "stored evaluations reused" in out.stdout


def kill_tree(pid: int) -> None:
    """SIGKILL a process and its children (gunicorn's worker would keep the port open)."""
    import os
    from pathlib import Path

    children = Path(f"/proc/{pid}/task/{pid}/children")
    kids = [int(c) for c in children.read_text().split()] if children.exists() else []
    for kid in kids:
        kill_tree(kid)
    os.kill(pid, signal.SIGKILL)


@pytest.mark.slow
def test_workers_and_task_manager_survive_a_server_restart(procs, store_url, tmp_path):
    from modgait.protocol.client import ApiClient, Retry
    from modgait.server.embedded import free_port

    from modgait.local_server import server_process

    port = free_port()
    log = str(tmp_path / "server.log")
    with server_process(store_url, port=port, lease_s=3, log_path=log) as url:
        client = ApiClient(url, retry=Retry(attempts=3, base_s=0.1, max_s=0.5))
        procs.workers(url, 2)
        tm = procs.start(
            "optimise",
            "--server",
            url,
            "--robot",
            "quadruped",
            "--duration",
            "1",
            "-a",
            "cma-es",
            "-o",
            "popsize=6",
            "--budget",
            "36",
            "--trials",
            "2",
            "--seed",
            "5",
            "--no-render",
            "-v",
            log="tm.log",
        )
        run_id = wait_run_id(procs, "tm.log")
        procs.wait_for(lambda: client.get_run(run_id)["generation"] >= 1, 60, "generation 1")
        kill_tree(url.proc.pid)  # the server dies mid-run
        url.proc.wait(timeout=10)
    time.sleep(4.0)  # longer than the client's own retries: the driver's patience is needed too
    with server_process(store_url, port=port, lease_s=3, log_path=log):
        assert client.get_run(run_id)["status"] == "running"  # it really was cut mid-run
        tm.wait(timeout=120)
        assert tm.returncode == 0, procs.log("tm.log")
        assert_complete(client, run_id, 36, 2)
        # the workers first, as the `server` fixture does: their long polls on kept-alive
        # connections would otherwise hold the server's graceful stop for its whole 10 s
        procs.stop_all()
    assert "server away" in procs.log("workers.log")
    assert "server unavailable" in procs.log("tm.log")


@pytest.mark.slow
def test_worker_sigterm_finishes_current_job_and_exits(procs, server, client):
    workers = procs.workers(server, 2, "--batch", "1")
    tm = procs.start(
        "optimise",
        "--server",
        server,
        "--robot",
        "quadruped",
        "--duration",
        "10",
        "-a",
        "random",
        "-o",
        "batch_size=6",
        "--budget",
        "60",
        "--trials",
        "1",
        "--seed",
        "1",
        "--no-render",
        log="tm.log",
    )
    run_id = wait_run_id(procs, "tm.log")
    procs.wait_for(lambda: client.get_run(run_id)["counts"]["done"] >= 2, 60, "two evaluations")
    workers.send_signal(signal.SIGTERM)
    started = time.monotonic()
    assert workers.wait(timeout=20) == 0
    assert time.monotonic() - started < 10
    mine = [w for w in client.list_workers() if w["worker_id"].split("-")[-2] == str(workers.pid)]
    assert len(mine) == 2
    assert all(w["running_jobs"] == 0 for w in mine), mine  # nothing left holding a lease
    assert "warm shutdown" in procs.log("workers.log")
    client.patch_run(run_id, status="cancelled")  # the task manager notices and stops
    assert tm.wait(timeout=40) == 1
    assert "was cancelled" in procs.log("tm.log")
