"""The report's statistical tests of the report's claims: each claim's families of
Mann-Whitney tests (Holm over the planned family), their verdict lines and the speed goal
past the report. The section "The report's claims, tested" of experiments/results.md; render.py
places it, the data and helpers come from data.py."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from modgait.experiment.aggregate import CellStats
from modgait.experiment.grid import METHODS
from modgait.experiment.quotes import REPORT_CLAIMS
from modgait.experiment.report.data import (
    SPEED_TARGET_BL_S,
    ReportData,
    find_cell,
    grid_complete,
    grid_runs,
    problem_dimension,
    speed,
)
from modgait.experiment.stats import ALPHA, Comparison, compare, holm_family


def _values(s: CellStats | None, held: bool) -> list[float]:
    if s is None:
        return []
    return list(s.held_out) if held and len(s.held_out) == s.n else list(s.finals)


@dataclass
class _Test:
    """One verdict of a family: the claim, the two cells and their labels."""
    claim: str
    a: CellStats | None
    b: CellStats | None
    la: str
    lb: str
    measure: str | None = None  # what the values are, when not the held-out or final best
    note: str = ""  # said right after the verdict


CI_NOTE = ("*The bootstrap intervals in this list are unadjusted percentile intervals and too narrow at n = 5 a "
           "side; the verdict is the Holm-adjusted Mann-Whitney test's, not the interval's.*")


def _verdict_lines(tests: Sequence[_Test], planned: int) -> list[str]:
    return _family(tests, planned)[0]


def _not_ready(t: _Test, planned: int) -> str | None:
    """Why a test waits: a cell without a finished run, or with fewer finished seeds than
    planned (a verdict on 2 runs against 5 would change as the cell fills up)."""
    for cell, label in ((t.a, t.la), (t.b, t.lb)):
        if cell is None:
            return f"{label} has no finished run"
        if cell.n < planned:
            return f"{label}: {cell.n} of {planned} planned seeds finished"
    return None


def _family(tests: Sequence[_Test], planned: int) -> tuple[list[str], list[Comparison | None]]:
    """One line per planned test of a family (and the family's comparisons); the verdicts
    rest on the family's Holm-adjusted p, over every planned test of the list. A test runs
    once both its cells have every planned seed finished."""
    helds, cmps, waits = [], [], []
    for t in tests:
        waits.append(_not_ready(t, planned))
        if waits[-1] is not None or t.a is None or t.b is None:  # (None is never ready: for the type checker)
            helds.append(False)
            cmps.append(None)
            continue
        held = len(t.a.held_out) == t.a.n and len(t.b.held_out) == t.b.n
        helds.append(held)
        cmps.append(compare(_values(t.a, held), _values(t.b, held)))
    out = []
    family = holm_family(cmps)
    for t, held, cmp, wait in zip(tests, helds, family, waits, strict=True):
        if cmp is None:
            out.append(f"- {t.claim}: **not tested yet** ({wait}).")
            continue
        what = t.measure or ("held-out" if held else "final best")
        out.append(f"- {t.claim}: {t.la} {cmp.mean_a:.2f} m vs {t.lb} {cmp.mean_b:.2f} m ({what}) — "
                   f"**{cmp.verdict(t.la, t.lb)}** ({cmp.figures()}).{' ' + t.note if t.note else ''}")
    if any(c is not None and c.ci_low is not None for c in family):
        out += ["", CI_NOTE]
    return out, family


def _convergence_lines(data: ReportData, stats: Sequence[CellStats]) -> list[str]:
    """The simplex-converges-faster claim: evaluations to 90 % of each run's own final best."""
    ctrls = data.config.controllers
    pairs = [(find_cell(stats, c, "nm-report"), find_cell(stats, c, "ga-report")) for c in ctrls]
    planned = len(data.config.seeds)
    waits = [_not_ready(_Test(c, a, b, "nm-report", "ga-report"), planned) for c, (a, b) in zip(ctrls, pairs, strict=True)]
    cmps = holm_family([None if wait is not None or a is None or b is None else
                        compare([v for v in a.evals_to_fraction(0.9) if v is not None],
                                [v for v in b.evals_to_fraction(0.9) if v is not None])
                        for wait, (a, b) in zip(waits, pairs, strict=True)])
    out = []
    for controller, cmp, wait in zip(ctrls, cmps, waits, strict=True):
        if cmp is None:
            out.append(f"- {controller}: **not tested yet** ({wait}).")
            continue
        if not cmp.significant:
            verdict = cmp.verdict("nm-report", "ga-report")
        else:
            verdict = "nm-report needs fewer" if cmp.mean_a < cmp.mean_b else "nm-report needs more"
        out.append(f"- {controller}: nm-report {cmp.mean_a:.0f} vs ga-report {cmp.mean_b:.0f} evaluations — "
                   f"**{verdict}** ({cmp.figures('evaluations')}).")
    early = []
    for controller, (nm, _) in zip(ctrls, pairs, strict=True):
        run = next((r for r in grid_runs(data) if r.controller == controller), None)
        if nm is None or run is None:
            continue
        simplex = problem_dimension(run) + 1
        hits = [(seed, v) for seed, v in zip(nm.seeds, nm.evals_to_fraction(0.9), strict=True)
                if v is not None and v <= 2 * simplex]
        if hits:
            early.append(f"{controller}/nm-report " + ", ".join(f"seed {s} at {v}" for s, v in hits)
                         + f" (its initial simplex alone is {simplex} evaluations)")
    out += ["", "*Caveat: a run that stagnates early also reaches 90 % of its own (low) final best early, so this "
            "count measures stagnation as much as convergence; a smaller count is not by itself faster learning."
            + (f" Runs that reach it within twice their initial simplex: {'; '.join(early)}." if early else "")
            + "*"]
    if any(c is not None and c.ci_low is not None for c in cmps):
        out += ["", CI_NOTE]
    return out


def _ga_generations(data: ReportData, controller: str) -> int | None:
    """Generations of the report's GA (4n first, then 2n children each) in the controller's budget."""
    run = next((r for r in grid_runs(data) if r.controller == controller), None)
    if run is None:
        return None
    n = problem_dimension(run)
    budget = data.config.budget(controller)
    return 1 + (budget - 4 * n) // (2 * n) if budget >= 4 * n else 0


def _controller_family(data: ReportData, stats: Sequence[CellStats], method: str
                       ) -> tuple[list[str], list[Comparison | None]]:
    """The CPG against every other controller under one method, as run (held-out where every
    run has one)."""
    cpg = find_cell(stats, "cpg", method)
    return _family([_Test(f"cpg vs {c}", cpg, find_cell(stats, c, method), f"cpg/{method}", f"{c}/{method}")
                    for c in data.config.controllers if c != "cpg"], len(data.config.seeds))


def at_budget(s: CellStats | None, budget: int) -> CellStats | None:
    """The cell as if each run had stopped after `budget` evaluations: per run the best
    fitness so far then (no held-out score exists for those vectors)."""
    if s is None:
        return None
    finals = [float(np.nanmax(c[:budget])) for c in s.curves]
    return replace(s, finals=finals, final_mean=float(np.mean(finals)), held_out=[], held_out_mean=None,
                   held_out_std=None)


def _equal_budget_lines(data: ReportData, stats: Sequence[CellStats], method: str) -> list[str]:
    """The same pairs at the smallest controller budget: a larger budget must not be what
    puts a controller ahead."""
    budgets = {c: data.config.budget(c) for c in data.config.controllers}
    common = min(budgets.values())
    if len(set(budgets.values())) == 1:
        return []
    cpg = at_budget(find_cell(stats, "cpg", method), common)
    measure = f"best within {common} evaluations"
    return ["", f"*Secondary (equal budget).* The controllers' budgets differ "
            f"({', '.join(f'{c} {b}' for c, b in budgets.items())}); the same pairs at equal budget, each run's best fitness within its first {common} evaluations (not "
            "held-out: no held-out score exists for those vectors, so these values are biased upwards as the final "
            "best is, on both sides alike; one family):", "",
            *_verdict_lines([_Test(f"cpg vs {c} at {common}", cpg, at_budget(find_cell(stats, c, method), common),
                                   f"cpg/{method}", f"{c}/{method}", measure)
                             for c in data.config.controllers if c != "cpg"], len(data.config.seeds))]


def _best_cell_lines(data: ReportData, stats: Sequence[CellStats]) -> list[str]:
    """Exploratory: each controller's best complete cell, which the held-out means choose."""
    best_per: dict[str, CellStats] = {}
    for controller in data.config.controllers:
        # only complete cells compete: a cell with fewer seeds than planned could win on a lucky seed
        mine = [s for s in stats if s.controller == controller and s.n == len(data.config.seeds)
                and (s.held_out_mean or s.final_mean) is not None]
        if mine:
            best_per[controller] = max(mine, key=lambda s: (s.held_out_mean if s.held_out_mean is not None
                                                            else s.final_mean) or 0.0)
    cpg = best_per.get("cpg")
    return ["", "*Secondary, exploratory, not a test of the claim:* each controller's best complete cell (every planned seed "
            "finished) by held-out mean. The same held-out scores choose the cells and then test them, so these "
            "p-values are optimistic (one family):", "",
            *_verdict_lines([_Test(f"cpg vs {c}", cpg, best_per.get(c), f"cpg/{cpg.method}" if cpg else "cpg",
                                   f"{c}/{best_per[c].method}" if c in best_per else f"{c} (no complete cell)")
                             for c in data.config.controllers if c != "cpg"], len(data.config.seeds))]


def verdicts(data: ReportData, stats: Sequence[CellStats]) -> list[str]:
    out = ["## The report's claims, tested", "",
           "Each verdict: a two-sided Mann-Whitney U test (scipy.stats.mannwhitneyu, method \"auto\": the exact "
           "null distribution when no two of the pooled values are equal (a tie within one sample counts too) and "
           "a sample has at most 8 values, "
           "else the normal approximation with tie correction, marked \"asymptotic: tied values\" where it happens) of one value per run. Each list below "
           "is one family of tests: its p-values are adjusted by Holm's step-down method over the m planned tests "
           "of the list (m = planned: every test the grid plans for that list, run or not; a planned test whose "
           "data is still missing counts as p = 1, which is conservative), and a verdict says \"ahead\" only when "
           f"the adjusted p is below {ALPHA} (a family of one is not adjusted). Next to each test, the 95 % "
           "percentile-bootstrap interval of the difference of means (10,000 resamples, seed 0) is printed for "
           "scale only: it is not adjusted for the family and it is too narrow at n = 5 a side (the percentile "
           "bootstrap under-covers with so few values), so an interval that excludes 0 next to a \"not separated\" "
           "verdict is no contradiction: the verdict is the Holm-adjusted Mann-Whitney test's. Scores are held-out "
           "where every run of both cells has one, else the final best (said each time). With 5 runs a side the "
           "smallest possible two-sided p is 0.008, so a family of up to 6 tests can still separate cells. A test "
           "runs only once both its cells have every planned seed finished: a verdict on a partial cell would "
           "change as the cell fills up (the table shows partial cells with their n).", ""]
    ctrls = data.config.controllers
    out.append(f"**Claim: the GA ends higher than the simplex** ({REPORT_CLAIMS['ga_vs_nm']}):")
    out.append("")
    tests = []
    for c in ctrls:
        gens = _ga_generations(data, c)
        note = ""
        report_ga = {"fourier": "the report's GA took \"about 100 generations\" on Fourier (ch. 5.3.1)",
                     "lsm": "the report's LSM figure for the GA is \"6.0 after 30 generation\" (ch. 5.3.3)"}
        if c in report_ga and gens is not None:
            note = (f"At equal cost ({data.config.budget(c)} evaluations = {gens} generations of the GA), not at "
                    f"the GA's convergence: {report_ga[c]}.")
        tests.append(_Test(c, find_cell(stats, c, "ga-report"), find_cell(stats, c, "nm-report"), "ga-report", "nm-report",
                           note=note))
    out += _verdict_lines(tests, len(data.config.seeds))
    out += ["", f"**Claim: the simplex converges in fewer evaluations** ({REPORT_CLAIMS['nm_faster']}); evaluations "
            "until the best so far reached 90 % of the run's own final best:", ""]
    out += _convergence_lines(data, stats)
    out += ["", f"**Claim: the CPG learns best; Fourier and the LSM stay below it** ({REPORT_CLAIMS['cpg_best']}).",
            "", "**Primary test of this claim**, declared before the secondary ones below: the report's own method, "
            "`ga-report`, on every controller at the report's budgets, on held-out scores; the pairs are fixed in "
            "advance, so no cell is picked by the scores the test then uses (one family):", ""]
    lines, primary = _controller_family(data, stats, "ga-report")
    out += lines
    out += ["", _claim_summary(data, primary)]
    out += _equal_budget_lines(data, stats, "ga-report")
    out += _best_cell_lines(data, stats)
    ours = [m for m in data.config.methods if METHODS[m].origin == "ours"]
    baselines = [m for m in ours if m == "random"]
    base_txt = (f"; `{baselines[0]}` is not a learning variant but the baseline, a uniform random search: it is "
                f"counted in each family (m = {len(ours)}) because it is tested against the report's GA like the "
                "others, which makes the family's adjustment a little stricter for the variants"
                if baselines else "")
    out += ["", "**Past the report: our methods against the report's GA** (same controller, problem and budget; "
            f"one family per controller, over every method of ours the grid plans{base_txt}):", ""]
    for controller in ctrls:
        ref = find_cell(stats, controller, "ga-report")
        family = [_Test(f"{controller}, {m}", find_cell(stats, controller, m), ref, m, "ga-report")
                  for m in ours]
        out += _verdict_lines(family, len(data.config.seeds))
        out.append("")
    return out + [*speed_target(data, stats), ""]


def _claim_summary(data: ReportData, primary: Sequence[Comparison | None]) -> str:
    others = [c for c in data.config.controllers if c != "cpg"]
    parts, ahead = [], 0
    for controller, cmp in zip(others, primary, strict=True):
        if cmp is None or cmp.p is None:
            parts.append(f"vs {controller}: not tested yet")
            continue
        v = "cpg ahead" if cmp.significant and cmp.mean_a > cmp.mean_b else (
            f"{controller} ahead" if cmp.significant else "not separated")
        ahead += v == "cpg ahead"
        p = cmp.p_verdict
        parts.append(f"vs {controller}: {v} (p = {p:.3g}{', Holm' if cmp.family > 1 else ''})")
    if ahead == len(others):
        word = "supported"
    elif all(c is not None and c.p is not None for c in primary):
        word = "not shown"
    else:
        word = "not settled yet"
    return (f"**The claim by its primary test: {word}** ({'; '.join(parts)}). The two families that follow are "
            "**secondary**: they are reported for what they show and do not change this verdict.")


def speed_target(data: ReportData, stats: Sequence[CellStats]) -> list[str]:
    """The goal past the report (not one of its claims): a learned gait whose held-out
    mean is at least SPEED_TARGET_BL_S body lengths per second on the grid's body."""
    runs = {(r.controller, r.method): r for r in grid_runs(data)}
    speeds = [(speed(s.held_out_mean, runs[s.controller, s.method]), s)
              for s in stats if s.held_out_mean is not None and s.n == len(s.held_out)]
    head = (f"**Goal past the report: a held-out mean of at least {SPEED_TARGET_BL_S:g} body length per second** "
            f"on the {data.config.robot} (ours, not a claim of the report): ")
    if not speeds:
        return [head + "**not tested yet** (no cell has held-out scores)."]
    fastest, best = max(speeds, key=lambda x: x[0])
    met = "**met**" if fastest >= SPEED_TARGET_BL_S else "**not met**"
    beyond = f" {data.history.beyond_grid}" if data.history.beyond_grid else ""  # the data's history.json
    return [head + f"{met} by the grid{'' if grid_complete(data) else ' so far'}: the fastest cell, {best.controller}/{best.method}, "
            f"{fastest:.3f} BL/s held-out ({best.n} seeds; finished cells only)." + beyond]
