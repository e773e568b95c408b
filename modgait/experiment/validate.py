"""Held-out re-evaluation of each run's best vector.

A run's final best is the maximum over hundreds of noisy min-of-three evaluations, so it
is biased upwards (the luckiest vector wins), and more for methods that evaluate many
near-identical vectors. Re-evaluating the best vector on trial seeds no run ever used
gives an unbiased figure of what the learned gait does; the report shows both. The
held-out score is on the runs' own scale: the mean of ``HELD_OUT_EVALUATIONS`` fresh
evaluations, each the minimum of the run's trials per evaluation.

The records are kept in experiments/held-out.jsonl (committed), so the report reads them
and never simulates. The trials run in a local process pool (``held_out``; sim is pure and
deterministic, so a record can never go stale for the same run and params), or through the
server's workers as the run's validation (``held_out_on_server``: ``modgait validate``, the
scores stored with the run), which the record then names. A study's runs are validated by
``modgait experiment run`` on each of its held-out grounds; ``stored_held_out`` reads those
validations back, simulating nothing.

A record is one JSON line per run: ``run, params, seed, trials_per_evaluation`` and, for
the held-out trials on the run's own problem, ``trial_seeds, trial_fitness, scores,
computed_on`` (and ``validation``, the server's validation run). A study with named grounds
adds ``grounds``: ground name -> ``{"problem_patch", "trial_seeds", "trial_fitness",
"scores", "computed_on", "validation"}``; the ground that leaves the run's problem as it is
(flat for a flat-trained run) is also the record's own-problem fields.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from modgait.offline import TrialPool, pool_note
from modgait.protocol.aggregates import HELD_OUT_EVALUATIONS, aggregate_groups
from modgait.protocol.aggregates import held_out_score as shared_held_out_score
from modgait.protocol.seeds import derive_seed, held_out_run_seed

log = logging.getLogger(__name__)



def held_out_seeds(run_seed: int, trials: int) -> list[int]:
    """The committed records' held-out trial seeds: `trials` trials of one evaluation of the
    run's held-out seed (``protocol.seeds.held_out_run_seed``; a server validation numbers its
    held-out evaluations instead, so its seeds are others, as unused by any run)."""
    return [derive_seed(held_out_run_seed(run_seed), 0, t) for t in range(trials)]


def held_out_score(fitness: Sequence[float], trials_per_evaluation: int, aggregate: str = "min") -> float:
    """Mean over consecutive groups of `trials_per_evaluation` trials of each group's
    aggregate: the held-out evaluations scored like the run's own (min of N)."""
    return shared_held_out_score(aggregate, fitness, trials_per_evaluation)


def read_held_out(path: Path) -> dict[str, dict[str, Any]]:
    """experiments/held-out.jsonl: one record per run, by run name."""
    if not path.exists():
        return {}
    out: dict[str, dict[str, Any]] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            record = json.loads(line)
            out[record["run"]] = record
    return out


def write_held_out(path: Path, records: dict[str, dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(records[k], sort_keys=True) + "\n" for k in sorted(records)))


def held_out(
    items: Sequence[tuple[str, int, dict[str, Any], Sequence[float]]],
    path: Path,
    *,
    trials: int = 3,
    evaluations: int = HELD_OUT_EVALUATIONS,
    procs: int | None = None,
) -> dict[str, dict[str, Any]]:
    """Held-out records of runs (items: run name, run seed, problem, best params), kept in
    `path` (JSON lines ``{"run", "params", "scores", ...}``; scores = the `evaluations`
    held-out min-of-`trials` values). A run already there with the same params is not
    simulated again (sim is deterministic in problem, params and seed). The trials run
    in a local process pool, which each record says (``computed_on``)."""
    records = read_held_out(path)
    todo: list[tuple[str, int, dict[str, Any], list[float]]] = []
    for run, seed, problem, params in items:
        vec = [float(x) for x in params]
        old = records.get(run)
        if old is None or old["params"] != vec or old.get("trials_per_evaluation") != trials \
                or len(old["scores"]) != evaluations:
            todo.append((run, int(seed), problem, vec))
    if todo:
        per_run = trials * evaluations
        with TrialPool(procs) as pool:
            log.info("held-out re-evaluation of %d runs x %d trials on %d local processes", len(todo), per_run,
                     pool.procs)
            # one pool task per held-out evaluation, every run's in one map so that all processes have work
            tasks = [(problem, vec, seeds[i:i + trials]) for _, seed, problem, vec in todo
                     for seeds in [held_out_seeds(seed, per_run)] for i in range(0, per_run, trials)]
            fits = [f for task in pool.map(tasks) for f in task]
        for k, (run, seed, _problem, vec) in enumerate(todo):
            mine = fits[k * per_run:(k + 1) * per_run]
            records[run] = {
                "run": run, "params": vec, "seed": seed, "trials_per_evaluation": trials,
                "trial_seeds": held_out_seeds(seed, per_run), "trial_fitness": mine,
                "scores": aggregate_groups("min", mine, trials),
                "computed_on": pool_note(pool.procs),
            }
        write_held_out(path, records)
    return {run: records[run] for run, *_ in items}


