"""A co-evolution's elites: ranked and matched to their body runs, the grid's coverage and
QD-score, the top-down sketch and the dashboard's view, from a document alone."""

from __future__ import annotations

import json

import pytest
from modgait.sim.robot.presets import cross_body, hexapod_body, quadruped_body, snake_body
from modgait.taskmanager.coevolution import BodyGA, BodyGAOptions, MapElites, MapElitesOptions
from modgait.taskmanager.coevolution.elites import (
    archive_stats,
    archive_view,
    body_key,
    elites,
    sketch,
)

PRESETS = [snake_body(4), quadruped_body(), cross_body(), hexapod_body()]


def _told(loop, bodies, fitnesses):
    loop._pending = [(b, None) for b in bodies]
    payloads = [None if f is None else {"params": [float(i)], "fitness": f} for i, f in enumerate(fitnesses)]
    loop.tell(bodies, fitnesses, payloads)


def _document(loop, fitnesses, loop_name="map-elites"):
    told = [{"generation": 0, "index": k, "run_id": f"run{k}", "fitness": f, "evaluations": 4}
            for k, f in enumerate(fitnesses)]
    return {"config": {"loop": loop_name, "budget": 16}, "loop": loop.to_state(), "evaluations": 16,
            "told": told, "stop": "budget", "held_out": {"run3": {"score": 0.7, "status": "done"}}}


def test_elites_are_ranked_placed_and_matched_to_their_body_runs():
    loop = MapElites(0, MapElitesOptions())
    _told(loop, PRESETS, [1.0, -0.5, None, 4.0])
    rows = elites(_document(loop, [1.0, -0.5, None, 4.0]))
    # the failed cross is not kept; the hexapod (run3) is the best, then the snake, the quadruped
    assert [(r["rank"], r["run_id"], r["fitness"]) for r in rows] == [(1, "run3", 4.0), (2, "run0", 1.0), (3, "run1", -0.5)]
    assert [r["cell"] for r in rows] == [[5, 4], [1, 9], [4, 4]]
    assert rows[0]["held_out"] == {"score": 0.7, "status": "done"} and rows[1]["held_out"] is None
    assert rows[0]["params"] == [3.0] and set(rows[0]["descriptors"]) >= {"limbs", "length_of_limbs"}


def test_elites_of_equal_fitness_are_told_apart_by_their_bodies():
    loop = MapElites(0, MapElitesOptions())
    _told(loop, PRESETS, [1.0, 1.0, 1.0, 1.0])
    document = _document(loop, [1.0] * 4)
    for t, body in zip(document["told"], PRESETS, strict=True):
        t["body_key"] = body_key(body)
    runs = {tuple(r["cell"]): r["run_id"] for r in elites(document)}
    assert sorted(runs.values()) == ["run0", "run1", "run2", "run3"]
    assert body_key(quadruped_body()) == body_key(quadruped_body()) != body_key(cross_body())
    # a document whose told entries have no key: matched by fitness alone, the first told
    for t in document["told"]:
        del t["body_key"]
    assert {r["run_id"] for r in elites(document)} == {"run0"}


def test_coverage_and_qd_score_clip_fitness_at_zero():
    loop = MapElites(0, MapElitesOptions())
    _told(loop, PRESETS, [1.0, -0.5, 2.0, 4.0])
    stats = archive_stats(loop)
    # four cells of 100; the quadruped walks backwards and adds nothing to the QD-score
    assert stats == {"kept": 4, "cells": 4, "coverage": 4 / 100, "qd_score": 1.0 + 0.0 + 2.0 + 4.0, "best_so_far": 4.0}
    coarse = MapElites(0, MapElitesOptions(bins=(5, 5)))
    _told(coarse, PRESETS, [1.0, -0.5, 2.0, 4.0])
    # bins of 5: the quadruped, the cross and the hexapod share a cell, which keeps the hexapod
    assert archive_stats(coarse) == {"kept": 2, "cells": 2, "coverage": 2 / 25, "qd_score": 5.0, "best_so_far": 4.0}


def test_the_body_ga_is_placed_on_the_default_grid():
    loop = BodyGA(0, BodyGAOptions(population_size=4, elitism=1))
    _told(loop, PRESETS, [1.0, 2.0, 3.0, 4.0])
    view = archive_view(_document(loop, [1.0, 2.0, 3.0, 4.0], "body-ga"))
    assert view["grid"] == {"descriptors": ["limbs", "length_of_limbs"], "bins": [10, 10],
                            "ranges": [[0.0, 1.0], [0.0, 1.0]], "own": False}
    assert archive_stats(loop)["cells"] == 4 and len(view["elites"]) == 4


def test_the_view_holds_each_elites_sketch_and_is_plain_json():
    loop = MapElites(0, MapElitesOptions())
    _told(loop, PRESETS, [1.0, 2.0, 3.0, 4.0])
    view = archive_view({**_document(loop, [1.0, 2.0, 3.0, 4.0]), "curve": [{"generation": 0}]})
    assert json.loads(json.dumps(view, allow_nan=False)) == view
    assert view["format"] == "modgait-coevolution-archive" and view["curve"] == [{"generation": 0}]
    quadruped = next(e for e in view["elites"] if e["run_id"] == "run1")
    assert quadruped["modules"] == sketch(quadruped_body())
    assert "body" not in quadruped and "params" not in quadruped  # the sketch draws it


def test_the_sketch_places_every_module_with_its_parent():
    drawn = sketch(snake_body(4))
    # the snake of 4 segments: the core, then hinge and block four times, along x
    assert drawn[0] == [0, 0, 0, "core", -1] and len(drawn) == 9
    assert [m[3] for m in drawn[1:]] == ["hinge", "block"] * 4 and {m[1] for m in drawn} == {0}
    for x, y, _z, kind, parent in drawn[1:]:
        px, py = drawn[parent][0], drawn[parent][1]
        assert abs(x - px) + abs(y - py) <= 1 and kind in ("block", "hinge", "vertebra")


@pytest.mark.parametrize("document", [{"config": {"loop": "map-elites", "budget": 8}, "loop": None,
                                       "evaluations": 0, "told": []}])
def test_a_coevolution_before_its_first_generation_has_no_elites(document):
    assert elites(document) == []
    assert archive_view(document)["elites"] == [] and archive_view(document)["curve"] == []
