"""A whole task-manager job on one run: drive it to its end, then render the best gait."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from modgait.protocol.client import ApiClient, ApiError
from modgait.protocol.status import RunStatus
from modgait.taskmanager.driver import DriveResult, GenerationReport, RunDriver
from modgait.taskmanager.render import ARTIFACT_NAME, NothingToRender, render_best

log = logging.getLogger(__name__)


def run_to_end(
    client: ApiClient,
    run_id: str,
    *,
    render: bool = True,
    gif_path: Path | None = None,
    on_generation: Callable[[GenerationReport], None] | None = None,
    on_wait: Callable[[int, int, int], None] | None = None,
    wait_s: float = 10.0,
    make_optimiser: Callable[[str, int, int, dict[str, Any]], Any] | None = None,
) -> DriveResult:
    """Drive (or resume) a run to its end; then, for locomotion runs, render the best
    evaluation's gait and upload it as the `best.gif` artifact (also when resuming a run
    that finished without one). A failed render is logged, never fails the run."""
    kwargs: dict[str, Any] = {"on_generation": on_generation, "on_wait": on_wait, "wait_s": wait_s}
    if make_optimiser is not None:
        kwargs["make_optimiser"] = make_optimiser
    result = RunDriver(client, run_id, **kwargs).drive()
    if render and result.status == RunStatus.FINISHED:
        result.gif_path = _render(client, run_id, gif_path)
    return result


def _render(client: ApiClient, run_id: str, gif_path: Path | None) -> str | None:
    run = client.get_run(run_id)
    if run["problem"].get("kind") != "locomotion":
        return None
    if gif_path is None and _has_artifact(client, run_id):
        log.info("run %s already has %s", run_id, ARTIFACT_NAME)
        return None
    try:
        path = render_best(client, run_id, out_path=gif_path, upload=True, run=run)
    except NothingToRender as err:
        log.warning("run %s: nothing to render: %s", run_id, err)
        return None
    except (ApiError, OSError, RuntimeError, ValueError) as err:
        log.error("run %s: rendering the best gait failed: %s", run_id, err)
        return None
    return str(path) if path else None


def _has_artifact(client: ApiClient, run_id: str) -> bool:
    try:
        return any(a.get("name") == ARTIFACT_NAME for a in client.list_artifacts(run_id))
    except ApiError:
        return False
