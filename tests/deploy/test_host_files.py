"""deploy/: the systemd unit for lab-machine workers and the TLS reverse-proxy examples."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

LONGEST_POLL_S = 60  # evaluations/wait answers within 60 s at the latest (docs/api.md)


def unit_sections(path: Path) -> dict[str, dict[str, list[str]]]:
    """A systemd unit as {section: {key: [values...]}} (keys may repeat)."""
    sections: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] | None = None
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            current = sections.setdefault(line[1:-1], {})
            continue
        assert current is not None, f"{path.name}: key outside a section: {line}"
        key, sep, value = line.partition("=")
        assert sep, f"{path.name}: not key=value: {line}"
        current.setdefault(key.strip(), []).append(value.strip())
    return sections


def env_file(path: Path) -> dict[str, str]:
    pairs = {}
    for line in path.read_text().splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            key, _, value = line.partition("=")
            pairs[key.strip()] = value.strip()
    return pairs


def seconds(value: str) -> float:
    match = re.fullmatch(r"(\d+(?:\.\d+)?)(ms|s|m|h)?", value)
    assert match, value
    scale = {"ms": 0.001, "s": 1, None: 1, "m": 60, "h": 3600}[match[2]]
    return float(match[1]) * scale


@pytest.fixture(scope="module")
def unit(root: Path) -> dict[str, dict[str, list[str]]]:
    return unit_sections(root / "deploy" / "modgait-worker.service")


def test_worker_unit_runs_a_real_worker_command(kit: Any, root: Path, unit: dict[str, Any]) -> None:
    service = unit["Service"]
    (exec_start,) = service["ExecStart"]
    argv = shlex.split(exec_start)
    assert argv[0].startswith("/") and Path(argv[0]).name == "modgait", "systemd needs an absolute path"
    env = env_file(root / "deploy" / "worker.env.example")
    parsed = kit.parse(argv[1:], env)
    assert parsed.path == ["modgait", "worker"]
    assert parsed.value("--server") == env["MODGAIT_SERVER"]
    assert parsed.value("--token") == env["MODGAIT_TOKEN"]
    unread = {k for k in env if k.startswith("MODGAIT_")} - parsed.envvars()
    assert not unread, f"worker.env.example sets {sorted(unread)}, which the worker never reads"
    assert "MODGAIT_TOKEN" not in exec_start and "--token" not in argv, "keep the token out of `ps`"


def test_worker_unit_is_safe_and_comes_back(unit: dict[str, Any]) -> None:
    service = unit["Service"]
    assert service["User"][0] not in ("root", "0")
    assert service["EnvironmentFile"], "URL and token come from an environment file"
    assert service["Restart"][0] in ("always", "on-failure")
    assert service["KillSignal"][0] in ("SIGTERM", "SIGINT"), "the worker shuts down cleanly on these"
    assert seconds(service["TimeoutStopSec"][0]) >= 10
    assert "network-online.target" in unit["Unit"]["After"][0]
    assert unit["Install"]["WantedBy"] == ["multi-user.target"]


def test_nginx_example_outlasts_long_polls(root: Path, compose: dict[str, Any]) -> None:
    text = (root / "deploy" / "nginx-modgait.conf").read_text()
    for directive in ("proxy_read_timeout", "proxy_send_timeout"):
        (value,) = re.findall(rf"^\s*{directive}\s+(\S+);", text, flags=re.M)
        assert seconds(value) > LONGEST_POLL_S, directive
    (body,) = re.findall(r"^\s*client_max_body_size\s+(\d+)m;", text, flags=re.M)
    assert int(body) >= 20, "artifacts may be 20 MB"
    (upstream,) = re.findall(r"^\s*server\s+127\.0\.0\.1:(\d+);", text, flags=re.M)
    ports = compose["services"]["server"]["ports"]
    assert [str(p).split(":")[-1] for p in ports] == [upstream], "proxy to the server's port"


def test_caddy_example_outlasts_long_polls(root: Path) -> None:
    text = (root / "deploy" / "Caddyfile").read_text()
    (value,) = re.findall(r"^\s*response_header_timeout\s+(\S+)", text, flags=re.M)
    assert seconds(value) > LONGEST_POLL_S


@pytest.mark.skipif(not (shutil.which("nginx") and shutil.which("openssl")), reason="nginx/openssl not installed")
def test_nginx_accepts_the_example(root: Path, tmp_path: Path) -> None:
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=t",
         "-keyout", str(tmp_path / "privkey.pem"), "-out", str(tmp_path / "fullchain.pem")],
        check=True, capture_output=True, timeout=60,
    )
    site = (root / "deploy" / "nginx-modgait.conf").read_text().replace("/etc/ssl/modgait", str(tmp_path))
    (tmp_path / "site.conf").write_text(site)
    (tmp_path / "nginx.conf").write_text(
        f"pid {tmp_path}/nginx.pid;\nerror_log stderr;\nevents {{}}\n"
        f"http {{\n include {tmp_path}/site.conf;\n}}\n"
    )
    result = subprocess.run(["nginx", "-t", "-p", str(tmp_path), "-c", str(tmp_path / "nginx.conf")],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stderr


@pytest.mark.skipif(not shutil.which("caddy"), reason="caddy not installed")
def test_caddy_accepts_the_example(root: Path) -> None:
    result = subprocess.run(["caddy", "adapt", "--config", str(root / "deploy" / "Caddyfile"),
                             "--adapter", "caddyfile"], capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stderr
    assert '"response_header_timeout":120000000000' in result.stdout.replace(" ", "")


def test_worker_unit_does_not_restart_a_refused_worker(unit: dict[str, Any]) -> None:
    # `modgait worker` exits 2 when the server refuses it (bad token): restarting it every
    # RestartSec would retry the same token forever (test_refused_worker_exits_2 below).
    statuses = " ".join(unit["Service"].get("RestartPreventExitStatus", [])).split()
    assert "2" in statuses


def test_refused_worker_exits_2(tmp_path: Path) -> None:
    from modgait.server.embedded import live_server

    with live_server(f"sqlite:///{tmp_path}/modgait.db", token="the-right-token") as url:
        result = subprocess.run(
            [sys.executable, "-m", "modgait", "worker", "--server", url, "--procs", "1",
             "--wait", "0", "--idle-exit", "30"],
            env={**os.environ, "MODGAIT_TOKEN": "a-wrong-token"},
            capture_output=True, text=True, timeout=120,
        )
    assert result.returncode == 2, (result.returncode, result.stderr[-2000:])
    assert "refuses" in result.stderr
