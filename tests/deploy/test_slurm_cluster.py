"""deploy/slurm/ on a real Slurm cluster: a single-node cluster of this machine
(deploy/slurm/single-node-cluster.sh), a token-protected `modgait server`, the workers as
an array job of modgait-workers.sbatch and the task manager as a job of
modgait-taskmanager.sbatch, exactly as docs/scale.md tells a lab to submit them.

- the array completes a run, every evaluation stored once, and its idle workers leave
  after IDLE_EXIT_S, freeing the node;
- the task manager's job is cancelled mid-run and a second job running `modgait resume`
  ends with the result of the undisturbed run;
- `scancel` of a worker task: its workers finish the trials they hold and exit within the
  grace (KillWait); `scancel --signal=KILL` of another loses only its leases, which expire
  and are redone by other workers; the run's result is still the undisturbed one.

Skipped, saying why, without Slurm's and munge's binaries (apt-get install slurm-wlm
munge) or without root. Needs about a minute.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from modgait.protocol.client import ApiClient

from modgait.local_server import server_process
from tests.deploy.conftest import wait_for
from tests.faults.conftest import Snapshot

ROOT = Path(__file__).resolve().parents[2]
SLURM = ROOT / "deploy" / "slurm"
TOKEN = "slurm-test-token-0123456789abcdef"
LEASE_S = 3.0  # a killed task's trials come back within seconds
IDLE_EXIT_S = 4
TRIALS = 3
EVALUATIONS = 24
# A 2-second quadruped gait (CPG, 12 parameters), GA with 8 individuals: 24 evaluations in
# 5 generations, 72 trials of a fraction of a second each (long enough to be caught holding
# trials, short enough for the whole module to take about a minute).
RUN_ARGS = [
    "--robot", "quadruped", "--controller", "cpg", "--duration", "2",
    "--algorithm", "ga", "-o", "population_size=8", "--budget", str(EVALUATIONS),
    "--trials", str(TRIALS), "--seed", "5", "--no-render",
]  # fmt: skip
TOOLS = ("munged", "slurmctld", "slurmd", "sbatch", "scancel", "scontrol", "sinfo", "squeue")

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(420)]


def _why_not() -> str | None:
    missing = [tool for tool in TOOLS if shutil.which(tool) is None]
    if missing:
        return f"no {', '.join(missing)} (apt-get install slurm-wlm munge)"
    if os.geteuid() != 0:
        return "a Slurm cluster needs root (slurmd starts jobs as their users)"
    return None


class Slurm:
    """The test's cluster: submit, signal and inspect jobs through the real commands."""

    def __init__(self, folder: Path, env: dict[str, str]) -> None:
        self.folder = folder
        self.env = env

    def run(self, *argv: str, check: bool = True) -> str:
        result = subprocess.run(argv, env=self.env, capture_output=True, text=True, timeout=60)
        if check and result.returncode != 0:
            raise AssertionError(f"{' '.join(argv)} failed ({result.returncode}): {result.stderr}")
        return result.stdout

    def sbatch(self, script: str, *args: str, options: tuple[str, ...] = (), env: dict[str, str] | None = None) -> str:
        """Submit deploy/slurm/SCRIPT with `sbatch` as the docs do; the job id."""
        argv = ["sbatch", "--parsable", f"--chdir={self.folder}", *options, str(SLURM / script), *args]
        result = subprocess.run(argv, env={**self.env, **(env or {})}, capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, f"sbatch failed: {result.stderr}"
        return result.stdout.strip().split(";")[0]

    def states(self, job_id: str) -> dict[str, str]:
        """{job or array task id: JobState}, e.g. {"4_0": "RUNNING", "4_1": "PENDING"}."""
        out = self.run("scontrol", "show", "job", "-o", job_id, check=False)
        states = {}
        for line in out.splitlines():
            fields = dict(re.findall(r"(\w+)=(\S*)", line))
            task = fields.get("ArrayTaskId")
            key = f"{fields['ArrayJobId']}_{task}" if task and task.isdigit() else fields["JobId"]
            states[key] = fields["JobState"]
        return states

    def wait_state(self, job_id: str, wanted: set[str], timeout_s: float, *, logs: Callable[[], str]) -> dict[str, str]:
        """Wait until every task of the job is in one of `wanted` (e.g. COMPLETED)."""
        seen: dict[str, str] = {}

        def arrived() -> dict[str, str] | None:
            seen.clear()
            seen.update(self.states(job_id))
            return seen if seen and set(seen.values()) <= wanted else None

        return wait_for(arrived, timeout_s, lambda: f"job {job_id} in {wanted}, still {seen}", logs)

    def kill_outright(self, task: str) -> None:
        """SIGKILL every process of a job or array task, as `scontrol listpids` lists them."""
        fields = dict(re.findall(r"(\w+)=(\S*)", self.run("scontrol", "show", "job", "-o", task).splitlines()[0]))
        lines = self.run("scontrol", "listpids", fields["JobId"]).splitlines()[1:]
        pids = [int(line.split()[0]) for line in lines if line.strip()]
        assert pids, f"no processes of {task}"
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)

    def output(self, name: str) -> str:
        path = self.folder / name
        return path.read_text(errors="replace") if path.exists() else ""

    def logs(self) -> str:
        return "\n".join(
            f"--- {path.name}\n{path.read_text(errors='replace')[-2500:]}" for path in sorted(self.folder.glob("*.out"))
        )

    def node_state(self) -> str:
        return self.run("sinfo", "-h", "-N", "-o", "%T").strip()


