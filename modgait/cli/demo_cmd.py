"""`modgait demo`: the zero-setup tour. Starts a task server on SQLite in a data folder (on a
free loopback port), one worker process per core and a task manager on a default run
(quadruped, CPG controller, CMA-ES), shows the progress, renders the best gait to a GIF and
stops everything it started, also on Ctrl-C."""

from __future__ import annotations

import logging
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

import click

from modgait.cli.client_options import fmt_fitness
from modgait.cli.interrupts import dropped_interrupts_noted
from modgait.local_workers import start_workers, stop_workers
from modgait.protocol.wire import DEFAULT_ALGORITHM
from modgait.sim.plugins import optimisers


@click.command("demo")
@click.option(
    "--data-dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("modgait-data"),
    envvar="MODGAIT_DATA_DIR",
    show_envvar=True,
    show_default=True,
    help="Folder for the SQLite store, logs and the GIF.",
)
@click.option(
    "--procs",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Worker processes; 0 = one per core.",
)
@click.option(
    "--algorithm",
    "-a",
    type=click.Choice(tuple(optimisers.names())),
    default=DEFAULT_ALGORITHM,
    show_default=True,
    help="Optimiser.",
)
@click.option(
    "--budget",
    type=click.IntRange(min=1),
    default=165,
    show_default=True,
    help="Evaluations (parameter vectors), each of --trials trials.",
)
@click.option(
    "--trials",
    type=click.IntRange(1, 20),
    default=3,
    show_default=True,
    help="Trials per evaluation (min is kept).",
)
@click.option(
    "--duration",
    type=click.FloatRange(0.5, 60),
    default=10.0,
    show_default=True,
    help="Simulated seconds of one trial.",
)
@click.option(
    "--seed", type=click.IntRange(0, 2**31 - 1), default=7, show_default=True, help="Run seed."
)
@click.option("--no-render", is_flag=True, help="Skip rendering the best gait.")
@click.option(
    "--port",
    type=click.IntRange(0, 65535),
    default=0,
    show_default=True,
    help="Server port on 127.0.0.1; 0 = a free one.",
)
def demo(**options: Any) -> None:
    """Zero-setup demo: server, workers and an optimisation run on this machine.

    Teaches the quadruped to walk with a CPG controller (CMA-ES, about 2-4 minutes on two
    cores), then prints the best fitness and renders its gait. Everything it starts is
    stopped at the end; the results stay in --data-dir.
    """
    interrupt = _Interrupt()
    interrupt.install()
    try:
        # a dropped Ctrl-C is noted by the handler (`check` raises it again): print nothing
        with dropped_interrupts_noted(lambda: None):
            _demo(interrupt, **options)  # typed there; click checked every value
    except KeyboardInterrupt:
        # Everything started has been stopped on the way out (the ExitStack below).
        sys.exit(130)
    finally:
        interrupt.uninstall()


