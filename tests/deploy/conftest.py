"""Helpers for the deployment tests: the compose file, its interpolation and the CLI.

Most of these tests run without a container engine and check what can be checked without
one: the files parse, every command is a real `modgait` command with real flags (parsed by
the real click group), and hosts, ports and environment agree across services.
test_slurm_cluster.py and test_compose_podman.py run the real thing (a Slurm cluster, podman).
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click
import pytest

ROOT = Path(__file__).resolve().parents[2]

# Values standing in for what an operator exports before `docker compose up`.
OPERATOR_ENV = {"MODGAIT_TOKEN": "test-token-0123456789abcdef"}

_VAR = re.compile(
    r"\$(?:(?P<escaped>\$)|\{(?P<braced>[A-Za-z_][A-Za-z0-9_]*)(?P<op>:?[-?])?(?P<arg>[^}]*)\}"
    r"|(?P<named>[A-Za-z_][A-Za-z0-9_]*))"
)


class MissingVariable(ValueError):
    """A `${VAR:?message}` whose variable is unset (compose refuses to start)."""


def interpolate(value: str, env: Mapping[str, str]) -> str:
    """Compose's variable interpolation: $$, $VAR, ${VAR}, ${VAR:-d}, ${VAR-d}, ${VAR:?m}, ${VAR?m}."""

    def replace(match: re.Match[str]) -> str:
        if match["escaped"]:
            return "$"
        name = match["braced"] or match["named"]
        op, arg = match["op"], match["arg"] or ""
        if match["named"] is None and op is None and arg:
            raise ValueError(f"invalid interpolation {match[0]!r}")
        present = name in env
        empty = present and env[name] == ""
        if op in (":-", "-"):
            unset = not present or (op == ":-" and empty)
            return arg if unset else env[name]
        if op in (":?", "?"):
            if not present or (op == ":?" and empty):
                raise MissingVariable(f"{name}: {arg}")
            return env[name]
        return env.get(name, "")

    return _VAR.sub(replace, value)


def interpolate_tree(node: Any, env: Mapping[str, str]) -> Any:
    if isinstance(node, str):
        return interpolate(node, env)
    if isinstance(node, list):
        return [interpolate_tree(item, env) for item in node]
    if isinstance(node, dict):
        return {key: interpolate_tree(item, env) for key, item in node.items()}
    return node


def environment_of(service: Mapping[str, Any]) -> dict[str, str]:
    """A service's `environment`, in either of compose's two forms, as a dict."""
    raw = service.get("environment") or {}
    if isinstance(raw, list):
        pairs = (item.split("=", 1) if "=" in item else (item, "") for item in raw)
        return {key: value for key, value in pairs}
    return {key: "" if value is None else str(value) for key, value in raw.items()}


def dockerfile_env() -> dict[str, str]:
    """The ENV of the Dockerfile's final stage (what every container starts with)."""
    env: dict[str, str] = {}
    for instruction, args in dockerfile_instructions():
        if instruction == "FROM":
            env = {}
        elif instruction == "ENV":
            for pair in re.findall(r'(\w+)=("[^"]*"|\S+)', args):
                env[pair[0]] = pair[1].strip('"')
    return env


