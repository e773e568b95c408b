"""`modgait runs`: list a server's runs (by tag, archived ones on request); `modgait runs show
RUN_ID`: one run's status, best evaluation and per-generation history; `modgait runs cancel
RUN_ID`; `modgait runs export RUN_ID`: its results as a CSV, JSON-lines or Parquet table.
Tags, notes, archive, delete and parameter importance are in ``runs_manage``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, NamedTuple

import click

from modgait.cli.client_options import (
    api_errors,
    fmt_age,
    fmt_fitness,
    group_connection,
    make_client,
    problem_label,
    server_options,
    subcommand_server_options,
    table,
)
from modgait.cli.failures import failure_lines
from modgait.cli.runs_manage import COMMANDS
from modgait.cli.umbrella import (
    coevolution_document,
    held_out_lines,
    may_be_umbrella,
    umbrella_evaluations,
)
from modgait.protocol.status import SPENT_EVAL_STATUSES, EvalStatus, RunStatus

# the values, not the members: click matches an enum Choice by member name (RUNNING), and the
# wire's statuses are the values (running)
STATUSES = tuple(s.value for s in RunStatus)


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
@click.option("--tag", default=None, help="Only runs with this tag (`modgait runs tag RUN_ID TAG`).")
@click.option("--archived", is_flag=True, help="List archived runs too (`modgait runs archive RUN_ID` hides one).")
@click.option("--json", "as_json", is_flag=True, help="Print the runs as JSON lines.")
@click.pass_context
@api_errors
def runs(
    ctx: click.Context,
    server: str,
    token: str | None,
    status: str | None,
    limit: int,
    tag: str | None,
    archived: bool,
    as_json: bool,
) -> None:
    """List runs (newest first) with status, progress, best fitness and tags; or, with a
    subcommand, show, label, export or delete one."""
    ctx.obj = {"server": server, "token": token}
    if ctx.invoked_subcommand is not None:
        return
    _list_runs(server, token, status=status, limit=limit, tag=tag, archived=archived, as_json=as_json)


def _list_runs(server: str, token: str | None, *, status: str | None, limit: int, tag: str | None, archived: bool,
               as_json: bool) -> None:
    with make_client(server, token) as client:
        found: list[dict[str, Any]] = []
        for run in client.iter_runs(status=status, page_size=min(limit, 1000), tag=tag, archived=archived):
            found.append(run)
            if len(found) >= limit:
                break
        umbrellas = {} if as_json else _umbrellas(client, found)
    if as_json:
        for run in found:
            click.echo(json.dumps(run))
        return
    if not found:
        which = [f"status {status}"] * bool(status) + [f"tag {tag}"] * bool(tag)
        click.echo(
            "no runs"
            + (f" with {' and '.join(which)}" if which else "")
            + ("" if archived else " (archived runs are left out: --archived lists them)")
            + "; start one with: modgait optimise --robot quadruped --controller cpg"
        )
        return
    rows = [_run_row(run, umbrellas.get(run["id"])) for run in found]
    click.echo(
        table(
            ["id", "name", "status", "problem", "algorithm", "gen", "evaluations", "best", "age", "tags"],
            rows,
        )
    )


@runs.command("list")
@subcommand_server_options
@click.option("--status", type=click.Choice(STATUSES), default=None, help="Only runs with this status.")
@click.option("--limit", type=click.IntRange(1, 100000), default=50, show_default=True,
              help="Show at most this many runs (newest first).")
@click.option("--tag", default=None, help="Only runs with this tag.")
@click.option("--archived", is_flag=True, help="List archived runs too.")
@click.option("--json", "as_json", is_flag=True, help="Print the runs as JSON lines.")
@click.pass_context
@api_errors
def list_cmd(ctx: click.Context, server: str | None, token: str | None, status: str | None, limit: int,
             tag: str | None, archived: bool, as_json: bool) -> None:
    """List runs, as `modgait runs` alone does."""
    server, token = group_connection(ctx, server, token)
    _list_runs(server, token, status=status, limit=limit, tag=tag, archived=archived, as_json=as_json)


class _Umbrella(NamedTuple):
    """What the list shows of a co-evolution umbrella run, from its document and body runs."""

    loop: str
    evaluations: int
    best: float | None


def _umbrellas(client: Any, found: list[dict[str, Any]]) -> dict[str, _Umbrella]:
    """The listed co-evolution umbrellas by run id; only runs without evaluations of their
    own are looked at (one artifact listing each)."""
    from modgait.taskmanager.coevolution.driver import DriverError, best_body_run

    umbrellas = {}
    for run in found:
        try:
            document = coevolution_document(client, run["id"]) if may_be_umbrella(run) else None
        except DriverError:  # an artifact of that name that is no document: listed as a run
            document = None
        if document is not None:
            top = best_body_run(document)
            umbrellas[run["id"]] = _Umbrella(str((document.get("config") or {}).get("loop", "?")),
                                             umbrella_evaluations(client, document), None if top is None else top[1])
    return umbrellas


def _run_row(run: dict[str, Any], umbrella: _Umbrella | None = None) -> list[str]:
    """One row of the list; an umbrella's progress is its body runs' evaluations, its best
    its best body run's."""
    counts = run.get("counts") or {}
    done = sum(int(counts.get(status, 0)) for status in SPENT_EVAL_STATUSES)
    algorithm = str((run.get("algorithm") or {}).get("name", ""))
    best = (run.get("best") or {}).get("fitness") if run.get("best") else None
    if umbrella is not None:
        algorithm, done, best = f"co-evolution {umbrella.loop}", umbrella.evaluations, umbrella.best
    budget = (run.get("budget") or {}).get("max_evaluations")
    return [
        str(run["id"]),
        str(run.get("name") or ""),
        str(run["status"]),
        problem_label(run.get("problem") or {}),
        algorithm,
        str(run.get("generation", 0)),
        f"{done}/{budget}" if budget else str(done),
        fmt_fitness(best) + (" (all failed)" if best is None and int(counts.get(EvalStatus.FAILED, 0)) else ""),
        fmt_age(run.get("created_at")),
        " ".join(run.get("tags") or []) + (" (archived)" if run.get("archived") else ""),
    ]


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
    server, token = group_connection(ctx, server, token)
    with make_client(server, token) as client:
        run = client.get_run(run_id)
        history = client.history(run_id)
        best = client.best(run_id)
        artifacts = _artifacts(client, run_id)
        validations = client.validations(run_id)
        why = failure_lines(client, run)
        coevolution = coevolution_document(client, run_id) if artifacts else None
        front = client.front(run_id) if run.get("objectives") else None
    if as_json:
        click.echo(
            json.dumps({"run": run, "history": history, "best": best, "artifacts": artifacts, "failures": why,
                        "validations": validations, "coevolution": coevolution,
                        **({"front": front} if front is not None else {})})
        )
        return
    _show_settings(run)
    _show_counts(run, coevolution)
    for n, line in enumerate(why):
        click.echo(("  failures    " if n == 0 else "              ") + line)
    _show_best(run, best, coevolution, why)
    if front is not None:
        _show_front(front)
    if artifacts:
        click.echo("  artifacts   " + ", ".join(a.get("name", "?") for a in artifacts))
    _echo_validations(run, validations)
    click.echo(f"  created     {run.get('created_at')}   updated {run.get('updated_at')}")
    if history:
        click.echo("")
        rows = [[str(h.get("generation")), str(h.get("evaluations"))]
                + [fmt_fitness(h.get(k)) for k in ("best", "mean", "median", "worst", "best_so_far")]
                for h in history]
        click.echo(table(["gen", "evals", "best", "mean", "median", "worst", "best so far"], rows))
    if coevolution is not None:
        _show_coevolution(coevolution)


