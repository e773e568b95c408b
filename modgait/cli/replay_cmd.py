"""`modgait replay RUN_ID [--evaluation ID]`: watch a stored gait. On a desktop (DISPLAY
set) it opens pybullet's GUI window; headless, or with --out, it writes an MP4 (when ffmpeg
is there) or a GIF."""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path
from typing import Any

import click

from modgait.cli.client_options import api_errors, fmt_fitness, make_client, server_options
from modgait.cli.film_progress import FilmProgress
from modgait.cli.umbrella import best_evaluation


@click.command("replay")
@click.argument("run_id")
@server_options
@click.option(
    "--evaluation",
    "evaluation_id",
    default=None,
    help="Evaluation to replay [default: the run's best].",
)
@click.option(
    "--seed",
    type=int,
    default=None,
    help="Trial seed [default: the seed of the trial whose fitness is the evaluation's].",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write a video instead of opening a window: .mp4 (needs ffmpeg) or .gif "
    "[default when headless: RUN_ID-EVALUATION.mp4, or .gif without ffmpeg].",
)
@click.option(
    "--gui/--headless",
    "gui",
    default=None,
    help="Force the window (needs a display) or a file [default: the window when DISPLAY is set].",
)
@click.option(
    "--speed",
    type=click.FloatRange(0.05, 20),
    default=1.0,
    show_default=True,
    help="Window: playback speed (x real time).",
)
@click.option(
    "--hold/--no-hold",
    default=True,
    show_default=True,
    help="Window: keep it open after the trial until you close it (or Ctrl-C).",
)
@click.option(
    "--width", type=click.IntRange(16, 1920), default=None, help="Video width [640 mp4, 320 gif]."
)
@click.option(
    "--height", type=click.IntRange(16, 1080), default=None, help="Video height [480 mp4, 240 gif]."
)
@click.option(
    "--fps", type=click.FloatRange(1, 60), default=None, help="Video frames per second [30 mp4, 10 gif]."
)
@api_errors
def replay(
    run_id: str,
    server: str,
    token: str | None,
    evaluation_id: str | None,
    seed: int | None,
    out: Path | None,
    gui: bool | None,
    speed: float,
    hold: bool,
    width: int | None,
    height: int | None,
    fps: float | None,
) -> None:
    """Replay a stored gait: the GUI on a desktop, an MP4 or GIF when headless.

    The trial is simulated again locally with the evaluation's parameters and the seed
    of its representative trial (with min aggregation, the worst one), so what you see
    is the gait that earned the stored fitness.
    """
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if gui and out is not None:
        raise click.UsageError("--gui shows a window; --out writes a file: give one of them")
    with make_client(server, token) as client:
        run, evaluation = _fetch(client, run_id, evaluation_id)
    from modgait.taskmanager.render import NothingToRender, representative_seed

    try:
        trial_seed = representative_seed(evaluation) if seed is None else seed
    except NothingToRender as err:
        raise click.ClickException(str(err)) from err
    params = list(evaluation["params"])
    click.echo(
        f"evaluation {evaluation['id']} of run {run['id']} (generation {evaluation.get('generation')}, "
        f"fitness {fmt_fitness(evaluation.get('fitness'))}), trial seed {trial_seed}",
        err=True,
    )
    use_gui = gui if gui is not None else (out is None and bool(os.environ.get("DISPLAY")))
    if use_gui:
        if _window(run["problem"], params, trial_seed, speed, hold):
            return
        if gui:  # asked for explicitly: no silent fallback
            raise click.ClickException("could not open the pybullet window (is DISPLAY a working X display?)")
        click.echo("no window could be opened: writing a video instead", err=True)
    _video(run["problem"], params, trial_seed, out, run["id"], evaluation["id"], width, height, fps)


def _fetch(client: Any, run_id: str, evaluation_id: str | None) -> tuple[dict[str, Any], dict[str, Any]]:
    run = client.get_run(run_id)
    if (run.get("problem") or {}).get("kind") != "locomotion":
        raise click.ClickException(f"run {run_id} optimises a benchmark function: no gait to replay")
    if evaluation_id is None:
        return best_evaluation(client, run)
    evaluation = client.get_evaluation(evaluation_id)
    if evaluation.get("run_id") != run_id:
        raise click.ClickException(f"evaluation {evaluation_id} belongs to run {evaluation.get('run_id')}, not {run_id}")
    return run, evaluation


def _window(problem: dict[str, Any], params: list[float], seed: int, speed: float, hold: bool) -> bool:
    """Play in the GUI; False when no window could be opened."""
    from modgait.sim.replay import replay_gui

    if hold:
        click.echo("replaying in the pybullet window; close it (or Ctrl-C) to quit", err=True)
    try:
        info = replay_gui(problem, params, seed, speed=speed, hold=(lambda: True) if hold else None)
    except RuntimeError as err:
        click.echo(f"{err}", err=True)
        return False
    except KeyboardInterrupt:
        sys.exit(130)
    if info["closed_by_user"] and info["fitness"] is None:
        click.echo("window closed", err=True)
    else:
        click.echo(f"replayed in the window: walked {fmt_fitness(info['fitness'])}")
    return True


def _video(
    problem: dict[str, Any],
    params: list[float],
    seed: int,
    out: Path | None,
    run_id: str,
    evaluation_id: str,
    width: int | None,
    height: int | None,
    fps: float | None,
) -> None:
    from modgait import sim

    ffmpeg = sim.ffmpeg_path()
    if out is None:
        out = Path(f"{run_id}-{evaluation_id}.{'mp4' if ffmpeg else 'gif'}")
        if not ffmpeg:
            click.echo("no ffmpeg found (apt-get install ffmpeg for MP4): writing a GIF", err=True)
    suffix = out.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise click.UsageError(f"--out must end in .mp4 or .gif, not {out.suffix or 'nothing'}")
    if suffix == ".mp4" and not ffmpeg:
        raise click.ClickException("MP4 needs ffmpeg (apt-get install ffmpeg, or pip install imageio-ffmpeg); use a .gif name")
    progress = FilmProgress(f"filming {out}")
    try:
        if suffix == ".mp4":
            look = {"width": width or 640, "height": height or 480, "fps": fps or 30.0}
            info = sim.render_mp4(problem, params, seed, out, ffmpeg=ffmpeg, progress=progress, **look)
        else:
            look = {"width": min(width or 320, 1280), "height": min(height or 240, 960), "fps": min(fps or 10.0, 50.0)}
            info = sim.render_gif(problem, params, seed, out, progress=progress, **look)
    finally:
        progress.done()
    click.echo(f"wrote {out} ({info['frames']} frames, walked {fmt_fitness(info.get('fitness'))})")
