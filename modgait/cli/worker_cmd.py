"""`modgait worker`: simulate trials for a task server, on this machine's cores."""

from __future__ import annotations

import logging
import sys

import click

from modgait.cli.client_options import server_options


@click.command("worker")
@server_options
@click.option(
    "--procs",
    "-n",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    envvar="MODGAIT_WORKER_PROCS",
    show_envvar=True,
    help="Worker processes; 0 = one per core.",
)
@click.option(
    "--max-jobs",
    type=click.IntRange(min=1),
    default=None,
    help="Each process exits after this many trials.",
)
@click.option("--run-id", default=None, help="Only take jobs of this run.")
@click.option(
    "--batch",
    type=click.IntRange(1, 64),
    default=2,
    show_default=True,
    help="Fewest jobs claimed per request by each process (fast trials: about a second's worth).",
)
@click.option(
    "--max-batch",
    type=click.IntRange(1, 64),
    default=64,
    show_default=True,
    help="Most jobs claimed per request by each process (at least --batch). Fast trials are "
    "claimed by about a second's worth up to this; a small value spreads a small run's trials "
    "over every worker.",
)
@click.option(
    "--wait",
    "wait_s",
    type=click.FloatRange(0, 30),
    default=10.0,
    show_default=True,
    help="Long-poll wait of a claim, in seconds (an idle worker stops within it).",
)
@click.option(
    "--idle-exit",
    "idle_exit_s",
    type=click.FloatRange(min=0),
    default=None,
    help="Exit after this many seconds without a job (default: never).",
)
@click.option(
    "--status-every",
    "status_s",
    type=click.FloatRange(min=1),
    default=60.0,
    show_default=True,
    help="Seconds between status lines.",
)
@click.option("-v", "--verbose", count=True, help="More log output (-vv: debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only warnings and errors.")
def worker(
    server: str,
    token: str | None,
    procs: int,
    max_jobs: int | None,
    run_id: str | None,
    batch: int,
    max_batch: int,
    wait_s: float,
    idle_exit_s: float | None,
    status_s: float,
    verbose: int,
    quiet: bool,
) -> None:
    """Pull trials from the task server, simulate them and post the results.

    Needs only the server URL (and its token, if it has one); start it on as many
    machines as you like. The first Ctrl-C / SIGTERM finishes the trials already claimed
    (a --batch per process) and exits, a second one abandons them at once (their leases
    expire and other workers retry them).
    """
    from modgait.worker import PoolConfig, WorkerConfig, run_workers
    from modgait.worker.pool import LOG_FORMAT

    if max_batch < batch:
        raise click.BadParameter(f"{max_batch} is below --batch {batch}", param_hint="'--max-batch'")

    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(level=level, format=LOG_FORMAT)
    if verbose < 2:
        logging.getLogger("urllib3").setLevel(logging.WARNING)
    config = PoolConfig(
        server=server,
        token=token,
        procs=procs,
        worker=WorkerConfig(
            batch=batch,
            max_batch=max_batch,
            wait_s=wait_s,
            run_id=run_id,
            max_jobs=max_jobs,
            idle_exit_s=idle_exit_s,
            status_interval_s=status_s,
        ),
        log_level=level,
    )
    sys.exit(run_workers(config))
