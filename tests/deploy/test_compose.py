"""docker-compose.yml: parses, runs real `modgait` commands, and its services line up."""

from __future__ import annotations

import re
import shlex
from typing import Any
from urllib.parse import urlparse

import click
import pytest

MODGAIT_SERVICES = {"server", "worker", "taskmanager"}
LONG_RUNNING = {"mongo", "server", "worker"}


def command_args(service: dict[str, Any]) -> list[str]:
    command = service.get("command")
    assert command, "a modgait service needs a command (the image's default is --help)"
    return shlex.split(command) if isinstance(command, str) else [str(a) for a in command]


def container_env(kit: Any, service: dict[str, Any]) -> dict[str, str]:
    """What the container's process sees: the image's ENV, then the service's environment."""
    return {**kit.dockerfile_env(), **kit.environment_of(service)}


@pytest.fixture(scope="module")
def parsed(kit: Any, modgait_services: dict[str, dict[str, Any]]) -> dict[str, Any]:
    return {
        name: kit.parse(command_args(svc), container_env(kit, svc))
        for name, svc in modgait_services.items()
    }


def container_port(mapping: str | dict[str, Any]) -> int:
    if isinstance(mapping, dict):
        return int(mapping["target"])
    return int(str(mapping).rsplit(":", 1)[-1].split("/")[0])


def test_services_present(compose: dict[str, Any], modgait_services: dict[str, Any]) -> None:
    assert set(compose["services"]) == {"mongo", *MODGAIT_SERVICES}
    assert set(modgait_services) == MODGAIT_SERVICES


def test_parser_rejects_unknown_flags(kit: Any) -> None:
    # The checks below are only worth something if a wrong flag fails the parse.
    with pytest.raises(click.UsageError):
        kit.parse(["server", "--no-such-flag", "1"], {})
    with pytest.raises(click.UsageError):
        kit.parse(["no-such-command"], {})


def test_every_command_is_a_real_modgait_command(parsed: dict[str, Any]) -> None:
    # Parsing already happened in the fixture (unknown flag / bad value -> UsageError);
    # here: each service runs the subcommand its name promises.
    assert parsed["server"].path == ["modgait", "server"]
    assert parsed["worker"].path == ["modgait", "worker"]
    assert parsed["taskmanager"].path == ["modgait", "optimise"]


def test_server_port_is_what_workers_use(compose: dict[str, Any], parsed: dict[str, Any]) -> None:
    server = compose["services"]["server"]
    port = int(parsed["server"].value("--port"))
    assert parsed["server"].value("--host") == "0.0.0.0"
    assert [container_port(m) for m in server["ports"]] == [port]
    health = " ".join(server["healthcheck"]["test"])
    assert f"http://127.0.0.1:{port}/api/v1/health" in health
    for client in ("worker", "taskmanager"):
        url = urlparse(parsed[client].value("--server"))
        assert (url.scheme, url.hostname, url.port) == ("http", "server", port), client
        assert compose["services"][client]["depends_on"]["server"]["condition"] == "service_healthy"


def test_store_is_the_mongo_service(compose: dict[str, Any], parsed: dict[str, Any]) -> None:
    url = urlparse(parsed["server"].value("--store"))
    assert url.scheme == "mongodb"
    assert url.hostname in compose["services"], "the store host must be a compose service"
    mongo = compose["services"][url.hostname]
    assert mongo["image"].split(":")[0] == "mongo", "official MongoDB image"
    assert url.port in (None, 27017), "the official image listens on 27017"
    assert url.path.strip("/"), "name the database"
    assert compose["services"]["server"]["depends_on"][url.hostname]["condition"] == "service_healthy"


def test_mongo_data_on_a_named_volume(compose: dict[str, Any]) -> None:
    mongo = compose["services"]["mongo"]
    assert "ports" not in mongo, "MongoDB has no auth here: never publish its port"
    named = {v.split(":")[0]: v.split(":")[1] for v in mongo["volumes"]}
    assert named.get("mongo-data") == "/data/db"
    assert "mongo-data" in compose["volumes"]
    for svc in compose["services"].values():
        for volume in svc.get("volumes", []):
            source = volume.split(":")[0]
            if not source.startswith((".", "/")):
                assert source in compose["volumes"], f"undeclared named volume {source}"


def test_token_is_required_and_reaches_every_modgait_process(
    kit: Any, compose_raw: dict[str, Any], parsed: dict[str, Any]
) -> None:
    for name in MODGAIT_SERVICES:
        raw = kit.environment_of(compose_raw["services"][name])["MODGAIT_TOKEN"]
        assert raw.startswith("${MODGAIT_TOKEN:?"), f"{name}: the token must be required"
        with pytest.raises(kit.MissingVariable):
            kit.interpolate(raw, {})
        with pytest.raises(kit.MissingVariable):
            kit.interpolate(raw, {"MODGAIT_TOKEN": ""})
        assert parsed[name].value("--token") == kit.OPERATOR_ENV["MODGAIT_TOKEN"], name


