"""Task manager: optimisers (pure ask/tell, `taskmanager.optimisers`), the budget loop that
drives them (`taskmanager.asktell`), the replay of a stored history through a rebuilt
optimiser (`taskmanager.replay`), the run driver that talks to the server
(`taskmanager.driver`), with rendering of the best gait at the end, and the held-out
validation of an ended run through the workers (`taskmanager.validation`).

    from modgait.protocol.client import ApiClient
    from modgait.taskmanager import run_spec, run_to_end
    client = ApiClient("http://127.0.0.1:8642")
    run = client.create_run(run_spec({"kind": "benchmark", "function": "sphere", "dimension": 4},
                                     algorithm="cma-es", max_evaluations=200, seed=7))
    result = run_to_end(client, run["id"])
"""

from modgait.taskmanager.driver import (
    DriverError,
    DriveResult,
    GenerationReport,
    RunDriver,
    RunStopped,
    run_spec,
)
from modgait.taskmanager.manager import run_to_end
from modgait.taskmanager.render import NothingToRender, render_best

__all__ = [
    "DriveResult",
    "DriverError",
    "GenerationReport",
    "NothingToRender",
    "RunDriver",
    "RunStopped",
    "render_best",
    "run_spec",
    "run_to_end",
]
