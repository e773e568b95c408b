"""Options shared by the commands that talk to a task server (`--server`, `--token`), and
small output helpers for them."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from typing import Any, TypeVar

import click

from modgait.protocol.client import DEFAULT_SERVER, ApiClient, ApiError

F = TypeVar("F", bound=Callable[..., Any])


def server_options(func: F) -> F:
    """Add ``--server`` and ``--token`` (also read from MODGAIT_SERVER / MODGAIT_TOKEN)."""
    func = click.option(
        "--token",
        envvar="MODGAIT_TOKEN",
        default=None,
        show_envvar=True,
        help="Bearer token of the server (if it has one).",
    )(func)
    func = click.option(
        "--server",
        envvar="MODGAIT_SERVER",
        default=DEFAULT_SERVER,
        show_default=True,
        show_envvar=True,
        help="Task server URL.",
    )(func)
    return func


def subcommand_server_options(func: F) -> F:
    """``--server`` / ``--token`` of a `modgait runs` subcommand (the group has them too):
    None means "as given to the group", resolved by the subcommand."""
    func = click.option("--token", envvar="MODGAIT_TOKEN", default=None, help="Bearer token.")(func)
    func = click.option(
        "--server",
        envvar="MODGAIT_SERVER",
        default=None,
        help="Task server URL (default: as for `modgait runs`).",
    )(func)
    return func


def make_client(server: str, token: str | None) -> ApiClient:
    return ApiClient(server, token)


def group_connection(ctx: click.Context, server: str | None, token: str | None) -> tuple[str, str | None]:
    """A `modgait runs` subcommand's server and token: its own, else the group's."""
    parent = ctx.obj or {}
    return server or parent.get("server"), token if token is not None else parent.get("token")


def api_errors(func: F) -> F:
    """Turn API errors into a one-line message and exit status 1, not a traceback."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except ApiError as err:
            where = "" if err.status == 0 else f" (HTTP {err.status} {err.code})"
            raise click.ClickException(f"{err.message}{where}") from err

    return wrapper  # type: ignore[return-value]


def fmt_fitness(value: float | None) -> str:
    if value is None:
        return "-"
    if not math.isfinite(value):
        return str(value)
    return f"{value:.4g}"


def fmt_age(iso: str | None, now: datetime | None = None) -> str:
    if not iso:
        return "-"
    try:
        then = datetime.fromisoformat(iso)
    except ValueError:
        return iso
    if then.tzinfo is None:
        then = then.replace(tzinfo=UTC)
    seconds = max(0.0, ((now or datetime.now(UTC)) - then).total_seconds())
    for unit, size in (("d", 86400), ("h", 3600), ("m", 60)):
        if seconds >= size:
            return f"{int(seconds // size)}{unit}"
    return f"{int(seconds)}s"


def problem_label(problem: dict[str, Any]) -> str:
    """`quadruped/cpg` or `rosenbrock-10`."""
    if problem.get("kind") == "benchmark":
        return f"{problem.get('function')}-{problem.get('dimension')}"
    robot = problem.get("robot") or {}
    body = robot.get("preset") or ("custom" if robot else "?")
    controller = (problem.get("controller") or {}).get("type", "?")
    return f"{body}/{controller}"


def table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Plain left-aligned text table (numbers right-aligned)."""
    widths = [len(h) for h in headers]
    for row in rows:
        widths = [max(w, len(cell)) for w, cell in zip(widths, row, strict=True)]

    def line(cells: Sequence[str]) -> str:
        out = []
        for cell, width in zip(cells, widths, strict=True):
            numeric = cell[:1].isdigit() or cell[:1] == "-" and cell[1:2].isdigit()
            out.append(cell.rjust(width) if numeric else cell.ljust(width))
        return "  ".join(out).rstrip()

    return "\n".join([line(headers), line(["-" * w for w in widths]), *(line(r) for r in rows)])