def _show_settings(run: dict[str, Any]) -> None:
    budget = run.get("budget") or {}
    algorithm = run.get("algorithm") or {}
    click.echo(f"run {run['id']}  {run.get('name') or ''}".rstrip())
    click.echo(f"  status      {run['status']} (generation {run.get('generation', 0)})")
    click.echo(f"  problem     {problem_label(run.get('problem') or {})}  dimension {run.get('dimension')}")
    click.echo(f"  algorithm   {algorithm.get('name')} {json.dumps(algorithm.get('options') or {})}")
    click.echo(f"  budget      max_evaluations={budget.get('max_evaluations')} "
               f"max_generations={budget.get('max_generations')}")
    click.echo(f"  trials      {run.get('trials')} per evaluation, aggregate {run.get('aggregate')}, "
               f"seed {run.get('seed')}")
    if run.get("tags") or run.get("archived"):
        click.echo(f"  tags        {' '.join(run.get('tags') or []) or '-'}" + ("  (archived)" if run.get("archived") else ""))
    if run.get("note"):
        click.echo(f"  note        {run['note']}")


def _show_counts(run: dict[str, Any], coevolution: dict[str, Any] | None) -> None:
    if coevolution is not None:
        # the umbrella's own counts are all 0: its evaluations are its body runs'
        click.echo(f"  kind        co-evolution umbrella run: no evaluations of its own, {coevolution['evaluations']} "
                   f"in its {len(coevolution['told'])} finished body runs")
        return
    counts = run.get("counts") or {}
    statuses = (EvalStatus.PENDING, EvalStatus.RUNNING, EvalStatus.DONE, EvalStatus.FAILED)
    n_pruned = counts.get(EvalStatus.PRUNED)
    pruned = f", pruned {n_pruned} (a trial below its batch's prune_below)" if n_pruned else ""
    click.echo("  counts      " + ", ".join(f"{k} {counts.get(k, 0)}" for k in statuses) + pruned)


