"""Why a run's evaluations failed, as lines for the terminal (``optimise``'s last lines,
``runs show``): the server's error counts (``GET /runs/{id}/failures``)."""

from __future__ import annotations

from typing import Any

from modgait.protocol.status import EvalStatus

SHOWN = 3  # distinct messages printed; the rest are summed up in one line


def failure_lines(client: Any, run: dict[str, Any]) -> list[str]:
    """Lines saying why the run's evaluations failed; [] when none did. A server without
    the endpoint (older than this client) gets a pointer to the export instead."""
    from modgait.protocol.client import ApiError

    failed = int((run.get("counts") or {}).get(EvalStatus.FAILED, 0))
    if failed == 0:
        return []
    done = int((run.get("counts") or {}).get(EvalStatus.DONE, 0))
    head = f"every evaluation failed ({failed})" if done == 0 else f"{failed} evaluations failed"
    try:
        report = client.failures(run["id"])
    except ApiError as err:
        if err.status != 404:
            raise
        return [f"{head}; the trials' errors are in the export's error column (modgait runs export {run['id']})"]
    errors = report.get("errors") or []
    if not errors:
        return [head]
    scope = "" if report.get("examined") == failed else f", counted over the first {report.get('examined')}"

    def said(entry: dict[str, Any]) -> str:
        return (f"{entry['message']} ({entry['trials']} trials of {entry['evaluations']} evaluations, "
                f"e.g. evaluation {entry['example_evaluation_id']}{scope})")

    lines = [f"{head}: {said(errors[0])}"]
    lines += [f"also: {said(entry)}" for entry in errors[1:SHOWN]]
    if len(errors) > SHOWN:
        lines.append(f"and {len(errors) - SHOWN} other messages (modgait runs export {run['id']}: column error)")
    return lines
