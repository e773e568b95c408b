"""The section "Other bodies": the other bodies' row each, how and when their method was
chosen, and whether their gaits hold up on held-out trials."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC

from modgait.experiment.aggregate import CellStats, cell_stats
from modgait.experiment.dataset import Run
from modgait.experiment.grid import cells
from modgait.experiment.machine import parse_iso
from modgait.experiment.report.data import (
    ReportData,
    find_cell,
    fmt,
    grid_runs,
    held_out_interval,
    histories,
    plus_minus,
    speed,
)
from modgait.experiment.stats import compare


def robot_runs(data: ReportData) -> list[Run]:
    """The finished runs on the other bodies (GridConfig.robots)."""
    planned = {c.name for c in cells(data.config) if c.robot != data.config.robot}
    return [r for r in data.runs if r.name in planned and r.finished]


def robots_section(data: ReportData, grid_stats: Sequence[CellStats]) -> list[str]:
    """`grid_stats`: the quadruped grid's cells (main_table.main_stats), which the method's choice is
    weighed against."""
    c = data.config
    if not c.robots:
        return ["## Other bodies", "", "Not run in this grid: the best method on the snake, the cross and the hexapod "
                "(`GridConfig.robots`) is still to do.", ""]
    rows = ["| robot | method | n | final best (m), mean ± std | held-out (m), mean ± std | held-out 95 % interval (m) "
            "| held-out speed (BL/s) |",
            "|---|---|---|---|---|---|---|"]
    runs = robot_runs(data)
    for robot in c.robots:
        mine = [r for r in runs if r.robot == robot]
        stats = cell_stats(histories(mine))
        if not stats:
            rows.append(f"| {robot} | {c.robot_method} | 0 | — | — | — | — |")
            continue
        s = stats[0]
        rows.append(f"| {robot} | {s.method} | {s.n} | {plus_minus(s.final_mean, s.final_std)} "
                    f"| {plus_minus(s.held_out_mean, s.held_out_std) if s.held_out else '—'} "
                    f"| {held_out_interval(s)} | {fmt(speed(s.held_out_mean, mine[0]), 3)} |")
    return ["## Other bodies", "", f"`{c.robot_method}` on the CPG of each body, the CPG budget, seeds "
            f"{', '.join(map(str, c.seeds))}; speeds in that body's lengths per second; the interval is the "
            "t-interval of the held-out mean, as in the main table. "
            + _robot_method_text(data, runs, grid_stats), "", *rows, "",
            *_fragile_lines(runs, c.robots)]


def _robot_method_text(data: ReportData, runs: Sequence[Run], grid_stats: Sequence[CellStats]) -> str:
    """How and when the other bodies' method was chosen, against this grid's fastest CPG cell,
    and the controller settings the bodies ran with."""
    c = data.config

    def span(rs: Sequence[Run]) -> str:
        a = [t.astimezone(UTC) for r in rs if (t := parse_iso(r.meta.get("created_at")))]
        b = [t.astimezone(UTC) for r in rs if (t := parse_iso(r.meta.get("updated_at")))]
        if not (a and b):
            return "at unrecorded times"
        first, last = min(a), max(b)
        same_day = first.date() == last.date()
        return f"{first:%H:%M}-{last:%H:%M} UTC" if same_day else f"{first:%Y-%m-%d %H:%M} to {last:%Y-%m-%d %H:%M} UTC"

    starts = [t for r in data.runs if (t := parse_iso(r.meta.get("created_at")))]
    milestone = data.history.robot_method_chosen  # when the data's history records it
    chosen = parse_iso(milestone.at) if milestone else None
    if milestone and chosen:
        out = [f"`{c.robot_method}` was fixed as the other bodies' method when they were added to the grid plan "
               f"(`GridConfig.robot_method`, commit {milestone.commit}, {chosen:%Y-%m-%d %H:%M UTC})"
               + (", before this data's first run started, so it was not picked from this grid's results"
                  if starts and chosen < min(starts) else "")
               + f"; the body runs ran {span(runs)}."]
    else:
        out = [f"`{c.robot_method}` is the other bodies' method (`GridConfig.robot_method`); the body runs ran "
               f"{span(runs)}."]
    stats = [s for s in grid_stats if s.controller == "cpg" and s.n == len(c.seeds)
             and len(s.held_out) == s.n]
    mine = find_cell(stats, "cpg", c.robot_method)
    best = max(stats, key=lambda s: s.held_out_mean or 0.0, default=None)
    if mine is not None and best is not None and best is not mine:
        cmp = compare(best.held_out, mine.held_out)
        best_runs = [r for r in grid_runs(data) if r.controller == "cpg" and r.method == best.method]
        out.append(f"On the quadruped's CPG the fastest complete cell is `{best.method}` ({best.held_out_mean:.2f} m "
                   f"held-out, its runs {span(best_runs)}), not `{c.robot_method}` ({mine.held_out_mean:.2f} m); "
                   f"the two are not told apart by the test of the verdicts (Mann-Whitney U, two-sided p = "
                   f"{cmp.p:.2g}, n = {cmp.n_a} vs {cmp.n_b}; one test, not adjusted): neither is shown the better."
                   if cmp.p is not None and not cmp.significant else
                   f"On the quadruped's CPG the fastest complete cell is `{best.method}` ({best.held_out_mean:.2f} m "
                   f"held-out), ahead of `{c.robot_method}` ({mine.held_out_mean:.2f} m; {cmp.figures()}; one test, "
                   "not adjusted, on a cell chosen by the same scores).")
    from modgait.sim.problem import parse_problem

    # the stored problems may leave defaults out: read the ranges off the parsed controller
    controllers = [parse_problem(r.problem).controller for r in runs]
    ranges = {(ct.freq_min_hz, ct.freq_max_hz) for ct in controllers if hasattr(ct, "freq_min_hz")}
    if len(ranges) == 1 and all(hasattr(ct, "freq_min_hz") for ct in controllers):
        lo, hi = next(iter(ranges))
        won = ((data.tuning.get("controllers") or {}).get("cpg") or {}).get("settings") or {}
        whose = (", the tuning pass's winner" if (won.get("freq_min_hz"), won.get("freq_max_hz")) == (lo, hi)
                 else "")
        out.append(f"Every body runs the CPG with the frequency range tuned on the quadruped ({lo:g}-{hi:g} Hz"
                   f"{whose}), not tuned per body.")
    return " ".join(out)


FRAGILE = 0.85  # held-out mean below this fraction of the final best: say the gaits do not hold up


def _fragile_lines(runs: Sequence[Run], robots: Sequence[str]) -> list[str]:
    out = []
    for robot in robots:
        mine = [r for r in runs if r.robot == robot and r.best is not None and r.held_out_mean is not None]
        if not mine:
            continue
        final = sum(r.best for r in mine) / len(mine)  # type: ignore[misc]
        held = sum(r.held_out_mean for r in mine) / len(mine)  # type: ignore[misc]
        if held >= FRAGILE * final:
            continue
        worst = max(mine, key=lambda r: r.best - r.held_out_mean)  # type: ignore[operator]
        trials = [float(t) for r in mine for t in (r.held_out or {}).get("trial_fitness", [])]
        spread = f"; its held-out trials range {min(trials):.2f}-{max(trials):.2f} m" if trials else ""
        out.append(f"The {robot}'s gaits are fragile under the held-out perturbations: final best {final:.2f} m "
                   f"against held-out {held:.2f} m on average, seed {worst.seed} {worst.best:.2f} → "
                   f"{worst.held_out_mean:.2f} m{spread}.")
    return out + ([""] if out else [])
