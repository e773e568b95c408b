"""`modgait simulate` and `modgait robots`: local trials without a server."""

from __future__ import annotations

import json
import logging
import math
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click

from modgait.cli.client_options import api_errors, server_options
from modgait.cli.problem_options import (
    JOINTS,
    problem_from_options,
    problem_options,
    split_problem_options,
)
from modgait.protocol.status import EvalStatus, TrialStatus
from modgait.sim.robot.presets import SnakeRobot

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


def _stored_evaluation(client: Any, run_id: str, index: int) -> dict[str, Any]:
    """Evaluation `index` of a run (its stored trials with their seeds and fitnesses)."""
    for ev in client.iter_evaluations(run_id, fields="summary"):
        if ev["index"] == index:
            return ev
        if ev["index"] > index:
            break
    raise click.UsageError(f"run {run_id} has no evaluation {index}")


def _stored_trials(server: str, token: str | None, run_id: str, index: int, trial: int | None) -> _Trials:
    """Trial `trial` (None: every trial) of evaluation `index` of a stored run, on the seeds the
    workers had, with what the server stored of them to compare with."""
    from modgait.cli.client_options import make_client
    from modgait.offline import evaluation_seeds
    from modgait.protocol.tables import run_objective_names

    with make_client(server, token) as client:
        run = client.get_run(run_id)
        ev = _stored_evaluation(client, run_id, index)
    per = int(run["trials"])
    if trial is not None and trial >= per:
        raise click.BadParameter(f"run {run_id} has {per} trials per evaluation (0-{per - 1})", param_hint="--trial")
    numbers = list(range(per)) if trial is None else [trial]
    # a multi-objective run's objectives and each trial's values of them, to compare every one
    several = {"objectives": objectives} if (objectives := run_objective_names(run)) else {}
    stored = {"run": run_id, "evaluation": index, "evaluation_id": ev["id"], "seed": run["seed"],
              "fitness": ev["fitness"], "status": ev["status"], "upper_bound": ev.get("upper_bound"), **several,
              "trials": [{"trial": t["trial"], "seed": t["seed"], "fitness": t["fitness"], "status": t["status"],
                          **({"fitnesses": t["fitnesses"]} if t.get("fitnesses") is not None else {})}
                         for t in ev["trials"] if t["trial"] in numbers]}
    every = evaluation_seeds(run["seed"], index, per)
    return _Trials(run["problem"], [float(v) for v in ev["params"]], numbers, [every[t] for t in numbers],
                   str(run["aggregate"]), stored)


def _explicit(ctx: click.Context, names: list[str]) -> list[str]:
    """The flags of the parameters `names` that were given on the command line."""
    from click.core import ParameterSource

    flags = {p.name: p.opts[0] for p in ctx.command.params}
    return [flags.get(n, n) for n in names if ctx.get_parameter_source(n) == ParameterSource.COMMANDLINE]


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
    help="Seed of the first trial; trial i uses seed + i (a stored trial: --run).",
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
@click.option("--run", "run_id", default=None, metavar="RUN_ID",
              help="Simulate a stored trial again: the run's problem, the evaluation's params and the worker's trial seed.")
@click.option("--evaluation", type=click.IntRange(0), default=None, metavar="N",
              help="With --run: the evaluation's index in the run (0-based, as the export numbers them).")
@click.option("--trial", type=click.IntRange(0), default=None, metavar="K",
              help="With --run: only trial K of the evaluation (default: all of its trials).")
@server_options
@click.pass_context
@api_errors
def simulate(ctx: click.Context, params_text: str, seed: int, trials: int, with_path: bool, run_id: str | None,
             evaluation: int | None, trial: int | None, server: str, token: str | None, **kw: Any) -> None:
    """Simulate trials of one parameter vector locally and print JSON.

    Prints one JSON object: the normalised problem, its dimension, the params, every
    trial (seed, fitness, metrics) and the aggregate (min, as the server does, plus mean
    and max). Progress goes to stderr.

    With --run RUN --evaluation N (and --trial K) it fetches the run's problem and the
    evaluation's params from --server and simulates the stored trials again on the seeds the
    workers had (``derive_seed``): the output adds "stored" (what the server holds), "same"
    (every trial bit for bit: every objective of a multi-objective run) and "differs" (each
    trial and objective that is not); the exit status is 1 when a trial differs. A pruned
    evaluation's skipped trials are simulated too, so "fitness" is its full score (the
    server stored only an upper bound) and "same" compares the trials that ran.

    \b
    Example: modgait simulate --robot quadruped --controller cpg --params random --seed 1
    Example: modgait simulate --server http://127.0.0.1:8000 --run RUN_ID --evaluation 12 --trial 2
    """
    from modgait.offline import score_trials

    if run_id is None:
        if evaluation is not None or trial is not None:
            raise click.UsageError("--evaluation and --trial need --run")
        what = _local_trials(params_text, seed, trials, kw)
    else:
        if evaluation is None:
            raise click.UsageError("--run needs --evaluation N (the evaluation's index in the run)")
        clash = _explicit(ctx, ["params_text", "seed", "trials", *split_problem_options(kw)[0]])
        if clash:
            raise click.UsageError(f"--run takes the problem, params and seeds from the server; drop {', '.join(clash)}")
        what = _stored_trials(server, token, run_id, evaluation, trial)

    def progress(i: int, res: Any) -> None:
        wall = res.metrics.get("wall_time_s")
        click.echo(f"trial {what.numbers[i]} ({i + 1}/{len(what.seeds)}) seed={what.seeds[i]} fitness={res.fitness:.4f}"
                   + (f" ({wall:.2f} s)" if wall is not None else ""), err=True)

    out = _output(what, score_trials(what.problem, what.params, what.seeds, what.aggregate, progress), with_path)
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write("\n")
    if what.stored is not None and not out["same"]:
        said = "; ".join(f"trial {d['trial']} {d['objective']}: stored {d['stored']}, here {d['simulated']}"
                         for d in out["differs"][:6])
        raise click.ClickException("a trial simulated here differs from the stored one (or was not stored done)"
                                   + (f": {said}" if said else ""))


