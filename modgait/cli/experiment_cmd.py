"""`modgait experiment`: the models x methods comparison grid on the quadruped, through a
real server and workers, resumable, then docs/results.md (see docs/results.md)."""

from __future__ import annotations

import logging
import sys
from contextlib import ExitStack
from pathlib import Path

import click


def _csv(kind: str, allowed: tuple[str, ...] | None = None):  # type: ignore[no-untyped-def]
    def convert(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, ...]:
        items = tuple(x.strip() for x in value.split(",") if x.strip())
        if not items:
            raise click.BadParameter(f"give at least one {kind}")
        if allowed is not None:
            bad = [x for x in items if x not in allowed]
            if bad:
                raise click.BadParameter(f"unknown {kind} {', '.join(bad)} (choose from {', '.join(allowed)})")
        return items

    return convert


def _seeds(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, ...]:
    """``3`` means seeds 0,1,2; ``0,4,7`` lists them."""
    try:
        if "," not in value and "-" not in value:
            n = int(value)
            if n < 1:
                raise ValueError
            return tuple(range(n))
        return tuple(int(x) for x in value.split(",") if x.strip())
    except ValueError:
        raise click.BadParameter("a count (e.g. 3) or a comma list of seeds (e.g. 0,1,5)") from None


def _methods() -> tuple[str, ...]:
    from modgait.experiment.grid import METHODS

    return tuple(METHODS)


@click.command("experiment")
@click.option("--server", envvar="MODGAIT_SERVER", default=None, show_envvar=True,
              help="Use this task server (and its workers) instead of an embedded one.")
@click.option("--token", envvar="MODGAIT_TOKEN", default=None, show_envvar=True,
              help="Bearer token of --server.")
