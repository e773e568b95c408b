"""A whole optimisation from Python, e.g. in a notebook, with no server to start.

    from modgait.notebook import optimise
    result = optimise({"kind": "benchmark", "function": "sphere", "dimension": 4}, budget=60, seed=7)
    result.best, result.dataframe()

``optimise`` starts what ``modgait demo`` starts (an embedded task server on SQLite in a data
folder, worker processes on this machine, the task manager), drives the run to its end,
optionally validates it on held-out trials, fetches its tables and stops everything it
started, also on an interrupt (Ctrl-C, a notebook's stop button). ``keep=True`` leaves the
server up for browsing until ``Result.close()``. Needs the ``server`` and ``data`` extras.
"""

from __future__ import annotations

import importlib.util
import logging
import sys
import tempfile
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from modgait.protocol.client import MissingExtra
from modgait.protocol.wire import DEFAULT_ALGORITHM

# modules optimise needs beyond the core: the embedded server's and the tables'
_NEEDED = ("flask", "werkzeug", "pandas")

log = logging.getLogger(__name__)

Progress = bool | Callable[[Any], None]  # True: one printed line per generation; a callable gets each report


@dataclass
class Result:
    """An ended run: its id, best fitness and named parameters, the per-evaluation table
    (``dataframe()``) and, when validated, the held-out trials (``held_out``). ``url`` is the
    server's while it is kept (``keep=True``; ``close()`` stops it), else None; the SQLite
    store stays in ``data_dir`` (``modgait server --store STORE_URL`` serves it again)."""

    run_id: str
    status: str
    seed: int
    best: float | None
    best_params: dict[str, float] | None
    generations: int
    evaluations: int
    data_dir: Path
    store_url: str
    url: str | None
    validation: dict[str, Any] | None
    held_out: Any
    _table: Any = field(repr=False)
    _stack: ExitStack | None = field(default=None, repr=False)

    def dataframe(self) -> Any:
        """One row per evaluation, as ``ApiClient.dataframe(run_id)`` returns it (a copy)."""
        return self._table.copy()

    def close(self) -> None:
        """Stop the kept server (nothing to do when it was not kept)."""
        if self._stack is not None:
            self._stack.close()
            self._stack, self.url = None, None

    def __enter__(self) -> Result:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def optimise(problem: dict[str, Any] | None = None, *, robot: str = "quadruped", controller: str = "cpg",
             duration: float = 10.0, algorithm: str = DEFAULT_ALGORITHM, options: dict[str, Any] | None = None,
             budget: int = 165, trials: int = 3, aggregate: str = "min", seed: int | None = None,
             procs: int | None = None, data_dir: str | Path | None = None, validate: int = 0,
             keep: bool = False, progress: Progress = True, name: str | None = None) -> Result:
    """Run one optimisation on an embedded server with `procs` local worker processes.

    `problem` is a problem document (docs/api.md, Problems); without one, a locomotion
    problem of `robot` (preset), `controller` (type) and trials of `duration` seconds, as
    ``modgait optimise --robot --controller --duration`` builds it. `budget` evaluations of
    `trials` trials each, scored by `aggregate`; `seed` None lets the server draw one
    (``Result.seed`` says which). `validate` N > 0 re-evaluates the best vector on N
    held-out trials (a multiple of `trials`). `data_dir` None makes a new temporary folder,
    kept. `procs` None: one worker per core. `progress` False prints nothing.
    Bad input is refused by the server's checks (``ApiError``) before any trial runs.
    """
    _check_extras()
    from modgait.server.embedded import live_server

    if validate < 0 or (trials > 0 and validate % trials):  # trials itself: the server's check
        raise ValueError(f"validate={validate}: held-out trials must be whole evaluations of {trials} trials")
    problem = problem if problem is not None else _locomotion(robot, controller, duration)
    folder = Path(data_dir) if data_dir is not None else Path(tempfile.mkdtemp(prefix="modgait-"))
    folder = folder.resolve()
    folder.mkdir(parents=True, exist_ok=True)
    stack = ExitStack()  # the server's stop; the workers' is inside, so they stop first, always
    try:
        url = str(stack.enter_context(live_server(_store_url(folder))))
        with ExitStack() as workers:
            _start_workers(workers, url, folder, procs)
            result = _run(url, folder, problem, progress, validate, algorithm=algorithm, options=options,
                          max_evaluations=budget, trials=trials, aggregate=aggregate, seed=seed, name=name)
    except BaseException:  # KeyboardInterrupt included: stop the server too
        stack.close()
        raise
    if keep:
        result.url, result._stack = url, stack
    else:
        stack.close()
    return result


def _check_extras() -> None:
    from modgait.cli import EXTRA_OF

    missing = [m for m in _NEEDED if importlib.util.find_spec(m) is None]
    if missing:
        extras = sorted({EXTRA_OF[m] for m in missing})
        raise MissingExtra(f"modgait.notebook.optimise needs {', '.join(missing)}: "
                           f"pip install 'modgait[{','.join(extras)}]'")


def _locomotion(robot: str, controller: str, duration: float) -> dict[str, Any]:
    return {"kind": "locomotion", "robot": {"preset": robot}, "controller": {"type": controller},
            "sim": {"duration_s": duration}}


def _start_workers(stack: ExitStack, url: str, folder: Path, procs: int | None) -> None:
    """`procs` worker processes on the server at `url`, their stop registered on `stack`."""
    from modgait.local_workers import start_workers, stop_workers
    from modgait.worker import default_procs

    stack.callback(stop_workers, start_workers(url, procs or default_procs(), folder / "workers.log"))


def _store_url(folder: Path) -> str:
    return f"sqlite:///{folder / 'modgait.db'}"


def _run(url: str, folder: Path, problem: dict[str, Any], progress: Progress, validate: int,
         **spec: Any) -> Result:
    """Create the run, drive it to its end, validate it, and read back what ``Result`` holds."""
    from modgait.protocol.client import ApiClient
    from modgait.taskmanager import run_spec, run_to_end
    from modgait.taskmanager.validation import validate_run

    with ApiClient(url) as client:
        run = client.create_run(run_spec(problem, **spec))
        try:
            drove = run_to_end(client, run["id"], render=False, on_generation=_on_generation(progress))
            validation = validate_run(client, run["id"], trials=validate) if validate else None
        except KeyboardInterrupt:
            log.warning("run %s interrupted; it keeps its results in %s; to continue it: modgait server --store %s "
                        "& modgait worker & modgait resume %s", run["id"], folder, _store_url(folder), run["id"])
            raise
        run = client.get_run(run["id"])
        names = [p["name"] for p in run.get("parameters") or []] or [f"p{i}" for i in range(run["dimension"])]
        return Result(
            run_id=run["id"], status=drove.status, seed=int(run["seed"]), best=drove.best_fitness,
            best_params=None if drove.best_params is None else dict(zip(names, drove.best_params, strict=True)),
            generations=drove.generations, evaluations=drove.evaluations, data_dir=folder,
            store_url=_store_url(folder), url=None, validation=validation,
            held_out=client.dataframe(run["id"], per="held-out") if validate else None,
            _table=client.dataframe(run["id"]),
        )


def _on_generation(progress: Progress) -> Callable[[Any], None] | None:
    if callable(progress):
        return progress
    if not progress:
        return None
    from modgait.taskmanager.progress import ProgressPrinter

    return ProgressPrinter(sys.stdout, live=False).generation  # a notebook shows stdout under the cell