class _Interrupt:
    """Ctrl-C as the demo needs it, at any moment: the first SIGINT raises
    ``KeyboardInterrupt`` wherever the demo is (start-up included); once the demo's handler
    has caught it, later ones are ignored, since stopping what was started is under way and
    bounded (before that, another Ctrl-C raises again, and ``check`` re-raises one that
    Python dropped). Inside ``shielded()``
    the first one waits for the block's end, so that a child process is never started
    without its stop being registered."""

    def __init__(self) -> None:
        self.raised = False
        self.delivered = False  # the demo's own handler caught it: stopping is under way
        self._pending = False
        self._shield = 0
        self._previous: Any = None

    def install(self) -> None:
        self._previous = signal.signal(signal.SIGINT, self._handle)

    def uninstall(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.delivered:
            return
        if self._shield:
            self._pending = True
            return
        self.raised = True
        raise KeyboardInterrupt

    def check(self) -> None:
        """Raise the interrupt again if it was raised but never reached the demo's handler:
        Python drops an exception raised while it runs a ``__del__`` or a finaliser (it
        only prints "Exception ignored"), and a signal can land in one."""
        if self.raised and not self.delivered:
            raise KeyboardInterrupt

    @contextmanager
    def shielded(self) -> Iterator[None]:
        self._shield += 1
        try:
            yield
        finally:
            self._shield -= 1
        if self._pending and not self._shield and not self.raised:
            self.raised = True
            raise KeyboardInterrupt


def _checked(interrupt: _Interrupt, callback: Callable[..., None]) -> Callable[..., None]:
    """``callback``, after re-raising an interrupt that never reached the demo's handler."""

    def call(*args: Any) -> None:
        interrupt.check()
        callback(*args)

    return call


def _demo(
    interrupt: _Interrupt,
    data_dir: Path,
    procs: int,
    algorithm: str,
    budget: int,
    trials: int,
    duration: float,
    seed: int,
    no_render: bool,
    port: int,
) -> None:
    from modgait.protocol.client import ApiClient
    from modgait.server.embedded import free_port, live_server
    from modgait.taskmanager import run_to_end
    from modgait.taskmanager.progress import ProgressPrinter
    from modgait.worker import default_procs

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    data_dir = data_dir.resolve()
    data_dir.mkdir(parents=True, exist_ok=True)
    store_url, procs = f"sqlite:///{data_dir / 'modgait.db'}", procs or default_procs()
    started = time.monotonic()
    run_id: str | None = None
    with ExitStack() as stack:
        try:
            url = stack.enter_context(live_server(store_url, port=port or free_port()))
            click.echo(f"server   {url}  (store {store_url})")
            with interrupt.shielded():  # the workers' stop is registered as they start
                workers = start_workers(url, procs, data_dir / "workers.log")
                stack.callback(stop_workers, workers)
                # first of all (last in): the claims the idle workers hold open are answered
                # now, so their warm stop does not wait out the poll (2 s) before the server's
                stack.callback(url.end_long_polls)
            click.echo(f"workers  {procs} process(es), log {data_dir / 'workers.log'}")
            client = stack.enter_context(ApiClient(url))
            run = _create_run(client, algorithm, budget, trials, duration, seed)
            run_id = run["id"]
            interrupt.check()
            click.echo(f"run      {run_id}: quadruped + CPG ({run['dimension']} parameters), {algorithm}, "
                       f"{budget} evaluations x {trials} trials of {duration:g} s")
            click.echo(f"watch    {url}/#/runs/{run_id}\n")
            gif = data_dir / f"{run_id}-best.gif"
            printer = ProgressPrinter()
            if not no_render:
                click.echo("(the best gait is rendered at the end)", err=True)
            result = run_to_end(
                client,
                run_id,
                render=not no_render,
                gif_path=None if no_render else gif,
                on_generation=_checked(interrupt, printer.generation),
                on_wait=_checked(interrupt, printer.waiting),
            )
            interrupt.check()
        except KeyboardInterrupt:
            interrupt.delivered = True
            click.echo("\ninterrupted: stopping workers and server ...", err=True)
            if run_id is not None:
                _hint_resume(store_url, run_id)
            raise
        _print_summary(result, run_id, data_dir, store_url, trials, duration, time.monotonic() - started)


def _create_run(client: Any, algorithm: str, budget: int, trials: int, duration: float, seed: int) -> dict[str, Any]:
    """The demo's run: the quadruped's default CPG, trials of `duration` seconds."""
    from modgait.taskmanager import run_spec

    problem = {
        "kind": "locomotion",
        "robot": {"preset": "quadruped"},
        "controller": {"type": "cpg"},
        "sim": {"duration_s": duration},
    }
    return client.create_run(run_spec(problem, algorithm=algorithm, max_evaluations=budget, trials=trials,
                                      aggregate="min", seed=seed, name="demo-quadruped-cpg"))


def _print_summary(result: Any, run_id: str, data_dir: Path, store_url: str, trials: int, duration: float,
                   elapsed: float) -> None:
    click.echo("")
    click.echo(
        f"best fitness  {fmt_fitness(result.best_fitness)} m walked in {duration:g} s "
        f"(worst of {trials} trials, evaluation {result.best_evaluation_id})"
    )
    click.echo(
        f"run id        {run_id}  ({result.generations} generations, {result.evaluations} evaluations, "
        f"{elapsed:.0f} s)"
    )
    if result.gif_path:
        click.echo(f"best gait     {result.gif_path}")
    click.echo(f"history       {data_dir / 'modgait.db'} (SQLite); to browse it again:")
    click.echo(f"                modgait server --store {store_url}")
    click.echo(f"              then open http://127.0.0.1:8642/#/runs/{run_id}  or  modgait runs show {run_id}")


def _hint_resume(store_url: str, run_id: str) -> None:
    click.echo("the run keeps its results; to continue it later:", err=True)
    click.echo(
        f"  modgait server --store {store_url} &  modgait worker &  modgait resume {run_id}",
        err=True,
    )