@pytest.fixture(scope="module")
def slurm(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Slurm]:
    reason = _why_not()
    if reason:
        pytest.skip(reason)
    folder = tmp_path_factory.mktemp("slurm")
    script = str(SLURM / "single-node-cluster.sh")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MODGAIT_", "SLURM_"))}
    try:
        started = subprocess.run([script, "start", str(folder)], env=env, capture_output=True, text=True, timeout=120)
        assert started.returncode == 0, f"the cluster did not start:\n{started.stdout}{started.stderr}"
        yield Slurm(folder, {**env, "SLURM_CONF": str(folder / "slurm.conf"), "PYTHONUNBUFFERED": "1"})
    finally:
        # cancels every job of this cluster, then stops its daemons: nothing is left running
        subprocess.run([script, "stop", str(folder)], env=env, capture_output=True, timeout=120)


@pytest.fixture(scope="module")
def server(slurm: Slurm) -> Iterator[Any]:
    with server_process(
        f"sqlite:///{slurm.folder}/modgait.db", token=TOKEN, lease_s=LEASE_S, threads=16,
        log_path=str(slurm.folder / "server.log"),
    ) as live:  # fmt: skip
        slurm.env.update(
            MODGAIT_SERVER=live.url,
            MODGAIT_TOKEN=TOKEN,
            # the workers and task managers run from the virtualenv that runs this test
            MODGAIT_VENV=sys.prefix,
            # short long polls and small claims: many workers share a small run
            MODGAIT_WORKER_WAIT="1",
            MODGAIT_WORKER_MAX_BATCH="2",
        )
        yield live


@pytest.fixture(scope="module")
def api(server: Any) -> Iterator[ApiClient]:
    with ApiClient(server.url, TOKEN) as client:
        yield client


def workers(slurm: Slurm, tasks: str, *, cpus: int, idle_exit_s: int = IDLE_EXIT_S) -> str:
    return slurm.sbatch(
        "modgait-workers.sbatch",
        options=(f"--array={tasks}", f"--cpus-per-task={cpus}"),
        env={"IDLE_EXIT_S": str(idle_exit_s)},
    )


def task_manager(slurm: Slurm, *args: str) -> str:
    return slurm.sbatch("modgait-taskmanager.sbatch", *args)


def run_id_of(slurm: Slurm, job_id: str) -> str:
    """The run a task manager job created, from the first line of its log."""
    log = f"modgait-taskmanager-{job_id}.out"
    match = wait_for(lambda: re.search(r"created run (\w+)", slurm.output(log)), 120, f"job {job_id} to create a run", slurm.logs)
    return match[1]


def posted(api: ApiClient, run_id: str, slurm: Slurm) -> None:
    """Wait until the task manager has posted its first generation."""
    wait_for(lambda: api.get_run(run_id)["counts"]["pending"], 120, "the first generation posted", slurm.logs)


