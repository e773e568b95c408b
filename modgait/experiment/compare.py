"""The comparison with the report's findings (ch. 5.3), written from the measured cells:
each statement of the report is checked against the numbers and called agreeing or not."""

from __future__ import annotations

from collections.abc import Sequence

from modgait.experiment.aggregate import CellStats
from modgait.experiment.grid import GridConfig


def _cell(stats: Sequence[CellStats], controller: str, method: str) -> CellStats | None:
    return next((s for s in stats if s.controller == controller and s.method == method), None)


def _m(x: float | None) -> str:
    return "—" if x is None else f"{x:.2f}"


def _mean(values: Sequence[int | None]) -> float | None:
    known = [v for v in values if v is not None]
    return sum(known) / len(known) if known else None


def ga_vs_nm(stats: Sequence[CellStats]) -> tuple[list[str], int, int, int, int]:
    """Per controller: does GA end higher than Nelder-Mead, and does NM converge sooner
    (fewer evaluations to reach 90 % of its own final best)? Returns lines and counts."""
    lines: list[str] = []
    higher = faster = compared = compared_speed = 0
    for controller in dict.fromkeys(s.controller for s in stats):
        ga, nm = _cell(stats, controller, "ga"), _cell(stats, controller, "nelder-mead")
        if ga is None or nm is None or ga.final_mean is None or nm.final_mean is None:
            continue
        compared += 1
        higher += ga.final_mean > nm.final_mean
        speed = ""
        ga90, nm90 = _mean(ga.evals_to_fraction(0.9)), _mean(nm.evals_to_fraction(0.9))
        if ga90 is not None and nm90 is not None:
            compared_speed += 1
            faster += nm90 < ga90
            speed = f"; 90 % of its own final best after {ga90:.0f} (GA) vs {nm90:.0f} (NM) evaluations"
        lines.append(f"  - {controller}: GA {_m(ga.final_mean)} m vs NM {_m(nm.final_mean)} m{speed}")
    return lines, higher, compared, faster, compared_speed


def comparison_lines(base: Sequence[CellStats], push: Sequence[CellStats], config: GridConfig,
                     body_length_m: float) -> list[str]:
    out: list[str] = []
    lines, higher, compared, faster, compared_speed = ga_vs_nm(base)
    if compared:
        verdict = "agrees" if higher == compared else "partly agrees" if higher else "disagrees"
        out.append(f"- **GA ends higher than Nelder-Mead** (report: 5 vs 3 Fourier, 30 vs 20 CPG, 6 vs 4 LSM): "
                   f"here GA's mean final best is higher on {higher} of {compared} controllers — {verdict}.")
        out += lines
    if compared_speed:
        verdict = "agrees" if faster == compared_speed else "partly agrees" if faster else "disagrees"
        out.append(f"- **Nelder-Mead converges in fewer evaluations** (report: ~400 vs ~8000 on Fourier): NM "
                   f"reaches 90 % of its own final best sooner on {faster} of {compared_speed} controllers — "
                   f"{verdict}.")
    finals = [s for s in base if s.final_mean is not None]
    if finals:
        top = max(finals, key=lambda s: s.final_mean or 0.0)
        by_controller = {c: max((s.final_mean or 0.0) for s in finals if s.controller == c)
                         for c in dict.fromkeys(s.controller for s in finals)}
        verdict = "agrees" if (top.controller, top.method) == ("cpg", "ga") else (
            "partly agrees" if top.controller == "cpg" else "disagrees")
        out.append(f"- **GA + CPG is the best combination** (report): the best cell here is "
                   f"{top.method} + {top.controller} ({_m(top.final_mean)} m mean) — {verdict}. Best cell per "
                   "controller: " + ", ".join(f"{c} {_m(v)} m" for c, v in by_controller.items()) + ".")
        if "cpg" in by_controller:
            others = {c: v for c, v in by_controller.items() if c != "cpg"}
            if others and by_controller["cpg"] > 0:
                parts = []
                for c, v in others.items():
                    share = v / by_controller["cpg"]
                    parts.append(f"{c} {share:.0%} ({'agrees' if share < 0.9 else 'disagrees'})")
                out.append("- **Fourier and LSM stay stuck below the CPG** (report): their best cells reach "
                           + ", ".join(parts) + " of the CPG's best cell (below 90 % counted as agreeing).")
    randoms = {s.controller: s for s in base if s.method == "random"}
    if randoms:
        beaten = [f"{s.method}/{s.controller}" for s in base if s.method != "random"
                  and s.final_mean is not None and s.controller in randoms
                  and randoms[s.controller].final_mean is not None
                  and s.final_mean <= (randoms[s.controller].final_mean or 0.0)]
        out.append("- Random search (not in the report's table) is the baseline at equal budget: "
                   + (f"not beaten by {', '.join(beaten)}." if beaten else "every other method beats it."))
    out += spread_lines(finals)
    if push:
        out += push_lines(push, config, body_length_m)
    out += [
        "",
        "Why the numbers differ from the report's: its fitness scale is the distance in its own ODE "
        "world units over an unstated trial length, with budgets of 720-8000 evaluations on 8 processors "
        f"for 12 hours; here trials are {config.duration_s:g} s in pybullet with randomised heading, friction, "
        f"masses and torques, the minimum of {config.trials} trials is kept (a lucky trial does not count), "
        f"and the budget is {config.budget} evaluations per run"
        + (f" ({config.long_push[0]} in the longer push)" if config.long_push else "")
        + ". Our CPG also has learnable phase biases "
        "(12 parameters instead of the report's 9), which make the asymmetric walk this body needs reachable "
        "(docs/sim.md). At this budget a GA runs only a handful of generations (population 4n = 48 on the CPG, "
        "80 on Fourier and LSM), so every statement above is about an early stage of learning, not about "
        "converged methods.",
    ]
    return out


