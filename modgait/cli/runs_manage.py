"""`modgait runs tag|note|archive|unarchive|delete|importance`: what people keep about a run
(tags, a note), hiding it from the list, removing it for good, and which of its parameters
decide its score. Each is one request to the server (docs/api.md, "Runs")."""

from __future__ import annotations

import json
from typing import Any

import click

from modgait.cli.client_options import (
    api_errors,
    group_connection,
    make_client,
    subcommand_server_options,
)


@click.command("tag")
@click.argument("run_id")
@click.argument("tags", nargs=-1, required=True)
@click.option("--remove", is_flag=True, help="Remove these tags instead of adding them.")
@subcommand_server_options
@click.pass_context
@api_errors
def tag(ctx: click.Context, run_id: str, tags: tuple[str, ...], remove: bool, server: str | None, token: str | None) -> None:
    """Add TAGS to a run (or --remove them); `modgait runs --tag TAG` lists the runs with one.

    A tag is 1-40 letters, digits and _ : + - (starting with a letter or digit); a run has at
    most 20."""
    server, token = group_connection(ctx, server, token)
    with make_client(server, token) as client:
        have = set(client.get_run(run_id).get("tags") or [])
        # the server replaces a run's tags with the list it is given: two people tagging one
        # run at the same instant may lose one's tag (the list shows what stuck)
        run = client.patch_run(run_id, tags=sorted(have - set(tags) if remove else have | set(tags)))
    click.echo(f"run {run['id']} tags: {' '.join(run['tags']) or '(none)'}")


@click.command("note")
@click.argument("run_id")
@click.argument("text")
@subcommand_server_options
@click.pass_context
@api_errors
def note(ctx: click.Context, run_id: str, text: str, server: str | None, token: str | None) -> None:
    """Set a run's note to TEXT (at most 4000 characters; "" clears it). `runs show` prints it."""
    server, token = group_connection(ctx, server, token)
    with make_client(server, token) as client:
        run = client.patch_run(run_id, note=text)
    click.echo(f"run {run['id']} note: {run['note'] or '(none)'}")


def _set_archived(ctx: click.Context, run_ids: tuple[str, ...], server: str | None, token: str | None,
                  archived: bool) -> None:
    server, token = group_connection(ctx, server, token)
    with make_client(server, token) as client:
        for run_id in run_ids:
            run = client.patch_run(run_id, archived=archived)
            click.echo(f"run {run['id']} is {'archived' if run['archived'] else 'no longer archived'}")


@click.command("archive")
@click.argument("run_ids", nargs=-1, required=True)
@subcommand_server_options
@click.pass_context
@api_errors
def archive(ctx: click.Context, run_ids: tuple[str, ...], server: str | None, token: str | None) -> None:
    """Hide runs from `modgait runs` and the dashboard's list (`--archived` shows them; nothing
    is removed; `modgait runs unarchive` undoes it)."""
    _set_archived(ctx, run_ids, server, token, True)


@click.command("unarchive")
@click.argument("run_ids", nargs=-1, required=True)
@subcommand_server_options
@click.pass_context
@api_errors
def unarchive(ctx: click.Context, run_ids: tuple[str, ...], server: str | None, token: str | None) -> None:
    """List archived runs again by default."""
    _set_archived(ctx, run_ids, server, token, False)


@click.command("delete")
@click.argument("run_id")
@click.option("--yes", is_flag=True, help="Do not ask for confirmation.")
@subcommand_server_options
@click.pass_context
@api_errors
def delete(ctx: click.Context, run_id: str, yes: bool, server: str | None, token: str | None) -> None:
    """Delete a run for good: its evaluations, trials, artifacts and held-out validations.

    Asks first unless --yes. A created or running run must be cancelled first (`modgait runs
    cancel RUN_ID`): its task manager or workers may still be using it. To hide a run without
    losing it, `modgait runs archive RUN_ID`."""
    server, token = group_connection(ctx, server, token)
    with make_client(server, token) as client:
        run = client.get_run(run_id)
        if not yes:
            counts = run.get("counts") or {}
            click.confirm(
                f"Delete run {run['id']} ({run.get('name') or 'unnamed'}, {run['status']}, "
                f"{sum(int(v) for v in counts.values())} evaluations) and its artifacts and validations for good?",
                abort=True,
            )
        deleted = client.delete_run(run_id)
    others = deleted[1:]
    click.echo(f"deleted run {deleted[0]}" + (f" and its validation runs {', '.join(others)}" if others else ""))


@click.command("importance")
@click.argument("run_id")
@click.option("--json", "as_json", is_flag=True, help="Print the server's answer as JSON.")
@subcommand_server_options
@click.pass_context
@api_errors
def importance(ctx: click.Context, run_id: str, as_json: bool, server: str | None, token: str | None) -> None:
    """Which parameters decide a run's score: fANOVA importances, most important first.

    Optuna's fANOVA (a random forest seeded with the run's seed, so the same evaluations give
    the same answer) on the run's first 1000 done evaluations; it needs at least 20."""
    server, token = group_connection(ctx, server, token)
    with make_client(server, token) as client:
        found = client.importance(run_id)
    if as_json:
        click.echo(json.dumps(found))
        return
    click.echo(f"parameter importance of run {run_id} ({found['method']}, {found['evaluations']} of "
               f"{found['done']} done evaluations, seed {found['seed']})")
    click.echo(_bars(found["parameters"]))


def _bars(parameters: list[dict[str, Any]], width: int = 30) -> str:
    """One line per parameter: name, unit, share and a bar of it."""
    names = [p["name"] + (f" ({p['unit']})" if p.get("unit") else "") for p in parameters]
    pad = max((len(n) for n in names), default=0)
    return "\n".join(
        f"  {name:<{pad}}  {p['importance']:6.1%}  {'#' * round(p['importance'] * width)}"
        for name, p in zip(names, parameters, strict=True)
    )


COMMANDS = (tag, note, archive, unarchive, delete, importance)
