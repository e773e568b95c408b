"""`modgait coevolve`: co-evolve bodies and brains on the service (docs/coevolution.md).

The co-evolution is one umbrella run; `modgait resume RUN_ID` continues it after a crash
(optimise_cmd.resume hands a co-evolution to `drive_coevolution` below).
"""

from __future__ import annotations

import sys
import time
from typing import Any

import click

from modgait.cli.client_options import api_errors, fmt_fitness, make_client, server_options
from modgait.cli.optimise_cmd import _logging, aggregate_option, seed_option, trials_option
from modgait.cli.problem_options import (
    key_values,
    parsed_problem_from_options,
    problem_options,
    split_problem_options,
)

LOOP_NAMES = ("map-elites", "body-ga")


@click.command("coevolve")
@server_options
@problem_options
@click.option(
    "--budget",
    type=click.IntRange(min=1),
    required=True,
    help="Total evaluations of the whole co-evolution (every body's CMA-ES together).",
)
@click.option(
    "--inner-budget",
    type=click.IntRange(min=1),
    required=True,
    help="Evaluations of each body's CMA-ES run (at least one CMA-ES generation).",
)
@click.option(
    "--time-budget",
    "duration_s",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    metavar="SECONDS",
    help="Start no outer generation after this many seconds (the running one finishes); "
    "--duration is a trial's length, as for every command.",
)
@click.option(
    "--loop",
    type=click.Choice(LOOP_NAMES),
    default="map-elites",
    show_default=True,
    help="Outer loop over bodies: MAP-Elites on a descriptor grid, or the plain body GA.",
)
@click.option(
    "--loop-option",
    "loop_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Outer-loop option (repeatable, JSON values), e.g. --loop-option batch_size=16 "
    "--loop-option 'bins=[8,8]'; see docs/coevolution.md.",
)
@click.option(
    "--inner-option",
    "inner_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="CMA-ES option of every body run (repeatable), e.g. --inner-option popsize=8.",
)
@click.option(
    "--lamarckian/--no-lamarckian",
    default=False,
    show_default=True,
    help="Start each child's CMA-ES mean from its parent's learned brain, mapped onto its joints.",
)
@click.option(
    "--validate-top",
    type=click.IntRange(0, 100),
    default=3,
    show_default=True,
    metavar="K",
    help="At the end, re-evaluate the best K elites' brains on held-out trials through the workers "
    "(0: none); `modgait runs show` prints their held-out scores.",
)
@click.option(
    "--validate-trials",
    type=click.IntRange(1, 100),
    default=None,
    metavar="N",
    help="Held-out trials per elite, a multiple of --trials  [default: three evaluations' worth].",
)
@click.option(
    "--render-top",
    type=click.IntRange(0, 100),
    default=1,
    show_default=True,
    metavar="K",
    help="At the end, render the best K elites' learned gaits to their body runs' best.gif (0: none).",
)
@trials_option
@aggregate_option
@seed_option("Seed of the outer loop and of every body run; default: drawn by the server.")
@click.option("--name", default=None, help="Name of the umbrella run shown in listings.")
@click.option("-v", "--verbose", count=True, help="Log what the task manager does (-vv: debug).")
@click.option("-q", "--quiet", is_flag=True, help="No progress lines, only the summary.")
@api_errors
def coevolve(  # one parameter per option above, the problem options in **kw
    server: str, token: str | None, budget: int, inner_budget: int, duration_s: float | None, loop: str,
    loop_options: tuple[str, ...], inner_options: tuple[str, ...], lamarckian: bool,
    validate_top: int, validate_trials: int | None, render_top: int, trials: int,
    aggregate: str, seed: int | None, name: str | None, verbose: int, quiet: bool, **kw: Any,
) -> None:
    """Co-evolve robot bodies and their brains on the server.

    An outer loop (MAP-Elites or a body GA) proposes bodies; each body's CPG (or the
    --controller's parameters) is learned by its own CMA-ES run of --inner-budget
    evaluations, every evaluation an ordinary job for `modgait worker`, many bodies at
    once; the body's fitness is its best evaluation's (the --aggregate of --trials
    trials). The whole co-evolution is one umbrella run: list it with `modgait runs`,
    cancel it with `modgait runs cancel RUN_ID` (its body runs are cancelled too) and
    continue it after a crash with `modgait resume RUN_ID`, to the same archive. The
    robot option is ignored but for its problem's other settings: every body replaces it.
    At the end the best --validate-top elites get held-out scores and the best
    --render-top gaits a GIF; `modgait runs export RUN_ID` writes every elite's body (JSON
    and URDF), brain and scores.

    \b
    Examples:
      modgait coevolve --budget 4000 --inner-budget 160 --seed 1 --lamarckian
      modgait coevolve --loop body-ga --budget 2000 --inner-budget 100 --time-budget 3600
    """
    from modgait.taskmanager.coevolution.config import CoevolutionConfig, CoevolutionConfigError
    from modgait.taskmanager.coevolution.driver import create_coevolution

    _logging(verbose, quiet)
    problem_kw, _ = split_problem_options(kw)
    problem = parsed_problem_from_options(**problem_kw).model_dump(mode="json")
    config = CoevolutionConfig(
        loop=loop,
        loop_options=key_values(loop_options, "--loop-option"),
        budget=budget,
        inner_budget=inner_budget,
        inner_options=key_values(inner_options, "--inner-option"),
        lamarckian=lamarckian,
        duration_s=duration_s,
        validate_top=validate_top,
        validate_trials=validate_trials,
        render_top=render_top,
    )
    with make_client(server, token) as client:
        try:
            run = create_coevolution(
                client, problem, config, seed=seed, trials=trials, aggregate=aggregate, name=name
            )
        except CoevolutionConfigError as err:
            raise click.BadParameter(str(err), param_hint=_hint(str(err))) from err
        click.echo(f"created co-evolution {run['id']} ({run['name']}): {loop}, budget {budget} "
                   f"evaluations, {inner_budget} per body, seed {run['seed']}")
        click.echo(f"  its archive: modgait runs show {run['id']} (artifact coevolution.json)", err=True)
        drive_coevolution(client, run["id"], quiet=quiet)


