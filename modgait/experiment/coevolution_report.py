"""A study page's co-evolution section: every arm's held-out speed of each seed's best body.

An arm is a co-evolution method (its best body per seed: the umbrella's best body run's
brain) or a fixed-body cell (its run's best vector per seed), at one problem and budget. Per
held-out ground: each arm's bodies' module limit (equal module budget), evaluations used, the
held-out speed in m/s and in body lengths per second (``aggregate.body_lengths_per_s``: the
body's largest horizontal extent at rest, the presets' rule, applied to each evolved body)
with 95 % t-intervals over seeds, and Mann-Whitney U verdicts of every co-evolved arm against
every fixed one, Holm-adjusted over that family (``stats``). Then the issue's target on the
first ground: the best co-evolved arm at least 15 % faster than the best fixed one, "met"
only when the co-evolved interval's low end clears 1.15 x the fixed interval's high end.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from modgait.experiment import dataset
from modgait.experiment.coevolution_data import UMBRELLA
from modgait.experiment.stats import compare, holm_family, t_interval
from modgait.experiment.study_report import (  # the study page's own, at 3 digits here
    _fmt,
    _interval,
    _mean,
)

TARGET = 1.15  # issue 34: a co-evolved body beats the best preset's held-out speed by >= 15 %


@dataclass
class Arm:
    """One arm: per seed the run whose best vector stands for it (a fixed-body run, or a
    co-evolution's best body run) and the evaluations it used."""

    label: str
    coevolved: bool
    max_modules: int
    loop: str = ""  # a co-evolved arm's outer loop
    seeds: list[int] = field(default_factory=list)
    runs: list[dataset.Run | None] = field(default_factory=list)  # None: no finished best body yet
    evaluations: list[int] = field(default_factory=list)

    def metres(self, ground: str) -> list[tuple[int, dataset.Run, float]]:
        from modgait.experiment.study_report import ground_mean

        return [(seed, run, m) for seed, run in zip(self.seeds, self.runs, strict=True)
                if run is not None and run.finished and (m := ground_mean(run, ground)) is not None]

    def speeds(self, ground: str) -> list[float]:
        """Held-out speed (m/s) of each seed's best body on `ground`."""
        return [m / _duration(run) for _, run, m in self.metres(ground)]

    def body_lengths(self, ground: str) -> list[float]:
        from modgait.experiment.study_report import in_body_lengths

        return [v for _, run, m in self.metres(ground) if (v := in_body_lengths(run, m)) is not None]


def _duration(run: dataset.Run) -> float:
    return float(run.problem["sim"]["duration_s"])


def _modules(problem: dict[str, Any]) -> int:
    from modgait.sim.problem import parse_problem

    return len(parse_problem(problem).layout.modules)


def _loop_max_modules(config: dict[str, Any]) -> int:
    from modgait.taskmanager.coevolution import LOOPS

    return int(LOOPS[config["loop"]].options_model.model_validate(config["loop_options"]).max_modules)


def arms(study: dict[str, Any], runs: list[dataset.Run], metas: list[dict[str, Any]]) -> list[Arm]:
    """The co-evolved arms (study method order) then the fixed-body ones (problem order)."""
    by_name = {r.name: r for r in runs}
    umbrellas = [m for m in metas if m.get("kind") == UMBRELLA]
    out: list[Arm] = []
    for method in study["methods"]:
        for problem in study["problems"]:
            for budget in sorted({m["budget"] for m in umbrellas if (m["method"], m["tag"]) == (method, problem)}):
                mine = sorted((m for m in umbrellas if (m["method"], m["tag"], m["budget"]) == (method, problem, budget)),
                              key=lambda m: m["seed"])
                config = mine[0]["coevolution"]["config"]
                arm = Arm(f"{method} on {problem}, {budget} evaluations", True, _loop_max_modules(config),
                          loop=config["loop"])
                for meta in mine:
                    best = meta["coevolution"]["best_body"]
                    arm.seeds.append(int(meta["seed"]))
                    arm.runs.append(by_name.get(best) if best and meta["status"] == "finished" else None)
                    arm.evaluations.append(int(meta["coevolution"]["evaluations"]))
                out.append(arm)
    fixed = [r for r in runs if r.kind == "study"]
    for problem in study["problems"]:
        for method in study["methods"]:
            for budget in sorted({r.budget for r in fixed if (r.tag, r.method) == (problem, method)}):
                mine = sorted((r for r in fixed if (r.tag, r.method, r.budget) == (problem, method, budget)),
                              key=lambda r: r.seed)
                arm = Arm(f"{method} on {problem}, {budget} evaluations", False, _modules(mine[0].problem))
                arm.seeds = [r.seed for r in mine]
                arm.runs = list(mine)
                arm.evaluations = [r.done for r in mine]
                out.append(arm)
    return out


def _arm_rows(all_arms: list[Arm], ground: str, n_seeds: int) -> list[str]:
    rows = ["| arm | body | bodies' modules (max) | best body's modules per seed | runs with a held-out best "
            "| evaluations used, mean | held-out speed (m/s), mean | 95 % t-interval | held-out speed (BL/s), mean "
            "| 95 % t-interval (BL/s) | per seed (m/s, BL/s) |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    from modgait.experiment.study_report import in_body_lengths

    for arm in all_arms:
        metres = arm.metres(ground)
        speeds, lengths = arm.speeds(ground), arm.body_lengths(ground)
        modules = ", ".join(f"s{seed} {_modules(run.problem)}" for seed, run in zip(arm.seeds, arm.runs, strict=True)
                            if run is not None) or "—"
        per_seed = ", ".join(f"s{seed} {m / _duration(run):.3f}, {_fmt(in_body_lengths(run, m), 3)}"
                             for seed, run, m in metres) or "—"
        used = _mean([float(e) for e in arm.evaluations])
        rows.append(f"| {arm.label} | {f'co-evolved ({arm.loop})' if arm.coevolved else 'fixed'} | {arm.max_modules} | {modules} "
                    f"| {len(metres)} of {n_seeds} | {_fmt(used, 0)} | {_fmt(_mean(speeds), 3)} | {_interval(speeds, 3)} "
                    f"| {_fmt(_mean(lengths), 3)} | {_interval(lengths, 3)} | {per_seed} |")
    return rows


def _verdicts(all_arms: list[Arm], ground: str) -> list[str]:
    pairs = [(a, b) for a in all_arms if a.coevolved for b in all_arms if not b.coevolved]
    if not pairs:
        return []
    tests = holm_family([compare(a.speeds(ground), b.speeds(ground)) if a.speeds(ground) and b.speeds(ground)
                         else None for a, b in pairs])
    lines = [f"Each co-evolved arm against each fixed one on held-out speed (m/s), Mann-Whitney U, Holm-adjusted "
             f"over the {len(pairs)} test{'s' if len(pairs) > 1 else ''} of this list:", ""]
    for (a, b), test in zip(pairs, tests, strict=True):
        said = "not tested (no held-out speeds on one side yet)" if test is None else \
            f"{test.verdict(a.label, b.label)}; {test.figures(unit='m/s')}"
        lines.append(f"- {said}")
    return [*lines, ""]


def target_lines(all_arms: list[Arm], ground: str) -> list[str]:
    """The issue's target, from the t-intervals of the best co-evolved and best fixed arms."""
    coevolved = [(m, a) for a in all_arms if a.coevolved and (m := _mean(a.speeds(ground))) is not None]
    fixed = [(m, a) for a in all_arms if not a.coevolved and (m := _mean(a.speeds(ground))) is not None]
    head = (f"**Target** (a co-evolved body at least {100 * (TARGET - 1):.0f} % faster held out than the best fixed "
            "body, at equal total evaluations):")
    if not coevolved or not fixed:
        return [head, "not met: no held-out speed of " + ("a co-evolved" if not coevolved else "a fixed") + " arm yet."]
    (co_mean, co), (fx_mean, fx) = max(coevolved, key=lambda x: x[0]), max(fixed, key=lambda x: x[0])
    co_ci, fx_ci = t_interval(co.speeds(ground)), t_interval(fx.speeds(ground))
    means = (f"the best co-evolved arm, {co.label}, {co_mean:.3f} m/s,", f"against the best fixed, {fx.label}, "
             f"{fx_mean:.3f} m/s")
    if co_ci is None or fx_ci is None:
        return [head, f"not met: {means[0]}", f"{means[1]}, but fewer than 2 seeds on one side give no interval."]
    cleared = co_ci[0] >= TARGET * fx_ci[1]
    return [head, f"{'met' if cleared else 'not met'}: {means[0]}", f"{means[1]}; the co-evolved 95 % t-interval's "
            f"low end {co_ci[0]:.3f} m/s {'clears' if cleared else 'does not clear'}",
            f"{TARGET:g} x the fixed interval's high end {fx_ci[1]:.3f} m/s = {TARGET * fx_ci[1]:.3f} m/s."]


def _umbrella_rows(metas: list[dict[str, Any]], runs: dict[str, dataset.Run], grounds: list[str]) -> list[str]:
    from modgait.experiment.study_report import ground_label, ground_mean

    rows = ["| co-evolution run | status | outer generations | bodies | evaluations | stop | best body run "
            "| its training best | " + " | ".join(f"held out on {ground_label(g)}" for g in grounds) + " |",
            "|---|---|---|---|---|---|---|---|" + "---|" * len(grounds)]
    for meta in sorted((m for m in metas if m.get("kind") == UMBRELLA), key=lambda m: m["run"]):
        co = meta["coevolution"]
        best = runs.get(co["best_body"] or "")
        held = " | ".join(_fmt(ground_mean(best, g), 2) if best is not None else "—" for g in grounds)
        rows.append(f"| {meta['run']} | {meta['status']} | {co['generations']} | {len(co['bodies'])} "
                    f"| {co['evaluations']} of {meta['budget']} | {co['stop'] or '—'} | {co['best_body'] or '—'} "
                    f"| {_fmt(co['best_fitness'], 2)} | {held} |")
    return rows


def section(study: dict[str, Any], runs: list[dataset.Run], metas: list[dict[str, Any]]) -> list[str]:
    """The page's co-evolution section (none when the study has no co-evolution cell)."""
    from modgait.experiment.study_report import ground_label, grounds_of

    if not any(m.get("kind") == UMBRELLA for m in metas):
        return []
    all_arms = arms(study, runs, metas)
    grounds = list(grounds_of(study))
    lines = ["## Co-evolution: each seed's best body, held out", "",
             "A co-evolved arm's best body per seed is its co-evolution's best body run (the highest training "
             "fitness); its brain is held out", "as a fixed-body run's best vector is. Module counts include the core; "
             "a co-evolved arm's bodies are limited to its max_modules.", ""]
    for ground in grounds:
        lines += [f"### On {ground_label(ground)}", "", *_arm_rows(all_arms, ground, len(study["seeds"])), "",
                  *_verdicts(all_arms, ground)]
    lines += [*target_lines(all_arms, grounds[0]), "", "### Co-evolution runs", "",
              *_umbrella_rows(metas, {r.name: r for r in runs}, grounds), ""]
    return lines
