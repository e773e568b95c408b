"""`modgait simulate` and `modgait robots`: local trials without a server."""

from __future__ import annotations

import json
import logging
import math
import statistics
import sys
from pathlib import Path
from typing import Any

import click

from modgait.cli.problem_options import problem_from_options, problem_options, split_problem_options

log = logging.getLogger(__name__)


def _parse_params(text: str, dimension: int, seed: int) -> list[float]:
    if text == "random":
        import numpy as np

        return np.random.default_rng(seed).uniform(-1.0, 1.0, dimension).tolist()
    if text == "zeros":
        return [0.0] * dimension
    try:
        raw = json.loads(
            Path(text[1:]).read_text(encoding="utf-8") if text.startswith("@") else text
        )
    except (OSError, json.JSONDecodeError) as exc:
        raise click.BadParameter(
            f"expected 'random', 'zeros', a JSON list or @file.json ({exc})", param_hint="--params"
        ) from None
    if isinstance(raw, dict) and "params" in raw:  # e.g. an exported evaluation
        raw = raw["params"]
    if not isinstance(raw, list) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in raw
    ):
        raise click.BadParameter("expected a JSON list of numbers", param_hint="--params")
    if len(raw) != dimension:
        raise click.BadParameter(
            f"this problem needs {dimension} values, got {len(raw)}", param_hint="--params"
        )
    if not all(math.isfinite(float(v)) for v in raw):
        raise click.BadParameter("all values must be finite", param_hint="--params")
    return [float(v) for v in raw]


@click.command("simulate")
@problem_options
@click.option(
    "--params",
    "params_text",
    default="random",
    show_default=True,
    metavar="random|zeros|JSON|@FILE",
    help="Parameter vector in [-1, 1]^n: 'random' (drawn from --seed), 'zeros', a JSON list or @file.json.",
)
@click.option(
    "--seed",
    type=int,
    default=1,
    show_default=True,
    help="Seed of the first trial; trial i uses seed + i.",
)
@click.option(
    "--trials",
    type=click.IntRange(1, 100),
    default=3,
    show_default=True,
    help="Trials; the fitness is their min.",
)
@click.option(
    "--with-path",
    is_flag=True,
    default=False,
    help="Include each trial's ground track in the output.",
)
def simulate(params_text: str, seed: int, trials: int, with_path: bool, **kw: Any) -> None:
    """Simulate trials of one parameter vector locally and print JSON.

    Prints one JSON object: the normalised problem, its dimension, the params, every
    trial (seed, fitness, metrics) and the aggregate (min, as the server does, plus mean
    and max). Progress goes to stderr.

    Example: modgait simulate --robot quadruped --controller cpg --params random --seed 1
    """
    from modgait import sim

    problem_kw, _ = split_problem_options(kw)
    problem = problem_from_options(**problem_kw)
    parsed = sim.parse_problem(problem)
    params = _parse_params(params_text, parsed.dimension, seed)
    results: list[dict[str, Any]] = []
    for i in range(trials):
        trial_seed = seed + i
        res = sim.evaluate(parsed, params, trial_seed)
        metrics = dict(res.metrics)
        if not with_path:
            metrics.pop("path", None)
        results.append({"trial": i, "seed": trial_seed, "fitness": res.fitness, "metrics": metrics})
        wall = metrics.get("wall_time_s")
        click.echo(
            f"trial {i + 1}/{trials} seed={trial_seed} fitness={res.fitness:.4f}"
            + (f" ({wall:.2f} s)" if wall is not None else ""),
            err=True,
        )
    fits = [r["fitness"] for r in results]
    out = {
        "problem": problem,
        "dimension": parsed.dimension,
        "params": params,
        "trials": results,
        "aggregate": {"min": min(fits), "mean": statistics.fmean(fits), "max": max(fits)},
        "fitness": min(fits),
    }
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write("\n")


@click.group("robots", invoke_without_command=True)
@click.option(
    "--json", "as_json", is_flag=True, default=False, help="Print JSON instead of a table."
)
@click.pass_context
def robots(ctx: click.Context, as_json: bool) -> None:
    """List robot presets with their degrees of freedom and parameter counts per controller.

    `modgait robots export NAME --urdf FILE` writes a body as URDF.
    """
    if ctx.invoked_subcommand is not None:
        return
    from modgait.sim.problem import parse_problem
    from modgait.sim.robot import PRESET_HELP, PRESET_NAMES

    variants: list[tuple[str, dict[str, Any]]] = []
    for name in PRESET_NAMES:
        variants.append((name, {"preset": name}))
        if name == "snake":
            variants.append(("snake (vertebra)", {"preset": "snake", "joint": "vertebra"}))
    rows = []
    for label, robot in variants:
        dims = {}
        dofs = 0
        for ctrl in ("cpg", "fourier", "lsm"):
            p = parse_problem({"kind": "locomotion", "robot": robot, "controller": {"type": ctrl}})
            dims[ctrl] = p.dimension
            dofs = p.layout.n_dofs
            modules = len(p.layout.modules)
        rows.append(
            {
                "preset": label,
                "robot": robot,
                "modules": modules,
                "dofs": dofs,
                "dimension": dims,
                "description": PRESET_HELP[robot["preset"]],
            }
        )
    if as_json:
        json.dump(rows, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return
    click.echo(
        f"{'preset':<18}{'modules':>8}{'dofs':>6}{'cpg':>6}{'fourier':>9}{'lsm':>6}  description"
    )
    for r in rows:
        d = r["dimension"]
        click.echo(
            f"{r['preset']:<18}{r['modules']:>8}{r['dofs']:>6}{d['cpg']:>6}{d['fourier']:>9}{d['lsm']:>6}  {r['description']}"
        )
    click.echo(
        "dimensions use the controller defaults (fourier: 2 harmonics, lsm: 5 neurons); "
        "snake: 4 segments (--segments)"
    )


@robots.command("export")
@click.argument("name", metavar="PRESET|@FILE")
@click.option(
    "--urdf",
    "urdf_path",
    type=click.Path(dir_okay=False, allow_dash=True, path_type=Path),
    required=True,
    help="URDF file to write ('-': standard output).",
)
@click.option("--segments", type=click.IntRange(1, 12), default=None, help="snake: segments [4].")
@click.option(
    "--joint", type=click.Choice(["hinge", "vertebra"]), default=None, help="snake: joint module."
)
def export_robot(name: str, urdf_path: Path, segments: int | None, joint: str | None) -> None:
    """Write a robot body as URDF: its links, joints (revolute with the servo's limits and
    torque), masses, inertias and boxes, as the simulation builds it.

    NAME is a preset (snake, quadruped, cross, hexapod) or @file.json with a robot body.

    \b
    Example: modgait robots export quadruped --urdf quadruped.urdf
    """
    from modgait.cli.problem_options import problem_from_options
    from modgait.sim.physics.urdf import layout_to_urdf
    from modgait.sim.problem import parse_problem

    problem = problem_from_options(robot=name, segments=segments, joint=joint)
    layout = parse_problem(problem).layout
    label = Path(name[1:]).stem if name.startswith("@") else name
    text = layout_to_urdf(layout, label)
    if str(urdf_path) == "-":
        sys.stdout.write(text)
        return
    urdf_path.parent.mkdir(parents=True, exist_ok=True)
    urdf_path.write_text(text, encoding="utf-8")
    click.echo(
        f"wrote {urdf_path}: {len(layout.modules)} modules, {layout.n_dofs} revolute joints",
        err=True,
    )
