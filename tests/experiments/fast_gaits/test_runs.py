"""experiments/fast_gaits/runs.py: the keys every run record shares."""

from __future__ import annotations

from experiments.fast_gaits import common, runs


def test_a_run_record_says_when_it_was_made() -> None:
    out = runs.run_outcome(common.quadruped_problem({"type": "cpg"}), [1.0, 2.0], 2.0, [0.0], [7],
                              [5.0, 6.0, 7.0], 3, 1_700_000_000.0)
    assert out["started_utc"] == "2023-11-14T22:13:20+00:00"
    assert out["finished_utc"] > out["started_utc"] and out["held_out"] == 5.0 and out["held_out_bl_s"] == 0.5