@click.option("--data-dir", envvar="MODGAIT_DATA_DIR", show_envvar=True, default="./modgait-data/experiment",
              show_default=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder of the embedded server's SQLite store and logs.")
@click.option("--port", type=click.IntRange(0, 65535), default=0, show_default=True,
              help="Port of the embedded server (0: a free one).")
@click.option("--workers", "procs", type=click.IntRange(min=0), default=None,
              help="Local worker processes with the embedded server [default: one per core]; "
                   "0 = none (workers started elsewhere). With --server: none unless given.")
@click.option("--controllers", default="fourier,cpg,lsm", show_default=True,
              callback=_csv("controller", ("fourier", "cpg", "lsm")), help="Controllers (comma list).")
@click.option("--methods", default="ga,nelder-mead,random,cma-es", show_default=True,
              callback=_csv("method"), help="Methods (comma list; see docs/results.md for the variants).")
@click.option("--seeds", default="2", show_default=True, callback=_seeds,
              help="Seeds per cell: a count (3 = 0,1,2) or a comma list.")
@click.option("--budget", type=click.IntRange(min=1), default=300, show_default=True,
              help="Evaluations per run (each the min of --trials trials).")
@click.option("--duration", "duration_s", type=click.FloatRange(0.5, 300), default=10.0, show_default=True,
              help="Simulated seconds per trial.")
@click.option("--trials", type=click.IntRange(1, 20), default=3, show_default=True,
              help="Trials per evaluation (fitness = their minimum).")
@click.option("--push/--no-push", default=False, show_default=True,
              help="Also run the report's winner and the pre-tuning variant (ga-report, cma-es-tuned; "
                   "docs/results.md) on the CPG, next to the tuned defaults.")
@click.option("--long-push", "long_push_budget", type=click.IntRange(min=1), default=None,
              help="Also compare --long-push-methods on the CPG at this budget (e.g. 720, what the "
                   "report's GA needed to converge there).")
@click.option("--long-push-methods", default="ga-report,cma-es", show_default=True, callback=_csv("method"),
              help="Methods of the --long-push comparison.")
@click.option("--long-push-seeds", default="2", show_default=True, callback=_seeds,
              help="Seeds of the --long-push comparison (count or comma list).")
@click.option("--concurrency", "-j", type=click.IntRange(1, 64), default=3, show_default=True,
              help="Runs driven at the same time.")
@click.option("--report", "report_path", default="docs/results.md", show_default=True,
              type=click.Path(dir_okay=False, path_type=Path), help="Markdown report to write.")
@click.option("--out-dir", default="experiments", show_default=True,
              type=click.Path(file_okay=False, path_type=Path), help="Folder for plots and GIFs.")
@click.option("--no-report", is_flag=True, help="Only run the grid.")
@click.option("--report-only", is_flag=True, help="Do not run anything: report on the finished runs.")
@click.option("--no-gif", is_flag=True, help="Do not render the best gait of each controller.")
@click.option("-v", "--verbose", count=True, help="Log what the task managers do (-vv: debug).")
def experiment(server: str | None, token: str | None, data_dir: Path, port: int, procs: int | None,
               controllers: tuple[str, ...], methods: tuple[str, ...], seeds: tuple[int, ...],
               budget: int, duration_s: float, trials: int, push: bool, long_push_budget: int | None,
               long_push_methods: tuple[str, ...], long_push_seeds: tuple[int, ...], concurrency: int,
               report_path: Path, out_dir: Path, no_report: bool, report_only: bool, no_gif: bool,
               verbose: int) -> None:
    """Run the comparison grid: quadruped x controllers x methods x seeds, one equal
    budget of evaluations each, through a task server and workers; then write the report.

    Without --server an embedded server (SQLite in --data-dir) and one worker per core
    are started and stopped again. Runs are named after their settings, so running the
    same command again reuses finished runs and resumes interrupted ones.

    \b
    Examples:
      modgait experiment                                  # the default grid (about an hour on 2 cores)
      modgait experiment --seeds 5 --budget 2000 --duration 20 --server http://10.0.0.5:8642
      modgait experiment --report-only                    # rewrite docs/results.md
    """
    from modgait.experiment.grid import PUSH_METHODS, GridConfig, cells
    from modgait.experiment.progress import GridProgress
    from protocol.client import ApiClient

    level = logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(threadName)s %(name)s: %(message)s")
    logging.getLogger("urllib3").setLevel(logging.WARNING)
    methods_all = _methods()
    bad = [m for m in methods + long_push_methods if m not in methods_all]
    if bad:
        raise click.BadParameter(f"unknown method {', '.join(bad)} (choose from {', '.join(methods_all)})",
                                 param_hint="--methods")
    config = GridConfig(controllers=controllers, methods=methods, seeds=seeds, budget=budget,
                        duration_s=duration_s, trials=trials,
                        push_methods=PUSH_METHODS if push else (),
                        long_push=(long_push_budget, long_push_methods, long_push_seeds)
                        if long_push_budget else None)
    grid = cells(config)
    with ExitStack() as stack:
        if server is None:
            from modgait.experiment.local import embedded_server, local_workers
            from worker.pool import default_procs

            server = stack.enter_context(embedded_server(data_dir, port=port or None))
            n = 0 if report_only else default_procs() if procs is None else procs
            if n:
                stack.enter_context(local_workers(server, n, data_dir))
            click.echo(f"embedded server {server} (store {data_dir}/modgait.db), {n} local worker process(es)")
        elif procs and not report_only:
            from modgait.experiment.local import local_workers

            data_dir.mkdir(parents=True, exist_ok=True)
            stack.enter_context(local_workers(server, procs, data_dir, token))

        def make_client() -> ApiClient:
            return ApiClient(server, token)

        if not report_only:
            from modgait.experiment.execute import GridExecutor

            progress = GridProgress(len(grid), budget)
            click.echo(f"grid: {len(grid)} runs ({len(controllers)} controllers x {len(methods)} methods x "
                       f"{len(seeds)} seeds{' + push variants' if push or long_push_budget else ''}), budget {budget} evaluations "
                       f"of {trials} x {duration_s:g} s trials, {concurrency} at a time")
            executor = GridExecutor(make_client, concurrency=concurrency, on_outcome=progress.outcome,
                                    on_tick=progress.tick)
            try:
                outcomes = executor.run(grid)
            except KeyboardInterrupt:
                click.echo("\ninterrupted; rerun the same command to resume the grid", err=True)
                sys.exit(130)
            progress.summary(outcomes)
        if not no_report:
            from modgait.experiment.report import write_results

            with make_client() as client:
                path = write_results(client, config, report_path, out_dir, gifs=not no_gif)
            click.echo(f"wrote {path}")
