"""`modgait runs export UMBRELLA`: a co-evolution's elites written as files, one folder each.

    OUT/
      coevolution.json        the run, its configuration, the grid and every elite's scores
      elite-001/              rank 1: the best training fitness
        body.json             the body genome (a ModuleSpec tree, as {"robot": {"body": ...}} takes it)
        problem.json          the problem its brain was learned on (the base problem with this body)
        robot.urdf            the body as URDF (sim.physics.urdf, the simulated multibody's links and joints)
        brain.json            the learned controller parameters, by name, and the raw vector in [-1, 1]
        params.json           that vector alone: modgait simulate --problem @problem.json --params @params.json
        scores.json           training fitness, held-out score, grid cell, descriptors, body run
      elite-002/ ...

docs/coevolution.md ("Export") describes the fields.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from modgait.protocol.client import ApiClient
from modgait.sim.problem import parse_problem
from modgait.sim.robot.spec import ModuleSpec
from modgait.taskmanager.coevolution.driver import body_problem
from modgait.taskmanager.coevolution.elites import archive_view, elites

EXPORT_FORMAT = "modgait-coevolution-export"
EXPORT_VERSION = 1


class ExportError(RuntimeError):
    """The export cannot be written (the message says why)."""


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")


def _brain(client: ApiClient, row: dict[str, Any], problem: dict[str, Any]) -> dict[str, Any]:
    """The elite's learned brain: its body run's best evaluation (what training scored),
    or the archive's copy when the body run is not known."""
    parsed = parse_problem(problem)
    best = client.best(row["run_id"]) if row["run_id"] else None
    params = list(best["params"]) if best is not None else list(row["params"] or [])
    names = parsed.parameters
    if len(names) != len(params):
        raise ExportError(
            f"elite {row['rank']}: {len(params)} learned parameters for a controller of {len(names)}"
        )
    return {
        "controller": problem["controller"],
        "evaluation_id": None if best is None else best["id"],
        "parameters": [
            {"name": p.name, "unit": p.unit, "value": float(x)}
            for p, x in zip(names, params, strict=True)
        ],
        "params": [float(x) for x in params],
    }


def export_coevolution(
    client: ApiClient, run_id: str, document: dict[str, Any], out: Path
) -> list[dict[str, Any]]:
    """Write every elite of the co-evolution ``run_id`` under ``out`` (a new folder).
    Returns the index's elite rows."""
    from modgait.sim.physics.urdf import layout_to_urdf  # pybullet only when exporting

    if out.exists():  # never mixed with an earlier export's elites
        raise ExportError(f"{out} exists: give a new folder as --out")
    umbrella = client.get_run(run_id)
    view = archive_view(document)
    out.mkdir(parents=True, exist_ok=True)
    index = []
    for row in elites(document):
        folder = f"elite-{row['rank']:03d}"
        target = out / folder
        target.mkdir()
        body = ModuleSpec.model_validate(row["body"])
        problem = body_problem(umbrella["problem"], body)
        layout = parse_problem(problem).layout
        _write_json(target / "body.json", row["body"])
        _write_json(target / "problem.json", problem)
        (target / "robot.urdf").write_text(layout_to_urdf(layout, f"{run_id}-{folder}"), encoding="utf-8")
        brain = _brain(client, row, problem)
        _write_json(target / "brain.json", brain)
        _write_json(target / "params.json", brain["params"])
        scores = {
            "rank": row["rank"],
            "training": {
                "fitness": row["fitness"],
                "aggregate": umbrella["aggregate"],
                "trials": umbrella["trials"],
            },
            "held_out": row["held_out"],
            "cell": row["cell"],
            "descriptors": row["descriptors"],
            "modules": len(layout.modules),
            "dofs": layout.n_dofs,  # revolute joints of robot.urdf
            "run_id": row["run_id"],
            "generation": row["generation"],
            "index": row["index"],
        }
        _write_json(target / "scores.json", scores)
        held = row["held_out"] or {}
        index.append(
            {
                "folder": folder,
                "rank": row["rank"],
                "cell": row["cell"],
                "fitness": row["fitness"],
                "held_out": held.get("score"),
                "modules": len(layout.modules),
                "dofs": layout.n_dofs,  # revolute joints of robot.urdf
                "run_id": row["run_id"],
            }
        )
    _write_json(
        out / "coevolution.json",
        {
            "format": EXPORT_FORMAT,
            "version": EXPORT_VERSION,
            "run_id": run_id,
            "name": umbrella.get("name"),
            "problem": umbrella["problem"],
            "config": document["config"],
            "grid": view["grid"],
            "evaluations": document["evaluations"],
            "stop": document.get("stop"),
            "curve": view["curve"],
            "elites": index,
        },
    )
    return index
