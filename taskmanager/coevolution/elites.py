"""A co-evolution's elites as the user sees them: ranked, placed on the descriptor grid,
matched to the body run that learned each brain, with the outer loop's learning curve.

    rows = elites(document)          # best first: cell, descriptors, fitness, run_id, ...
    stats = archive_stats(loop)      # coverage and QD-score of the loop's bodies now
    view = archive_view(document)    # what the dashboard draws (artifact coevolution-archive.json)

The elites are the bodies the outer loop keeps (MAP-Elites' archive, the body GA's last
population). The body GA has no grid of its own, so its bodies are placed on MAP-Elites'
default grid (``GRID_DESCRIPTORS``, 10 x 10 over [0, 1]): one rule places a body, the
archive's ``cell_of``.

QD-score is the sum over the filled cells of each cell's best fitness, clipped at 0 (a
body that walks backwards adds nothing), so it never falls as the archive grows.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Any

from modgait.sim.robot.descriptors import describe
from modgait.sim.robot.layout import build_layout
from modgait.sim.robot.spec import ModuleSpec

from . import BodyLoop, MapElites, MapElitesOptions, Scored, restore

VIEW_ARTIFACT = "coevolution-archive.json"
VIEW_FORMAT = "modgait-coevolution-archive"
VIEW_VERSION = 1


def grid_of(loop: BodyLoop) -> MapElites:
    """The MAP-Elites archive whose grid places ``loop``'s bodies (its own, or the default)."""
    return loop if isinstance(loop, MapElites) else MapElites(0, MapElitesOptions())


def _best_per_cell(loop: BodyLoop) -> dict[tuple[int, int], Scored]:
    grid = grid_of(loop)
    cells: dict[tuple[int, int], Scored] = {}
    for entry in loop.kept:
        if not math.isfinite(entry.fitness):
            continue
        cell = grid.cell_of(grid.features(entry.body))
        if cell not in cells or entry.fitness > cells[cell].fitness:
            cells[cell] = entry
    return cells


def archive_stats(loop: BodyLoop) -> dict[str, Any]:
    """The loop's bodies now: how many it keeps, the grid's filled cells and their share
    (coverage), the QD-score and the best fitness."""
    cells = _best_per_cell(loop)
    bins = grid_of(loop).options.bins
    best = loop.best
    return {
        "kept": len(loop.kept),
        "cells": len(cells),
        "coverage": len(cells) / (bins[0] * bins[1]),
        "qd_score": sum(max(s.fitness, 0.0) for s in cells.values()),
        "best_so_far": None if best is None else best.fitness,
    }


def body_key(body: ModuleSpec) -> str:
    """A short digest of a body, the same for equal trees (children in any order)."""
    text = json.dumps(body.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.blake2b(text.encode(), digest_size=8).hexdigest()


def _source(document: dict[str, Any], entry: Scored) -> dict[str, Any] | None:
    """The told entry an elite came from. The loop's state keeps an elite's body and
    fitness, not its run; the told entry keeps its run, its fitness (the same float: both
    are the body run's best) and its body's key. Documents written before told entries
    kept a key are matched by fitness alone (the first told of equal ones)."""
    key = body_key(entry.body)
    by_fitness = [t for t in document["told"] if t["fitness"] is not None and float(t["fitness"]) == entry.fitness]
    keyed = [t for t in by_fitness if t.get("body_key", key) == key]
    return keyed[0] if keyed else None


def elites(document: dict[str, Any]) -> list[dict[str, Any]]:
    """The bodies the loop keeps, best first, each with its rank, grid cell, six
    descriptors, training fitness, learned params, body run (``run_id``, ``generation``,
    ``index``; None if no told body matches) and held-out score (None until validated)."""
    if document.get("loop") is None:
        return []
    loop = restore(document["loop"])
    grid = grid_of(loop)
    held_out = document.get("held_out") or {}
    kept = sorted((s for s in loop.kept if math.isfinite(s.fitness)), key=lambda s: -s.fitness)
    rows = []
    for rank, entry in enumerate(kept, start=1):
        source = _source(document, entry)
        run_id = None if source is None else source["run_id"]
        rows.append(
            {
                "rank": rank,
                "cell": list(grid.cell_of(grid.features(entry.body))),
                "descriptors": describe(entry.body),
                "fitness": entry.fitness,
                "run_id": run_id,
                "generation": None if source is None else source["generation"],
                "index": None if source is None else source["index"],
                "body": entry.body.model_dump(mode="json"),
                "params": (entry.payload or {}).get("params"),
                "held_out": held_out.get(run_id) if run_id else None,
            }
        )
    return rows


def sketch(body: ModuleSpec | dict[str, Any]) -> list[list[Any]]:
    """A top-down drawing of the body: per module ``[x, y, z, type, parent]`` (grid cells,
    the core at the origin; ``parent`` the index of the module it hangs from, -1 for the core)."""
    layout = build_layout(ModuleSpec.model_validate(body), max_modules=10_000, max_dofs=10_000)
    return [
        [m.cell[0], m.cell[1], m.cell[2], m.type, -1 if m.parent is None else m.parent]
        for m in layout.modules
    ]


def archive_view(document: dict[str, Any]) -> dict[str, Any]:
    """What the dashboard draws of a co-evolution: the grid (axes, bins, ranges), every
    elite with its cell, scores, body run and top-down sketch, and the outer loop's curve."""
    config = document["config"]
    rows = elites(document)
    loop = None if document.get("loop") is None else restore(document["loop"])
    options = (grid_of(loop) if loop is not None else MapElites(0, MapElitesOptions())).options
    return {
        "format": VIEW_FORMAT,
        "version": VIEW_VERSION,
        "loop": config["loop"],
        "grid": {
            "descriptors": list(options.descriptors),
            "bins": list(options.bins),
            "ranges": [list(r) for r in options.ranges],
            "own": config["loop"] == MapElites.name,  # the body GA is placed on the default grid
        },
        "evaluations": document["evaluations"],
        "budget": config["budget"],
        "stop": document.get("stop"),
        "elites": [
            {**{k: v for k, v in row.items() if k not in ("body", "params")}, "modules": sketch(row["body"])}
            for row in rows
        ],
        "curve": document.get("curve") or [],
    }
