"""The section "Final best and held-out scores": the grid's cells in the planned order and
their table."""

from __future__ import annotations

from collections.abc import Sequence

from modgait.experiment.aggregate import CellStats, cell_stats
from modgait.experiment.grid import METHODS
from modgait.experiment.report.data import (
    ReportData,
    fmt,
    grid_runs,
    held_out_interval,
    histories,
    mean_of_known,
    plus_minus,
    speed,
)


def main_stats(data: ReportData) -> list[CellStats]:
    order = {(c, m): k for k, (c, m) in enumerate((c, m) for c in data.config.controllers
                                                  for m in data.config.methods)}
    stats = cell_stats(histories(grid_runs(data)))
    return sorted(stats, key=lambda s: order.get((s.controller, s.method), len(order)))


def main_table(data: ReportData, stats: Sequence[CellStats]) -> list[str]:
    first = {r.controller: r for r in grid_runs(data)}
    rows = ["| controller | method | origin | n | final best (m), mean ± std | min … max | held-out (m), mean ± std "
            "| held-out 95 % interval (m) | held-out speed (BL/s) | evals to 90 % of own final best, mean (per seed) |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for s in stats:
        bls = speed(s.held_out_mean, first[s.controller]) if s.controller in first else None
        e90 = s.evals_to_fraction(0.9)
        rows.append(
            f"| {s.controller} | {s.method} | {METHODS[s.method].origin} | {s.n} "
            f"| {plus_minus(s.final_mean, s.final_std if s.n > 1 else None)} "
            f"| {fmt(min(s.finals) if s.finals else None)} … {fmt(max(s.finals) if s.finals else None)} "
            f"| {plus_minus(s.held_out_mean, s.held_out_std if len(s.held_out) > 1 else None) if s.held_out else '—'} "
            f"| {held_out_interval(s)} "
            f"| {fmt(bls, 3)} "
            f"| {fmt(mean_of_known(e90), 0)} ({', '.join('—' if v is None else str(v) for v in e90)}) |")
    return ["## Final best and held-out scores", "",
            "*Final best* = each run's best `fitness` (the min of its trials); the cell's mean is the mean over "
            "its runs of that value. *Held-out* = that best vector evaluated again 3 times on trial seeds no run "
            "used, each the min of 3 trials; per run the mean, then mean ± std over the cell's runs (the final "
            "best is the luckiest of hundreds of noisy evaluations and biased upwards; the held-out score is not). "
            "*Held-out 95 % interval* = the t-interval of that mean (Student's t on the cell's runs, n − 1 degrees "
            "of freedom; it assumes their held-out scores roughly normal, which 5 runs cannot check). "
            "*Speed* = held-out mean / trial length / body length. *Evals to 90 %* = evaluations until the run's best "
            "so far reached 90 % of its own final best: a run that stagnates early on a low best also gets a small "
            "count, so the column measures stagnation as much as convergence (see the caveat under its test). "
            "Only finished runs count; the "
            "[status](#status-of-the-grid) says which are missing.", "", *rows, ""]
