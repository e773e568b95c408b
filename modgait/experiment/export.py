"""Export an experiment's runs from the task server into the committed files
(modgait.experiment.dataset), and re-evaluate each finished run's best vector on held-out
trial seeds. This is the only part of the report pipeline that talks to a server.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from modgait.experiment import dataset
from modgait.experiment.execute import runs_by_name
from modgait.experiment.grid import Cell, split_prefix_runs
from modgait.experiment.machine import machine_info
from modgait.protocol.client import ApiClient
from modgait.protocol.status import RunStatus

log = logging.getLogger(__name__)


@dataclass
class ExportSummary:
    runs: int
    finished: int
    evaluations: int
    held_out: int


def evaluation_line(cell: Cell, kind: str, run: dict[str, Any], ev: dict[str, Any]) -> dict[str, Any]:
    trials = sorted(ev.get("trials") or [], key=lambda t: int(t.get("trial", 0)))
    return {
        "run": cell.name, "run_id": run["id"], "kind": kind, "controller": cell.controller, "method": cell.method,
        "origin": cell.origin, "seed": cell.seed, "budget": cell.budget, "robot": cell.robot,
        "tag": cell.tag, "settings": dict(cell.settings), "problem": run["problem"], "algorithm": run["algorithm"],
        "trials_per_evaluation": run.get("trials"), "index": int(ev["index"]),
        "generation": int(ev.get("generation") or 0), "status": ev["status"], "params": ev["params"],
        "fitness": ev.get("fitness"),
        # a pruned evaluation's bound, what its optimiser was told; only when there is one, so
        # the lines of every other evaluation are as they always were
        **({"upper_bound": ev["upper_bound"]} if ev.get("upper_bound") is not None else {}),
        # a multi-objective evaluation's aggregate of each objective, what its optimiser was told
        # (the audit's replay tells them again); only when it has them, as above
        **({"fitnesses": ev["fitnesses"]} if ev.get("fitnesses") is not None else {}),
        # each trial's claim -> result stamps: the report's compute time is their union (the
        # time some worker process was busy), so pauses between sittings are not counted
        # (a multi-objective run's trial adds every objective's value, which the audit checks
        # too; only when it has them, so every other trial's line is as it always was)
        "trials": [{"seed": t.get("seed"), "fitness": t.get("fitness"),
                    **({"fitnesses": t["fitnesses"]} if t.get("fitnesses") is not None else {}),
                    "wall_time_s": t.get("wall_time_s"), "worker_id": t.get("worker_id"),
                    "started_at": t.get("started_at"), "finished_at": t.get("finished_at")} for t in trials],
    }


def export(client: ApiClient, groups: Sequence[tuple[str, Sequence[Cell]]], out_dir: Path, *,
           server_note: str, held_out: bool = True, procs: int | None = None, held_out_on: str = "local") -> ExportSummary:
    """Write evaluations.jsonl.gz and runs.json for the runs of `groups` ((kind, cells)
    pairs) found on the server, then held-out.jsonl for the finished ones: `held_out_on`
    "local" simulates them in a local pool of `procs`, "server" has the server's workers
    validate each run (``validate.held_out_on_server``; a run derived from a prefix of
    another has no server run of its own and is held out locally), "stored" reads the
    validations the server already holds on each cell's ``held_out_grounds`` (a study's:
    ``validate.stored_held_out``, nothing simulated).
    `server_note` says what computed the runs (written into runs.json)."""
    lines: list[dict[str, Any]] = []
    metas: list[dict[str, Any]] = []
    finished: list[str] = []
    best_bodies: dict[str, str] = {}  # a finished co-evolution cell's best body run (its export name) -> the cell
    for kind, cells in groups:
        found = runs_by_name(client, cells)
        for cell in cells:
            run = found.get(cell.name)
            if run is None:
                continue
            if getattr(cell, "coevolution", None) is not None:
                from modgait.experiment.coevolution_data import export_coevolution

                body_lines, body_metas, best = export_coevolution(client, cell, run, server_note, evaluation_line)
                lines += body_lines
                metas += body_metas
                if best is not None:  # a finished co-evolution: its cell is finished, its best body held out
                    best_bodies[best] = cell.name
                    finished.append(cell.name)
                continue
            evs = [ev for ev in client.iter_evaluations(run["id"], fields="summary")]
            mine = [evaluation_line(cell, kind, run, ev) for ev in evs]
            lines += mine
            workers = sorted({t["worker_id"] for line in mine for t in line["trials"] if t.get("worker_id")})
            metas.append({"run": cell.name, "run_id": run["id"], "kind": kind, "status": run["status"],
                          "created_at": run.get("created_at"), "updated_at": run.get("updated_at"),
                          "evaluations": len(mine), "workers": workers, "computed_on": server_note})
            if run["status"] == RunStatus.FINISHED:
                finished.append(cell.name)
    # one run per `run` value: the headline-prefix cell's rows are the headline's first ones,
    # an unfinished run of that cell's own keeps its rows under a name of its own
    lines, metas = split_prefix_runs(lines, metas)
    out_dir.mkdir(parents=True, exist_ok=True)
    n = dataset.write_jsonl_gz(out_dir / dataset.EVALUATIONS, lines)
    (out_dir / dataset.RUNS).write_text(json.dumps({"machine": machine_info(), "runs": metas}, indent=1,
                                                   sort_keys=True) + "\n")
    done = 0
    if held_out and finished:
        from modgait.experiment.validate import held_out as held_out_records

        # read back as the report reads it, so runs derived from a prefix of the headline
        # run (grid.prefix_cell) get their own held-out score too
        runs = [r for r in dataset.load(out_dir) if r.finished and r.best_params is not None]
        if held_out_on == "stored":  # a study's: validated by `experiment run`, read back here
            from modgait.experiment.validate import stored_held_out

            grounds = {c.name: c.held_out_grounds for _, cells in groups for c in cells}
            # a co-evolution is held out by its best body's brain (the cell's grounds); its
            # other body runs are not held out
            grounds |= {body: grounds[cell] for body, cell in best_bodies.items()}
            mine = [(r.name, str(r.meta["run_id"]), r.seed, r.trials_per_evaluation, r.problem, r.best_params,
                     grounds[r.name] or {"": {}}) for r in runs if r.meta.get("run_id") and r.name in grounds]
            return _summary(metas, finished, n, len(stored_held_out(client, mine, out_dir / dataset.HELD_OUT)))
        if held_out_on == "server":
            from modgait.experiment.validate import held_out_on_server

            own = [r for r in runs if not r.meta.get("derived_from") and r.meta.get("run_id")]
            for n_trials in sorted({r.trials_per_evaluation for r in own}):
                mine = [(r.name, str(r.meta["run_id"]), r.seed, r.best_params) for r in own
                        if r.trials_per_evaluation == n_trials]
                done += len(held_out_on_server(client, mine, out_dir / dataset.HELD_OUT, trials=n_trials))
            runs = [r for r in runs if r.name not in {o.name for o in own}]
        items = [(r.name, r.seed, r.problem, r.best_params) for r in runs]
        trials = {r.trials_per_evaluation for r in runs}
        for n_trials in sorted(trials):
            mine = [it for it, r in zip(items, runs, strict=True) if r.trials_per_evaluation == n_trials]
            done += len(held_out_records(mine, out_dir / dataset.HELD_OUT, trials=n_trials, procs=procs))
    return _summary(metas, finished, n, done)


def _summary(metas: list[dict[str, Any]], finished: list[str], evaluations: int, held_out: int) -> ExportSummary:
    log.info("exported %d runs (%d finished), %d evaluations, held-out records for %d", len(metas), len(finished),
             evaluations, held_out)
    return ExportSummary(len(metas), len(finished), evaluations, held_out)

