"""`modgait runs`: list a server's runs; `modgait runs show RUN_ID`: one run's status, best
evaluation and per-generation history; `modgait runs cancel RUN_ID`; `modgait runs export
RUN_ID`: its results as a CSV, JSON-lines or Parquet table."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import click

from modgait.cli.client_options import (
    api_errors,
    fmt_age,
    fmt_fitness,
    make_client,
    problem_label,
    server_options,
    subcommand_server_options,
    table,
)
from modgait.protocol.status import EvalStatus, RunStatus

STATUSES = tuple(RunStatus)


@click.group("runs", invoke_without_command=True)
@server_options
@click.option(
    "--status", type=click.Choice(STATUSES), default=None, help="Only runs with this status."
)
@click.option(
    "--limit",
    type=click.IntRange(1, 100000),
    default=50,
    show_default=True,
    help="Show at most this many runs (newest first).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the runs as JSON lines.")
@click.pass_context
@api_errors
def runs(
    ctx: click.Context,
    server: str,
    token: str | None,
    status: str | None,
    limit: int,
    as_json: bool,
) -> None:
    """List runs (newest first) with status, progress and best fitness."""
    ctx.obj = {"server": server, "token": token}
    if ctx.invoked_subcommand is not None:
        return
    with make_client(server, token) as client:
        found: list[dict[str, Any]] = []
        for run in client.iter_runs(status=status, page_size=min(limit, 1000)):
            found.append(run)
            if len(found) >= limit:
                break
    if as_json:
        for run in found:
            click.echo(json.dumps(run))
        return
    if not found:
        click.echo(
            "no runs"
            + (f" with status {status}" if status else "")
            + "; start one with: modgait optimise --robot quadruped --controller cpg"
        )
        return
    rows = [_run_row(run) for run in found]
    click.echo(
        table(
            ["id", "name", "status", "problem", "algorithm", "gen", "evaluations", "best", "age"],
            rows,
        )
    )


def _run_row(run: dict[str, Any]) -> list[str]:
    counts = run.get("counts") or {}
    done = int(counts.get(EvalStatus.DONE, 0)) + int(counts.get(EvalStatus.FAILED, 0))
    budget = (run.get("budget") or {}).get("max_evaluations")
    best = (run.get("best") or {}).get("fitness") if run.get("best") else None
    return [
        str(run["id"]),
        str(run.get("name") or ""),
        str(run["status"]),
        problem_label(run.get("problem") or {}),
        str((run.get("algorithm") or {}).get("name", "")),
        str(run.get("generation", 0)),
        f"{done}/{budget}" if budget else str(done),
        fmt_fitness(best),
        fmt_age(run.get("created_at")),
    ]


def _connection(
    ctx: click.Context, server: str | None, token: str | None
) -> tuple[str, str | None]:
    parent = ctx.obj or {}
    return server or parent.get("server"), token if token is not None else parent.get("token")


@runs.command("show")
@click.argument("run_id")
@subcommand_server_options
@click.option("--json", "as_json", is_flag=True, help="Print run + history as one JSON object.")
@click.pass_context
@api_errors
def show(
    ctx: click.Context, run_id: str, server: str | None, token: str | None, as_json: bool
) -> None:
    """A run's settings, status, best evaluation and per-generation history."""
    server, token = _connection(ctx, server, token)
    with make_client(server, token) as client:
        run = client.get_run(run_id)
        history = client.history(run_id)
        best = client.best(run_id)
        artifacts = _artifacts(client, run_id)
        validations = client.validations(run_id)
    if as_json:
        click.echo(
            json.dumps({"run": run, "history": history, "best": best, "artifacts": artifacts,
                        "validations": validations})
        )
        return
    counts = run.get("counts") or {}
    budget = run.get("budget") or {}
    algorithm = run.get("algorithm") or {}
    click.echo(f"run {run['id']}  {run.get('name') or ''}".rstrip())
    click.echo(f"  status      {run['status']} (generation {run.get('generation', 0)})")
    click.echo(
        f"  problem     {problem_label(run.get('problem') or {})}  dimension {run.get('dimension')}"
    )
    click.echo(
        f"  algorithm   {algorithm.get('name')} {json.dumps(algorithm.get('options') or {})}"
    )
    click.echo(
        f"  budget      max_evaluations={budget.get('max_evaluations')} "
        f"max_generations={budget.get('max_generations')}"
    )
    click.echo(
        f"  trials      {run.get('trials')} per evaluation, aggregate {run.get('aggregate')}, "
        f"seed {run.get('seed')}"
    )
    click.echo(
        "  counts      "
        + ", ".join(f"{k} {counts.get(k, 0)}" for k in (EvalStatus.PENDING, EvalStatus.RUNNING, EvalStatus.DONE, EvalStatus.FAILED))
    )
    if best is not None:
        params = ", ".join(f"{x:.3f}" for x in best.get("params") or [])
        click.echo(
            f"  best        {fmt_fitness(best.get('fitness'))} (evaluation {best['id']}, "
            f"generation {best.get('generation')})"
        )
        click.echo(f"  best params [{params}]")
    else:
        click.echo("  best        - (no evaluation done yet)")
    if artifacts:
        click.echo("  artifacts   " + ", ".join(a.get("name", "?") for a in artifacts))
    _echo_validations(run, validations)
    click.echo(f"  created     {run.get('created_at')}   updated {run.get('updated_at')}")
    if history:
        click.echo("")
        rows = [
            [
                str(h.get("generation")),
                str(h.get("evaluations")),
                fmt_fitness(h.get("best")),
                fmt_fitness(h.get("mean")),
                fmt_fitness(h.get("median")),
                fmt_fitness(h.get("worst")),
                fmt_fitness(h.get("best_so_far")),
            ]
            for h in history
        ]
        click.echo(table(["gen", "evals", "best", "mean", "median", "worst", "best so far"], rows))


