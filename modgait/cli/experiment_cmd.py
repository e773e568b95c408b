"""`modgait experiment`: the models x methods comparison (experiments/results.md), and
studies declared in a file (modgait.experiment.study).

    modgait experiment run      # the grid (or --tuning: the tuning pass) through a server + workers
    modgait experiment export   # the runs -> experiments/evaluations.jsonl.gz, runs.json, held-out.jsonl
    modgait experiment report   # experiments/results.md from those committed files only
    modgait experiment run|export|report STUDY.json  # the same for a study file's cells
    modgait experiment audit    # re-simulate a sample of the committed trials, bit for bit
    modgait experiment audit --replay  # replay every run's optimiser against its stored vectors
"""

from __future__ import annotations

import logging
import sys
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import click

from modgait.cli.conventions import RenamedOption


def _csv(kind: str, allowed: tuple[str, ...] | None = None):  # type: ignore[no-untyped-def]
    def convert(ctx: click.Context, param: click.Parameter, value: str | None) -> tuple[str, ...] | None:
        if value is None:
            return None
        items = tuple(x.strip() for x in value.split(",") if x.strip())
        if not items:
            raise click.BadParameter(f"give at least one {kind}")
        if allowed is not None:
            bad = [x for x in items if x not in allowed]
            if bad:
                raise click.BadParameter(f"unknown {kind} {', '.join(bad)} (choose from {', '.join(allowed)})")
        return items

    return convert


def _seeds(ctx: click.Context, param: click.Parameter, value: str | None) -> tuple[int, ...] | None:
    """``3`` means seeds 0,1,2; ``0,4,7`` lists them."""
    if value is None:
        return None
    try:
        if "," not in value:
            n = int(value)
            if n < 1:
                raise ValueError
            return tuple(range(n))
        return tuple(int(x) for x in value.split(",") if x.strip())
    except ValueError:
        raise click.BadParameter("a count (e.g. 3) or a comma list of seeds (e.g. 0,1,5)") from None


def _logging(verbose: int) -> None:
    level = logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(threadName)s %(name)s: %(message)s")
    logging.getLogger("urllib3").setLevel(logging.WARNING)


def _configs(controllers, methods, seeds, duration_s, tuning_budget, robots=None):  # type: ignore[no-untyped-def]
    from modgait.experiment.grid import GridConfig, TuningConfig

    grid_kw: dict = {}
    if robots:
        grid_kw["robots"] = robots
    if controllers:
        grid_kw["controllers"] = controllers
    if methods:
        grid_kw["methods"] = methods
    if seeds:
        grid_kw["seeds"] = seeds
    if duration_s:
        grid_kw["duration_s"] = duration_s
    try:
        grid = GridConfig(**grid_kw)
        tune = TuningConfig(controllers=controllers or GridConfig().controllers, duration_s=grid.duration_s,
                            **({"budget": tuning_budget} if tuning_budget else {}))
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    return grid, tune


GRID_OPTIONS = ("controllers", "methods", "seeds", "duration_s", "tuning_budget", "robots", "tuning",
                "no_headline", "tuning_seeds")


def _study(path: Path | None):  # type: ignore[no-untyped-def]
    """The study of a STUDY argument (None without one); the grid's options do not apply to it."""
    if path is None:
        return None
    from modgait.experiment.study import StudyError, load_study

    ctx = click.get_current_context()
    given = [f"--{name.replace('_', '-')}" for name in GRID_OPTIONS if name in ctx.params
             and ctx.get_parameter_source(name) is not click.core.ParameterSource.DEFAULT]
    if given:
        raise click.UsageError(f"{', '.join(given)} choose the built-in grid's runs; a study file declares its own")
    try:
        return load_study(path)
    except StudyError as err:
        raise click.BadParameter(str(err), param_hint="STUDY") from None


def _given(name: str) -> bool:
    return click.get_current_context().get_parameter_source(name) is not click.core.ParameterSource.DEFAULT


_study_argument = click.argument("study_path", metavar="[STUDY]", required=False,
                                 type=click.Path(dir_okay=False, path_type=Path))


