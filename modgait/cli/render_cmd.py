"""`modgait render`: a gait to an animated GIF, from a run's best evaluation on the server
(`modgait render RUN_ID [--out f.gif] [--upload]`) or from local parameters
(`modgait render --robot quadruped --controller cpg --params @best.json --out f.gif`)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import click

from modgait.cli.client_options import api_errors, fmt_fitness, make_client, server_options
from modgait.cli.film_progress import FilmProgress
from modgait.cli.problem_options import problem_from_options, problem_options, split_problem_options
from modgait.cli.umbrella import best_evaluation


@click.command("render")
@click.argument("run_id", required=False)
@server_options
@problem_options
@click.option(
    "--params",
    "params_text",
    default=None,
    metavar="random|zeros|JSON|@FILE",
    help="Local form: the parameter vector (JSON list, @file.json, an exported evaluation).",
)
@click.option(
    "--seed",
    type=int,
    default=None,
    help="Trial seed. Default: the best evaluation's trial seed (RUN_ID form), 1 otherwise.",
)
@click.option(
    "--out",
    # no -o: in `modgait optimise` -o is --option (one meaning per flag)
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="GIF file to write [RUN_ID-best.gif or gait.gif].",
)
@click.option(
    "--upload", is_flag=True, help="RUN_ID form: also upload it as the run's best.gif artifact."
)
@click.option(
    "--width", type=click.IntRange(16, 1280), default=320, show_default=True, help="Frame width."
)
@click.option(
    "--height", type=click.IntRange(16, 960), default=240, show_default=True, help="Frame height."
)
@click.option(
    "--fps",
    type=click.FloatRange(1, 50),
    default=10.0,
    show_default=True,
    help="Frames per second.",
)
@api_errors
def render(
    run_id: str | None,
    server: str,
    token: str | None,
    params_text: str | None,
    seed: int | None,
    out: Path | None,
    upload: bool,
    width: int,
    height: int,
    fps: float,
    **kw: Any,
) -> None:
    """Render a gait to an animated GIF (the camera follows the robot).

    With RUN_ID, the run's best parameters and problem come from the server; without,
    the problem options and --params describe the gait.
    """
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    look = {"width": width, "height": height, "fps": fps}
    if run_id:
        _render_run(run_id, server, token, seed, out or Path(f"{run_id}-best.gif"), upload, look)
        return
    if upload:
        raise click.UsageError("--upload needs a RUN_ID")
    if params_text is None:
        raise click.UsageError("give a RUN_ID, or --params with the problem options")
    from modgait.cli.sim_cmd import _parse_params
    from modgait.sim.problem import parse_problem
    problem_kw, _ = split_problem_options(kw)
    problem = problem_from_options(**problem_kw)
    parsed = parse_problem(problem)
    if parsed.kind != "locomotion":
        raise click.UsageError("a benchmark function has no gait to render")
    seed = 1 if seed is None else seed
    params = _parse_params(params_text, parsed.dimension, seed)
    out = out or Path("gait.gif")
    info = _filmed(problem, params, seed, out, look)
    click.echo(
        f"wrote {out} ({info.get('frames', '?')} frames, walked {fmt_fitness(info.get('fitness'))})"
    )


def _render_run(
    run_id: str,
    server: str,
    token: str | None,
    seed: int | None,
    out: Path,
    upload: bool,
    look: dict[str, Any],
) -> None:
    from modgait.taskmanager.render import ARTIFACT_NAME, NothingToRender, representative_seed

    with make_client(server, token) as client:
        run = client.get_run(run_id)
        if run["problem"].get("kind") != "locomotion":
            raise click.ClickException(
                f"run {run_id} optimises a benchmark function: no gait to render"
            )
        shown, best = best_evaluation(client, run)
        try:
            trial_seed = representative_seed(best) if seed is None else seed
        except NothingToRender as err:
            raise click.ClickException(str(err)) from err
        click.echo(
            f"rendering evaluation {best['id']} of run {shown['id']} (fitness {fmt_fitness(best.get('fitness'))}, "
            f"seed {trial_seed}) ...",
            err=True,
        )
        info = _filmed(shown["problem"], list(best["params"]), trial_seed, out, look)
        click.echo(
            f"wrote {out} ({info.get('frames', '?')} frames, walked {fmt_fitness(info.get('fitness'))})"
        )
        if upload:
            client.put_artifact(run_id, ARTIFACT_NAME, out.read_bytes(), "image/gif")
            click.echo(
                f"uploaded as {client.server}/api/v1/runs/{run_id}/artifacts/{ARTIFACT_NAME}"
            )


def _filmed(problem: dict[str, Any], params: list[float], seed: int, out: Path, look: dict[str, Any]) -> dict[str, Any]:
    """render_evaluation with a progress line on standard error."""
    from modgait.taskmanager.render import render_evaluation

    progress = FilmProgress(f"rendering {out}")
    try:
        return render_evaluation(problem, params, seed, out, progress=progress, **look)
    finally:
        progress.done()
