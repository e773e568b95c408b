"""modgait.protocol.tables: the flat columns of a run's results."""

from __future__ import annotations

import math

from modgait.protocol import tables


def _evaluation(index: int, fitness: float | None, status: str = "done") -> dict:
    trials = [
        {"job_id": f"e{index}-{t}", "trial": t, "seed": 100 * index + t, "status": status,
         "fitness": None if fitness is None else fitness + t, "worker_id": "w-1", "attempts": 1,
         "error": None, "started_at": "a", "finished_at": "b",
         "metrics": {"distance": 1.5 + t, "displacement": [0.1, 0.2], "flipped": t == 1,
                     "path": [[0.0, 0.0, 0.0]] * 50, "joints": {"count": 8, "series": list(range(20))}}}
        for t in (1, 0)  # out of order: rows come sorted by trial
    ]
    return {"id": f"e{index}", "run_id": "r", "generation": index // 2, "index": index,
            "params": [0.5, -0.25], "status": status, "fitness": fitness, "trials": trials}


def test_flatten_metrics_keeps_scalars_and_short_lists_only() -> None:
    flat = tables.flatten_metrics({"a": 1, "b": None, "v": [1, 2], "long": list(range(9)),
                                   "nested": {"x": 2.5, "deep": {"y": True}}, "mixed": [1, [2]]})
    assert flat == {"m_a": 1, "m_b": None, "m_v_0": 1, "m_v_1": 2, "m_nested_x": 2.5,
                    "m_nested_deep_y": True}


def test_trial_rows_one_per_trial_with_metrics_and_params() -> None:
    rows = list(tables.trial_rows([_evaluation(0, 2.0), _evaluation(1, None, "failed")]))
    assert [(r["evaluation_id"], r["trial"]) for r in rows] == [("e0", 0), ("e0", 1), ("e1", 0), ("e1", 1)]
    first = rows[0]
    assert first["seed"] == 0 and first["fitness"] == 2.0 and first["evaluation_fitness"] == 2.0
    assert first["m_distance"] == 1.5 and first["m_displacement_1"] == 0.2 and first["m_flipped"] is False
    assert first["m_joints_count"] == 8 and "m_path_0" not in first and "m_joints_series_0" not in first
    assert first["p0"] == 0.5 and first["p1"] == -0.25
    assert rows[2]["evaluation_status"] == "failed" and rows[2]["fitness"] is None


def test_trial_columns_order_and_union() -> None:
    rows = list(tables.trial_rows([_evaluation(0, 2.0)]))
    rows[1]["m_extra"] = 3  # another trial recorded one more metric
    columns = tables.trial_columns(rows)
    assert columns[: len(tables.EVALUATION_FIELDS)] == list(tables.EVALUATION_FIELDS)
    metric_cols = [c for c in columns if c.startswith("m_")]
    assert metric_cols == sorted(metric_cols) and "m_extra" in metric_cols
    assert columns[-2:] == ["p0", "p1"]
    assert set(columns) == set().union(*rows)


def test_evaluation_row_matches_its_columns() -> None:
    ev = _evaluation(3, 1.0)
    columns = tables.evaluation_columns(2, 2)
    row = dict(zip(columns, tables.evaluation_row(ev, 2), strict=True))
    assert row["trial_0_fitness"] == 1.0 and row["trial_1_fitness"] == 2.0
    assert row["trial_1_seed"] == 301 and row["p1"] == -0.25
    assert columns[0] == "run_id" and row["run_id"] == "r"
    # a run with 3 trials per evaluation whose third trial is missing
    by_name = dict(zip(tables.evaluation_columns(3, 2), tables.evaluation_row(ev, 3), strict=True))
    assert by_name["trial_2_fitness"] is None and by_name["trial_2_seed"] is None


def test_a_pruned_evaluation_keeps_its_upper_bound_in_a_column_appended_last() -> None:
    before = [*tables.EVALUATION_TABLE_FIELDS, "trial_0_fitness", "trial_1_fitness", "trial_0_seed", "trial_1_seed",
              "p0", "p1"]
    columns = tables.evaluation_columns(2, 2)
    assert columns == [*before, "upper_bound"]  # every earlier column where it was
    pruned = {**_evaluation(4, None, "pruned"), "upper_bound": 0.75}
    pruned["trials"][0]["fitness"], pruned["trials"][1]["fitness"] = 0.75, None  # one trial ran, one was skipped
    row = dict(zip(columns, tables.evaluation_row(pruned, 2), strict=True))
    assert row["status"] == "pruned" and row["fitness"] is None and row["upper_bound"] == 0.75
    done = dict(zip(columns, tables.evaluation_row(_evaluation(3, 1.0), 2), strict=True))
    assert done["upper_bound"] is None and done["fitness"] == 1.0
    assert tables.parameter_columns(["upper_bound"]) == ["param.upper_bound"]  # never overwritten by a parameter