# a CoevolutionConfigError's field -> the option that sets it
_HINTS = {
    "inner_budget": "--inner-budget",
    "budget": "--budget",
    "loop options": "--loop-option",
    "inner_options": "--inner-option",
    "lamarckian": "--lamarckian",
    "problem": "problem options",
    "validate_trials": "--validate-trials",
}


def _hint(message: str) -> str:
    field = message.split(":", 1)[0].split(".", 1)[0]
    return _HINTS.get(field, field)


def drive_coevolution(client: Any, run_id: str, *, quiet: bool) -> None:
    """Drive (or resume) a co-evolution to its end, printing a line per outer generation."""
    from modgait.taskmanager.coevolution.config import CoevolutionConfigError
    from modgait.taskmanager.coevolution.driver import CoevolutionDriver, OuterReport, read_document
    from modgait.taskmanager.driver import DriverError

    started = time.monotonic()

    def progress(report: OuterReport) -> None:
        click.echo(
            f"gen {report.generation:>3}  bodies {report.bodies}  evals {report.evaluations}/"
            f"{report.budget}  best {fmt_fitness(report.best)}  best so far "
            f"{fmt_fitness(report.best_so_far)}  kept {report.kept}  "
            f"[{time.monotonic() - started:.0f}s]",
            err=True,
        )

    def held_out(elite: dict[str, Any], record: dict[str, Any]) -> None:
        click.echo(f"held-out elite {elite['rank']} (body run {elite['run_id']}): training "
                   f"{fmt_fitness(elite['fitness'])}, held-out {fmt_fitness(record['score'])} ({record['status']})", err=True)

    driver = CoevolutionDriver(client, run_id, on_generation=None if quiet else progress,
                               on_held_out=None if quiet else held_out)
    try:
        result = driver.drive()
    except KeyboardInterrupt:
        click.echo(
            f"\ninterrupted; the co-evolution keeps its results. Continue it with: modgait resume {run_id}",
            err=True,
        )
        sys.exit(130)
    except (DriverError, CoevolutionConfigError) as err:  # RunStopped (cancelled) included
        raise click.ClickException(str(err)) from err
    click.echo(
        f"co-evolution {run_id} {result.status} ({result.stop or '-'}): {result.generations} "
        f"generations, {result.evaluations} evaluations, best fitness {fmt_fitness(result.best_fitness)}"
        + (f" (body run {result.best_run_id})" if result.best_run_id else "")
    )
    if result.best_run_id:
        click.echo(
            f"  best body's gait: modgait render {result.best_run_id} --server {client.server}"
        )
        from modgait.cli.umbrella import held_out_lines

        for line in held_out_lines(read_document(client, run_id)):
            click.echo(f"  {line}")
        click.echo(f"  its bodies, brains and scores: modgait runs export {run_id} --server {client.server}")

