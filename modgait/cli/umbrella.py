"""A co-evolution's umbrella run, as the commands that show a run's best gait see it.

The umbrella has no evaluations of its own (its bodies learn in body runs, see
docs/coevolution.md), so "its best evaluation" is its best body run's best evaluation.
"""

from __future__ import annotations

from typing import Any

import click

from modgait.cli.client_options import fmt_fitness
from modgait.protocol.client import ApiError
from modgait.protocol.status import SPENT_EVAL_STATUSES


def coevolution_document(client: Any, run_id: str) -> dict[str, Any] | None:
    """The run's co-evolution document, or None when the run is no umbrella."""
    from modgait.taskmanager.coevolution.driver import DOCUMENT, read_document

    if not any(a.get("name") == DOCUMENT for a in client.list_artifacts(run_id)):
        return None
    return read_document(client, run_id)


def may_be_umbrella(run: dict[str, Any]) -> bool:
    """Whether `run` can be an umbrella, from the run alone: it has no evaluations of its own.
    Only such runs are worth the artifact lookup of `coevolution_document`."""
    return not run.get("best") and not any((run.get("counts") or {}).values()) and not run.get("validates")


def umbrella_evaluations(client: Any, document: dict[str, Any]) -> int:
    """The evaluations an umbrella's body runs have used, its progress against its budget:
    those of its told body runs (the document adds them up as each generation is told) and
    the spent ones so far (done, failed, pruned) of the generation being driven (what a
    run's progress counts). The dashboard's runs list (pages/runs.js, umbrellaProgress) counts the same."""
    used = int(document.get("evaluations") or 0)
    for run_id in (document.get("pending") or {}).get("runs") or []:
        try:
            counts = client.get_run(run_id)["counts"]
        except ApiError as err:
            if err.status != 404:  # a body run deleted by hand counts nothing
                raise
            continue
        used += sum(int(counts.get(status, 0)) for status in SPENT_EVAL_STATUSES)
    return used


def best_evaluation(client: Any, run: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run whose best evaluation stands for ``run`` and that evaluation: the run itself,
    or for an umbrella its best body run (said on stderr). ClickException when there is none."""
    best = client.best(run["id"])
    if best is not None:
        return run, best
    document = coevolution_document(client, run["id"])
    if document is None:
        raise click.ClickException(f"run {run['id']} has no done evaluation yet")
    from modgait.taskmanager.coevolution.driver import best_body_run

    top = best_body_run(document)
    if top is None:
        raise click.ClickException(
            f"run {run['id']} is a co-evolution umbrella run and none of its body runs has a "
            "done evaluation yet"
        )
    body_run = client.get_run(top[0])
    best = client.best(body_run["id"])
    if best is None:  # the document says it has one: the body run was deleted since
        raise click.ClickException(f"run {run['id']}'s best body run {top[0]} has no done evaluation")
    click.echo(
        f"run {run['id']} is a co-evolution umbrella run (no evaluations of its own): "
        f"using its best body run {body_run['id']}",
        err=True,
    )
    return body_run, best


def held_out_lines(document: dict[str, Any]) -> list[str]:
    """The validated elites' training and held-out scores, best first (`runs show` too)."""
    from modgait.taskmanager.coevolution.elites import elites

    lines = []
    for e in elites(document):
        held = e["held_out"]
        if held is None:
            continue
        score = fmt_fitness(held["score"]) if held["score"] is not None else f"- ({held['status']})"
        lines.append(f"elite {e['rank']} cell {tuple(e['cell'])}: training {fmt_fitness(e['fitness'])}, "
                     f"held-out {score} on {held['trials'] or 'default'} trials (body run {e['run_id']})")
    return lines