def _echo_validations(run: dict[str, Any], validations: list[dict[str, Any]]) -> None:
    """`runs show`'s held-out lines: the run a validation run validates, or the best vector's
    held-out score of each of the run's validations."""
    if run.get("validates"):
        click.echo(f"  validates   run {run['validates']} (held-out trials of its best vectors)")
    for v in validations:
        best_score = v["vectors"][0]["score"] if v["vectors"] else None
        click.echo(f"  held-out    {fmt_fitness(best_score)} (best vector, {v['trials']} trials; validation {v['id']}, "
                   f"{v['status']}, top {v['top']})")


def _artifacts(client: Any, run_id: str) -> list[dict[str, Any]]:
    from modgait.protocol.client import ApiError

    try:
        return client.list_artifacts(run_id)
    except ApiError as err:
        if err.status == 404:
            return []
        raise


@runs.command("cancel")
@click.argument("run_id")
@subcommand_server_options
@click.pass_context
@api_errors
def cancel(ctx: click.Context, run_id: str, server: str | None, token: str | None) -> None:
    """Cancel a run: its task manager stops at its next check, pending jobs stay unclaimed."""
    server, token = _connection(ctx, server, token)
    with make_client(server, token) as client:
        run = client.patch_run(run_id, status=RunStatus.CANCELLED)
    click.echo(f"run {run['id']} is {run['status']}")


@runs.command("export")
@click.argument("run_id")
@subcommand_server_options
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "jsonl", "parquet"]),
    default="csv",
    show_default=True,
    help="File format (parquet needs pyarrow: pip install 'modgait[data]').",
)
@click.option(
    "--per",
    type=click.Choice(["trial", "evaluation", "held-out"]),
    default="trial",
    show_default=True,
    help="One row per trial (with every scalar metric the worker recorded), per evaluation, or per held-out "
    "trial of the run's validations (`modgait validate`).",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, allow_dash=True, path_type=Path),
    default=None,
    help="File to write; '-' for standard output (csv, jsonl)  [default: run-RUN_ID-PER.FORMAT].",
)
@click.pass_context
@api_errors
def export(
    ctx: click.Context,
    run_id: str,
    server: str | None,
    token: str | None,
    fmt: str,
    per: str,
    out: Path | None,
) -> None:
    """Write a run's results as a table: CSV, JSON lines or Parquet.

    Per trial (default): run_id, evaluation_id, generation, index, evaluation_status,
    evaluation_fitness, trial, job_id, seed, status, fitness, worker_id, attempts, error,
    started_at, finished_at, the trial's metrics as m_* columns (m_distance, m_energy_j,
    m_flipped, ...; the ground track is left out) and the parameters p0, p1, ...
    Per held-out trial: the run's validations, one row per held-out trial (its vector's rank,
    evaluation, training fitness and held-out score, the held-out evaluation, seed and fitness).
    In Python, ApiClient(server).dataframe(RUN_ID, per="trial") gives the same table.
    """
    from modgait.protocol import tables
    from modgait.protocol.client import MissingExtra
    from modgait.results import write_table

    server, token = _connection(ctx, server, token)
    target: Path | None = None if out is not None and str(out) == "-" else (
        out or Path(f"run-{run_id}-{per}s.{fmt}")
    )
    if target is None and fmt == "parquet":
        raise click.UsageError("parquet is binary: give --out FILE, not '-'")
    with make_client(server, token) as client:
        if per == "trial":
            rows = list(tables.trial_rows(client.iter_export(run_id)))
            columns = tables.trial_columns(rows)
        elif per == "held-out":
            rows, columns = list(tables.held_out_rows(client.validations(run_id))), list(tables.HELD_OUT_COLUMNS)
        else:
            run = client.get_run(run_id)
            trials = int(run["trials"])
            columns = tables.evaluation_columns(trials, int(run["dimension"]))
            rows = [
                dict(zip(columns, tables.evaluation_row(ev, trials), strict=True))
                for ev in client.iter_evaluations(run_id, fields="summary")
            ]
    try:
        write_table(rows, columns, fmt, target if target is not None else sys.stdout)
    except MissingExtra as err:
        raise click.ClickException(str(err)) from err
    if target is not None:
        click.echo(f"wrote {target}: {len(rows)} rows x {len(columns)} columns ({per}s of run {run_id})", err=True)