def _show_best(run: dict[str, Any], best: dict[str, Any] | None, coevolution: dict[str, Any] | None,
               why: list[str]) -> None:
    if best is not None:
        first = f"; the first objective, {run['objectives'][0]['name']}" if run.get("objectives") else ""
        click.echo(f"  best        {fmt_fitness(best.get('fitness'))} (evaluation {best['id']}, "
                   f"generation {best.get('generation')}{first})")
        click.echo("  best params (in [-1, 1]; the unit is that of the value each maps to)")
        click.echo(_params_table(run, best.get("params") or []))
    elif coevolution is not None:
        from modgait.taskmanager.coevolution.driver import best_body_run

        top = best_body_run(coevolution)
        click.echo("  best        - (no body run scored yet)" if top is None
                   else f"  best        {fmt_fitness(top[1])} (best body run {top[0]}: modgait runs show {top[0]})")
    else:
        click.echo("  best        - (" + ("no evaluation succeeded: see failures" if why else "no evaluation done yet") + ")")


# front members listed by `runs show` (the rest: the dashboard, or runs show --json)
SHOWN_FRONT = 20


def _show_front(front: dict[str, Any]) -> None:
    """A multi-objective run's front: its size and its members, best first objective first
    (the run's best above is the first objective's)."""
    names = [o["name"] + (f" ({o['unit']})" if o.get("unit") else "") for o in front["objectives"]]
    members = sorted((p for p in front["points"] if p["front"]), key=lambda p: (-p["fitnesses"][0], p["index"]))
    click.echo(f"  front       {front['front_size']} of {front['evaluations']} done evaluations are non-dominated "
               f"({', '.join(names)}; each maximised)")
    if not members:
        return
    rows = [[str(p["index"]), str(p["generation"]), *(fmt_fitness(v) for v in p["fitnesses"]), p["evaluation_id"]]
            for p in members[:SHOWN_FRONT]]
    click.echo(table(["index", "gen", *names, "evaluation"], rows))
    if len(members) > SHOWN_FRONT:
        click.echo(f"  ... and {len(members) - SHOWN_FRONT} more (modgait runs show --json, or the dashboard)")


