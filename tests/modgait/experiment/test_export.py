"""Server -> committed files -> report data: the export keeps every evaluation with its
trials, the run's problem and resolved algorithm, and the held-out scores."""

from modgait.experiment import dataset
from modgait.experiment.execute import GridExecutor
from modgait.experiment.export import export
from modgait.experiment.machine import parse_iso


def test_export_writes_every_evaluation_with_its_trials_and_the_held_out_scores(make_client, bench_cell, tmp_path):
    grid = [bench_cell("ga-report", budget=12), bench_cell("random", seed=1, budget=8)]
    unfinished = bench_cell("cma-es", seed=2, budget=8)
    GridExecutor(make_client, concurrency=2).run(grid)
    with make_client() as c:
        c.create_run(unfinished.spec())  # created, never driven
        summary = export(c, [("grid", grid + [unfinished])], tmp_path, server_note="test server", procs=1)
    assert (summary.runs, summary.finished, summary.evaluations, summary.held_out) == (3, 2, 20, 2)
    rows = list(dataset.read_jsonl_gz(tmp_path / dataset.EVALUATIONS))
    assert len(rows) == 20
    for row in rows:
        assert set(dataset.EVALUATION_KEYS) <= set(row)
        assert row["fitness"] == min(t["fitness"] for t in row["trials"])  # min of the trials
        assert row["algorithm"]["name"] in ("ga", "random") and "options" in row["algorithm"]
        assert row["problem"] == {"kind": "benchmark", "function": "sphere", "dimension": 4}
        for t in row["trials"]:  # the report's compute time
            start, end = parse_iso(t["started_at"]), parse_iso(t["finished_at"])
            assert start is not None and end is not None and start <= end
    ga = [r for r in rows if r["method"] == "ga-report"]
    assert [r["index"] for r in ga] == list(range(12)) and ga[0]["algorithm"]["options"]["min_sigma"] == 0.0
    runs = {r.name: r for r in dataset.load(tmp_path)}
    assert runs[grid[0].name].finished and runs[grid[0].name].meta["computed_on"] == "test server"
    held = runs[grid[0].name].held_out
    assert held["params"] == runs[grid[0].name].best_params and len(held["scores"]) == 3
    assert "local process pool" in held["computed_on"]
    # an unchanged export gives the same bytes (no git churn), held-out is not simulated again
    before = (tmp_path / dataset.EVALUATIONS).read_bytes()
    with make_client() as c:
        export(c, [("grid", grid)], tmp_path, server_note="test server", procs=1)
    assert (tmp_path / dataset.EVALUATIONS).read_bytes() == before  # the unfinished run had no evaluation


def test_held_out_scores_can_come_from_the_servers_validations(make_client, bench_cell, tmp_path):
    from modgait.experiment import audit

    grid = [bench_cell("random", seed=3, budget=8)]
    GridExecutor(make_client, concurrency=1).run(grid)
    with make_client() as c:
        summary = export(c, [("grid", grid)], tmp_path, server_note="test server", held_out_on="server")
        run = next(r for r in dataset.load(tmp_path) if r.name == grid[0].name)
        (validation,) = c.validations(run.meta["run_id"])
    held = run.held_out
    assert summary.held_out == 1 and held["validation"] == validation["id"] and "server's workers" in held["computed_on"]
    vector = validation["vectors"][0]
    assert held["params"] == run.best_params == vector["params"] and held["scores"] == vector["scores"]
    assert held["trial_seeds"] == vector["trial_seeds"] and len(held["trial_fitness"]) == 3
    # the audit re-simulates the held-out trials the workers made: the same fitness bit for bit
    result = audit.audit(tmp_path, sample=100, procs=1)
    assert result.ok and any(t.evaluation is None for t in result.checked)
    with make_client() as c:  # exported again: recorded, the server is not asked for another validation
        export(c, [("grid", grid)], tmp_path, server_note="test server", held_out_on="server")
        assert len(c.validations(run.meta["run_id"])) == 1


def test_a_multi_objective_trial_keeps_every_objectives_value_and_any_other_its_keys():
    from modgait.experiment.export import evaluation_line
    from modgait.experiment.grid import Cell

    cell = Cell("cpg", "random", 1, 2, 1.0, 1, "quadruped")
    run = {"id": "r1", "problem": {"kind": "locomotion"}, "algorithm": {"name": "optuna-nsga2"}, "trials": 1}
    ev = {"index": 0, "generation": 0, "status": "done", "params": [0.1], "fitness": 1.0, "fitnesses": [1.0, -2.0],
          "trials": [{"trial": 0, "seed": 3, "fitness": 1.0, "fitnesses": [1.0, -2.0]}]}
    line = evaluation_line(cell, "grid", run, ev)
    (trial,) = line["trials"]
    assert trial["fitnesses"] == [1.0, -2.0]
    assert line["fitnesses"] == [1.0, -2.0]  # what its optimiser was told, which the audit's replay tells again
    assert "fitnesses" not in evaluation_line(cell, "grid", run, {k: v for k, v in ev.items() if k != "fitnesses"})
    (single,) = evaluation_line(cell, "grid", run, {**ev, "trials": [{"trial": 0, "seed": 3, "fitness": 1.0}]})["trials"]
    assert list(single) == ["seed", "fitness", "wall_time_s", "worker_id", "started_at", "finished_at"]
