"""Network faults between machines, on a test bed of Linux network namespaces (conftest.py).

Each test runs the fixed-seed run of tests/faults (RUN_ARGS) with the server, three lab
machines and the task manager on separate hosts of the bed, injects one network fault, and
then demands exactly the undisturbed run's result (the module's `reference`, made on the same
bed): same best params and fitness bit for bit, every evaluation stored once with all of its
trials. Each also checks that its fault really happened while it mattered.
"""

from __future__ import annotations

import random
import re
import subprocess
import sys
import time
from typing import Any

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.slow, pytest.mark.timeout(240)]


def test_topology_is_isolated(bed: Any, cluster: Any) -> None:
    """Addresses only inside the bed, no route out, and hosts reach the server over the bridge."""
    c = cluster
    for host in c.HOSTS:
        routes = bed.routes(host)
        assert "default" not in routes, routes
        assert routes.strip() == f"198.18.0.0/24 dev eth0 proto kernel scope link src {c.HOSTS[host]}", routes
    root_addrs = subprocess.run(["ip", "-o", "addr"], capture_output=True, text=True, check=True).stdout
    assert "198.18." not in root_addrs, "the root namespace must not have bed addresses"
    c.start_server()
    probe = c.spawn("probe", "lab1", [sys.executable, "-c", (
        f"import socket; s = socket.create_connection(('{c.SERVER_IP}', {c.PORT}), timeout=10); "
        "print('peer', s.getpeername()[0], 'me', s.getsockname()[0])"
    )])  # fmt: skip
    assert probe.popen.wait(timeout=30) == 0, probe.output()
    assert f"peer {c.SERVER_IP} me {c.HOSTS['lab1']}" in probe.output()


def test_undisturbed_run_uses_the_labs(cluster: Any, reference: Any) -> None:
    c = cluster
    hosts = {t["worker_id"].split("-")[0] for t in reference.trials()}
    assert hosts <= set(c.LABS) and len(hosts) >= 2, hosts  # workers name their host: labN-pid-slot


def hold_lab_with_leases(c: Any, run_id: str, lab: str, tries: int = 300) -> list[dict[str, Any]]:
    """Freeze `lab`'s worker at a moment the server shows it holding unfinished trials, and
    return those trials (the worker stays frozen: the caller cuts its link, then thaws it).
    Trials take tens of ms, so a random moment usually lands in one; otherwise try again."""
    rng = random.Random(3)
    worker = c.workers[lab]
    for _ in range(tries):
        c.freeze([worker])
        held = [t for t in c.running_trials(run_id) if t["worker_id"].startswith(f"{lab}-")]
        if held:
            return held
        c.thaw([worker])
        time.sleep(rng.uniform(0.01, 0.06))
    raise AssertionError(f"never caught {lab} holding a lease\n{c.logs()}")


# How worker/outbox.py logs a result the server answered about. Results go in batches
# (`POST /jobs/results`), answered item by item: a lost lease is that item's error
# ({"code": "lease_lost", "message": "the lease of job '...' is not held by this worker"}),
# which the worker logs by its message; a duplicate is `accepted: false` without an error.
LEASE_LOST_LINE = r"result of job {job} .*dropped: the lease of job '{job}' is not held by this worker"
ALREADY_DONE_LINE = r"posted job {job} .*\(not accepted: already done\)"
POSTED_LINE = r"posted job {job} "


def late_outcome(log: str, job_id: str) -> str | None:
    """How the server answered the worker's late result for `job_id`, from the worker's log."""
    job = re.escape(job_id)
    if re.search(LEASE_LOST_LINE.format(job=job), log):
        return "lease_lost"
    if re.search(ALREADY_DONE_LINE.format(job=job), log):
        return "not accepted: already done"
    if re.search(POSTED_LINE.format(job=job), log):
        return "accepted"
    return None


