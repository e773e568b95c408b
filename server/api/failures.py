"""Why a run's evaluations failed: ``GET /runs/{id}/failures`` counts the failed trials'
errors by their first line (the exception and its message), so a run whose every
evaluation failed says why on the dashboard, in ``modgait runs show`` and at the end of
``modgait optimise``, not only in an export's ``error`` column."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from flask import jsonify
from modgait.protocol.status import EvalStatus
from modgait.protocol.wire import MAX_FAILURES_EXAMINED

from ..state import store
from . import bp

_PAGE = 500
_MESSAGE_CHARS = 300  # a first line longer than this is cut (the key of a count)


def first_line(error: str | None) -> str:
    """The line an error is counted under: its first non-empty line, cut to 300 chars."""
    for line in (error or "").splitlines():
        if line.strip():
            return line.strip()[:_MESSAGE_CHARS]
    return "(no error text)"


def count_errors(evaluations: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Failed trials of ``evaluations`` (API Evaluations, in index order) by message, most
    frequent first (ties: the message seen first)."""
    counts: dict[str, dict[str, Any]] = {}
    for ev in evaluations:
        seen_here: set[str] = set()
        for trial in ev.get("trials") or []:
            if trial.get("status") != EvalStatus.FAILED:
                continue
            message = first_line(trial.get("error"))
            entry = counts.setdefault(
                message, {"message": message, "trials": 0, "evaluations": 0, "example_evaluation_id": ev["id"]}
            )
            entry["trials"] += 1
            if message not in seen_here:
                entry["evaluations"] += 1
                seen_here.add(message)
    return sorted(counts.values(), key=lambda e: -e["trials"])  # stable: first seen wins ties


@bp.get("/runs/<id:run_id>/failures")
def run_failures(run_id: str):
    st = store()
    run = st.get_run(run_id)  # 404 for an unknown run
    examined: list[dict[str, Any]] = []
    cursor: str | None = None
    while len(examined) < MAX_FAILURES_EXAMINED:
        page, cursor = st.list_evaluations(
            run_id, status=EvalStatus.FAILED, sort="index", limit=min(_PAGE, MAX_FAILURES_EXAMINED - len(examined)),
            cursor=cursor, with_metrics=False,
        )
        examined += page
        if cursor is None:
            break
    return jsonify({
        "failed": int((run.get("counts") or {}).get(EvalStatus.FAILED, 0)),
        "examined": len(examined),
        "errors": count_errors(examined),
    })
