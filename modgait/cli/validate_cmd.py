"""`modgait validate RUN_ID`: a run's best vectors re-evaluated by the workers on held-out
trials, the scores stored with the run."""

from __future__ import annotations

import json
from typing import Any

import click

from modgait.cli.client_options import api_errors, fmt_fitness, make_client, server_options, table
from modgait.protocol.status import ValidationStatus


def validation_lines(validation: dict[str, Any]) -> list[str]:
    """A validation as `modgait validate` and `modgait runs show` print it."""
    head = (f"validation {validation['id']}: {validation['status']}, {validation['trials']} held-out trials per vector "
            f"({validation['trials'] // validation['trials_per_evaluation']} evaluations), seed {validation['seed']}"
            + (f", problem patched with {json.dumps(validation['problem_patch'], sort_keys=True)}"
               if validation.get("problem_patch") else ""))
    rows = [[str(v["rank"]), str(v["index"]), fmt_fitness(v["fitness"]), fmt_fitness(v["score"]),
             " ".join(fmt_fitness(s) for s in v["scores"]), v["status"]] for v in validation["vectors"]]
    return [head, table(["rank", "evaluation", "training", "held-out", "held-out evaluations", "status"], rows)]


def _patch(value: str | None) -> dict[str, Any] | None:
    if value is None:
        return None
    try:
        patch = json.loads(value)
    except json.JSONDecodeError as err:
        raise click.BadParameter(f"not JSON: {err}") from None
    if not isinstance(patch, dict):
        raise click.BadParameter("give a JSON object, e.g. '{\"sim\": {\"friction\": 0.6}}'")
    return patch


def _validate_coevolution(client: Any, run_id: str, document: dict[str, Any], top: int, trials: int | None,
                          *, wait: bool, as_json: bool) -> None:
    """`validate UMBRELLA`: the ended co-evolution's best `top` elites, scores stored in its document."""
    from modgait.cli.umbrella import held_out_lines
    from modgait.protocol.status import TERMINAL_RUN_STATUSES
    from modgait.taskmanager.coevolution.driver import store_document
    from modgait.taskmanager.coevolution.held_out import validate_elites

    run = client.get_run(run_id)
    if run["status"] not in TERMINAL_RUN_STATUSES:
        raise click.ClickException(f"run {run_id} is a co-evolution that is {run['status']}: it validates its best "
                                   "elites itself when it ends (modgait coevolve --validate-top K)")
    if not wait:
        raise click.UsageError("a co-evolution's elites are validated with --wait: their scores are stored as they come in")
    if trials is not None and trials % int(run["trials"]):
        raise click.BadParameter(f"{trials} held-out trials are not whole evaluations of {run['trials']} trials",
                                 param_hint="--trials")
    validate_elites(client, run_id, document, top=top, trials=trials,
                    store=lambda: store_document(client, run_id, document), check_open=lambda: None)
    if as_json:
        click.echo(json.dumps(document.get("held_out") or {}))
        return
    for line in held_out_lines(document):
        click.echo(line)


def print_progress(done: int, total: int) -> None:
    click.echo(f"  held-out evaluations {done}/{total}", err=True)


@click.command("validate")
@click.argument("run_id")
@server_options
@click.option("--top", type=click.IntRange(1, 100), default=1, show_default=True,
              help="Validate the run's best K done evaluations (a co-evolution's: its best K elites).")
@click.option("--trials", type=click.IntRange(1, 100), default=None,
              help="Held-out trials per vector, a multiple of the run's trials.  [default: three evaluations' worth]")
@click.option("--problem-patch", "problem_patch", default=None, callback=lambda ctx, param, value: _patch(value),
              metavar="JSON",
              help="Merge this JSON object into the run's problem for the held-out trials, e.g. "
                   "'{\"sim\": {\"terrain\": {\"type\": \"rough\", \"height_m\": 0.025}}}' (other ground).  "
                   "[default: the run's own problem]")
@click.option("--wait/--no-wait", default=True, show_default=True,
              help="Wait for the workers and print the scores, or only ask for the validation.")
@click.option("--json", "as_json", is_flag=True, help="Print the validation as JSON.")
@click.option("-q", "--quiet", is_flag=True, help="No progress lines.")
@api_errors
def validate(run_id: str, server: str, token: str | None, top: int, trials: int | None,
             problem_patch: dict[str, Any] | None, wait: bool, as_json: bool, quiet: bool) -> None:
    """Re-evaluate an ended run's best vector (or its best K) on held-out trials.

    A run's best fitness is the highest of many noisy evaluations, so it is optimistic. The
    server's workers simulate the best vectors again on trial seeds no optimisation used
    (each held-out evaluation scored like the run's own, its aggregate of the run's trials
    per evaluation); the held-out score is their mean, stored with the run (`modgait runs
    show`, the dashboard, GET /api/v1/runs/RUN_ID/validations). Asking again with the same
    --top and --trials finds the same validation: an interrupted one continues, a finished
    one is printed, nothing is simulated twice. With --problem-patch the vectors are held out
    on the run's problem changed so (a validation of its own, on the same trial seeds).

    A co-evolution's umbrella run (`modgait coevolve`, once it has ended) validates its best
    --top elites instead, each its body run's best vector, and stores their scores with the
    co-evolution; elites that have a score keep it, so --top K adds the next ones.

    \b
    Example: modgait validate RUN_ID --server http://127.0.0.1:8642 --top 3 --trials 9
    """
    from modgait.cli.umbrella import coevolution_document
    from modgait.taskmanager import RunStopped
    from modgait.taskmanager.validation import validate_run

    with make_client(server, token) as client:
        document = coevolution_document(client, run_id)
        if document is not None:
            if problem_patch is not None:
                raise click.UsageError("--problem-patch is for a run's own best vectors, not a co-evolution's elites")
            _validate_coevolution(client, run_id, document, top, trials, wait=wait, as_json=as_json)
            return
        if wait:
            try:
                done = validate_run(client, run_id, top=top, trials=trials, problem_patch=problem_patch,
                                    on_wait=None if quiet or as_json else print_progress)
            except RunStopped as err:
                raise click.ClickException(str(err)) from err
        else:
            done = client.validate(run_id, top, trials, problem_patch)
    if as_json:
        click.echo(json.dumps(done))
        return
    for line in validation_lines(done):
        click.echo(line)
    if done["status"] == ValidationStatus.FAILED:
        raise click.ClickException("a held-out trial failed: its vector has no held-out score")
