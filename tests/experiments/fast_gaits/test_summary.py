"""experiments/fast_gaits/summary.py: the optimiser tables ``summary`` prints."""

from __future__ import annotations

import pytest

from experiments.fast_gaits import reuse, summary


def test_a_screened_runs_stages_are_tabled(capsys: pytest.CaptureFixture[str]) -> None:
    fitness = [1.0, 5.0, 2.0, 6.0, 7.0, 3.0, 9.0, 8.0]  # descent 0-2, screen 3-5, refinement 6-7
    rec = {"kind": "run", "label": "s", "seed": 3, "budget": 8, "held_out": 8.5, "fitness": fitness,
           "algorithm": {"name": "screened-cma-es"}, "optimiser": {"stage_starts": {"descent": 0, "screen": 3, "refine": 6}}}
    summary.stages_table([rec, {**rec, "algorithm": {"name": "cma-es"}}])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| s |")]
    assert rows == ["| s | 3 | 8 | 5.00 | 7.00 | 2 of 3 | 9.00 | 8.50 |"]
    cut = {**rec, "fitness": fitness[:5], "optimiser": {"stage_starts": {"descent": 0, "screen": 3}}}
    summary.stages_table([cut])  # a budget that ends inside the screen: no refinement
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| s |")]
    assert rows == ["| s | 3 | 8 | 5.00 | 7.00 | 2 of 2 | — | 8.50 |"]


def test_the_wall_column_says_how_a_reuse_on_another_cpu_was_checked() -> None:
    same = {"wall_s": 300.4, "reused": {"evaluations": 1440, "from_line": 103, "verified_evaluations": 18,
                                        "resimulated_equal": 18, "best_vector_max_abs_diff": 0.0}}
    assert summary._wall(same) == "300 (evaluations 1-1440 reused from line 103, its last 18 re-simulated to check)"
    other = {**same, "reused": {**same["reused"], "resimulated_equal": 0, "best_vector_max_abs_diff": 7.5e-15}}
    assert summary._wall(other) == ("300 (evaluations 1-1440 reused from line 103, asks within 7.5e-15 of the "
                                       "source's best vector; its last 18 re-simulated, 0 bit for bit)")


def test_each_descent_of_a_restarting_run_is_tabled(capsys: pytest.CaptureFixture[str]) -> None:
    run = {"kind": "run", "label": "two-descents", "seed": 0, "budget": 6, "algorithm": {"name": "cma-es"},
           "fitness": [1.0, 2.0, 5.0, 4.0, 5.0, 0.0], "optimiser": {"restarted_at": [3]}, "held_out": 4.5}
    plain = {**run, "label": "plain", "optimiser": {"restarted_at": []}}
    summary.descents_table([run, plain])
    out = capsys.readouterr().out
    # the second descent ties the first's best: the run kept the first (a later equal one does not replace it)
    assert "| two-descents | 0 | 6 | 1-3, 4-6 | 5.00 (3), 5.00 (5) | 1 | 4.50 |" in out
    assert "| plain |" not in out  # no restart, no descents to table


def test_the_wall_column_reads_a_reuse_record_made_on_another_cpu() -> None:
    source = {"from_line": 7, "from_label": "src", "from_budget": 8, "from_options": {},
              "from_best_evaluation": 5, "from_best_params": [0.5, -0.5]}
    prefix = reuse.ReusedPrefix([float(i) for i in range(8)], source)
    for base in (0, 2, 4):  # the best (evaluation 5) asked 1e-13 off: nothing after its batch is reused
        prefix.take(base, [[0.5 + 1e-13, -0.5] if base + i == 5 else [0.1, 0.1] for i in range(2)])
    prefix.verify(lambda base, xs: [4.25, 5.0])  # contact chaos moved one of the two
    assert summary._wall({"wall_s": 9.0, "reused": prefix.record}) == (
        "9 (evaluations 1-6 reused from line 7, asks within 1e-13 of the source's best vector; its last 2 "
        "re-simulated, 1 bit for bit)")


def test_the_restarts_column_names_a_screened_runs_stages() -> None:
    record = {"optimiser": {"stage_starts": {"descent": 0, "refine": 1080, "screen": 720}}}
    assert summary._restarts(record) == "screen 720, refine 1080"  # in stage order
    assert summary._restarts({"optimiser": {"restarts": 0}}) == "none"
    assert summary._restarts({"optimiser": {"restarted_at": [1450]}}) == "1450"
    assert summary._restarts({}) == "—"  # an older record that did not keep it
