"""`modgait optimise` (create a run and drive it) and `modgait resume RUN_ID` (continue a
run whose task manager stopped)."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import Any

import click

from modgait.cli.client_options import api_errors, fmt_fitness, make_client, server_options
from modgait.cli.failures import failure_lines
from modgait.cli.problem_options import (
    key_values,
    parse_problem_document,
    problem_document_from_options,
    problem_options,
    split_problem_options,
)
from modgait.protocol.aggregates import AGGREGATES
from modgait.protocol.status import SPENT_EVAL_STATUSES, TERMINAL_RUN_STATUSES
from modgait.protocol.wire import DEFAULT_ALGORITHM
from modgait.recipes import recipes
from modgait.sim.plugins import optimisers

# every installed optimiser plugin and recipe (entry-point metadata only: nothing is imported)
ALGORITHMS = tuple(optimisers.names())
RECIPES = tuple(recipes.names())
DEFAULT_BUDGET = 500

# the evaluation options every command that creates runs shares (optimise, coevolve)
trials_option = click.option(
    "--trials",
    type=click.IntRange(1, 20),
    default=3,
    show_default=True,
    help="Trials (perturbed simulations) per evaluation.",
)
aggregate_option = click.option(
    "--aggregate",
    type=click.Choice(AGGREGATES),
    default="min",
    show_default=True,
    help="How an evaluation's fitness is made from its trials.",
)


def seed_option(help: str) -> Any:
    """``--seed``: the run seeds the server accepts, default drawn by the server."""
    return click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=None, help=help)


def parse_key_values(pairs: tuple[str, ...]) -> dict[str, Any]:
    """``key=value`` pairs of ``--option`` (see ``problem_options.key_values``)."""
    return key_values(pairs, "--option")


def version_drift(run: dict[str, Any]) -> list[str]:
    """How this host differs from what the run was created with (``run["environment"]``):
    a plugin missing here or of another package version, another modgait. A replay through
    a different optimiser version may ask other vectors, which the driver then refuses."""
    from modgait.sim.plugins import REGISTRIES, PluginError, package_version

    env = run.get("environment") or {}
    out = []
    if env.get("modgait") and env["modgait"] != package_version("modgait"):
        out.append(f"the run was created with modgait {env['modgait']}, this is {package_version('modgait')}")
    for kind, used in (env.get("plugins") or {}).items():
        if kind not in REGISTRIES:
            continue
        try:
            here = REGISTRIES[kind].info(used["name"])
        except PluginError:
            out.append(f"{kind} {used['name']!r} (package {used.get('package')} {used.get('version')}) is not installed here")
            continue
        if (here.package, here.version) != (used.get("package"), used.get("version")):
            out.append(f"{kind} {used['name']!r}: the run used {used.get('package')} {used.get('version')}, "
                       f"this host has {here.package} {here.version}")  # fmt: skip
    return out


def dashboard_url(server: str, run_id: str, public_url: str | None = None) -> str:
    """The run's dashboard page; `public_url` is the server as a person's browser reaches it
    (in docker compose the task manager talks to `http://server:8642`, a name only the
    compose network resolves)."""
    return f"{(public_url or server).rstrip('/')}/#/runs/{run_id}"


def _logging(verbose: int, quiet: bool) -> None:
    level = (
        logging.WARNING
        if quiet
        else (logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING)
    )
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if verbose < 2:
        logging.getLogger("urllib3").setLevel(logging.WARNING)


def _drive(
    client: Any,
    run_id: str,
    *,
    render: bool,
    gif: Path | None,
    quiet: bool,
    public_url: str | None = None,
    already_closed: str | None = None,
) -> None:
    """Drive a run to its end and say how it ended (``already_closed``: the status of a run
    that had ended before a resume)."""
    from modgait.taskmanager import RunStopped, run_to_end
    from modgait.taskmanager.progress import ProgressPrinter

    printer = ProgressPrinter()
    try:
        result = run_to_end(
            client,
            run_id,
            render=render,
            gif_path=gif,
            on_generation=None if quiet else printer.generation,
            on_wait=None if quiet else printer.waiting,
        )
    except KeyboardInterrupt:
        click.echo(
            f"\ninterrupted; the run keeps its results. Continue it with: modgait resume {run_id}",
            err=True,
        )
        sys.exit(130)
    except RunStopped as err:
        raise click.ClickException(str(err)) from err
    run = client.get_run(run_id)
    why = failure_lines(client, run)
    best = (run.get("best") or {}).get("fitness")
    line = _ended_line(run, already_closed) if already_closed is not None else _result_line(result)
    if why and best is None:  # nothing succeeded: the reason belongs on the result's line
        line, why = f"{line}; {why[0]}", why[1:]
    click.echo(line)
    for extra in why:
        click.echo(f"  {extra}")
    if result.reused_evaluations:
        click.echo(
            f"  {result.reused_evaluations} stored evaluations reused, {result.posted_evaluations} new"
        )
    if result.gif_path:
        click.echo(f"  best gait: {result.gif_path}")
    if run.get("objectives"):  # several objectives: the best above is the first one's
        front = client.front(run_id)
        names = ", ".join(o["name"] for o in run["objectives"])
        click.echo(f"  front: {front['front_size']} of {front['evaluations']} evaluations non-dominated ({names}; "
                   f"best above: {run['objectives'][0]['name']})")
    click.echo(f"  history: modgait runs show {run_id} --server {client.server}")
    click.echo(f"  dashboard: {dashboard_url(client.server, run_id, public_url)}")


def _ended_line(run: dict[str, Any], status: str) -> str:
    """A resume of a run that had ended: nothing was run again."""
    counts = run.get("counts") or {}
    spent = sum(int(counts.get(status, 0)) for status in SPENT_EVAL_STATUSES)
    best = (run.get("best") or {}).get("fitness")
    return (f"run {run['id']} was already {status} (generation {run.get('generation', 0)}, "
            f"{spent} evaluations, best fitness {fmt_fitness(best)}); nothing left to run")


def _result_line(result: Any) -> str:
    return (f"run {result.run_id} {result.status}: {result.generations} generations, {result.evaluations} "
            f"evaluations, best fitness {fmt_fitness(result.best_fitness)}"
            + (f" (evaluation {result.best_evaluation_id})" if result.best_evaluation_id else ""))


def _method(recipe: str | None, problem: dict[str, Any], algorithm: str | None,
            options: dict[str, Any], budget: int | None) -> Any:
    """The recipe (if any) merged with the explicit flags: ``modgait.recipes.ResolvedMethod``."""
    from modgait.recipes import RecipeError, resolve

    try:
        return resolve(recipe, problem, algorithm=algorithm or (None if recipe else DEFAULT_ALGORITHM),
                       options=options, budget=budget)
    except RecipeError as err:
        raise click.BadParameter(str(err), param_hint="--recipe") from err


def _spec(method: Any, *, budget: int | None, generations: int | None, trials: int, aggregate: str,
          seed: int | None, name: str | None, as_given: bool = False) -> dict[str, Any]:
    """The body of POST /runs for a resolved method; bad options refused before a run exists."""
    from modgait.taskmanager import run_spec
    from modgait.taskmanager.optimisers import OptionsError, make_optimiser

    parsed = parse_problem_document(method.problem, as_given=as_given)  # as_given: a whole --problem
    problem = parsed.model_dump(mode="json")
    if method.recipe and not name:  # the run stores what the recipe resolved to; its name says which
        name = f"{problem.get('kind', 'run')}-recipe-{method.recipe}"
    try:
        make_optimiser(method.algorithm, parsed.dimension, seed or 0, method.options)
    except (OptionsError, ValueError) as err:
        raise click.BadParameter(str(err), param_hint="--option") from err
    return run_spec(problem, algorithm=method.algorithm, options=method.options, max_evaluations=budget,
                    max_generations=generations, trials=trials, aggregate=aggregate, seed=seed, name=name)


_common = [
    click.option(
        "--no-render", is_flag=True, help="Do not render the best gait to best.gif at the end."
    ),
    click.option(
        "--gif",
        type=click.Path(dir_okay=False, path_type=Path),
        default=None,
        help="Also keep the rendered best gait in this local file.",
    ),
    click.option(
        "-v", "--verbose", count=True, help="Log what the task manager does (-vv: debug)."
    ),
    click.option("-q", "--quiet", is_flag=True, help="No progress lines, only the summary."),
    click.option(
        "--public-url",
        envvar="MODGAIT_PUBLIC_URL",
        show_envvar=True,
        default=None,
        help="The server's URL as a browser reaches it, for the dashboard links printed "
        "[default: --server].",
    ),
]


def common_options(func: Any) -> Any:
    for opt in reversed(_common):
        func = opt(func)
    return func


@click.command("optimise")
@server_options
@problem_options
@click.option(
    "--algorithm",
    "-a",
    type=click.Choice(ALGORITHMS),
    default=None,
    show_default=f"{DEFAULT_ALGORITHM}, or the recipe's",
    help="Optimiser: any installed optimiser plugin (`modgait plugins` lists them).",
)
@click.option(
    "--recipe",
    "-r",
    type=click.Choice(RECIPES),
    default=None,
    help="A named method setup (optimiser, options, budget, maybe a controller option; "
    "`modgait plugins` lists them). --algorithm, -o, --budget and controller options given "
    "explicitly win over the recipe's.",
)
@click.option(
    "--option",
    "-o",
    "algo_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="Optimiser option (repeatable), e.g. -o popsize=16; see docs/optimisers.md.",
)
@click.option(
    "--budget",
    type=click.IntRange(min=1),
    default=None,
    help=f"Stop after this many evaluations (parameter vectors).  [default: the recipe's, else "
    f"{DEFAULT_BUDGET} unless --generations]",
)
@click.option(
    "--generations",
    type=click.IntRange(min=1),
    default=None,
    help="Stop after this many generations.",
)
@trials_option
@aggregate_option
@seed_option("Run seed (optimiser + trial seeds); default: drawn by the server.")
@click.option("--name", default=None, help="Run name shown in listings.")
@click.option(
    "--validate",
    "validate_trials",
    type=click.IntRange(0, 100),
    default=0,
    show_default=True,
    metavar="N",
    help="When the run ends, re-evaluate its best vector on N held-out trials through the workers "
    "(a multiple of --trials; 0: no validation; later: `modgait validate RUN_ID`).",
)
@common_options
@api_errors
def optimise(
    server: str,
    token: str | None,
    algorithm: str | None,
    recipe: str | None,
    algo_options: tuple[str, ...],
    budget: int | None,
    generations: int | None,
    trials: int,
    aggregate: str,
    seed: int | None,
    name: str | None,
    validate_trials: int,
    no_render: bool,
    gif: Path | None,
    verbose: int,
    quiet: bool,
    public_url: str | None,
    **kw: Any,
) -> None:
    """Create an optimisation run on the server and drive it to its end.

    Workers (`modgait worker`) do the simulations; this process asks the optimiser for
    populations, posts them and waits for their fitness. If it stops, `modgait resume
    RUN_ID` continues the run to the same result.

    \b
    Examples:
      modgait optimise --robot quadruped --controller cpg --budget 720 --validate 9
      modgait optimise --robot quadruped --controller cpg --algorithm ga --budget 2000
      modgait optimise --function rosenbrock --dimension 10 -a cma-es --budget 3000 --trials 1
      modgait optimise --robot quadruped --recipe fast-gait --seed 0
    """
    _logging(verbose, quiet)
    problem_kw, _ = split_problem_options(kw)
    method = _method(recipe, problem_document_from_options(**problem_kw), algorithm,
                     parse_key_values(algo_options), budget)
    budget = method.budget if method.budget is not None or generations else DEFAULT_BUDGET
    _check_validate(validate_trials, trials)
    spec = _spec(method, budget=budget, generations=generations, trials=trials, aggregate=aggregate,
                 seed=seed, name=name, as_given=bool(problem_kw.get("problem")))
    algorithm, options = method.algorithm, spec["algorithm"]["options"]
    with make_client(server, token) as client:
        run = client.create_run(spec)
        run_id = run["id"]
        click.echo(
            f"created run {run_id} ({run['name']}): {algorithm}"
            + (f" (recipe {recipe}: {json.dumps(options, sort_keys=True)})" if recipe else "")
            + f", dimension {run['dimension']}, "
            f"seed {run['seed']}, budget {budget or '-'} evaluations"
            + (f" / {generations} generations" if generations else "")
        )
        click.echo(f"  follow it: {dashboard_url(client.server, run_id, public_url)}", err=True)
        _drive(
            client, run_id, render=not no_render, gif=gif, quiet=quiet, public_url=public_url
        )
        if validate_trials:
            _validate(client, run_id, validate_trials, quiet)


def _check_validate(validate_trials: int, trials: int) -> None:
    """``--validate N`` refused here, not by the server once the run has ended."""
    if validate_trials % trials:
        raise click.BadParameter(f"{validate_trials} held-out trials are not whole evaluations of {trials} trials",
                                 param_hint="--validate")


def _validate(client: Any, run_id: str, trials: int, quiet: bool) -> None:
    """``--validate N``: the ended run's best on N held-out trials, its score printed."""
    from modgait.cli.validate_cmd import print_progress, validation_lines
    from modgait.taskmanager import RunStopped
    from modgait.taskmanager.validation import validate_run

    click.echo(f"validating the best vector on {trials} held-out trials")
    try:
        done = validate_run(client, run_id, trials=trials, on_wait=None if quiet else print_progress)
    except KeyboardInterrupt:
        click.echo(f"\ninterrupted; continue the validation with: modgait validate {run_id} --trials {trials}", err=True)
        sys.exit(130)
    except RunStopped as err:
        raise click.ClickException(str(err)) from err
    for line in validation_lines(done):
        click.echo(f"  {line}".replace("\n", "\n  "))