def test_link_down_longer_than_lease(cluster: Any, reference: Any) -> None:
    """lab1 is cut off while holding leases, for longer than a lease: the others redo its
    trials; when it comes back its late results are refused cleanly ({"accepted": false}:
    already done; the next test makes the lease_lost case)."""
    c = cluster
    c.start_server()
    c.start_workers()
    tm = c.start_optimise("netns-run")
    run_id = c.run_id("netns-run")
    c.wait_until(lambda: c.counts(run_id).get("done", 0) >= 2, 60, "work under way", proc=tm)
    held = hold_lab_with_leases(c, run_id, "lab1")
    c.bed.link("lab1", up=False)
    c.thaw([c.workers["lab1"]])
    assert not c.bed.link_is_up("lab1")

    def redone_by_others() -> bool:
        snap = c.snapshot(run_id)
        return all(
            (t := c.trial(snap, h["job_id"]))["status"] == "done" and not t["worker_id"].startswith("lab1-")
            for h in held
        )

    c.wait_until(redone_by_others, 90, "lab1's trials redone by lab2/lab3", poll_s=0.2)
    server_log = c.server.output()
    for h in held:  # they moved on because lab1's leases expired, as the server logged
        assert re.search(rf"lease expired job={h['job_id']} .*worker=lab1-", server_log), server_log[-3000:]
    c.bed.link("lab1", up=True)
    c.finish(tm)

    snap = c.snapshot(run_id)
    snap.assert_same_as(reference)
    for h in held:
        t = c.trial(snap, h["job_id"])
        assert t["attempts"] >= 2 and not t["worker_id"].startswith("lab1-"), t

    # lab1 finishes the trials it held and posts them late: each one is refused, none stored
    log = c.workers["lab1"].output
    claimed = [h["job_id"] for h in held if f"claimed job {h['job_id']}" in log()]
    assert claimed, f"lab1 never learnt of the jobs it held\n{log()}"
    outcomes = c.wait_until(
        lambda: (o := {j: late_outcome(log(), j) for j in claimed}) and all(o.values()) and o,
        120, "lab1 posting its late results", poll_s=0.2,
    )  # fmt: skip
    print(f"lab1 held {len(held)} trial(s) when cut; its late results: {outcomes}")
    # its link came back only after the others had finished them: the answer is "already done"
    assert set(outcomes.values()) == {"not accepted: already done"}, outcomes
    assert c.workers["lab1"].alive() and "Traceback" not in log(), log()
    assert c.trial(c.snapshot(run_id), claimed[0]) == c.trial(snap, claimed[0]), "nothing changed after"


def test_suspended_host_unplugged_gets_409_for_its_late_result(cluster: Any, reference: Any) -> None:
    """lab1 is suspended (SIGSTOP) while it holds leases and unplugged for longer than a lease.
    One of its trials is re-leased to lab2 or lab3, whose result post for it a proxy holds, so
    that trial is still leased to another host when lab1 is plugged in and resumed: lab1's late
    result is refused as lease_lost (the test above sees the other answer, "already done").
    lab1 posts its results in a batch, so the refusal is that item's error in a 200 answer, not
    a 409 of the whole request (the single-result endpoint's form, docs/api.md)."""
    c = cluster
    c.start_server("--max-attempts", "5")  # a held re-lease may expire once more; nothing fails
    hold_jobs, release = c.root / "hold-jobs", c.root / "release"
    _, ev = c.start_proxy("proxy", c.PROXY_PORT, "--hold-jobs", str(hold_jobs), "--release", str(release))
    via = f"http://{c.SERVER_IP}:{c.PROXY_PORT}"
    c.start_workers(urls={"lab2": via, "lab3": via})  # lab1 talks to the server directly
    tm = c.start_optimise("netns-run")
    run_id = c.run_id("netns-run")
    c.wait_until(lambda: c.counts(run_id).get("done", 0) >= 2, 60, "work under way", proc=tm)
    held = hold_lab_with_leases(c, run_id, "lab1")  # lab1 stays suspended from here on
    c.bed.link("lab1", up=False)
    job_id = held[0]["job_id"]
    hold_jobs.write_text(job_id + "\n")

    kept = c.wait_until(lambda: c.events(ev, "held_job"), 90, "the trial re-leased, redone and its post held")[0]
    assert kept["job_ids"] == [job_id] and kept["peer"] in (c.HOSTS["lab2"], c.HOSTS["lab3"]), kept
    assert re.search(rf"lease expired job={job_id} .*worker=lab1-", c.server.output())
    t = c.trial(c.snapshot(run_id), job_id)
    assert t["status"] == "running" and not t["worker_id"].startswith("lab1-") and t["attempts"] == 2, t
    c.bed.link("lab1", up=True)
    c.thaw([c.workers["lab1"]])
    log = c.workers["lab1"].output
    c.wait_until(lambda: late_outcome(log(), job_id), 60, "lab1 posting its late result", poll_s=0.1)
    assert late_outcome(log(), job_id) == "lease_lost", log()
    release.touch()
    c.finish(tm)

    snap = c.snapshot(run_id)
    snap.assert_same_as(reference)
    assert c.events(ev, "forwarded_job"), "the held post went on"
    assert c.trial(snap, job_id)["attempts"] >= 2
    assert c.workers["lab1"].alive() and "Traceback" not in log(), log()