def worker_ids(slurm: Slurm, task: str, procs: int) -> set[str]:
    """The worker ids of one array task, from its log, once all its processes started."""

    def started() -> set[str] | None:
        ids = set(re.findall(r"worker (\S+) started on", slurm.output(f"modgait-workers-{task}.out")))
        return ids if len(ids) == procs else None

    return wait_for(started, 120, f"task {task} to start {procs} workers", slurm.logs)


def held_trials(api: ApiClient, run_id: str, ids: set[str]) -> set[tuple[str, int]]:
    """(evaluation id, trial) of every trial leased to one of `ids` right now."""
    page = api.list_evaluations(run_id, status="running", limit=100)
    return {
        (ev["id"], t["trial"])
        for ev in page["evaluations"]
        for t in ev["trials"]
        if t["status"] == "running" and t["worker_id"] in ids
    }


def freeze_holding(slurm: Slurm, api: ApiClient, run_id: str, task: str, ids: set[str]) -> set[tuple[str, int]]:
    """Stop every process of an array task (SIGSTOP through Slurm) at a moment when it holds
    leased trials, and return them: what it holds is then known exactly. Trials take a
    fraction of a second, so a freeze usually lands mid-trial; one that lands between two
    claims is let go and tried again."""
    for _ in range(100):
        slurm.run("scancel", "--full", "--signal=STOP", task)
        time.sleep(0.3)  # the signal reaches the processes; a result in flight lands
        held = held_trials(api, run_id, ids)
        if held:
            return held
        slurm.run("scancel", "--full", "--signal=CONT", task)
        time.sleep(0.1)
    raise AssertionError(f"never caught {task} holding trials\n{slurm.logs()}")


def snapshot(api: ApiClient, run_id: str) -> Snapshot:
    return Snapshot(run=api.get_run(run_id), evaluations=list(api.iter_evaluations(run_id, page_size=10)))


@pytest.fixture(scope="module")
def reference(slurm: Slurm, api: ApiClient) -> Snapshot:
    """The run done undisturbed: an array of two workers and a task manager job."""
    tm = task_manager(slurm, "optimise", *RUN_ARGS, "--name", "reference")
    run_id = run_id_of(slurm, tm)
    posted(api, run_id, slurm)  # workers that found no work would leave after IDLE_EXIT_S
    array = workers(slurm, "0-1", cpus=1)
    slurm.wait_state(tm, {"COMPLETED"}, 240, logs=slurm.logs)
    snap = snapshot(api, run_id)
    snap.check_complete(trials=TRIALS, evaluations=EVALUATIONS)
    # idle workers leave by themselves (IDLE_EXIT_S), and the node is free again
    states = slurm.wait_state(array, {"COMPLETED"}, 60 + IDLE_EXIT_S, logs=slurm.logs)
    assert len(states) == 2, states
    for task in states:
        assert f"idle for {IDLE_EXIT_S}s" in slurm.output(f"modgait-workers-{task}.out")
    wait_for(lambda: slurm.node_state() == "idle", 30, "the node idle again", slurm.logs)
    return snap


def test_an_array_of_workers_completes_a_run_and_leaves_when_idle(reference: Snapshot) -> None:
    # every evaluation once, with all its trials, done by the array's workers
    workers_seen = {t["worker_id"] for t in reference.trials()}
    assert len({w.rsplit("-", 1)[0] for w in workers_seen}) == 2, f"both tasks worked: {workers_seen}"