@click.command("resume")
@click.argument("run_id")
@server_options
@common_options
@api_errors
def resume(
    run_id: str,
    server: str,
    token: str | None,
    no_render: bool,
    gif: Path | None,
    verbose: int,
    quiet: bool,
    public_url: str | None,
) -> None:
    """Continue a run whose task manager stopped (killed, crashed, Ctrl-C).

    The optimiser is rebuilt from the run's algorithm and seed and replays the stored
    generations, so the run reaches the same result as without the interruption and no
    stored evaluation is computed again. A finished run only gets its best gait rendered
    if it has none yet. A co-evolution (`modgait coevolve`) continues from its stored
    archive, its unfinished body runs resumed, to the same archive.
    """
    _logging(verbose, quiet)
    from modgait.taskmanager import DriverError
    from modgait.taskmanager.optimisers import OptionsError

    with make_client(server, token) as client:
        run = client.get_run(run_id)
        if _is_coevolution(client, run_id):
            from modgait.cli.coevolve_cmd import drive_coevolution

            click.echo(f"resuming co-evolution {run_id} ({run['name']}), status {run['status']}, "
                       f"outer generation {run['generation']}")
            drive_coevolution(client, run_id, quiet=quiet)
            return
        click.echo(
            f"resuming run {run_id} ({run['name']}), status {run['status']}, generation {run['generation']}"
        )
        for line in version_drift(run):
            click.echo(f"warning: {line}", err=True)
        try:
            _drive(
                client,
                run_id,
                render=not no_render,
                gif=gif,
                quiet=quiet,
                public_url=public_url,
                already_closed=run["status"] if run["status"] in TERMINAL_RUN_STATUSES else None,
            )
        except (DriverError, OptionsError) as err:  # e.g. its optimiser plugin is not installed here
            raise click.ClickException(str(err)) from err


def _is_coevolution(client: Any, run_id: str) -> bool:
    """An umbrella run of `modgait coevolve` (it carries the co-evolution's document)."""
    from modgait.taskmanager.coevolution.driver import is_coevolution

    return is_coevolution(client, run_id)