def dockerfile_instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of the Dockerfile, continuation lines joined, comments dropped."""
    joined: list[str] = []
    pending = ""
    for line in (ROOT / "Dockerfile").read_text().splitlines():
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if stripped.endswith("\\"):
            pending += stripped[:-1] + " "
            continue
        joined.append(pending + stripped)
        pending = ""
    assert not pending, "Dockerfile ends inside a continued line"
    result = []
    for line in joined:
        instruction, _, args = line.partition(" ")
        result.append((instruction.upper(), args.strip()))
    return result


@dataclass
class ParsedCommand:
    path: list[str]  # e.g. ["modgait", "server"]
    command: click.Command
    ctx: click.Context

    def value(self, flag: str) -> Any:
        """The parsed value of the option spelled `flag` (e.g. "--port")."""
        for param in self.command.params:
            if flag in getattr(param, "opts", []) or flag in getattr(param, "secondary_opts", []):
                return self.ctx.params[param.name]
        raise KeyError(f"{' '.join(self.path)} has no option {flag}")

    def envvars(self) -> set[str]:
        """Every environment variable this command (and its parents) reads through click."""
        names: set[str] = set()
        ctx: click.Context | None = self.ctx
        while ctx is not None:
            for param in ctx.command.params:
                envvar = getattr(param, "envvar", None)
                if isinstance(envvar, str):
                    names.add(envvar)
                elif envvar:
                    names.update(envvar)
            ctx = ctx.parent
        return names


def parse_modgait(args: list[str], env: Mapping[str, str]) -> ParsedCommand:
    """Parse `modgait ARGS` with the real click group exactly as the CLI would, without
    running anything: unknown flags, bad values and missing required options raise
    click.UsageError. Only `env` (plus PATH/HOME) is visible to envvar= options."""
    from modgait.cli import main

    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update({k: v for k, v in saved.items() if k in ("PATH", "HOME", "LANG")})
    os.environ.update(env)
    try:
        ctx = main.make_context("modgait", list(args), resilient_parsing=False)
        command: click.Command = main
        path = ["modgait"]
        while isinstance(command, click.Group):
            name, sub, rest = command.resolve_command(ctx, _leftover(ctx))
            assert sub is not None and name is not None, f"no subcommand in {args}"
            ctx = sub.make_context(name, rest, parent=ctx, resilient_parsing=False)
            command, path = sub, [*path, name]
        return ParsedCommand(path=path, command=command, ctx=ctx)
    finally:
        os.environ.clear()
        os.environ.update(saved)


def _leftover(ctx: click.Context) -> list[str]:
    """The arguments a group context left for its subcommand (click keeps the subcommand
    name apart from its arguments; the attribute was renamed in click 8.2)."""
    protected = getattr(ctx, "_protected_args", None)
    if protected is None:
        protected = ctx.protected_args
    return [*protected, *ctx.args]


def wait_for(
    predicate: Callable[[], Any],
    timeout_s: float,
    what: str | Callable[[], str],
    logs: Callable[[], str],
    *,
    every_s: float = 0.2,
) -> Any:
    """Poll `predicate` every `every_s` until it returns something true, and return that;
    after `timeout_s`, fail naming `what` (a callable: what it says then, e.g. the last state
    seen) with `logs()`, the processes' output that tells why. The real-deployment tests
    (test_compose_podman.py, test_slurm_cluster.py) wait for containers and jobs with it."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            described = what() if callable(what) else what
            raise AssertionError(f"timed out after {timeout_s} s waiting for {described}\n{logs()}")
        time.sleep(every_s)


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def compose_raw() -> dict[str, Any]:
    yaml = pytest.importorskip("yaml", reason="pyyaml is in the test extra")
    with open(ROOT / "docker-compose.yml") as f:
        data = yaml.safe_load(f)
    assert isinstance(data, dict)
    return data


@pytest.fixture(scope="session")
def compose(compose_raw: dict[str, Any]) -> dict[str, Any]:
    """The compose file as `docker compose config` would see it with the operator's env."""
    return interpolate_tree(compose_raw, OPERATOR_ENV)


@pytest.fixture(scope="session")
def modgait_services(compose: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Services that run the modgait image (entrypoint `modgait`)."""
    services = {
        name: svc for name, svc in compose["services"].items()
        if str(svc.get("image", "")).startswith("modgait") or "build" in svc
    }
    assert services, "no service runs the modgait image"
    return services


class Kit:
    """The helpers above, handed to test modules as the `kit` fixture (test modules cannot
    import conftest under --import-mode=importlib)."""

    OPERATOR_ENV = OPERATOR_ENV
    MissingVariable = MissingVariable
    interpolate = staticmethod(interpolate)
    interpolate_tree = staticmethod(interpolate_tree)
    environment_of = staticmethod(environment_of)
    dockerfile_env = staticmethod(dockerfile_env)
    dockerfile_instructions = staticmethod(dockerfile_instructions)
    parse = staticmethod(parse_modgait)


@pytest.fixture(scope="session")
def kit() -> type[Kit]:
    return Kit