def _grid_options(f):  # type: ignore[no-untyped-def]
    from modgait.experiment.grid import CONTROLLERS, METHODS

    for deco in reversed([
        click.option("--controllers", default=None, callback=_csv("controller", CONTROLLERS),
                     help=f"Controllers (comma list) [default: {','.join(CONTROLLERS)}]."),
        click.option("--methods", default=None, callback=_csv("method", tuple(METHODS)),
                     help=f"Methods (comma list) [default: {','.join(METHODS)}]."),
        click.option("--seeds", default=None, callback=_seeds,
                     help="Seeds per cell: a count (5 = 0..4) or a comma list [default: 5]."),
        click.option("--duration", "duration_s", type=click.FloatRange(0.5, 300), default=None,
                     help="Simulated seconds per trial [default: the library's, docs/sim.md]."),
        click.option("--tuning-budget", type=click.IntRange(min=1), default=None,
                     help="Evaluations per tuning run [default: 48]."),
        click.option("--robots", default=None, callback=_csv("robot", ("snake", "cross", "hexapod")),
                     help="Also run CMA-ES on the CPG of these bodies (comma list), after the grid."),
    ]):
        f = deco(f)
    return f


@click.group("experiment")
def experiment() -> None:
    """The models x methods comparison of the report (ch. 5.3), or a study file: run it,
    export the data, write its page from the committed data.

    A study file (JSON or TOML: problems x methods x seeds x budgets, methods by algorithm
    or by recipe) is given as STUDY to run, export and report; docs/studies.md.
    """


@experiment.command("run")
@_study_argument
@click.option("--server", envvar="MODGAIT_SERVER", default=None, show_envvar=True,
              help="Use this task server (and its workers) instead of an embedded one.")
