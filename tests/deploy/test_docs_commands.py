"""The deployment commands printed in README.md and docs/deploy.md work with the files."""

from __future__ import annotations

import re
import shlex
from pathlib import Path
from typing import Any

DOCS = ("README.md", "docs/deploy.md")
# `docker compose ...` up to the end of the line or the closing backtick
COMPOSE_CMD = re.compile(r"docker compose ([^`\n#]+)")


def compose_commands(root: Path) -> list[list[str]]:
    found = []
    for doc in DOCS:
        for match in COMPOSE_CMD.finditer((root / doc).read_text()):
            found.append(shlex.split(match[1].strip().rstrip(",.;")))
    return found


def test_docs_name_only_real_services(root: Path, compose: dict[str, Any]) -> None:
    commands = compose_commands(root)
    assert len(commands) >= 5
    services = set(compose["services"])
    for argv in commands:
        verb, rest = argv[0], argv[1:]
        if verb in ("up", "stop", "ps", "build", "logs", "restart", "pull"):
            names = [a for a in rest if not a.startswith("-") and "=" not in a]
            assert set(names) <= services, f"docker compose {' '.join(argv)}"
            for scale in (a.split("=")[0] for a, prev in zip(rest, ["", *rest], strict=False) if prev == "--scale"):
                assert scale in services, scale
        elif verb in ("run", "exec"):
            names = [a for a in rest if not a.startswith("-")]
            assert names and names[0] in services, f"docker compose {' '.join(argv)}"


def test_docs_taskmanager_commands_parse(root: Path, compose: dict[str, Any], kit: Any) -> None:
    """`docker compose run --rm taskmanager ARGS` replaces the command: ARGS must be a
    valid `modgait` command line (RUN_ID stands for a run id)."""
    service = compose["services"]["taskmanager"]
    env = {**kit.dockerfile_env(), **kit.environment_of(service)}
    checked = 0
    for argv in compose_commands(root):
        if argv[:3] == ["run", "--rm", "taskmanager"] and len(argv) > 3:
            args = ["abc123" if a == "RUN_ID" else a for a in argv[3:]]
            parsed = kit.parse(args, env)
            assert parsed.path[1] in ("optimise", "resume"), args
            checked += 1
    assert checked >= 2


def test_docs_docker_run_worker_parses(root: Path, kit: Any) -> None:
    text = (root / "docs" / "deploy.md").read_text()
    (line,) = re.findall(r"modgait:latest (worker[^\n`]*)", text)
    parsed = kit.parse(shlex.split(line), {"MODGAIT_SERVER": "https://x.example.org", "MODGAIT_TOKEN": "t"})
    assert parsed.path == ["modgait", "worker"]