def _show_coevolution(document: dict[str, Any]) -> None:
    """The outer loop of a co-evolution's umbrella run, from its document."""
    from modgait.taskmanager.coevolution.driver import outer_history

    config = document["config"]
    rows = outer_history(document)
    click.echo("")
    click.echo(
        f"co-evolution {config['loop']}: {document['evaluations']}/{config['budget']} evaluations, "
        f"{config['inner_budget']} per body, lamarckian {str(config['lamarckian']).lower()}, "
        f"stop {document['stop'] or '-'}"
    )
    if rows:
        # coverage and QD-score per generation: documents written before they were kept have none
        curve = {c["generation"]: c for c in document.get("curve") or []}
        click.echo(f"  best body run {rows[-1]['best_run_id'] or '-'}")
        click.echo(
            table(
                ["outer gen", "bodies", "evals", "best", "best so far", "cells", "coverage", "QD-score"],
                [
                    [
                        str(r["generation"]),
                        str(r["bodies"]),
                        str(r["evaluations"]),
                        fmt_fitness(r["best"]),
                        fmt_fitness(r["best_so_far"]),
                        *_curve_cells(curve.get(r["generation"])),
                    ]
                    for r in rows
                ],
            )
        )
    for line in held_out_lines(document):
        click.echo(f"  held-out    {line}")


def _curve_cells(point: dict[str, Any] | None) -> list[str]:
    if point is None:
        return ["-", "-", "-"]
    return [str(point["cells"]), f"{100 * point['coverage']:.0f} %", fmt_fitness(point["qd_score"])]



def _params_table(run: dict[str, Any], params: list[float]) -> str:
    """A vector as one indented line per parameter: name, value, unit."""
    described = [p for p in run.get("parameters") or [] if isinstance(p, dict)]
    if len(described) != len(params):  # an older server: no names
        described = [{"name": f"p{i}", "unit": None} for i in range(len(params))]
    width = max((len(str(p.get("name"))) for p in described), default=0)
    return "\n".join(
        f"    {str(p.get('name')):<{width}}  {x:+.4f}" + (f"  {p['unit']}" if p.get("unit") else "")
        for p, x in zip(described, params, strict=True)
    )