def test_link_down_mid_result_post(cluster: Any, reference: Any) -> None:
    """lab2's link goes down while its result post is half way to the server (the proxy in
    front of the server holds the post after half its body); the link comes back shortly."""
    c = cluster
    c.start_server()
    release = c.root / "release"
    _, ev = c.start_proxy("proxy", c.PROXY_PORT, "--hold-result-from", c.HOSTS["lab2"], "--release", str(release))
    c.start_workers(urls={"lab2": f"http://{c.SERVER_IP}:{c.PROXY_PORT}"})
    tm = c.start_optimise("netns-run")
    run_id = c.run_id("netns-run")
    held = c.wait_until(lambda: c.events(ev, "held"), 90, "a result post of lab2 held mid-body", proc=tm)[0]
    assert 0 < held["sent"] < held["of"] and held["job_ids"], held
    held_ids = held["job_ids"]  # a batch: every result in it was cut off
    c.bed.link("lab2", up=False)
    assert not c.bed.link_is_up("lab2")
    release.touch()
    c.wait_until(lambda: c.events(ev, "cut"), 30, "the post cut off")
    # the server got half a body and stored nothing (still leased, or expired on a slow machine)
    cut_snap = c.snapshot(run_id)
    for job_id in held_ids:
        job = c.trial(cut_snap, job_id)
        assert job["status"] in ("running", "pending") and job["fitness"] is None, job
    time.sleep(1.0)  # down for a moment (less than a lease): a short outage, not a lost host
    c.bed.link("lab2", up=True)
    c.finish(tm)

    snap = c.snapshot(run_id)
    snap.assert_same_as(reference)
    jobs = [c.trial(snap, job_id) for job_id in held_ids]
    assert all(job["status"] == "done" for job in jobs), jobs
    cut_t = c.events(ev, "cut")[0]["t"]

    def all_posted_again() -> bool:
        again = {j for e in c.events(ev, "posted_again") if e["t"] > cut_t for j in e["job_ids"]}
        return again == set(held_ids)

    c.wait_until(all_posted_again, 60, "lab2 posting those results again")
    print(f"held post of job(s) {held_ids} ({held['sent']} of {held['of']} body bytes sent) finally stored: "
          + ", ".join(f"{job['job_id']} by {job['worker_id']} at attempt {job['attempts']}" for job in jobs))
    log = c.workers["lab2"].output()
    assert c.workers["lab2"].alive() and "Traceback" not in log, log


@pytest.mark.parametrize("how", ["rides-it-out", "killed-then-resumed"])
def test_task_manager_host_cut_off_mid_generation(cluster: Any, reference: Any, how: str) -> None:
    """The task manager's host drops off the network while a generation is being worked on.
    Either the same process carries on when the link is back, or the host is given up for
    lost (the process killed while cut off) and `modgait resume` continues from that host."""
    c = cluster
    c.start_server()
    c.start_workers()
    tm = c.start_optimise("netns-run")
    run_id = c.run_id("netns-run")
    labs = list(c.workers.values())

    def mid_generation() -> bool:
        run = c.try_get(f"/runs/{run_id}")
        if run is None or run["generation"] < 1:
            return False
        c.freeze(labs)  # hold the labs still for the check and the cut (milliseconds)
        counts = c.counts(run_id)
        if counts.get("done", 0) >= 8 and counts.get("pending", 0) + counts.get("running", 0) > 0:
            return True
        c.thaw(labs)
        return False

    c.wait_until(mid_generation, 90, "a later generation in flight", proc=tm, poll_s=0.01)
    c.bed.link("tm", up=False)
    generation = c.get(f"/runs/{run_id}")["generation"]
    c.thaw(labs)
    # the labs finish the generation; nobody can post the next one
    c.wait_until(lambda: (n := c.counts(run_id)) and n["pending"] + n["running"] == 0, 60, "the generation done")
    stalled = c.get(f"/runs/{run_id}")
    assert stalled["counts"]["done"] < 24 and stalled["status"] == "running", stalled
    time.sleep(c.LEASE_S)
    still = c.get(f"/runs/{run_id}")
    assert (still["generation"], still["counts"]) == (generation, stalled["counts"]), "the task manager was cut off"
    if how == "rides-it-out":
        assert tm.alive(), f"the task manager gave up while cut off\n{tm.output()}"
        c.bed.link("tm", up=True)
        c.finish(tm)
    else:
        tm.kill()
        c.bed.link("tm", up=True)
        c.finish(c.start_resume(run_id))
    c.snapshot(run_id).assert_same_as(reference)


