"""A study's co-evolution cells in its exported folder: the umbrella run and its body runs.

The umbrella has no evaluations of its own: runs.json gets its record (kind ``umbrella``)
with the co-evolution's configuration, evaluations used, stop reason, every told body and
the best one, and each body run gets its rows in evaluations.jsonl.gz under
``<cell>/g<generation>/b<index>`` (kind ``body``; the server's names carry the umbrella's
id, which another server would not have) and a record of its own (kind ``body``, with its
``umbrella``). The best body's brain is what the study holds out, so its held-out record is
the cell's (``held_out_grounds``), as a fixed-body run's best vector is.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from modgait.experiment.grid import Cell
from modgait.protocol.client import ApiClient
from modgait.protocol.status import RunStatus

UMBRELLA = "umbrella"  # runs.json kind of a co-evolution's umbrella run
BODY = "body"  # runs.json / evaluations kind of one of its body runs


def body_run_name(cell_name: str, generation: int, index: int) -> str:
    """A body run's name in the export: the cell's, not the server's umbrella id."""
    return f"{cell_name}/g{generation}/b{index}"


def export_coevolution(client: ApiClient, cell: Cell, umbrella: dict[str, Any], server_note: str,
                       line: Callable[[Cell, str, dict[str, Any], dict[str, Any]], dict[str, Any]]
                       ) -> tuple[list[dict[str, Any]], list[dict[str, Any]], str | None]:
    """The evaluation rows and run records of a co-evolution cell's umbrella and body runs,
    and the export name of its best body run (None before any body has a score). `line`
    makes one evaluation row (``export.evaluation_line``)."""
    from modgait.sim.problem import parse_problem
    from modgait.taskmanager.coevolution.driver import best_body_run, read_document

    document = read_document(client, umbrella["id"])
    best = best_body_run(document)
    lines: list[dict[str, Any]] = []
    metas: list[dict[str, Any]] = []
    names: dict[str, str] = {}  # server run id -> export name
    told = [(t["generation"], t["index"], t["run_id"]) for t in document["told"]]
    pending = document.get("pending") or {}
    told += [(pending["generation"], k, rid) for k, rid in enumerate(pending.get("runs") or [])]
    bodies = []
    for generation, index, run_id in told:
        name = names[run_id] = body_run_name(cell.name, generation, index)
        run = client.get_run(run_id)
        mine = []
        for ev in client.iter_evaluations(run_id, fields="summary"):
            row = line(cell, BODY, run, ev)
            # the body run's own settings: its seed (derived from the umbrella's), its budget
            row.update(run=name, run_id=run_id, seed=int(run["seed"]), robot="evolved",
                       budget=int(run["budget"]["max_evaluations"]))
            mine.append(row)
        lines += mine
        workers = sorted({t["worker_id"] for row in mine for t in row["trials"] if t.get("worker_id")})
        metas.append({"run": name, "run_id": run_id, "kind": BODY, "umbrella": cell.name, "status": run["status"],
                      "created_at": run.get("created_at"), "updated_at": run.get("updated_at"),
                      "evaluations": len(mine), "workers": workers, "computed_on": server_note})
        modules = len(parse_problem(run["problem"]).layout.modules)
        bodies.append({"run": name, "generation": generation, "index": index, "modules": modules,
                       "fitness": next((t["fitness"] for t in document["told"] if t["run_id"] == run_id), None),
                       "told": any(t["run_id"] == run_id for t in document["told"])})
    best_name = None if best is None else names[best[0]]
    metas.insert(0, {
        "run": cell.name, "run_id": umbrella["id"], "kind": UMBRELLA, "status": umbrella["status"],
        "created_at": umbrella.get("created_at"), "updated_at": umbrella.get("updated_at"), "evaluations": 0,
        "workers": [], "computed_on": server_note, "method": cell.method, "tag": cell.tag, "seed": cell.seed,
        "budget": cell.budget,
        "coevolution": {
            "config": document["config"], "evaluations": int(document["evaluations"]), "stop": document["stop"],
            "generations": len({t["generation"] for t in document["told"]}), "bodies": bodies,
            "best_body": best_name, "best_fitness": None if best is None else best[1],
            # the driver's held-out scores of its best elites on their own problems, by body run
            "elites_held_out": {names[rid]: record for rid, record in (document.get("held_out") or {}).items()
                                if rid in names},
        },
    })
    finished = umbrella["status"] == RunStatus.FINISHED
    return lines, metas, best_name if finished else None