def spread_lines(finals: Sequence[CellStats]) -> list[str]:
    """Whether the leading cells can be told apart with this many seeds."""
    ranked = sorted((s for s in finals if s.final_mean is not None), key=lambda s: -(s.final_mean or 0.0))
    if len(ranked) < 2 or ranked[0].n < 2:
        return []
    top = ranked[0]
    close = [s for s in ranked[1:] if (top.final_mean or 0.0) - (s.final_mean or 0.0) < (top.final_std or 0.0)]
    if not close:
        return [f"- The best cell ({top.method} + {top.controller}) is ahead of every other by more than its "
                "own seed-to-seed standard deviation."]
    return [f"- **Caveat:** {len(close)} other cell(s) are within one standard deviation "
            f"({top.final_std:.2f} m) of the best cell's mean: "
            + ", ".join(f"{s.method} + {s.controller} {_m(s.final_mean)}" for s in close)
            + f". With {top.n} seeds per cell these are not separated; the ranking among them is not "
            "reliable."]


def _score(s: CellStats, held_out: bool) -> tuple[float | None, float | None]:
    return (s.held_out_mean, s.held_out_std) if held_out else (s.final_mean, s.final_std)


def push_lines(push: Sequence[CellStats], config: GridConfig, body_length_m: float) -> list[str]:
    """Per budget: the report's GA (its operators only) against the best other method on
    the push controller at that same budget. Judged on the held-out re-evaluation among
    the cells that have one for every seed (the final best is biased upwards), else on it."""
    out: list[str] = []
    suffixes = dict.fromkeys(("@" + s.method.split("@")[1]) if "@" in s.method else "" for s in push)
    for suffix in suffixes:
        group = [s for s in push if (("@" + s.method.split("@")[1]) if "@" in s.method else "") == suffix]
        report_ga = _cell(group, config.push_controllers[0], "ga-report" + suffix)
        contenders = [s for s in group if s.method != "ga-report" + suffix and s.finals]
        if report_ga is None or not report_ga.final_mean or not contenders:
            continue
        full = [s for s in contenders if len(s.held_out) == s.n]
        held = len(report_ga.held_out) == report_ga.n and bool(full)
        if held:
            contenders = full  # compare like with like
        what = "held-out distance" if held else "final best"
        ref_mean, ref_std = _score(report_ga, held)
        best = max(contenders, key=lambda s: _score(s, held)[0] or 0.0)
        mean, std = _score(best, held)
        if not ref_mean or mean is None:
            continue
        gain = mean / ref_mean
        top = max(best.finals)
        budget = suffix[1:] if suffix else str(config.budget)
        spread = max(ref_std or 0.0, std or 0.0)
        clear = mean - ref_mean > spread
        verdict = ("clearly ahead (by more than either cell's seed-to-seed standard deviation)" if clear else
                   f"not a clear win: the gap is within one standard deviation ({spread:.2f} m) with "
                   f"{min(report_ga.n, best.n)} seeds")
        out.append(
            f"- **Past the report, {budget} evaluations** (mean {what}): the report's GA (its operators only) "
            f"reaches {_m(ref_mean)} m on the {report_ga.controller} (mean of {report_ga.n}); the best other "
            f"method, {best.method}, {_m(mean)} m ({gain:.2f}x, mean of {best.n}) — {verdict}; its "
            f"best run {top:.2f} m in {config.duration_s:g} s = {top / config.duration_s / body_length_m:.3f} "
            "body lengths per second (min of its trials).")
    return out
