"""Render a run's best gait to an animated GIF and upload it as the run's `best.gif`.

Used by the driver when a run ends and by `modgait render RUN_ID`.
"""

from __future__ import annotations

import logging
import math
import tempfile
from pathlib import Path
from typing import Any

from modgait.protocol.client import ApiClient
from modgait.protocol.status import EvalStatus

log = logging.getLogger(__name__)

ARTIFACT_NAME = "best.gif"


class NothingToRender(RuntimeError):
    """The run has no done evaluation yet, or its problem is a benchmark function."""


def representative_seed(evaluation: dict[str, Any]) -> int:
    """The seed of the trial whose fitness is the evaluation's (with min aggregation, the
    worst trial), so the GIF shows the gait the stored fitness stands for."""
    trials = [t for t in evaluation.get("trials") or [] if t.get("status") == EvalStatus.DONE]
    if not trials:
        raise NothingToRender(f"evaluation {evaluation.get('id')} has no done trial")
    target = evaluation.get("fitness")
    if target is not None:
        for trial in trials:
            if trial.get("fitness") is not None and math.isclose(
                float(trial["fitness"]), float(target), rel_tol=1e-12, abs_tol=1e-12
            ):
                return int(trial["seed"])
    return int(trials[0]["seed"])


def render_evaluation(
    problem: dict[str, Any],
    params: list[float],
    seed: int,
    out_path: Path,
    **render_kw: Any,
) -> dict[str, Any]:
    """Simulate one trial locally and write its GIF; returns sim.render_gif's summary
    (path, frames, fitness, metrics)."""
    from modgait import sim  # pybullet only in processes that render

    out_path.parent.mkdir(parents=True, exist_ok=True)
    return dict(sim.render_gif(problem, params, seed, out_path, **render_kw) or {})


def render_best(
    client: ApiClient,
    run_id: str,
    *,
    out_path: Path | None = None,
    upload: bool = True,
    run: dict[str, Any] | None = None,
    **render_kw: Any,
) -> Path | None:
    """Render the run's best evaluation; returns the GIF's local path (None when it was
    only uploaded from a temporary file).

    Raises:
        NothingToRender: benchmark problem, or no done evaluation yet.
    """
    run = run or client.get_run(run_id)
    if run["problem"].get("kind") != "locomotion":
        raise NothingToRender(f"run {run_id} optimises a benchmark function: no gait to render")
    best = client.best(run_id)
    if best is None:
        raise NothingToRender(f"run {run_id} has no done evaluation yet")
    seed = representative_seed(best)
    keep = out_path is not None
    with tempfile.TemporaryDirectory(prefix="modgait-render-") as tmp:
        path = Path(out_path) if keep else Path(tmp) / ARTIFACT_NAME
        log.info(
            "run %s: rendering evaluation %s (fitness %s, seed %d) to %s",
            run_id,
            best["id"],
            best.get("fitness"),
            seed,
            path,
        )
        info = render_evaluation(run["problem"], list(best["params"]), seed, path, **render_kw)
        if info.get("fitness") is not None:
            log.info(
                "run %s: rendered trial walked %.4g (stored trial fitness %s)",
                run_id,
                info["fitness"],
                best.get("fitness"),
            )
        if upload:
            client.put_artifact(run_id, ARTIFACT_NAME, path.read_bytes(), "image/gif")
            log.info("run %s: uploaded %s (%d bytes)", run_id, ARTIFACT_NAME, path.stat().st_size)
    return path if keep else None
