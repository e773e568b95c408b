"""experiments/fast_gaits/grid_runs.py: continuing a committed grid run, and checking ``run`` against one."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from experiments.fast_gaits import common, grid_runs

ROOT = Path(__file__).resolve().parents[3]


def test_the_exploration_asks_what_the_grids_cma_es_run_asked() -> None:
    """experiments/fast-gaits.md pairs its exploration seeds with the grid's on the claim that both
    paths run the same optimiser on the same problem: checked on the committed grid data."""
    record = grid_runs.same_path("cmp-quadruped-cpg-cma-es-s0-b720-d20-t3", ROOT / "experiments", simulate=False)
    assert record["same_problem"] and record["options_equal"] and record["asks_equal"]
    assert record["asks_compared"] == 11


def test_same_path_refuses_a_run_outside_the_cpg_cma_es_cell(tmp_path: Path) -> None:
    from modgait.experiment.dataset import EVALUATIONS, write_jsonl_gz

    name = "cmp-quadruped-cpg-ga-report-s1-b720-d20-t3"
    row = {"run": name, "index": 0, "controller": "cpg", "method": "ga-report", "robot": "quadruped"}
    write_jsonl_gz(tmp_path / EVALUATIONS, [row])
    with pytest.raises(SystemExit, match="not a quadruped cpg/cma-es grid run"):
        grid_runs.same_path(name, tmp_path, simulate=False)
    with pytest.raises(SystemExit, match="no run"):
        grid_runs.same_path("cmp-quadruped-cpg-cma-es-s9-b720-d20-t3", tmp_path, simulate=False)


def test_same_path_refuses_an_unknown_run(tmp_path: Path) -> None:
    from modgait.experiment.dataset import EVALUATIONS, write_jsonl_gz

    write_jsonl_gz(tmp_path / EVALUATIONS, [])
    with pytest.raises(SystemExit, match="no run"):
        grid_runs.same_path("nope", tmp_path, simulate=False)


def _toy_run(budget: int) -> Any:
    """An empty run record of CMA-ES on the quadruped's CPG (12 parameters, population 11)."""
    from modgait.taskmanager.optimisers import resolved_options

    from modgait.experiment.dataset import Run

    return Run(name="toy", kind="grid", controller="cpg", method="cma-es", origin="ours", seed=3, budget=budget,
               robot="quadruped", tag="", settings={}, problem=common.quadruped_problem({"type": "cpg"}),
               algorithm={"name": "cma-es", "options": resolved_options("cma-es", {})}, trials_per_evaluation=3)


def _sphere(x: Any) -> float:  # a cheap stand-in for a trial's distance
    return -sum((v - 0.3) ** 2 for v in x)


def _cheap(_indices: Any, xs: Any) -> list[float]:
    return [_sphere(x) for x in xs]


def _as_run(run: Any, ext: Any, budget: int) -> Any:
    return replace(run, budget=budget, fitness=list(ext.fitness), params=list(ext.params),
                   statuses=["done"] * len(ext.params))


def test_an_extended_run_asks_and_tells_what_a_run_with_the_larger_budget_would() -> None:
    from modgait.experiment.audit import replay_run

    toy = _toy_run(30)
    stored = _as_run(toy, grid_runs.extend_trace(toy, 30, 12, _cheap), 30)  # the last generation cut at 22-29
    calls: list[list[int]] = []

    def simulate(indices: Any, xs: Any) -> list[float]:
        calls.append(list(indices))
        return _cheap(indices, xs)

    ext = grid_runs.extend_trace(stored, 60, 12, simulate)
    assert ext.fitness[:30] == stored.fitness and ext.params[:30] == stored.params
    assert calls[0] == list(range(22, 30)) and ext.verified == 8  # the cut generation's stored part, checked
    assert calls[1] == [30, 31, 32]  # the rest of that generation, then whole ones
    assert sum(len(c) for c in calls[1:]) == 30
    # the audit's independent replay of the task manager's driving accepts the extended history
    replay = replay_run(_as_run(toy, ext, 60))
    assert replay.ok and replay.checked == 60


def test_extend_refuses_a_history_its_optimiser_does_not_ask_again() -> None:
    toy = _toy_run(30)
    stored = _as_run(toy, grid_runs.extend_trace(toy, 30, 12, _cheap), 30)
    moved = [list(p) for p in stored.params]
    moved[9][2] += 1e-12
    with pytest.raises(SystemExit, match="evaluation 9 asked differs"):
        grid_runs.extend_trace(replace(stored, params=moved), 60, 12, _cheap)
    with pytest.raises(SystemExit, match="re-simulated stored batch differs"):
        # the simulation no longer gives the stored fitnesses (other physics, other seeds)
        grid_runs.extend_trace(stored, 60, 12, lambda i, xs: [f + 1e-9 for f in _cheap(i, xs)])
    with pytest.raises(SystemExit, match="still open"):
        grid_runs.extend_trace(replace(stored, statuses=["done"] * 29 + ["running"]), 60, 12, _cheap)
    with pytest.raises(SystemExit, match="or its generation"):
        grid_runs.extend_trace(replace(stored, generations=[0] * 30), 60, 12, _cheap)