def test_environment_is_read_by_the_command(
    kit: Any, modgait_services: dict[str, Any], parsed: dict[str, Any]
) -> None:
    # A misspelt variable (MODGAIT_SEVER=...) would be silently ignored by the process.
    for name, svc in modgait_services.items():
        names = {k for k in kit.environment_of(svc) if k.startswith("MODGAIT_")}
        unread = names - parsed[name].envvars()
        assert not unread, f"{name} sets {sorted(unread)} but `{' '.join(parsed[name].path)}` reads none of them"


def test_workers_scale(compose: dict[str, Any]) -> None:
    worker = compose["services"]["worker"]
    for key in ("container_name", "ports", "hostname"):
        assert key not in worker, f"`--scale worker=N` needs worker without {key}"
    assert "deploy" not in worker or "replicas" not in worker["deploy"], "scale from the command line"


def test_healthchecks_and_restart_policies(compose: dict[str, Any]) -> None:
    services = compose["services"]
    for name in ("mongo", "server"):
        test = services[name]["healthcheck"]["test"]
        assert test[0] in ("CMD", "CMD-SHELL") and len(test) > 1, name
    for name in LONG_RUNNING:
        assert services[name]["restart"] in ("always", "unless-stopped"), name
    # A restarted `optimise` would create a second run: the task manager is one-shot.
    taskmanager = services["taskmanager"]
    assert taskmanager["restart"] == "no"
    assert taskmanager["profiles"], "started by hand only"
    for svc in services.values():
        for dep in svc.get("depends_on", {}):
            assert dep in services


def test_interpolation_semantics(kit: Any) -> None:
    # The checks above rely on this small re-implementation of compose's rules.
    env = {"A": "1", "E": ""}
    assert kit.interpolate("${A:-2}/${B:-2}/${E:-2}/${E-2}/$A/$$A", env) == "1/2/2//1/$A"
    assert kit.interpolate("${A:?x}", env) == "1"
    with pytest.raises(kit.MissingVariable, match="needed"):
        kit.interpolate("${B:?needed}", env)
    assert not re.search(r"\$\{", str(kit.interpolate_tree({"a": ["${A}"]}, env)))


def test_server_healthcheck_command_works(compose: dict[str, Any], tmp_path: Any) -> None:
    """Run the server's healthcheck as written (with this interpreter as `python`, and the
    live test server's port): healthy while the server answers, failing once it is gone."""
    import shlex
    import subprocess
    import sys

    from modgait.server.embedded import live_server

    test = compose["services"]["server"]["healthcheck"]["test"]
    assert test[0] == "CMD-SHELL" and len(test) == 2, test  # one line, as /bin/sh -c runs it
    words = shlex.split(test[1])
    assert words[0] == "python"
    argv = [sys.executable, *words[1:]]
    with live_server(f"sqlite:///{tmp_path}/h.db", token="t0ken") as url:
        port = url.rsplit(":", 1)[1]
        live = [arg.replace("127.0.0.1:8642", f"127.0.0.1:{port}") for arg in argv]
        assert live != argv, "the healthcheck names the server's port"
        assert subprocess.run(live, capture_output=True, timeout=30).returncode == 0
    assert subprocess.run(live, capture_output=True, timeout=30).returncode != 0


def test_taskmanager_prints_a_url_the_hosts_browser_reaches(
    compose: dict[str, Any], parsed: dict[str, Any]
) -> None:
    # `server` resolves only inside the compose network; the dashboard links must not use it
    public = urlparse(parsed["taskmanager"].value("--public-url"))
    assert public.scheme in ("http", "https") and public.hostname
    assert public.hostname not in compose["services"], "a compose service name is not reachable from the host"
    published = [str(p).split(":")[-2] if str(p).count(":") else str(p) for p in compose["services"]["server"]["ports"]]
    assert str(public.port or 80) in published, "the public URL uses the server's published port"


def test_only_the_server_has_a_data_volume(kit: Any, compose: dict[str, Any]) -> None:
    # an image-level VOLUME would give every worker container an anonymous, unused volume
    assert not [args for ins, args in kit.dockerfile_instructions() if ins == "VOLUME"]
    data_dir = kit.dockerfile_env()["MODGAIT_DATA_DIR"]
    server_targets = [v.split(":")[1] for v in compose["services"]["server"]["volumes"]]
    assert data_dir in server_targets
    for name in ("worker", "taskmanager"):
        assert not compose["services"][name].get("volumes"), name