def test_task_manager_job_cancelled_then_resumed_by_a_second_job(
    slurm: Slurm, api: ApiClient, reference: Snapshot
) -> None:
    tm = task_manager(slurm, "optimise", *RUN_ARGS, "--name", "resumed")
    run_id = run_id_of(slurm, tm)
    posted(api, run_id, slurm)
    array = workers(slurm, "0-1", cpus=1, idle_exit_s=30)  # they wait out the gap between the two jobs
    wait_for(lambda: api.get_run(run_id)["counts"]["done"] >= 8, 180, "8 evaluations done", slurm.logs)
    slurm.run("scancel", tm)
    slurm.wait_state(tm, {"CANCELLED"}, 60, logs=slurm.logs)
    stopped = api.get_run(run_id)
    assert stopped["status"] != "finished" and stopped["counts"]["done"] < EVALUATIONS, stopped

    second = task_manager(slurm, "resume", run_id)
    slurm.wait_state(second, {"COMPLETED"}, 240, logs=slurm.logs)
    snap = snapshot(api, run_id)
    snap.check_complete(trials=TRIALS, evaluations=EVALUATIONS)
    assert snap.canonical() == reference.canonical(), snap.diff(reference)
    assert (snap.run["best"]["params"], snap.run["best"]["fitness"]) == (
        reference.run["best"]["params"], reference.run["best"]["fitness"]
    )
    slurm.run("scancel", array)
    slurm.wait_state(array, {"CANCELLED", "COMPLETED"}, 60, logs=slurm.logs)


def test_worker_tasks_stopped_by_scancel_finish_their_trials_and_killed_ones_lose_only_leases(
    slurm: Slurm, api: ApiClient, reference: Snapshot
) -> None:
    procs = 2  # two processes per task: the supervisor passes Slurm's signal on to both
    tm = task_manager(slurm, "optimise", *RUN_ARGS, "--name", "faults")
    run_id = run_id_of(slurm, tm)
    posted(api, run_id, slurm)
    array = workers(slurm, "0-1", cpus=procs)
    warm_task, killed_task = f"{array}_0", f"{array}_1"
    warm_ids, killed_ids = worker_ids(slurm, warm_task, procs), worker_ids(slurm, killed_task, procs)

    # scancel: Slurm sends SIGTERM, the workers finish what they hold, post it and exit
    wait_for(lambda: held_trials(api, run_id, warm_ids), 120, "the first task holding trials", slurm.logs)
    held_warm = freeze_holding(slurm, api, run_id, warm_task, warm_ids)
    slurm.run("scancel", warm_task)  # Slurm sends SIGCONT, then SIGTERM (SIGKILL after KillWait)
    slurm.wait_state(warm_task, {"CANCELLED"}, 60, logs=slurm.logs)
    log = slurm.output(f"modgait-workers-{warm_task}.out")
    assert "warm shutdown" in log and "cold shutdown" not in log, log[-3000:]
    for worker_id in warm_ids:  # each process exited by itself, all results sent (not killed at KillWait)
        assert re.search(rf"worker {worker_id} stopped: \d+ done, 0 failed, 0 unsent", log), log[-3000:]

    # killed outright while it holds trials (as the OOM killer or a node failure would: in
    # Slurm 22.05 `scancel --signal=KILL` is a cancel like `scancel`, SIGTERM first): they
    # are lost with it
    held_killed = freeze_holding(slurm, api, run_id, killed_task, killed_ids)
    slurm.kill_outright(killed_task)
    slurm.wait_state(killed_task, {"CANCELLED", "FAILED"}, 60, logs=slurm.logs)
    log = slurm.output(f"modgait-workers-{killed_task}.out")
    assert "shutdown" not in log and "stopped:" not in log, log[-3000:]

    # nobody else is left to take the expired leases (which may take a few seconds to come back)
    rescue = workers(slurm, "0", cpus=1, idle_exit_s=2 * IDLE_EXIT_S)
    slurm.wait_state(tm, {"COMPLETED"}, 240, logs=slurm.logs)
    snap = snapshot(api, run_id)
    snap.check_complete(trials=TRIALS, evaluations=EVALUATIONS)
    assert snap.canonical() == reference.canonical(), snap.diff(reference)
    trials = {(ev["id"], t["trial"]): t for ev in snap.evaluations for t in ev["trials"]}
    for key in held_warm:
        assert trials[key]["worker_id"] in warm_ids and trials[key]["attempts"] == 1, trials[key]
    for key in held_killed:
        assert trials[key]["worker_id"] not in killed_ids and trials[key]["attempts"] >= 2, trials[key]
    # the reference saw idle workers leave by themselves; this one need not idle out its 8 s
    slurm.run("scancel", rescue)
    slurm.wait_state(f"{rescue}_0", {"CANCELLED", "COMPLETED"}, 60, logs=slurm.logs)
