"""The held-out comparisons ``summary`` prints: the continued grid runs, point 7's methods on
one problem, and the other bodies' two-descent runs, each with its test."""

from __future__ import annotations

import itertools
import math
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from modgait.experiment.aggregate import body_lengths_per_s

# point 7's comparison: methods on one problem (the CPG with one offset for every leg), the grid's
# seeds 0-4, one budget; summary tables them and tests each pair (results.md's rule)
COMPARED = ("screened-cma-es-shared-offset", "cma-es-shared-offset", "ga-report-shared-offset",
            "cma-es-2x1440-shared-offset")
COMPARED_SEEDS = (0, 1, 2, 3, 4)
# point 7's second half: the quadruped's two-descent method run on the other bodies, each on its
# default CPG; summary tables them and pairs each run with the one it took its first descent from
OTHER_BODIES = ("cross", "snake", "hexapod")
BODY_LABEL = "cma-es-2x1440-{robot}"


def grid_run_of(r: dict[str, Any]) -> str | None:
    """The committed grid run an ``extend`` record continues (None for the others)."""
    return (r.get("reused") or {}).get("grid_run")


def mean_interval(values: Sequence[float], level: float = 0.95) -> tuple[float, float]:
    """Student's t interval of the mean of `values` (one held-out score per seed); NaN
    with fewer than two values."""
    from scipy import stats

    if len(values) < 2:
        return math.nan, math.nan
    mean, sem = statistics.fmean(values), statistics.stdev(values) / math.sqrt(len(values))
    half = float(stats.t.ppf(0.5 + level / 2, len(values) - 1)) * sem
    return mean - half, mean + half


def paired_line(after: dict[int, float], before: dict[int, float]) -> str:
    """`after` against `before` on the seeds both have: how many seeds rose, and the exact
    two-sided Wilcoxon signed-rank test of the paired differences (scipy)."""
    from scipy.stats import wilcoxon

    seeds = sorted(set(after) & set(before))
    diff = [after[s] - before[s] for s in seeds]
    if len(seeds) < 2:
        return f"{len(seeds)} seed(s) in both, not tested"
    p = float(wilcoxon(diff, alternative="two-sided").pvalue)
    return (f"higher on {sum(d > 0 for d in diff)} of {len(seeds)} seeds, mean difference "
            f"{statistics.fmean(diff):+.2f} m, Wilcoxon signed-rank two-sided p = {p:.3g}")


def held_out_cells(held: dict[int, float], problem: dict[str, Any]) -> str:
    """A held-out table row's cells: seeds, held-out score per seed, their mean, the mean's
    95 % t-interval and the mean in body lengths per second."""
    seeds = sorted(held)
    mean = statistics.fmean(held.values())
    low, high = mean_interval(list(held.values()))
    interval = "—" if math.isnan(low) else f"{low:.2f}-{high:.2f}"
    return (f"{', '.join(map(str, seeds))} | {', '.join(f'{held[s]:.2f}' for s in seeds)} | {mean:.2f} "
            f"| {interval} | {body_lengths_per_s(problem, mean):.3f}")


def extended_tables(recs: Sequence[dict[str, Any]], data: Path) -> None:
    """Grid runs continued (``extend``): each body's seeds' held-out scores at the grid's budget
    (experiments/held-out.jsonl) and at the continued one, and, where a body has two methods
    continued, the methods compared at each budget by the grid's test
    (``modgait.experiment.stats.compare``)."""
    from modgait.experiment.dataset import HELD_OUT
    from modgait.experiment.stats import compare
    from modgait.experiment.validate import read_held_out

    ext = [r for r in recs if r["kind"] == "run" and grid_run_of(r)]
    if not ext:
        return
    grid = {run: statistics.fmean(h["scores"]) for run, h in read_held_out(data / HELD_OUT).items()}
    by: dict[tuple[str, str, int], dict[int, float]] = {}
    problem: dict[str, dict[str, Any]] = {}
    for r in ext:
        problem[r["robot"]] = r["problem"]
        by.setdefault((r["robot"], r["method"], r["budget"]), {})[r["seed"]] = r["held_out"]
        by.setdefault((r["robot"], r["method"], r["reused"]["evaluations"]), {})[r["seed"]] = grid[grid_run_of(r)]
    robots = list(problem)  # in the order the records were made: the quadruped first
    order = sorted(by, key=lambda k: (robots.index(k[0]), k))
    print("\n| robot | method | budget | seeds | held-out per seed (m) | held-out mean (m) "
          "| 95 % t-interval of the mean (m) | BL/s |")
    print("|---|---|---|---|---|---|---|---|")
    for robot, method, budget in order:
        print(f"| {robot} | {method} | {budget} | {held_out_cells(by[(robot, method, budget)], problem[robot])} |")
    for robot, method, budget in order:  # each continued budget against the grid's, seed by seed
        grid_budget = min(b for r, m, b in by if (r, m) == (robot, method))
        if budget != grid_budget:
            print(f"{robot} {method}: {paired_line(by[(robot, method, budget)], by[(robot, method, grid_budget)])} "
                  f"({budget} against {grid_budget} evaluations, held-out)")
    for robot in robots:
        methods = sorted({m for r, m, _ in by if r == robot})
        for budget in sorted({b for r, _, b in by if r == robot}):
            if len(methods) == 2 and all((robot, m, budget) in by for m in methods):
                a, b = (by[(robot, m, budget)] for m in methods)
                c = compare(list(a.values()), list(b.values()))
                print(f"{robot}: {methods[0]} vs {methods[1]} at {budget} evaluations, held-out: "
                      f"{c.verdict(*methods)}; {c.figures()}")


