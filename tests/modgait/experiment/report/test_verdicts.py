"""The report's verdict machinery (modgait.experiment.report.verdicts), tested directly; the verdict
lines as they appear in the written report are tested in test_render.py."""

import numpy as np

from modgait.experiment.aggregate import CellStats
from modgait.experiment.report.verdicts import at_budget


def test_a_cell_cut_to_a_budget_keeps_each_runs_best_so_far_then():
    curves = [np.array([1.0, 3.0, 2.0, 5.0]), np.array([np.nan, 2.0, 4.0, 4.5])]
    cell = CellStats("cpg", "ga-report", [0, 1], [5.0, 4.5], 4.75, 0.35, [1, 1], 1.0, [1, 1], curves,
                     held_out=[4.9, 4.4], held_out_mean=4.65, held_out_std=0.35)
    cut = at_budget(cell, 3)
    assert cut.finals == [3.0, 4.0] and cut.final_mean == 3.5
    assert cut.held_out == [] and cut.held_out_mean is None  # no held-out score for those vectors
    assert at_budget(None, 3) is None
