"""The section "Tuning pass": the candidates, the winner by the rule, its tests, and what
the pass does not tune."""

from __future__ import annotations

import json

from modgait.experiment.grid import tuning_cells
from modgait.experiment.report.data import ReportData, fmt, grid_runs, problem_dimension
from modgait.experiment.stats import compare


def tuning_section(data: ReportData) -> list[str]:
    t = data.tuning
    tc = data.tuning_config
    out = ["## Tuning pass", "",
           f"One procedure for every controller: four candidate settings of its frequency (range) and, where it has "
           f"one, its scale parameter; each candidate runs `{tuning_cells(tc)[0].method if tuning_cells(tc) else 'random'}` "
           f"search for {tc.budget} evaluations (min of {tc.trials} trials of {tc.duration_s:g} s) on each tuning "
           f"seed {', '.join(map(str, tc.seeds))}, through the same server and workers as the grid; then each run's "
           f"best vector is scored on held-out trial seeds. Rule: {t.get('rule', '—')}. The winners are the library "
           "defaults (docs/sim.md; tests/sim/test_tuned_defaults.py pins them) and so the problem of every grid cell. "
           + _tuning_method_text(data), "",
           "| controller | candidate | settings | seeds done | final best (m), mean | held-out (m), per seed | "
           "held-out mean (m) | winner |", "|---|---|---|---|---|---|---|---|"]
    for controller, entry in (t.get("controllers") or {}).items():
        for c in entry["candidates"]:
            fb = sum(c["final_best"]) / len(c["final_best"]) if c["final_best"] else None
            out.append(f"| {controller} | `{c['tag']}` | `{json.dumps(c['settings'], sort_keys=True)}` "
                       f"| {', '.join(map(str, c['seeds']))} | {fmt(fb)} | {', '.join(f'{h:.2f}' for h in c['held_out'])} "
                       f"| {fmt(c['held_out_mean'])} | {'**yes**' if entry['winner'] == c['tag'] else ''} |")
    if not t.get("controllers"):
        out.append("| — | not run yet | | | | | | |")
    out.append("")
    for controller, entry in (t.get("controllers") or {}).items():
        win = next((c for c in entry["candidates"] if c["tag"] == entry["winner"]), None)
        if win is None:
            out.append(f"- {controller}: no winner yet (a candidate needs a held-out score on every tuning seed).")
            continue
        tests = [f"`{c['tag']}` p = {compare(win['held_out'], c['held_out']).p:.2g}" for c in entry["candidates"]
                 if c is not win and len(c["held_out"]) >= 2 and len(win["held_out"]) >= 2]
        out.append(f"- {controller}: `{win['tag']}` wins by the rule; the winner against each other candidate by the "
                   f"test of the verdicts (Mann-Whitney U, two-sided): {', '.join(tests) or 'not testable'}. "
                   + ("With two tuning seeds no p-value can fall below 0.33: the pick is the rule's, not a "
                      "demonstrated difference." if len(win["held_out"]) < 3 else ""))
    out += _tuning_limits(data)
    return out + [""]


def _tuning_method_text(data: ReportData) -> str:
    from modgait.taskmanager.optimisers import make_optimiser

    budget = data.tuning_config.budget
    dims = {r.controller: problem_dimension(r) for r in grid_runs(data)}
    per = []
    for controller, n in sorted(dims.items()):
        cma = int(make_optimiser("cma-es", n, 0, {}).state_summary()["popsize"])  # its default population
        per.append(f"{controller} (n = {n}): the report's GA would still be in its first generation "
                   f"({'exactly' if budget == 4 * n else 'less than'} one population of 4n = {4 * n}), CMA-ES "
                   f"(population {cma}) would have told {budget // cma} generations")
    return ("Random search is the tuning method: one method for every controller, with nothing to adapt that "
            "could favour one setting's landscape. It is not independent of the comparison (it is also one of the "
            f"grid's methods, `random`), and at {budget} evaluations it picks settings by the quality of random "
            "gaits, not by what the learners reach later: " + "; ".join(per) + ".")


def _tuning_limits(data: ReportData) -> list[str]:
    """Winners on the edge of their grid, and what the pass does not tune."""
    out = []
    for controller, entry in (data.tuning.get("controllers") or {}).items():
        win = next((c for c in entry["candidates"] if c["tag"] == entry["winner"]), None)
        if win is None:
            continue
        edges = []
        for key, value in sorted(win["settings"].items()):
            tried = sorted({c["settings"].get(key) for c in entry["candidates"] if key in c["settings"]})
            if len(tried) > 1 and value in (tried[0], tried[-1]):
                edges.append(f"{key} {value:g} is the {'highest' if value == tried[-1] else 'lowest'} tried "
                             f"({', '.join(f'{t:g}' for t in tried)})")
        if edges:
            out.append(f"- {controller}: the winner `{win['tag']}` sits on the edge of its tuning grid ("
                       + "; ".join(edges) + "): the best setting may lie outside the grid tried.")
    first = {r.controller: r.problem["controller"] for r in grid_runs(data)}
    untuned = []
    if "lsm" in first:
        lsm = first["lsm"]
        untuned.append(f"the LSM's `spectral_radius` ({lsm.get('spectral_radius')}) and its number of neurons "
                       f"({lsm.get('neurons')}, the report's); the reservoir itself: every LSM run uses the one random "
                       f"reservoir of `reservoir_seed` {lsm.get('reservoir_seed')}, so the LSM result rests on a single "
                       "random reservoir")
    if "fourier" in first:
        untuned.append(f"the Fourier number of harmonics ({first['fourier'].get('harmonics')}, fixed by the report's "
                       "20 parameters)")
    if "cpg" in first:
        untuned.append(f"the CPG's `convergence_gain` ({first['cpg'].get('convergence_gain')}, the report's a_r = a_x) "
                       "and `coupling_weight`, which changes the joint targets only at rounding level here (Setup)")
    if untuned:
        out.append("- **Not tuned** (library defaults, the same for every method; a limitation of the comparison): "
                   + "; ".join(untuned) + ".")
    return out
