"""Held-out validations of a run: re-evaluate its best vectors through the workers on trial
seeds no optimisation used (``server.store.validation`` says what a validation is)."""

from __future__ import annotations

import json
import logging
from typing import Any

from flask import jsonify
from modgait.protocol.wire import ValidationCreate

from ..errors import ApiError
from ..state import state, store
from ..validation import parse_body
from . import bp

log = logging.getLogger("modgait.server")


@bp.post("/runs/<id:run_id>/validations")
def create_validation(run_id: str):
    body = parse_body(ValidationCreate)
    st = store()
    problem = _patched(st.get_run(run_id), body.problem_patch) if body.problem_patch else None
    made, created = st.create_validation(run_id, top=body.top, trials=body.trials, problem=problem,
                                         problem_patch=body.problem_patch if problem is not None else None)
    state().jobs_changed.notify()  # its held-out trials may be new jobs
    log.info("validation %s run=%s validation=%s top=%d trials=%d patch=%s", "created" if created else "asked again",
             run_id, made["id"], made["algorithm"]["options"]["top"], made["algorithm"]["options"]["trials"],
             json.dumps(made["algorithm"]["options"].get("problem_patch") or {}, sort_keys=True))
    summary = next(v for v in st.validations(run_id) if v["id"] == made["id"])
    return jsonify(summary), 201 if created else 200


def _patched(run: dict[str, Any], patch: dict[str, Any]) -> dict[str, Any] | None:
    """The run's problem with `patch` merged in, checked here at the boundary (400
    invalid_problem naming the field, nothing stored); None when it is the run's own problem
    (that validation is the unpatched one, found again by ``modgait validate``)."""
    from modgait.sim.problem import (  # pure: never pybullet
        ProblemError,
        patched_problem,
        resolved_problem,
    )

    try:
        problem = patched_problem(run["problem"], patch)
        return None if problem == resolved_problem(run["problem"]) else problem
    except ProblemError as exc:
        raise ApiError(400, "invalid_problem", f"problem_patch: {exc}", getattr(exc, "details", None)) from None


@bp.get("/runs/<id:run_id>/validations")
def list_validations(run_id: str):
    return jsonify({"validations": store().validations(run_id)})
