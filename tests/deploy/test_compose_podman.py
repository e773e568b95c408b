"""docker-compose.yml brought up for real with podman-compose, on the image that
deploy/podman/build-image.sh built from the Dockerfile: the server's health check passes,
a worker container registers, a `modgait optimise` run in the taskmanager container
finishes, and the run is still there after `down` and `up` (the server's named volume).

No image registry is reachable where this runs, so the mongo service (mongo:7.0) cannot be
pulled: the compose file is run as it is except that the mongo service is left out and the
server's `--store` points at SQLite on its volume (derived_compose below says exactly what
changes). Everything else, image, commands, environment, ports, volume, health check,
init, is the user's file.

Minutes of building come first, so this test runs only when asked: `.ci/run-deploy`
(MODGAIT_TEST_IMAGE=1, after build-image.sh).
"""

from __future__ import annotations

import copy
import json
import os
import secrets
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from modgait.protocol.client import ApiClient
from modgait.server.embedded import free_port

from tests.deploy.conftest import wait_for

ROOT = Path(__file__).resolve().parents[2]
IN_PODMAN_ENV = ROOT / "deploy" / "podman" / "in-podman-env.sh"
PROJECT = "modgait-composetest"  # not the user's project name: its volumes stay apart
SQLITE_STORE = "sqlite:////data/modgait.db"
IMAGE = "modgait:latest"
POLL_S = 0.5  # each look is a podman command

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(900)]


def _why_not() -> str | None:
    if os.environ.get("MODGAIT_TEST_IMAGE") != "1":
        return "builds and runs the container image (minutes): run .ci/run-deploy"
    missing = [tool for tool in ("podman", "podman-compose") if shutil.which(tool) is None]
    if missing:
        return f"no {', '.join(missing)} (apt-get install podman podman-compose)"
    if _needs_namespace() and os.environ.get("MODGAIT_PODMAN_NS") != "1":
        # podman's network namespaces are mounts: every podman call of the test must see
        # them, so all run in the one mount namespace in-podman-env.sh makes
        return "run pytest through deploy/podman/in-podman-env.sh on this host (.ci/run-deploy does)"
    return None


def _needs_namespace() -> bool:
    """The test of podman-env.sh: a hybrid cgroup host, where podman runs in a private
    mount namespace without the cgroup2 `unified` mount."""
    with open("/proc/mounts") as mounts:
        return any(line.split()[1:3] == ["/sys/fs/cgroup/unified", "cgroup2"] for line in mounts)


def derived_compose(compose: dict[str, Any]) -> dict[str, Any]:
    """docker-compose.yml without MongoDB: the mongo service, its volume and the server's
    dependency on it are dropped and the server's --store is SQLite on /data (its named
    volume). The build context is made absolute, since this file lives elsewhere."""
    derived = copy.deepcopy(compose)
    derived["services"].pop("mongo")
    derived["volumes"].pop("mongo-data")
    server = derived["services"]["server"]
    command = server["command"]
    command[command.index("--store") + 1] = SQLITE_STORE
    server.pop("depends_on")
    for service in derived["services"].values():
        if "build" in service:
            service["build"] = {**service["build"], "context": str(ROOT)}
    return derived


def test_derived_compose_changes_only_the_store(compose_raw: dict[str, Any]) -> None:
    # runs everywhere: what the real test below leaves out of the user's file
    derived = derived_compose(compose_raw)
    assert set(compose_raw["services"]) - set(derived["services"]) == {"mongo"}
    for name, service in derived["services"].items():
        original = compose_raw["services"][name]
        if name == "server":
            changed = {k for k in {*service, *original} if service.get(k) != original.get(k)}
            assert changed <= {"command", "depends_on", "build"}, changed
            store = original["command"][original["command"].index("--store") + 1]
            assert [a if a != SQLITE_STORE else store for a in service["command"]] == original["command"]
        else:
            assert {k: v for k, v in service.items() if k != "build"} == {
                k: v for k, v in original.items() if k != "build"
            }


