import math

import numpy as np
import pytest

from modgait.experiment.aggregate import (
    RunHistory,
    best_so_far,
    body_length_m,
    cell_stats,
    evaluations_to_half_best,
    evaluations_to_reach,
    mean_std,
    parse_export_csv,
)


def test_best_so_far_skips_failed_evaluations():
    curve = best_so_far([None, 1.0, 0.5, None, 3.0, 2.0])
    assert math.isnan(curve[0])
    assert curve[1:].tolist() == [1.0, 1.0, 1.0, 3.0, 3.0]


def test_evaluations_to_reach_and_half_best():
    fitness = [0.1, 0.2, 1.1, 0.3, 2.0, 4.0]
    assert evaluations_to_reach(fitness, 1.0) == 3
    assert evaluations_to_reach(fitness, 5.0) is None
    assert evaluations_to_half_best(fitness) == 5  # half of 4.0 is first reached by the 5th (2.0)
    assert evaluations_to_half_best([-1.0, -0.5]) is None
    assert evaluations_to_half_best([None, None]) is None


def test_mean_std_uses_the_sample_standard_deviation():
    assert mean_std([1.0, 3.0]) == (2.0, pytest.approx(math.sqrt(2.0)))
    assert mean_std([5.0]) == (5.0, 0.0)
    assert mean_std([]) == (None, None)


def _h(method, seed, fitness, controller="cpg"):
    return RunHistory(f"{controller}-{method}-{seed}", controller, method, seed, fitness)


def test_cell_stats_on_synthetic_histories():
    runs = [
        _h("ga", 0, [0.0, 1.0, 2.0, 4.0]),
        _h("ga", 1, [1.0, 1.0, 3.0, 2.0]),
        _h("nelder-mead", 0, [2.0, 2.0, 2.0, 2.0]),
        _h("nelder-mead", 1, [None, 1.0, 1.0, 1.0]),
    ]
    stats = {s.method: s for s in cell_stats(runs)}
    ga, nm = stats["ga"], stats["nelder-mead"]
    assert ga.finals == [4.0, 3.0] and ga.final_mean == 3.5 and ga.final_std == pytest.approx(math.sqrt(0.5))
    assert ga.half_own == [3, 3] and ga.half_own_mean == 3.0
    assert nm.half_own == [1, 2] and nm.half_own_mean == 1.5
    # grid best 4.0: half is 2.0
    assert ga.half_grid == [3, 3] and nm.half_grid == [1, None]
    assert ga.evals_to_fraction(0.9) == [4, 3] and nm.evals_to_fraction(0.9) == [1, 2]
    mean, low, high = ga.mean_curve()
    assert mean.tolist() == [0.5, 1.0, 2.5, 3.5]
    assert low.tolist() == [0.0, 1.0, 2.0, 3.0] and high.tolist() == [1.0, 1.0, 3.0, 4.0]


def test_parse_export_csv_orders_by_index_and_drops_failed():
    text = ("evaluation_id,generation,index,status,fitness,p0\n"
            "b,0,1,failed,,0.1\n"
            "c,1,2,done,0.75,0.2\n"
            "a,0,0,done,1.5,0.3\n")
    assert parse_export_csv(text) == [1.5, None, 0.75]


def test_quadruped_body_length_is_half_a_metre():
    problem = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    assert body_length_m(problem) == pytest.approx(0.5)
    assert np.isfinite(body_length_m({**problem, "robot": {"preset": "snake"}}))


def test_learning_curves_write_a_small_png(tmp_path):
    from modgait.experiment.plots import learning_curves

    stats = cell_stats([_h("ga", 0, [0.0, 1.0, 2.0]), _h("ga", 1, [1.0, 1.0, 3.0]),
                        _h("cma-es@720", 0, [0.5, 2.5, 2.5, 4.0])])
    out = learning_curves("cpg", stats, tmp_path / "c.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and 5_000 < len(data) < 200_000


def test_busy_seconds_counts_overlaps_once_and_skips_pauses():
    from modgait.experiment.aggregate import busy_seconds

    assert busy_seconds([(0, 10), (5, 15), (12, 14), (100, 110)]) == 25.0
    assert busy_seconds([]) == 0.0
