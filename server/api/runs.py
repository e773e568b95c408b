"""Runs: create, list, read, patch (status, generation, tags, note, archived), delete,
history, best, parameter importance, export."""

from __future__ import annotations

import csv
import io
import json
import logging
import secrets
from collections.abc import Iterator
from typing import Any

from flask import Response, jsonify, stream_with_context, url_for
from modgait.protocol.status import CLOSING_RUN_STATUSES, EvalStatus
from modgait.protocol.tables import evaluation_columns, evaluation_row
from modgait.protocol.wire import (
    MAX_IMPORTANCE_EVALUATIONS,
    MAX_SEED,
    ExportQuery,
    RunCreate,
    RunDelete,
    RunPatch,
    RunsQuery,
)

from ..errors import ApiError
from ..state import state, store
from ..validation import parse_body, parse_query
from . import bp

log = logging.getLogger("modgait.server")


# run id -> (parameters, fitness unit): a run's problem never changes, so its labels are
# computed once per server process (the dashboard polls a live run every 2 s); bounded
_LABELS: dict[str, tuple[list[dict[str, Any]], str | None]] = {}
_MAX_LABELS = 4096


def named(run: dict[str, Any], *, parameters: bool = True) -> dict[str, Any]:
    """The run document with ``parameters``: the names of its vectors' coordinates, computed
    from its stored problem by sim.problem (pure; never pybullet), ``p0..`` when its
    controller plugin is not installed here; and ``fitness_unit``, its objective's.
    ``parameters=False`` (the run list) leaves the names out: they would double a page's
    size (30 names of a hexapod's lsm), and whoever needs them reads the run."""
    from modgait.sim.problem import stored_fitness_unit, stored_parameters

    labels = _LABELS.get(run["id"])
    if labels is None or len(labels[0]) != run["dimension"]:
        names = stored_parameters(run.get("problem"), int(run["dimension"]))
        labels = ([p.to_json() for p in names], stored_fitness_unit(run.get("problem")))
        if len(_LABELS) >= _MAX_LABELS:
            _LABELS.clear()
        _LABELS[run["id"]] = labels
    if not parameters:
        return {**run, "fitness_unit": labels[1]}
    return {**run, "parameters": [dict(p) for p in labels[0]], "fitness_unit": labels[1]}


def _parse_problem(data: dict[str, Any]) -> Any:
    """The new run's problem: what it leaves out gets the defaults of new runs (a real
    servo; ``sim.problem.new_problem``), written out in the stored, normalised form."""
    from modgait.sim.problem import (  # pure module: never imports pybullet
        ProblemError,
        new_problem,
    )

    try:
        return new_problem(data)
    except ProblemError as exc:
        raise ApiError(400, "invalid_problem", _restart_note(str(exc)), getattr(exc, "details", None)) from None


def _restart_note(message: str) -> str:
    """A plugin refusal, with a note when a plugin this server loaded was upgraded since:
    the server runs the code it loaded until it is restarted (docs/plugins.md)."""
    from modgait.sim.plugins import stale_plugins

    stale = stale_plugins("the server")
    return f"{message} (note: {'; '.join(stale)})" if stale else message


def _algorithm(name: str, options: dict[str, Any], dimension: int) -> dict[str, Any]:
    """The run's optimiser, checked against the installed plugins; its options validated
    by the plugin's model (which is told the run's dimension) and completed with its
    defaults (so a resume replays the same even after a default changes). Loads the
    plugin's options model only."""
    from modgait.sim.plugins import PluginError, PluginOptionsError, UnknownPlugin, optimisers

    try:
        return {"name": name, "options": optimisers.resolved_options(name, options, dimension=dimension)}
    except UnknownPlugin as exc:
        raise ApiError(400, "unknown_plugin", _restart_note(str(exc)), {"kind": "optimiser", "name": name, "installed": exc.installed}) from None
    except PluginOptionsError as exc:
        raise ApiError(400, "invalid_options", _restart_note(f"algorithm.options: {exc}"), exc.details) from None
    except PluginError as exc:  # installed but broken (fails to import, name registered twice)
        raise ApiError(400, "plugin_unavailable", _restart_note(str(exc)), {"kind": "optimiser", "name": name}) from None


def _plugins_of(problem: Any, algorithm: str) -> tuple[list[str], dict[str, Any]]:
    """What a worker needs to run the run's trials ("kind:name"), and the versions of
    modgait, pybullet and each plugin's package here (read from package metadata:
    pybullet is never imported by the server)."""
    from modgait.sim.plugins import REGISTRIES, package_version

    used = [("optimiser", algorithm)]
    requires = []
    if hasattr(problem, "controller_name"):  # a locomotion problem
        used += [("controller", problem.controller_name), ("objective", problem.objective.name)]
        requires = [f"controller:{problem.controller_name}", f"objective:{problem.objective.name}"]
    plugins = {kind: REGISTRIES[kind].info(name).to_json() for kind, name in used}
    environment = {"modgait": package_version("modgait"), "pybullet": package_version("pybullet"), "plugins": plugins}
    return requires, environment


@bp.post("/runs")
def create_run():
    body = parse_body(RunCreate)
    problem = _parse_problem(body.problem)
    algorithm = _algorithm(body.algorithm.name, body.algorithm.options, int(problem.dimension))
    requires, environment = _plugins_of(problem, algorithm["name"])
    normalised = problem.model_dump(mode="json")
    spec = {
        "name": body.name or f"{normalised.get('kind', 'run')}-{body.algorithm.name}",
        "problem": normalised,
        "dimension": int(problem.dimension),
        "algorithm": algorithm,
        "budget": body.budget.model_dump(mode="json"),
        "trials": body.trials,
        "aggregate": body.aggregate,
        "seed": body.seed if body.seed is not None else secrets.randbelow(MAX_SEED + 1),
        "requires": requires,
        "environment": environment,
    }
    run = store().create_run(spec)
    log.info("run created run=%s name=%r dimension=%d algorithm=%s", run["id"], run["name"], run["dimension"], body.algorithm.name)
    resp = jsonify(named(run))
    resp.status_code = 201
    resp.headers["Location"] = url_for("api.get_run", run_id=run["id"])
    return resp


