"""`modgait workers`: a server's workers, what they can run, and why jobs are waiting."""

from __future__ import annotations

import click

from modgait.cli.client_options import api_errors, fmt_age, make_client, server_options, table


@click.command("workers")
@server_options
@click.option("--all", "show_all", is_flag=True, help="Also list workers that are gone.")
@api_errors
def workers(server: str, token: str | None, show_all: bool) -> None:
    """List the workers of a server (alive first) and the runs whose jobs wait because no
    live worker has the plugins they need (a mixed fleet: install the plugin package on
    some workers, `modgait plugins` shows what a host has)."""
    with make_client(server, token) as client:
        answer = client.workers_overview()
    rows = [w for w in answer["workers"] if show_all or w["alive"]]
    rows.sort(key=lambda w: (not w["alive"], w["worker_id"]))
    if rows:
        click.echo(table(
            ["worker", "state", "host", "seen", "done", "failed", "plugins"],
            [[w["worker_id"], "alive" if w["alive"] else "exited" if w.get("exited_at") else "gone", w.get("host") or "-", fmt_age(w["last_seen"]),
              str(w["jobs_done"]), str(w["jobs_failed"]),
              "any" if w.get("plugins") is None else ", ".join(p for p in w["plugins"])] for w in rows],
        ))  # fmt: skip
    else:
        click.echo("no live worker" if not show_all else "no worker has connected yet")
    for run in answer.get("waiting", []):
        missing = ", ".join(run["missing"]) or "all of " + ", ".join(run["requires"]) + " on one worker"
        click.echo(
            f"waiting: run {run['run_id']} ({run['name']}): {run['pending']} evaluations; "
            f"no live worker has {missing}"
        )