def _echo_validations(run: dict[str, Any], validations: list[dict[str, Any]]) -> None:
    """`runs show`'s held-out lines: the run a validation run validates, or the best vector's
    held-out score of each of the run's validations."""
    if run.get("validates"):
        click.echo(f"  validates   run {run['validates']} (held-out trials of its best vectors)")
    for v in validations:
        best_score = v["vectors"][0]["score"] if v["vectors"] else None
        patch = v.get("problem_patch")
        on = f"; problem patched with {json.dumps(patch, sort_keys=True)}" if patch else ""
        click.echo(f"  held-out    {fmt_fitness(best_score)} (best vector, {v['trials']} trials; validation {v['id']}, "
                   f"{v['status']}, top {v['top']}{on})")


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
    server, token = group_connection(ctx, server, token)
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
    type=click.Path(allow_dash=True, path_type=Path),  # a folder for a co-evolution (checked below)
    default=None,
    help="File to write; '-' for standard output  [default: standard output when it is "
    "redirected or piped, else run-RUN_ID-PER.FORMAT]. For a co-evolution: the folder to "
    "write its elites to  [default: coevolution-RUN_ID].",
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

    `modgait runs export RUN_ID > run.csv` writes to the redirect; on a terminal the table
    goes to run-RUN_ID-trials.csv (the command says so at once).

    Per trial (default): run_id, evaluation_id, generation, index, evaluation_status,
    evaluation_fitness, trial, job_id, seed, status, fitness, worker_id, attempts, error,
    started_at, finished_at, the trial's metrics as m_* columns (m_distance, m_energy_j,
    m_flipped, ...; the ground track is left out) and the parameters under their names
    (frequency, amplitude.<joint>, ...; p0, p1, ... for a controller that names none).
    Per evaluation: run_id, evaluation_id, generation, index, status, fitness, each trial's
    fitness and seed, the parameters, then upper_bound (a pruned evaluation's bound; empty
    for the others).
    Per held-out trial: the run's validations, one row per held-out trial (its vector's rank,
    evaluation, training fitness and held-out score, the held-out evaluation, seed and fitness).
    A run of several objectives adds each one's values: fitness.<objective> (and per trial
    evaluation_fitness.<objective>), training_fitness.<objective> and held_out_score.<objective>.
    In Python, ApiClient(server).dataframe(RUN_ID, per="trial") gives the same table.

    A co-evolution's umbrella run (`modgait coevolve`) has no evaluations of its own: its
    export is a folder (--out, default coevolution-RUN_ID) with coevolution.json (the run,
    its grid and every elite's scores) and per elite, best first, elite-001/ ...: body.json
    (the genome), problem.json, robot.urdf, brain.json (the learned parameters by name)
    and scores.json (training and held-out). Export a body run for its evaluations.
    """
    from modgait.protocol import tables
    from modgait.protocol.client import MissingExtra
    from modgait.results import write_table

    server, token = group_connection(ctx, server, token)
    with make_client(server, token) as client:
        document = coevolution_document(client, run_id)
        if document is not None:
            _export_coevolution(ctx, client, run_id, document, out)
            return
    to_stdout = str(out) == "-" if out is not None else not _stdout_is_terminal()
    if out is not None and out.is_dir():
        raise click.BadParameter(f"{out} is a folder: a run's table is a file", param_hint="--out")
    target: Path | None = None if to_stdout else (out or Path(f"run-{run_id}-{per}s.{fmt}"))
    if to_stdout and fmt == "parquet" and _stdout_is_terminal():
        raise click.UsageError("parquet is binary: give --out FILE or redirect standard output to a file")
    if target is not None and out is None:  # say where it goes before the download starts
        click.echo(f"writing {target} (standard output is a terminal; --out - prints the table)", err=True)
    with make_client(server, token) as client:
        if per == "held-out":
            objectives = tables.run_objective_names(client.get_run(run_id))
            rows = list(tables.held_out_rows(client.validations(run_id), objectives))
            columns = tables.held_out_columns(objectives)
        else:
            run = client.get_run(run_id)
            evaluations = (
                client.iter_export(run_id) if per == "trial" else client.iter_evaluations(run_id, fields="summary")
            )
            columns, rows = tables.run_table(run, evaluations, per)
    stream: Any = sys.stdout.buffer if fmt == "parquet" else sys.stdout
    try:
        write_table(rows, columns, fmt, target if target is not None else stream)
    except MissingExtra as err:
        raise click.ClickException(str(err)) from err
    if target is not None:
        click.echo(f"wrote {target}: {len(rows)} rows x {len(columns)} columns ({per}s of run {run_id})", err=True)


def _export_coevolution(
    ctx: click.Context, client: Any, run_id: str, document: dict[str, Any], out: Path | None
) -> None:
    """`runs export UMBRELLA`: the co-evolution's elites as a folder of files."""
    from modgait.coevolution_export import ExportError, export_coevolution

    for name in ("fmt", "per"):
        if ctx.get_parameter_source(name) is not click.core.ParameterSource.DEFAULT:
            raise click.UsageError(
                f"run {run_id} is a co-evolution umbrella run: its export is a folder of bodies, "
                f"without --{'format' if name == 'fmt' else name} (a body run exports its evaluations)"
            )
    if out is not None and str(out) == "-":
        raise click.UsageError("a co-evolution exports a folder: give --out DIR, not '-'")
    target = out or Path(f"coevolution-{run_id}")
    try:
        rows = export_coevolution(client, run_id, document, target)
    except ExportError as err:
        raise click.ClickException(str(err)) from err
    validated = sum(1 for r in rows if r["held_out"] is not None)
    click.echo(f"wrote {target}: {len(rows)} elites of co-evolution {run_id} (body, URDF, brain and scores each; "
               f"{validated} with a held-out score)", err=True)


def _stdout_is_terminal() -> bool:
    return sys.stdout.isatty()


for _command in COMMANDS:  # tag, note, archive, unarchive, delete, importance
    runs.add_command(_command)