@bp.get("/runs")
def list_runs():
    q = parse_query(RunsQuery)
    runs, cursor = store().list_runs(
        status=q.status, limit=q.limit, cursor=q.cursor, tag=q.tag, include_archived=q.archived
    )
    return jsonify({"runs": [named(run, parameters=False) for run in runs], "next_cursor": cursor})


@bp.get("/runs/<id:run_id>")
def get_run(run_id: str):
    return jsonify(named(store().get_run(run_id)))


@bp.patch("/runs/<id:run_id>")
def patch_run(run_id: str):
    body = parse_body(RunPatch)
    if body.status is not None or body.generation is not None:
        run = store().update_run(run_id, status=body.status, generation=body.generation)
        if body.status in CLOSING_RUN_STATUSES:
            # its open evaluations are now cancelled: wake the task managers waiting for them
            state().results_changed.notify()
        log.info("run updated run=%s status=%s generation=%s", run_id, run["status"], run["generation"])
    labels = body.labels()
    if labels:
        run = store().label_run(run_id, **labels)
        log.info("run labelled run=%s %s", run_id, " ".join(f"{k}={_short(v)}" for k, v in labels.items()))
    return jsonify(named(run))


def _short(value: Any) -> str:
    """A label as its log line shows it: a note by its length (it is free text)."""
    if isinstance(value, str):
        return f"<{len(value)} chars>"
    return ",".join(value) if isinstance(value, list) else str(value).lower()


@bp.delete("/runs/<id:run_id>")
def delete_run(run_id: str):
    q = parse_query(RunDelete)
    if q.confirm != run_id:
        raise ApiError(400, "confirm_mismatch", f"to delete run {run_id!r} for good, repeat its id: ?confirm={run_id}",
                       [{"loc": "confirm", "msg": "must be the run's id"}])  # fmt: skip
    deleted = store().delete_run(run_id)
    _LABELS.pop(run_id, None)
    log.info("run deleted run=%s runs=%s", run_id, ",".join(deleted))
    return jsonify({"deleted": deleted})


@bp.get("/runs/<id:run_id>/importance")
def run_importance(run_id: str):
    from ..importance import METHOD, TooFewEvaluations, importances

    st = store()
    run = named(st.get_run(run_id))
    rows: list[tuple[list[float], float]] = []
    cursor = None
    while len(rows) < MAX_IMPORTANCE_EVALUATIONS:
        page, cursor = st.list_evaluations(run_id, status=EvalStatus.DONE, limit=1000, cursor=cursor, with_metrics=False)
        rows += [(ev["params"], ev["fitness"]) for ev in page if ev["fitness"] is not None]
        if cursor is None:
            break
    rows = rows[:MAX_IMPORTANCE_EVALUATIONS]
    try:
        ranked = importances(run["parameters"], rows, int(run["seed"]))
    except TooFewEvaluations as exc:
        raise ApiError(409, "too_few_evaluations", f"run {run_id!r}: {exc}", {"done": run["counts"]["done"]}) from None
    return jsonify({"method": METHOD, "evaluations": len(rows), "done": run["counts"]["done"],
                    "seed": int(run["seed"]), "parameters": ranked})  # fmt: skip


@bp.get("/runs/<id:run_id>/history")
def run_history(run_id: str):
    return jsonify({"generations": store().history(run_id)})


@bp.get("/runs/<id:run_id>/best")
def run_best(run_id: str):
    best = store().best_evaluation(run_id)  # NotFound (404) for an unknown run
    if best is None:  # the run exists and has no best yet: nothing to send, not a 404
        return Response(status=204)
    return jsonify(best)


def _csv_lines(run: dict[str, Any], evaluations: Iterator[dict[str, Any]]) -> Iterator[str]:
    # the columns are protocol.tables' (one definition for the server, the CLI and pandas)
    trials = run["trials"]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(evaluation_columns(trials, [p["name"] for p in named(run)["parameters"]]))
    for n, ev in enumerate(evaluations, 1):
        writer.writerow(evaluation_row(ev, trials))  # None -> "", floats as repr
        if n % 500 == 0:  # hand the WSGI server reasonably sized pieces
            yield buf.getvalue()
            buf.seek(0)
            buf.truncate()
    yield buf.getvalue()


def _jsonl_lines(evaluations: Iterator[dict[str, Any]]) -> Iterator[str]:
    chunk: list[str] = []
    for ev in evaluations:
        chunk.append(json.dumps(ev, separators=(",", ":")))
        if len(chunk) == 500:
            yield "\n".join(chunk) + "\n"
            chunk = []
    if chunk:
        yield "\n".join(chunk) + "\n"


@bp.get("/runs/<id:run_id>/export")
def export_run(run_id: str):
    q = parse_query(ExportQuery)
    st = store()
    run = st.get_run(run_id)  # 404 before the stream starts
    evaluations = st.iter_evaluations(run_id)
    if q.format == "csv":
        body, mimetype = _csv_lines(run, evaluations), "text/csv"
    else:
        body, mimetype = _jsonl_lines(evaluations), "application/x-ndjson"
    log.info("export run=%s format=%s", run_id, q.format)
    resp = Response(stream_with_context(body), mimetype=mimetype)
    resp.headers["Content-Disposition"] = f'attachment; filename="run-{run_id}.{q.format}"'
    return resp