@click.option("--token", envvar="MODGAIT_TOKEN", default=None, show_envvar=True, help="Bearer token of --server.")
@click.option("--data-dir", envvar="MODGAIT_DATA_DIR", show_envvar=True, default="./modgait-data/experiment",
              show_default=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder of the embedded server's SQLite store and logs.")
@click.option("--procs", "--workers", "procs", cls=RenamedOption, old=("--workers",),
              type=click.IntRange(min=0), default=None,
              help="Local worker processes [default: one per core with the embedded server, none with --server].")
@_grid_options
@click.option("--tuning", is_flag=True, help="Run the tuning pass instead of the grid.")
@click.option("--no-headline", is_flag=True,
              help="Leave out the 40-generation headline run (a finished one on the server still stands in "
                   "for the ga-report seed-0 CPG cell, its first 720 evaluations).")
@click.option("--concurrency", "-j", type=click.IntRange(1, 64), default=3, show_default=True,
              help="Runs driven at the same time.")
@click.option("-v", "--verbose", count=True, help="Log what the task managers do (-vv: debug).")
def run_cmd(study_path: Path | None, server: str | None, token: str | None, data_dir: Path, procs: int | None, controllers, methods, seeds,
            duration_s, tuning_budget, robots, tuning: bool, no_headline: bool, concurrency: int, verbose: int) -> None:
    """Run the grid (or the tuning pass, or the cells of a STUDY file) through a task
    server and workers. Runs are named after their settings: rerunning reuses finished
    runs and resumes interrupted ones. The grid's order is the priority: the headline run,
    then per controller the methods two at a time over all seeds; a study's is per problem
    and budget, seed by seed, all methods of a seed together. A study's finished runs are
    then validated by the workers on each of its held-out grounds (stored with the run;
    a validation already stored is reused). A study's co-evolution method is one umbrella
    run per seed, driven as `modgait coevolve` drives it (and resumed as `modgait resume`
    does); its best body's brain is what is held out."""
    from dataclasses import replace

    from modgait.experiment.execute import GridExecutor
    from modgait.experiment.progress import GridProgress
    from modgait.protocol.client import ApiClient

    _logging(verbose)
    study = _study(study_path)
    grid_config, tune_config = _configs(controllers, methods, seeds, duration_s, tuning_budget, robots)
    if no_headline:
        grid_config = replace(grid_config, headline=False)
    with ExitStack() as stack:
        if server is None:
            from modgait.experiment.local import embedded_server, local_workers
            from modgait.worker.pool import default_procs

            server = stack.enter_context(embedded_server(data_dir))
            n = default_procs() if procs is None else procs
            if n:
                stack.enter_context(local_workers(server, n, data_dir))
            click.echo(f"embedded server {server} (store {data_dir}/modgait.db), {n} local worker process(es)")
        elif procs:
            from modgait.experiment.local import local_workers

            data_dir.mkdir(parents=True, exist_ok=True)
            stack.enter_context(local_workers(server, procs, data_dir, token))
        url = server
        todo = _cells_to_run(study, tuning, grid_config, tune_config, url, token)
        what = f"study {study.name}" if study is not None else "tuning" if tuning else "grid"
        progress = GridProgress(len(todo), max(c.budget for c in todo), what=what if study is not None else "grid")
        click.echo(f"{what}: {len(todo)} runs, {concurrency} at a time, "
                   f"{sum(c.budget for c in todo)} evaluations in all")
        executor = GridExecutor(lambda: ApiClient(url, token), concurrency=concurrency,
                                on_outcome=progress.outcome, on_tick=progress.tick)
        try:
            outcomes = executor.run(todo)
        except KeyboardInterrupt:
            click.echo("\ninterrupted; rerun the same command to resume", err=True)
            sys.exit(130)
        progress.summary(outcomes)
        if any(o.action == "error" for o in outcomes):
            sys.exit(1)  # a script (or CI) must see that cells failed, not only read it


def _cells_to_run(study: Any, tuning: bool, grid_config: Any, tune_config: Any, url: str,
                  token: str | None) -> list[Any]:
    """The cells of this invocation: the study's, the tuning pass's or the grid's."""
    from modgait.experiment.execute import headline_finished
    from modgait.experiment.grid import cells, tuning_cells
    from modgait.protocol.client import ApiClient

    if study is not None:
        return study.cells()  # type: ignore[no-any-return]
    if tuning:
        return tuning_cells(tune_config)
    # without the headline in this invocation, a finished headline run on the server still
    # holds the ga-report seed-0 CPG cell's evaluations (grid.prefix_cell)
    done = False
    if not grid_config.headline:
        with ApiClient(url, token) as client:
            done = headline_finished(client, grid_config)
    return cells(grid_config, runnable=True, headline_finished=done)


@experiment.command("export")
@_study_argument
@click.option("--server", envvar="MODGAIT_SERVER", required=True, show_envvar=True, help="The task server.")
@click.option("--token", envvar="MODGAIT_TOKEN", default=None, show_envvar=True, help="Bearer token of --server.")
@click.option("--to", "out_dir", default="experiments", show_default=True,
              type=click.Path(file_okay=False, path_type=Path),
              help="Folder of the committed data [a study's: a folder named after it, beside its file].")
@_grid_options
@click.option("--tuning/--no-tuning", default=True, show_default=True, help="Export the tuning runs too.")
@click.option("--tuning-seeds", default=None, callback=_seeds,
              help="Tuning seeds whose runs to export (comma list) [default: the pass's seeds]; runs of other "
                   "seeds are exported too so that every run made is in the data, and the report lists them as "
                   "left out.")
@click.option("--held-out/--no-held-out", default=True, show_default=True,
              help="Re-evaluate each finished run's best vector on held-out seeds.")
@click.option("--held-out-on", type=click.Choice(["server", "local"]), default="server", show_default=True,
              help="Where: the server's workers (`modgait validate`, stored with the run, so the run's page and "
                   "`runs show` carry the same scores), or a local process pool (how the committed grid's scores "
                   "were made, docs/results.md). Not for a STUDY: its runs' stored validations are read.")
@click.option("--procs", type=click.IntRange(min=1), default=None,
              help="Processes of the local held-out pool (not for a STUDY).")
@click.option("--computed-on", default=None,
              help="What computed the runs, for the report [default: 'modgait server at URL + modgait worker "
                   "processes'].")
@click.option("-v", "--verbose", count=True)
def export_cmd(study_path: Path | None, server: str, token: str | None, out_dir: Path, controllers, methods, seeds, duration_s, tuning_budget,
               robots, tuning: bool, tuning_seeds, held_out: bool, held_out_on: str, procs: int | None,
               computed_on: str | None, verbose: int) -> None:
    """Write the grid's (and the tuning pass's) runs, or a STUDY's, from the server into the
    committed files: evaluations.jsonl.gz, runs.json and held-out.jsonl (and a study's
    study.json, the study as read). A study's held-out.jsonl is read from the validations
    stored with its runs (on each of its held-out grounds): nothing is simulated."""
    from modgait.experiment.export import export
    from modgait.experiment.grid import cells, tuning_cells
    from modgait.protocol.client import ApiClient

    _logging(verbose)
    study = _study(study_path)
    grid_config, tune_config = _configs(controllers, methods, seeds, duration_s, tuning_budget, robots)
    all_cells = cells(grid_config)
    groups = [("headline", [c for c in all_cells if c.tag]), ("grid", [c for c in all_cells if not c.tag])]
    if study is not None:
        from modgait.experiment.study import write_study_record

        given = [f"--{name.replace('_', '-')}" for name in ("held_out_on", "procs") if _given(name)]
        if given:
            raise click.UsageError(f"{', '.join(given)}: a study's held-out scores are the validations `modgait "
                                   "experiment run` had the workers make; its export reads them and simulates nothing")
        held_out_on = "stored"
        groups = [("study", study.cells())]
        if not _given("out_dir"):
            out_dir = study.data_dir()
        write_study_record(study, out_dir)
    elif tuning:
        if tuning_seeds:
            from dataclasses import replace

            tune_config = replace(tune_config, seeds=tuple(dict.fromkeys(tune_config.seeds + tuning_seeds)))
        groups.append(("tuning", tuning_cells(tune_config)))
    note = computed_on or f"`modgait server` (embedded SQLite store) at {server} + `modgait worker` processes"
    with ApiClient(server, token) as client:
        summary = export(client, groups, out_dir, server_note=note, held_out=held_out, procs=procs,
                         held_out_on=held_out_on)
    click.echo(f"exported {summary.runs} runs ({summary.finished} finished, {summary.evaluations} evaluations) "
               f"to {out_dir}; held-out records for {summary.held_out} runs")


@experiment.command("report")
@_study_argument
@click.option("--from", "from_dir", default="experiments", show_default=True,
              type=click.Path(file_okay=False, path_type=Path),
              help="Folder of the committed data [a study's: a folder named after it, beside its file].")
@click.option("--out", "report_path", default="experiments/results.md", show_default=True,
              type=click.Path(dir_okay=False, path_type=Path),
              help="Markdown report to write [a study's: results.md in its data folder].")
@_grid_options
@click.option("--no-plots", is_flag=True, help="Do not draw the learning curves.")
def report_cmd(study_path: Path | None, from_dir: Path, report_path: Path, controllers, methods, seeds, duration_s, tuning_budget, robots,
               no_plots: bool) -> None:
    """Write experiments/results.md (and tuning-pass.json), or a STUDY's page, from the
    committed data alone: no server, no simulation."""
    study = _study(study_path)
    if study is not None:
        _study_report(study, study_path, from_dir, report_path)
        return
    if not from_dir.is_dir():
        raise click.BadParameter(f"directory {str(from_dir)!r} does not exist", param_hint="'--from'")
    from modgait.experiment.report import write_report

    config = tune = None
    if any(v is not None for v in (controllers, methods, seeds, duration_s, tuning_budget, robots)):
        config, tune = _configs(controllers, methods, seeds, duration_s, tuning_budget, robots)
    path = write_report(from_dir, report_path, config, tune, plots=not no_plots)
    click.echo(f"wrote {path}")


def _study_report(study, study_path: Path, from_dir: Path, report_path: Path) -> None:  # type: ignore[no-untyped-def]
    from modgait.experiment.study import STUDY_FILE
    from modgait.experiment.study_report import write_study_report

    if not _given("from_dir"):
        from_dir = study.data_dir()
    if not (from_dir / STUDY_FILE).is_file():
        raise click.UsageError(f"{from_dir} holds no exported study ({STUDY_FILE}): run `modgait experiment export "
                               f"{study_path} --server URL` first")
    page = report_path if _given("report_path") else from_dir / "results.md"
    # the page names the study file as given (a relative path), never this machine's absolute path
    shown = study_path.name if study_path.is_absolute() else study_path.as_posix()
    path = write_study_report(from_dir, page, f"modgait experiment report {shown}")
    click.echo(f"wrote {path}")


@experiment.command("audit")
@click.option("--from", "from_dir", default="experiments", show_default=True,
              type=click.Path(file_okay=False, exists=True, path_type=Path), help="Folder of the committed data.")
@click.option("--replay", is_flag=True,
              help="Instead of re-simulating trials, replay the optimiser of every run (no simulation, all runs): "
                   "its algorithm, options and seed, told the stored fitnesses in order, must ask the stored "
                   "vectors, float for float or (on a CPU whose BLAS kernel rounds otherwise) to rounding, 1e-9, "
                   "counted apart. Cannot be combined with --sample, --per-run, --seed or --procs (they choose "
                   "and run the re-simulation).")
@click.option("--exact", is_flag=True,
              help="With --replay: fail unless every vector is asked float for float (on the data's own kind of "
                   "CPU and BLAS kernel); without it, a match to rounding passes and is counted.")
@click.option("--sample", type=click.IntRange(min=0), default=50, show_default=True,
              help="Trials to re-simulate, drawn at random from the evaluations and held-out records (besides "
                   "--per-run's); 0 for a per-run-only audit.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the draw (the same seed, the same trials).")
@click.option("--procs", type=click.IntRange(min=1), default=1, show_default=True, help="Local simulation processes.")
@click.option("--per-run", type=click.IntRange(min=0), default=0, show_default=True,
              help="Also re-simulate this many trials of EVERY run (stratified; deterministic given --seed).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write what was checked to this JSON record (its 'resimulation' or 'replay' part; the other part "
                   "is kept), e.g. experiments/audit.json, which experiments/results.md cites.")
@click.option("-v", "--verbose", count=True)
def audit_cmd(from_dir: Path, replay: bool, exact: bool, sample: int, seed: int, procs: int, per_run: int,
              out: Path | None, verbose: int) -> None:
    """Check the committed data against this checkout: re-simulate a random sample of the
    stored trials (problem, params, seed) and compare each fitness bit for bit, or with
    --replay check that each run's vectors are what its optimiser asks. Exits 1 if any
    differs (or there is nothing to check)."""
    _logging(verbose)
    if replay:
        ctx = click.get_current_context()
        given = [f"--{name.replace('_', '-')}" for name in ("sample", "seed", "procs", "per_run")
                 if ctx.get_parameter_source(name) is not click.core.ParameterSource.DEFAULT]
        if given:
            raise click.UsageError(f"{', '.join(given)} cannot be combined with --replay: they choose and run "
                                   "the re-simulation, and --replay simulates nothing")
        _audit_replay(from_dir, out, exact)
        return
    if exact:
        raise click.UsageError("--exact is for --replay: a re-simulated trial is always compared bit for bit")
    if sample == 0 and per_run == 0:
        raise click.UsageError("nothing to check: --sample 0 and --per-run 0 choose no trials (give --per-run 1 "
                               "or more for a per-run-only audit)")
    from modgait.experiment.audit import audit, resimulation_record, write_record

    result = audit(from_dir, sample=sample, seed=seed, procs=procs, per_run=per_run)
    if out is not None:
        write_record(out, "resimulation", resimulation_record(from_dir, result, sample=sample, per_run=per_run,
                                                              seed=seed))
    for m in result.mismatches:
        objectives = "".join(f"; {name}: committed {value!r}, simulated {here!r}" for name, value, here in m.objectives)
        click.echo(f"MISMATCH {m.trial.where} (seed {m.trial.seed}): committed {m.trial.fitness!r}, simulated "
                   f"{m.fitness!r}{objectives}")
    click.echo(f"{len(result.checked)} trials re-simulated, {len(result.mismatches)} differ "
               f"({'the data is reproduced bit for bit' if result.ok else 'NOT reproduced'})")
    if not result.ok:
        sys.exit(1)


def _audit_replay(from_dir: Path, out: Path | None = None, exact: bool = False) -> None:
    import time

    from modgait.experiment.audit import (
        Replay,
        platform_identity,
        replay,
        replay_record,
        write_record,
    )

    def line(i: int, total: int, r: Replay) -> None:  # one line per run, as it is replayed
        where = ("ok" if r.exact else f"ok to rounding (max |diff| {r.max_abs_diff:.2g})" if r.ok
                 else f"MISMATCH at evaluation {r.mismatch}: {r.why}")
        source = f", the first {r.evaluations} of {r.derived_from}" if r.derived_from else ""
        click.echo(f"[{i}/{total}] {r.run} ({r.algorithm}{source}): {r.checked}/{r.evaluations} vectors asked again, "
                   f"{where}")

    here = platform_identity()
    click.echo(f"replaying the optimiser of every run in {from_dir} on {here['cpu']} "
               f"(BLAS kernel {here['blas_core'] or 'unknown'}) ...")
    started = time.monotonic()
    results = replay(from_dir, progress=line)
    if out is not None:
        write_record(out, "replay", replay_record(from_dir, results, exact=exact))
    bad = [r for r in results if not r.ok]
    rounding = [r for r in results if r.ok and not r.exact]
    derived = sum(1 for r in results if r.derived_from)
    verdict = ("NOT reproduced" if not results or bad or (exact and rounding) else
               "every vector is what its optimiser asks" if not rounding else
               "every vector is what its optimiser asks, to rounding: this CPU's arithmetic is not the data's")
    click.echo(f"{len(results)} runs replayed{f' ({derived} made of the first evaluations of another)' if derived else ''}, "
               f"{sum(r.checked for r in results)} of {sum(r.evaluations for r in results)} stored vectors asked "
               f"again, {len(bad)} runs differ"
               + (f", {len(rounding)} match only to rounding (max |diff| {max(r.max_abs_diff for r in rounding):.2g})"
                  if rounding else "")
               + f" ({time.monotonic() - started:.1f} s; {verdict}{'; --exact demands float for float' if exact and rounding else ''})")
    if not results or bad or (exact and rounding):
        sys.exit(1)