class Compose:
    """podman-compose on the derived file, every call with deploy/podman's settings."""

    def __init__(self, folder: Path, env: dict[str, str]) -> None:
        self.file = folder / "docker-compose.yml"
        self.env = env
        self.folder = folder

    def podman(self, *args: str, check: bool = True, timeout: float = 300) -> subprocess.CompletedProcess[str]:
        result = subprocess.run(
            [str(IN_PODMAN_ENV), *args], env=self.env, capture_output=True, text=True, timeout=timeout
        )
        with open(self.folder / "commands.log", "a") as log:
            log.write(f"$ {' '.join(args)}\n{result.stdout}{result.stderr}(exit {result.returncode})\n")
        if check and result.returncode != 0:
            raise AssertionError(f"{' '.join(args)} failed ({result.returncode}):\n{result.stdout}\n{result.stderr}")
        return result

    def compose(self, *args: str, check: bool = True, timeout: float = 300) -> subprocess.CompletedProcess[str]:
        return self.podman("podman-compose", "-p", PROJECT, "-f", str(self.file), *args, check=check, timeout=timeout)

    def container(self, service: str) -> str:
        return f"{PROJECT}_{service}_1"

    def logs(self, service: str) -> str:
        return self.podman("podman", "logs", self.container(service), check=False).stdout[-3000:]


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory, compose_raw: dict[str, Any]) -> Iterator[tuple[Compose, str]]:
    reason = _why_not()
    if reason:
        pytest.skip(reason)
    yaml = pytest.importorskip("yaml")
    folder = tmp_path_factory.mktemp("compose")
    (folder / "docker-compose.yml").write_text(yaml.safe_dump(derived_compose(compose_raw), sort_keys=False))
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("MODGAIT_")}
    env.update(
        MODGAIT_TOKEN=secrets.token_hex(16),
        MODGAIT_PUBLISH=f"127.0.0.1:{port}",
        MODGAIT_PUBLIC_URL=f"http://127.0.0.1:{port}",
        MODGAIT_WORKER_PROCS="2",
        MODGAIT_SERVER_HTTP_PROCS="2",
    )
    c = Compose(folder, env)
    image = c.podman("podman", "image", "exists", IMAGE, check=False)
    if image.returncode != 0:
        pytest.fail(f"no image {IMAGE}: run deploy/podman/build-image.sh first")
    try:
        c.compose("down", "-v", check=False)
        yield c, f"http://127.0.0.1:{port}"
    finally:
        c.compose("down", "-v", check=False, timeout=120)
        c.podman("podman", "network", "rm", f"{PROJECT}_default", check=False)  # down leaves it


def health_check_passes(c: Compose) -> bool:
    """The compose file's own health test, run by podman inside the server container."""
    return c.podman("podman", "healthcheck", "run", c.container("server"), check=False).returncode == 0


def test_compose_up_run_and_data_survive_down_up(stack: tuple[Compose, str]) -> None:
    c, url = stack
    c.compose("up", "-d", "server")
    wait_for(lambda: health_check_passes(c), 120, "the server's health check", lambda: c.logs("server"), every_s=POLL_S)
    api = ApiClient(url, c.env["MODGAIT_TOKEN"])
    assert api.health()["store"] == SQLITE_STORE

    c.compose("up", "-d", "--no-deps", "worker")
    # MODGAIT_WORKER_PROCS=2: both processes of the one worker container register
    wait_for(lambda: len(api.list_workers()) == 2, 120, "the worker container registering", lambda: c.logs("worker"), every_s=POLL_S)
    assert {w["host"] for w in api.list_workers()} == {c.podman("podman", "inspect", "-f", "{{.Config.Hostname}}", c.container("worker")).stdout.strip()}

    run = c.compose(
        "run", "--rm", "--no-deps", "taskmanager",
        "optimise", "--robot", "quadruped", "--duration", "1", "-a", "ga", "-o", "population_size=6",
        "--budget", "12", "--trials", "1", "--seed", "3", "--name", "composed", "--no-render",
        timeout=600,
    )  # fmt: skip
    assert "finished" in run.stdout, run.stdout + run.stderr
    (listed,) = [r for r in api.list_runs()["runs"] if r["name"] == "composed"]
    assert listed["status"] == "finished" and listed["counts"]["done"] == 12, listed
    before = json.dumps(api.history(listed["id"]), sort_keys=True)

    # down keeps named volumes: a new server container finds the run as it was
    c.compose("down", timeout=180)
    assert c.podman("podman", "container", "exists", c.container("server"), check=False).returncode != 0
    c.compose("up", "-d", "server")
    wait_for(lambda: health_check_passes(c), 120, "the server's health check after up", lambda: c.logs("server"), every_s=POLL_S)
    assert json.dumps(api.history(listed["id"]), sort_keys=True) == before
    assert api.get_run(listed["id"])["status"] == "finished"
