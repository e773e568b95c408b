"""The comparison with the report's findings (ch. 5.3), written from the measured cells:
each statement of the report is checked against the numbers and called agreeing or not."""

from __future__ import annotations

from collections.abc import Sequence

from taskmanager.experiment.aggregate import CellStats
from taskmanager.experiment.grid import GridConfig


def _cell(stats: Sequence[CellStats], controller: str, method: str) -> CellStats | None:
    return next((s for s in stats if s.controller == controller and s.method == method), None)


def _m(x: float | None) -> str:
    return "—" if x is None else f"{x:.2f}"


def ga_vs_nm(stats: Sequence[CellStats]) -> tuple[list[str], int, int, int, int]:
    """Per controller: does GA end higher than Nelder-Mead, and does NM need fewer
    evaluations to reach half its own best? Returns lines and counts."""
    lines: list[str] = []
    higher = faster = compared = compared_speed = 0
    for controller in dict.fromkeys(s.controller for s in stats):
        ga, nm = _cell(stats, controller, "ga"), _cell(stats, controller, "nelder-mead")
        if ga is None or nm is None or ga.final_mean is None or nm.final_mean is None:
            continue
        compared += 1
        higher += ga.final_mean > nm.final_mean
        speed = ""
        if ga.half_own_mean is not None and nm.half_own_mean is not None:
            compared_speed += 1
            faster += nm.half_own_mean < ga.half_own_mean
            speed = (f"; half of its own best after {ga.half_own_mean:.0f} (GA) vs "
                     f"{nm.half_own_mean:.0f} (NM) evaluations")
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
        out.append(f"- **Nelder-Mead needs fewer evaluations** (report: ~400 vs ~8000 on Fourier): NM reaches half "
                   f"of its own best sooner on {faster} of {compared_speed} controllers — {verdict}.")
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
            if others:
                ratio = ", ".join(f"{c} {v / by_controller['cpg']:.0%}" if by_controller["cpg"] > 0 else f"{c} —"
                                  for c, v in others.items())
                out.append(f"- **Fourier and LSM stay stuck below the CPG** (report): their best cells reach "
                           f"{ratio} of the CPG's best cell.")
    randoms = {s.controller: s for s in base if s.method == "random"}
    if randoms:
        beaten = [f"{s.method}/{s.controller}" for s in base if s.method != "random"
                  and s.final_mean is not None and s.controller in randoms
                  and randoms[s.controller].final_mean is not None
                  and s.final_mean <= (randoms[s.controller].final_mean or 0.0)]
        out.append("- Random search (not in the report's table) is the baseline at equal budget: "
                   + (f"not beaten by {', '.join(beaten)}." if beaten else "every other method beats it."))
    if push:
        out += push_lines(push, config, body_length_m)
    out += [
        "",
        "Why absolute numbers differ from the report's: its fitness scale is the distance in its own ODE "
        "world units over an unstated trial length, with budgets of 720-8000 evaluations on 8 processors "
        f"for 12 hours; here trials are {config.duration_s:g} s in pybullet with randomised heading, friction, "
        f"masses and torques, the minimum of {config.trials} trials is kept (a lucky trial does not count), "
        f"and the budget is {config.budget} evaluations per run. Our CPG also has learnable phase biases "
        "(12 parameters instead of the report's 9), which make the asymmetric walk this body needs reachable "
        "(docs/sim.md). With so few generations the GA is far from converged, which favours methods that "
        "climb early (Nelder-Mead, CMA-ES); the statements above are about this budget only.",
    ]
    return out


def push_lines(push: Sequence[CellStats], config: GridConfig, body_length_m: float) -> list[str]:
    """The report's GA (its operators only) against every other method on the push controller."""
    report_ga = _cell(push, config.push_controllers[0], "ga-report")
    contenders = [s for s in push if s.method != "ga-report" and s.finals]
    if report_ga is None or not report_ga.final_mean or not contenders:
        return []
    best = max(contenders, key=lambda s: s.final_mean or 0.0)
    gain = (best.final_mean or 0.0) / report_ga.final_mean
    top = max(best.finals)
    return [f"- **Past the report:** under the same budget the report's GA (its operators only) reaches "
            f"{_m(report_ga.final_mean)} m on the {report_ga.controller} (mean of {report_ga.n}); the best method "
            f"here, {best.method}, {_m(best.final_mean)} m ({gain:.2f}x); its best run {top:.2f} m in "
            f"{config.duration_s:g} s = {top / config.duration_s / body_length_m:.3f} body lengths per second."]