def held_out_on_server(client: Any, items: Sequence[tuple[str, str, int, Sequence[float]]], path: Path, *,
                       trials: int = 3, evaluations: int = HELD_OUT_EVALUATIONS) -> dict[str, dict[str, Any]]:
    """Held-out records of runs (items: run name, server run id, run seed, best params) made
    by the server's workers: each run's validation of its best on `trials` x `evaluations`
    held-out trials (``taskmanager.validation.validate_run``; asked again, it is found, not
    simulated again), kept in `path` as ``held_out`` keeps the local ones. A run already
    there with the same params and shape is not asked again."""
    from modgait.protocol.status import ValidationStatus
    from modgait.taskmanager.validation import validate_run

    records = read_held_out(path)
    for run, run_id, seed, params in items:
        vec = [float(x) for x in params]
        old = records.get(run)
        if old is not None and old["params"] == vec and old.get("trials_per_evaluation") == trials \
                and len(old["scores"]) == evaluations:
            continue
        done = validate_run(client, run_id, top=1, trials=trials * evaluations)
        (vector,) = done["vectors"]
        if done["status"] != ValidationStatus.DONE or vector["params"] != vec:
            raise RuntimeError(f"run {run}: validation {done['id']} is {done['status']} of vector {vector['params']}, "
                               f"not done of the run's best {vec}")
        records[run] = {
            "run": run, "params": vec, "seed": int(seed), "trials_per_evaluation": trials,
            "trial_seeds": vector["trial_seeds"], "trial_fitness": vector["trials"], "scores": vector["scores"],
            "computed_on": f"the server's workers (validation run {done['id']}, seed {done['seed']})",
            "validation": done["id"],
        }
        write_held_out(path, records)  # after each run: an interrupted export keeps what it made
    return {run: records[run] for run, *_ in items}


def _validation_fields(done: dict[str, Any], patch: dict[str, Any]) -> dict[str, Any]:
    (vector,) = done["vectors"]
    return {"problem_patch": patch, "trial_seeds": vector["trial_seeds"], "trial_fitness": vector["trials"],
            "scores": vector["scores"],
            "computed_on": f"the server's workers (validation run {done['id']}, seed {done['seed']})",
            "validation": done["id"]}


def stored_held_out(client: Any, items: Sequence[tuple[str, str, int, int, dict[str, Any], Sequence[float],
                                                       dict[str, dict[str, Any]]]],
                    path: Path, *, evaluations: int = HELD_OUT_EVALUATIONS) -> dict[str, dict[str, Any]]:
    """Held-out records of runs (items: run name, server run id, run seed, trials per
    evaluation, problem, best params, grounds: name -> problem patch) read from the
    validations the server stores with each run (``modgait experiment run`` asked them):
    nothing is simulated or asked. A ground is the done validation of the best vector (top 1,
    `evaluations` held-out evaluations) whose problem is the run's patched so; a ground not
    validated yet is left out of the record (logged), and a run with none gets no record."""
    from modgait.protocol.status import ValidationStatus
    from modgait.sim.problem import patched_problem, resolved_problem

    records = read_held_out(path)
    out: dict[str, dict[str, Any]] = {}
    for run, run_id, seed, per, problem, params, grounds in items:
        vec = [float(x) for x in params]
        own = resolved_problem(problem)
        found: dict[str, dict[str, Any]] = {}
        candidates = [v for v in client.validations(run_id) if v["status"] == ValidationStatus.DONE
                      and v["top"] == 1 and v["trials"] == evaluations * per and v["vectors"][0]["params"] == vec]
        problems = {v["id"]: resolved_problem(client.get_run(v["id"])["problem"]) for v in candidates}
        for ground, patch in grounds.items():
            want = patched_problem(problem, patch)
            match = [v for v in candidates if problems[v["id"]] == want]
            if match:
                found[ground] = _validation_fields(match[-1], patch)
            else:
                log.warning("run %s: no done validation of its best on held-out ground %r yet (modgait experiment "
                            "run validates it)", run, ground or "its own problem")
        if not found:
            records.pop(run, None)
            continue
        record: dict[str, Any] = {"run": run, "params": vec, "seed": int(seed), "trials_per_evaluation": per}
        as_trained = [g for g, patch in grounds.items() if g in found and patched_problem(problem, patch) == own]
        if as_trained:
            record.update({k: v for k, v in found[as_trained[0]].items() if k != "problem_patch"})
        if set(grounds) != {""}:  # named grounds (a study's held_out); "" alone is the run's own problem
            record["grounds"] = found
        records[run] = out[run] = record
    write_held_out(path, records)
    return out