def compared_table(recs: Sequence[dict[str, Any]]) -> None:
    """Point 7's comparison: each COMPARED label's held-out scores on COMPARED_SEEDS per
    budget, and every pair of labels tested by the grid's rule (``stats.compare``, Holm-adjusted
    over the pairs of a budget)."""
    from modgait.experiment.stats import compare, holm_family

    by: dict[tuple[int, str], dict[int, dict[str, Any]]] = {}
    for r in recs:
        if r["kind"] == "run" and r["label"] in COMPARED and r["seed"] in COMPARED_SEEDS:
            by.setdefault((r["budget"], r["label"]), {})[r["seed"]] = r
    if not by:
        return
    held = {key: {seed: r["held_out"] for seed, r in runs.items()} for key, runs in by.items()}
    print("\n| label | budget | seeds | held-out per seed (m) | held-out mean (m) "
          "| 95 % t-interval of the mean (m) | BL/s |")
    print("|---|---|---|---|---|---|---|")
    for budget, label in sorted(by, key=lambda k: (k[0], COMPARED.index(k[1]))):
        problem = next(iter(by[(budget, label)].values()))["problem"]
        print(f"| {label} | {budget} | {held_out_cells(held[(budget, label)], problem)} |")
    for label in COMPARED:  # a label's runs at a larger budget continue its runs at the smaller (--reuse)
        budgets = sorted(b for b, lab in by if lab == label)
        for low, high in itertools.pairwise(budgets):
            print(f"{label} at {high} against {low} evaluations, held-out, paired by seed: "
                  f"{paired_line(held[(high, label)], held[(low, label)])}")
    for budget in sorted({b for b, _ in by}):
        # every pair of one budget is one family: each verdict on its Holm-adjusted p; a label
        # without all COMPARED_SEEDS at this budget is not tested (a test needs the 5 seeds)
        labels = [lab for lab in COMPARED if len(held.get((budget, lab), {})) == len(COMPARED_SEEDS)]
        for lab in COMPARED:
            if (budget, lab) in held and lab not in labels:
                print(f"{lab} at {budget} evaluations: {len(held[(budget, lab)])} of {len(COMPARED_SEEDS)} seeds, "
                      "not tested")
        pairs = [(a, b) for i, a in enumerate(labels) for b in labels[i + 1:]]
        if not pairs:
            continue
        family = holm_family([compare(list(held[(budget, a)].values()), list(held[(budget, b)].values()))
                              for a, b in pairs])
        for (a, b), c in zip(pairs, family, strict=True):
            assert c is not None
            print(f"{a} vs {b} at {budget} evaluations, held-out: {c.verdict(a, b)}; {c.figures()}")


def bodies_table(recs: Sequence[dict[str, Any]]) -> None:
    """Point 7's second half: each other body's BODY_LABEL runs, their held-out scores per
    seed, and the runs paired by seed with the runs their first descents were reused from
    (``reused``: from_label at from_budget), so what the second descents bought is tested."""
    labels = {BODY_LABEL.format(robot=robot): robot for robot in OTHER_BODIES}
    by: dict[tuple[str, int], dict[int, dict[str, Any]]] = {}
    for r in recs:
        if r["kind"] == "run" and r["label"] in labels:
            by.setdefault((labels[r["label"]], r["budget"]), {})[r["seed"]] = r
    if not by:
        return
    print("\n| robot | label | budget | seeds | held-out per seed (m) | held-out mean (m) "
          "| 95 % t-interval of the mean (m) | BL/s |")
    print("|---|---|---|---|---|---|---|---|")
    order = sorted(by, key=lambda k: (OTHER_BODIES.index(k[0]), k[1]))
    for robot, budget in order:
        runs = by[(robot, budget)]
        held = {seed: r["held_out"] for seed, r in runs.items()}
        label = BODY_LABEL.format(robot=robot)
        print(f"| {robot} | {label} | {budget} | {held_out_cells(held, next(iter(runs.values()))['problem'])} |")
    for robot, budget in order:
        sources = {(r["reused"]["from_label"], r["reused"]["from_budget"])
                   for r in by[(robot, budget)].values() if r.get("reused")}
        for source, source_budget in sorted(sources):
            before = {r["seed"]: r["held_out"] for r in recs if r["kind"] == "run" and r["label"] == source
                      and r["budget"] == source_budget and r.get("robot") == robot}
            after = {seed: r["held_out"] for seed, r in by[(robot, budget)].items()
                     if (r.get("reused") or {}).get("from_label") == source}
            print(f"{robot}: {BODY_LABEL.format(robot=robot)} at {budget} against {source} at {source_budget} "
                  f"evaluations (its first descents' source), held-out, paired by seed: {paired_line(after, before)}")
