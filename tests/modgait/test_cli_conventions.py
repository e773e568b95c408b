"""The command line's conventions (modgait/cli/conventions.py), checked on every command:
each option has its MODGAIT_* variable, shown in --help and really read; a short flag
means one thing everywhere; renamed flags keep their old spelling hidden."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from modgait.cli import main
from modgait.cli.conventions import SHARED_ENVVARS, long_flag

ROOT = Path(__file__).resolve().parents[2]
# explicit names kept from before the scheme (documented in README and docs/server.md)
KEPT = {"MODGAIT_HOST", "MODGAIT_PORT", "MODGAIT_SERVER_WORKERS"}


def commands() -> Iterator[tuple[list[str], click.Command]]:
    ctx = click.Context(main)

    def walk(cmd: click.Command, path: list[str]) -> Iterator[tuple[list[str], click.Command]]:
        yield path, cmd
        if isinstance(cmd, click.Group):
            for name in cmd.list_commands(ctx):
                sub = cmd.get_command(ctx, name)
                assert sub is not None
                yield from walk(sub, [*path, name])

    for path, cmd in walk(main, []):
        if path:
            yield path, cmd


def options(cmd: click.Command) -> list[click.Option]:
    return [p for p in cmd.params if isinstance(p, click.Option) and p.expose_value and not p.hidden]


def envvars(option: click.Option) -> list[str]:
    return [option.envvar] if isinstance(option.envvar, str) else list(option.envvar or [])


def test_there_are_many_options_to_check() -> None:
    assert sum(len(options(cmd)) for _, cmd in commands()) > 150


@pytest.mark.parametrize("path", [" ".join(p) for p, _ in commands()])
def test_every_option_has_its_variable(path: str) -> None:
    cmd = dict((" ".join(p), c) for p, c in commands())[path]
    seen: dict[str, str] = {}
    for option in options(cmd):
        names = envvars(option)
        assert names, f"modgait {path} {option.opts}: no environment variable"
        assert option.show_envvar, f"modgait {path} {option.opts}: variable not shown in --help"
        flag = long_flag(option)
        assert flag is not None
        scheme = "_".join(["MODGAIT", *path.split(), flag[2:]]).upper().replace("-", "_")
        assert names[0] in (SHARED_ENVVARS.get(flag), scheme) or names[0] in KEPT, (path, flag, names)
        for name in names:
            assert name not in seen, f"modgait {path}: {name} read by {seen.get(name)} and {flag}"
            seen[name] = flag


@pytest.mark.parametrize(
    ("args", "env", "param", "value"),
    [
        (["worker"], {"MODGAIT_WORKER_BATCH": "5"}, "batch", 5),
        (["worker"], {"MODGAIT_WORKER_MAX_BATCH": "8"}, "max_batch", 8),
        (["worker"], {"MODGAIT_WORKER_IDLE_EXIT": "30"}, "idle_exit_s", 30.0),
        (["server"], {"MODGAIT_SERVER_LEASE_S": "7"}, "lease_s", 7.0),
        (["server"], {"MODGAIT_SERVER_HTTP_PROCS": "3"}, "workers", 3),
        (["server"], {"MODGAIT_SERVER_WORKERS": "2"}, "workers", 2),  # the old name
        (["server"], {"MODGAIT_SERVER_PORT": "9001"}, "port", 9001),
        (["server"], {"MODGAIT_PORT": "9002", "MODGAIT_SERVER_PORT": "9001"}, "port", 9002),
        (["optimise"], {"MODGAIT_OPTIMISE_BUDGET": "40"}, "budget", 40),
        (["optimise"], {"MODGAIT_OPTIMISE_ROBOT": "snake"}, "robot", "snake"),
        (["replay", "R"], {"MODGAIT_REPLAY_SPEED": "2"}, "speed", 2.0),
        (["runs", "show", "R"], {"MODGAIT_SERVER": "http://s:1"}, "server", "http://s:1"),
        (["runs", "export", "R"], {"MODGAIT_RUNS_EXPORT_FORMAT": "jsonl"}, "fmt", "jsonl"),
    ],
)
def test_variables_are_read(args: list[str], env: dict[str, str], param: str, value: object,
                            monkeypatch: pytest.MonkeyPatch) -> None:
    for name, text in env.items():
        monkeypatch.setenv(name, text)
    ctx = main.make_context("modgait", list(args))
    command: click.Command = main
    rest = list(args)
    while isinstance(command, click.Group):
        name, sub, rest = command.resolve_command(ctx, rest)
        assert sub is not None and name is not None
        ctx = sub.make_context(name, rest, parent=ctx)
        command = sub
    assert ctx.params[param] == value


def test_help_shows_the_variables() -> None:
    result = CliRunner().invoke(main, ["worker", "--help"], terminal_width=200)
    assert result.exit_code == 0
    for name in ("MODGAIT_SERVER", "MODGAIT_TOKEN", "MODGAIT_WORKER_PROCS", "MODGAIT_WORKER_BATCH",
                 "MODGAIT_WORKER_IDLE_EXIT"):
        assert name in result.output


def test_a_short_flag_means_one_thing_everywhere() -> None:
    meaning: dict[str, set[str]] = {}
    for _, cmd in commands():
        for option in options(cmd):
            for short in (o for o in option.opts + option.secondary_opts if not o.startswith("--")):
                meaning.setdefault(short, set()).add(long_flag(option) or "?")
    assert meaning, "no short flags found"
    assert {k: v for k, v in meaning.items() if len(v) > 1} == {}


def test_worker_processes_are_procs_everywhere() -> None:
    # `--workers` meant gunicorn processes in `server` and simulators in `experiment`
    for path, cmd in commands():
        for option in options(cmd):
            assert long_flag(option) != "--workers", f"modgait {' '.join(path)}"
    result = CliRunner().invoke(main, ["server", "--help"])
    assert "--http-procs" in result.output and "--workers" not in result.output


def test_old_spellings_still_parse(monkeypatch: pytest.MonkeyPatch) -> None:
    ctx = main.make_context("modgait", ["server", "--workers", "3"])
    name, sub, rest = main.resolve_command(ctx, ["server", "--workers", "3"])
    assert sub is not None and sub.make_context("server", rest, parent=ctx).params["workers"] == 3


def test_readme_documents_the_scheme_and_the_glossary() -> None:
    readme = (ROOT / "README.md").read_text()
    assert "MODGAIT_<COMMAND>_<FLAG>" in readme
    glossary = readme[readme.index("## Glossary"):]
    for word in ("run", "evaluation", "trial", "job", "generation"):
        assert re.search(rf"\*\*{word}\*\*", glossary, flags=re.I), word


# variables the docs name that are not command options: the test suite's, compose's
# interpolation and the Slurm script's own
NOT_OPTIONS = {"MODGAIT_TEST_MONGO_URI", "MODGAIT_PUBLISH", "MODGAIT_VENV", "MODGAIT_ENV_FILE",
               # the podman scripts' own settings (deploy/podman/), read by the scripts, not by modgait
               "MODGAIT_BASE_REBUILD", "MODGAIT_IMAGE", "MODGAIT_PODMAN_DIR", "MODGAIT_PODMAN_NS"}


def test_every_variable_the_docs_name_is_read_by_a_command() -> None:
    read = {name for _, cmd in commands() for option in options(cmd) for name in envvars(option)}
    files = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "docker-compose.yml",
             *sorted((ROOT / "deploy").rglob("*")), ROOT / "Dockerfile"]
    named: dict[str, str] = {}
    for path in files:
        if path.is_file():
            for name in re.findall(r"MODGAIT_[A-Z0-9_]*[A-Z0-9]", path.read_text(errors="replace")):
                named.setdefault(name, path.relative_to(ROOT).as_posix())
    assert len(named) > 10
    stale = {name: where for name, where in named.items() if name not in read | NOT_OPTIONS}
    assert stale == {}, "documented variables no command reads"