def test_parameter_columns_use_the_names_and_never_overwrite_another_column() -> None:
    assert tables.parameter_columns(3) == ["p0", "p1", "p2"]
    names = ["frequency", "fitness", "m_gain", "trial_0_seed", "run_id", "lag.core/left#0"]
    assert tables.parameter_columns(names) == [
        "frequency", "param.fitness", "param.m_gain", "param.trial_0_seed", "param.run_id", "lag.core/left#0"]
    assert tables.parameter_columns(["fitness", "param.fitness"]) == ["p0", "p1"]  # never two alike


def _run(parameters: list[dict] | None) -> dict:
    run = {"id": "r", "trials": 2, "dimension": 2}
    return run if parameters is None else {**run, "parameters": parameters}


def test_run_table_names_the_parameters_in_both_shapes() -> None:
    run = _run([{"name": "frequency", "unit": "Hz"}, {"name": "amplitude.core/left#0", "unit": "rad"}])
    columns, rows = tables.run_table(run, [_evaluation(0, 2.0)], "trial")
    assert columns[-2:] == ["frequency", "amplitude.core/left#0"] and "p0" not in columns
    assert rows[0]["frequency"] == 0.5 and rows[1]["amplitude.core/left#0"] == -0.25
    assert columns[0] == "run_id" and all(r["run_id"] == "r" for r in rows)
    columns, rows = tables.run_table(run, [_evaluation(0, 2.0)], "evaluation")
    assert columns[0] == "run_id" and columns[-3:] == ["frequency", "amplitude.core/left#0", "upper_bound"]
    assert rows == [dict(zip(columns, tables.evaluation_row(_evaluation(0, 2.0), 2), strict=True))]


def test_run_table_falls_back_to_positions_without_names() -> None:
    # an older server sends no parameters; names of the wrong length are not trusted
    for run in (_run(None), _run([{"name": "frequency", "unit": "Hz"}])):
        columns, _ = tables.run_table(run, [_evaluation(0, 2.0)], "trial")
        assert columns[-2:] == ["p0", "p1"]
        assert tables.run_table(run, [], "evaluation")[0][-3:] == ["p0", "p1", "upper_bound"]


def test_learning_curve_is_the_running_best_over_evaluations() -> None:
    evs = [_evaluation(2, 0.5), _evaluation(0, 1.0), _evaluation(1, None, "failed"),
           _evaluation(3, 3.0), _evaluation(4, None, "pending"), _evaluation(5, -math.inf)]
    assert tables.learning_curve(evs) == [(1, 1.0), (2, 1.0), (3, 1.0), (4, 3.0), (5, 3.0)]
    assert tables.learning_curve([_evaluation(0, None, "failed")]) == []


def test_held_out_rows_number_the_trials_of_each_held_out_evaluation() -> None:
    from modgait.protocol.tables import HELD_OUT_COLUMNS, held_out_rows

    vector = {"rank": 1, "evaluation_id": "e", "index": 4, "fitness": 2.0, "score": 1.5, "evaluations": ["h0", "h1"],
              "scores": [1.0, 2.0], "trials": [1.0, 3.0, 2.0, 4.0], "trial_seeds": [10, 11, 12, 13]}
    rows = list(held_out_rows([{"id": "v", "run_id": "r", "trials_per_evaluation": 2, "vectors": [vector]}]))
    assert all(tuple(row) == HELD_OUT_COLUMNS for row in rows)
    assert [(r["held_out_evaluation_id"], r["held_out_evaluation_fitness"], r["trial"], r["seed"]) for r in rows] == [
        ("h0", 1.0, 0, 10), ("h0", 1.0, 1, 11), ("h1", 2.0, 0, 12), ("h1", 2.0, 1, 13)]
    assert {r["problem_patch"] for r in rows} == {"{}"}
    rough = {"id": "w", "run_id": "r", "trials_per_evaluation": 2, "vectors": [vector],
             "problem_patch": {"sim": {"terrain": {"type": "rough", "height_m": 0.025}}}}
    assert {r["problem_patch"] for r in held_out_rows([rough])} == {
        '{"sim": {"terrain": {"height_m": 0.025, "type": "rough"}}}'}
