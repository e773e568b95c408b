"""Held-out validations of a run: re-evaluate its best vectors through the workers on trial
seeds no optimisation used (``server.store.validation`` says what a validation is)."""

from __future__ import annotations

import logging

from flask import jsonify
from modgait.protocol.wire import ValidationCreate

from ..state import state, store
from ..validation import parse_body
from . import bp

log = logging.getLogger("modgait.server")


@bp.post("/runs/<id:run_id>/validations")
def create_validation(run_id: str):
    body = parse_body(ValidationCreate)
    st = store()
    made, created = st.create_validation(run_id, top=body.top, trials=body.trials)
    state().jobs_changed.notify()  # its held-out trials may be new jobs
    log.info("validation %s run=%s validation=%s top=%d trials=%d", "created" if created else "asked again",
             run_id, made["id"], made["algorithm"]["options"]["top"], made["algorithm"]["options"]["trials"])
    summary = next(v for v in st.validations(run_id) if v["id"] == made["id"])
    return jsonify(summary), 201 if created else 200


@bp.get("/runs/<id:run_id>/validations")
def list_validations(run_id: str):
    return jsonify({"validations": store().validations(run_id)})