def test_server_restarted_while_hosts_keep_polling(cluster: Any, reference: Any) -> None:
    c = cluster
    server = c.start_server()
    c.start_workers()
    tm = c.start_optimise("netns-run")
    run_id = c.run_id("netns-run")
    c.wait_until(lambda: c.counts(run_id).get("done", 0) >= 6, 90, "6 evaluations done", proc=tm, poll_s=0.01)
    before = c.counts(run_id)
    server.kill()  # gunicorn master and worker at once, mid-request for some hosts
    assert not c.healthy()
    assert before["done"] < 24, f"the run finished before the restart: {before}"
    time.sleep(c.LEASE_S + 1)  # longer than a lease: leases held at the crash expire meanwhile
    for proc in [*c.workers.values(), tm]:
        assert proc.alive(), f"{proc.name} gave up while the server was down\n{proc.output()[-2000:]}"
    c.start_server()
    c.finish(tm)

    snap = c.snapshot(run_id)
    snap.assert_same_as(reference)
    def noticed(log: str) -> bool:
        away = log.find("server away")
        return away >= 0 and log.find("server back", away) > away

    for lab, proc in c.workers.items():
        assert proc.alive(), f"{lab} did not ride out the restart\n{proc.output()}"
        assert "server away" in proc.output(), f"{lab} never noticed\n{proc.output()}"
        # a lab may still be in its backoff pause (up to 30 s, jittered) when the others have
        # finished the run: it says "server back" at its next request, so wait for that
        c.wait_until(lambda p=proc: noticed(p.output()), 90, f"{lab} back after the restart", proc=proc)


def test_latency_and_loss_between_hosts(cluster: Any, reference: Any) -> None:
    """Every lab talks to the server through a proxy that delays each chunk by 20 ms and kills
    every 9th request's connection (alternately before the server sees it and after it
    answered); the task manager through one with 20 ms of latency only."""
    c = cluster
    c.start_server()
    _, lab_ev = c.start_proxy("proxy-labs", c.PROXY_PORT, "--latency-ms", "20", "--drop-every", "9")
    _, tm_ev = c.start_proxy("proxy-tm", c.TM_PROXY_PORT, "--latency-ms", "20")
    via = f"http://{c.SERVER_IP}:{c.PROXY_PORT}"
    c.start_workers(urls=dict.fromkeys(c.LABS, via))
    tm = c.start_optimise("netns-run", url=f"http://{c.SERVER_IP}:{c.TM_PROXY_PORT}")
    run_id = c.run_id("netns-run")
    c.finish(tm)

    snap = c.snapshot(run_id)
    snap.assert_same_as(reference)
    drops = c.events(lab_ev, "drop")
    assert {d["when"] for d in drops} == {"before", "after"}, drops
    assert {d["peer"] for d in drops} <= {c.HOSTS[lab] for lab in c.LABS}
    lost_answers = [d for d in drops if d["when"] == "after" and d["job_ids"]]
    claims_lost = [d for d in drops if d["when"] == "after" and "/jobs/claim" in d["request"]]
    # a result post whose answer was lost had been stored: the worker posted it again and was
    # told so (already done; lease_lost when the first post was itself a late one)
    # The run can finish while a worker is still in its retry pause: wait for the re-posts.
    def outcomes() -> list[tuple[dict[str, Any], dict[str, str | None]]] | None:
        logs = {c.HOSTS[lab]: proc.output() for lab, proc in c.workers.items()}
        found = [(d, {j: late_outcome(logs[d["peer"]], j) for j in d["job_ids"]}) for d in lost_answers]
        return found if all(all(o.values()) for _, o in found) else None

    found = c.wait_until(outcomes, 60, "the re-posts of results whose answers were lost", poll_s=0.2) if lost_answers else []
    for d, outcome in found:
        assert all(o in ("not accepted: already done", "lease_lost") for o in outcome.values()), (d, outcome)
    print(f"proxy: {len(drops)} connections killed ({len(lost_answers)} result answers lost, "
          f"{len(claims_lost)} claim answers lost); task manager proxy events: {len(c.events(tm_ev))}")  # fmt: skip