def differences(stored: dict[str, Any], results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each value a stored trial holds that its simulation here does not repeat bit for bit:
    ``{"trial", "seed", "objective", "stored", "simulated"}``. A multi-objective run's trial
    is compared on every objective it stored (``objective`` named as the run names it), any
    other on its fitness (``objective`` "fitness"); a trial not stored done differs."""
    names = list(stored.get("objectives") or [])
    again = {(r["trial"], r["seed"]): r for r in results}
    out: list[dict[str, Any]] = []
    for t in _compared(stored):
        here = again.get((t["trial"], t["seed"])) or {}
        if t.get("fitnesses") is not None:
            simulated = list(here.get("fitnesses") or [])
            pairs = [(names[k] if k < len(names) else f"objective {k}", v, simulated[k] if k < len(simulated) else None)
                     for k, v in enumerate(t["fitnesses"])]
        else:
            pairs = [("fitness", t["fitness"], here.get("fitness"))]
        out += [{"trial": t["trial"], "seed": t["seed"], "objective": name, "stored": value, "simulated": sim}
                for name, value, sim in pairs if value is None or sim is None or value != sim]
    return out


def _compared(stored: dict[str, Any]) -> list[dict[str, Any]]:
    """The stored trials a run again must repeat: all, but of a pruned evaluation only those
    that ran (the others were skipped, cancelled unrun: simulated here, they complete it)."""
    if stored["status"] == EvalStatus.PRUNED:
        return [t for t in stored["trials"] if t["status"] != TrialStatus.CANCELLED]
    return list(stored["trials"])


@dataclass(frozen=True)
class _Trials:
    """What `simulate` simulates: a problem, a vector, which trials on which seeds, the
    aggregate, and (--run) what the server stored of them."""

    problem: dict[str, Any]
    params: list[float]
    numbers: list[int]
    seeds: list[int]
    aggregate: str = "min"
    stored: dict[str, Any] | None = None


def _local_trials(params_text: str, seed: int, trials: int, kw: dict[str, Any]) -> _Trials:
    from modgait import sim

    problem = problem_from_options(**split_problem_options(kw)[0])
    params = _parse_params(params_text, sim.parse_problem(problem).dimension, seed)
    return _Trials(problem, params, list(range(trials)), [seed + i for i in range(trials)])


def _output(what: _Trials, scored: Any, with_path: bool) -> dict[str, Any]:
    """simulate's JSON: the trials with their metrics, the aggregate and (--run) the stored ones."""
    from modgait import sim

    results: list[dict[str, Any]] = []
    for number, trial_seed, res in zip(what.numbers, what.seeds, scored.results, strict=True):
        metrics = dict(res.metrics)
        if not with_path:
            metrics.pop("path", None)
        several = {} if res.fitnesses is None else {"fitnesses": list(res.fitnesses)}
        results.append({"trial": number, "seed": trial_seed, "fitness": res.fitness, **several, "metrics": metrics})
    fits = [r["fitness"] for r in results]
    out: dict[str, Any] = {
        "problem": what.problem,
        "dimension": sim.parse_problem(what.problem).dimension,
        "params": what.params,
        "trials": results,
        "aggregate": {"min": min(fits), "mean": statistics.fmean(fits), "max": max(fits)},
        "fitness": scored.fitness,
    }
    if what.stored is not None:
        out["stored"] = what.stored
        out["differs"] = differences(what.stored, results)
        out["same"] = len(what.stored["trials"]) == len(results) and not out["differs"]
    return out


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
    from modgait.sim.controllers.spec import FourierSpec, LSMSpec

    # the defaults read from the models, so the footnote cannot drift from them
    click.echo(
        f"dimensions use the controller defaults (fourier: {FourierSpec.model_fields['harmonics'].default} "
        f"harmonics, lsm: {LSMSpec.model_fields['neurons'].default} neurons); "
        f"snake: {SnakeRobot.model_fields['segments'].default} segments (--segments)"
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
@click.option("--segments", type=click.IntRange(1, 12), default=None,
              help=f"snake: segments [{SnakeRobot.model_fields['segments'].default}].")
@click.option("--joint", type=click.Choice(JOINTS), default=None, help="snake: joint module.")
def export_robot(name: str, urdf_path: Path, segments: int | None, joint: str | None) -> None:
    """Write a robot body as URDF: its links, joints (revolute with the servo's limits and
    torque), masses, inertias and boxes, as the simulation builds it.

    NAME is a preset (snake, quadruped, cross, hexapod, gecko, spider) or @file.json with a robot body.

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
