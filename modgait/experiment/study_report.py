"""A study's page, from its exported folder alone (study.json, evaluations.jsonl.gz,
runs.json, held-out.jsonl): no server, no simulation, so the page recomputes from what is
committed and the same files always give the same bytes.

Per problem x budget x method and per held-out ground: the runs finished, the mean training
best, the held-out mean with its 95 % t-interval (in the fitness's unit and, for a distance,
in body lengths per second: ``aggregate.body_lengths_per_s``), each seed's score, and a
Mann-Whitney U verdict against the block's first method, Holm-adjusted over the block
(``stats``). With two grounds or more, each run's retention: its held-out speed on a ground
over that on the first ground (rough / flat), with its interval per cell."""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from modgait.experiment import dataset
from modgait.experiment.stats import compare, holm_family, t_interval
from modgait.experiment.study import OWN, STUDY_FILE
from modgait.experiment.validate import HELD_OUT_EVALUATIONS

Block = tuple[str, int, list[tuple[str, list[dataset.Run]]]]  # problem, budget, (method, its runs by seed)


def _fmt(value: float | None, digits: int = 2) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _interval(values: Sequence[float], digits: int = 2) -> str:
    ci = t_interval(values)
    return "—" if ci is None else f"[{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"


def _mean(values: Sequence[float]) -> float | None:
    return statistics.fmean(values) if values else None


def grounds_of(study: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The study's held-out grounds (name -> problem patch); ``{OWN: {}}`` without any."""
    return study.get("held_out") or {OWN: {}}


def ground_label(ground: str) -> str:
    return "its own problem" if ground == OWN else ground


def ground_mean(run: dataset.Run, ground: str) -> float | None:
    """The run's held-out score on `ground`: the mean of its held-out evaluations there."""
    record = run.held_out or {}
    scores = (record.get("grounds") or {}).get(ground, {}).get("scores") if ground != OWN else record.get("scores")
    return statistics.fmean(scores) if scores else None


def in_body_lengths(run: dataset.Run, metres: float | None) -> float | None:
    """A distance of one trial of the run's problem as a speed in its body lengths per second;
    None for a fitness that is no distance (a benchmark, another objective)."""
    from modgait.experiment.aggregate import body_lengths_per_s
    from modgait.sim.problem import stored_fitness_unit

    if metres is None or run.problem.get("kind") != "locomotion" or stored_fitness_unit(run.problem) != "m":
        return None
    return body_lengths_per_s(run.problem, metres)


def retention(run: dataset.Run, ground: str, reference: str) -> float | None:
    """Held-out speed on `ground` over that on `reference` (the same trial duration: the
    ratio of the distances); None without both or with no forward speed on `reference`."""
    on, ref = ground_mean(run, ground), ground_mean(run, reference)
    return None if on is None or ref is None or ref <= 0 else on / ref


def _blocks(study: dict[str, Any], runs: list[dataset.Run]) -> list[Block]:
    """Per problem (study order) and budget (ascending), the methods (study order) that have runs."""
    out: list[Block] = []
    for problem in study["problems"]:
        for budget in sorted({r.budget for r in runs if r.tag == problem}):
            methods = []
            for method in study["methods"]:
                mine = sorted((r for r in runs if (r.tag, r.budget, r.method) == (problem, budget, method)),
                              key=lambda r: r.seed)
                if mine:
                    methods.append((method, mine))
            out.append((problem, budget, methods))
    return out


def _method_rows(study: dict[str, Any], runs: list[dataset.Run]) -> list[str]:
    rows = ["| method | recipe | algorithm | budgets | problems | options as stored (resolved) |",
            "|---|---|---|---|---|---|"]
    for name, method in study["methods"].items():
        if method.get("coevolve"):
            coevolve = method["coevolve"]
            problems = ", ".join(method.get("problems") or study["problems"])
            budgets = ", ".join(str(b) for b in method.get("budgets") or study.get("budgets") or [])
            rows.append(f"| {name} | — | co-evolution {coevolve['loop']} (every body's brain by cma-es) | {budgets} "
                        f"| {problems} | `{json.dumps(coevolve, sort_keys=True)}` |")
            continue
        mine = [r for r in runs if r.method == name]
        stored = mine[0].algorithm if mine else {"name": method.get("algorithm") or "?", "options": {}}
        options = json.dumps(stored.get("options") or {}, sort_keys=True)
        budgets = ", ".join(str(b) for b in method.get("budgets") or study.get("budgets") or []) or "the recipe's"
        problems = ", ".join(method.get("problems") or study["problems"])
        rows.append(f"| {name} | {method.get('recipe') or '—'} | {stored.get('name')} | {budgets} | {problems} "
                    f"| `{options}` |")
    return rows


def _held_out_rows(study: dict[str, Any], blocks: list[Block], ground: str, unit: str) -> list[str]:
    """One row per method of each block; the speed columns only when the fitness is a distance."""
    speed = unit == " (m)"
    rows = [f"| problem | budget | method | runs finished | training best, mean | held out | held-out mean{unit} "
            "| 95 % t-interval " + ("| held-out speed (BL/s) | 95 % t-interval (BL/s) " if speed else "")
            + "| held-out per seed | against the block's first method (Mann-Whitney U, Holm-adjusted over the block) |",
            "|---|---|---|---|---|---|---|---|" + ("---|---|" if speed else "") + "---|---|"]
    n_seeds = len(study["seeds"])
    for problem, budget, methods in blocks:
        done = {m: [r for r in mine if r.finished] for m, mine in methods}
        scores = {m: [s for r in done[m] if (s := ground_mean(r, ground)) is not None] for m, _ in methods}
        reference = methods[0][0]
        tests = holm_family([compare(scores[m], scores[reference]) if scores[m] and scores[reference] else None
                             for m, _ in methods[1:]])
        for k, (method, _mine) in enumerate(methods):
            held = [r for r in done[method] if ground_mean(r, ground) is not None]
            speeds = [v for r in held if (v := in_body_lengths(r, ground_mean(r, ground))) is not None]
            best = [r.best for r in done[method] if r.best is not None]
            seeds = ", ".join(f"s{r.seed} {_fmt(ground_mean(r, ground))}" for r in held) or "—"
            test = tests[k - 1] if k else None
            against = ("—" if test is None else
                       f"{test.verdict(method, reference)}; {test.figures(unit=unit.strip(' ()')).rstrip()}")
            speeds_cells = f"| {_fmt(_mean(speeds), 3)} | {_interval(speeds, 3)} " if speed else ""
            rows.append(f"| {problem} | {budget} | {method} | {len(done[method])} of {n_seeds} | {_fmt(_mean(best))} "
                        f"| {len(held)} | {_fmt(_mean(scores[method]))} | {_interval(scores[method])} "
                        f"{speeds_cells}| {seeds} | {against} |")
    return rows


def _retention_rows(blocks: list[Block], ground: str, reference: str) -> list[str]:
    rows = ["| problem | budget | method | runs | retention, mean | 95 % t-interval | per seed |", "|---|---|---|---|---|---|---|"]
    for problem, budget, methods in blocks:
        for method, mine in methods:
            kept = [(r.seed, v) for r in mine if r.finished and (v := retention(r, ground, reference)) is not None]
            values = [v for _, v in kept]
            per = ", ".join(f"s{seed} {_pct(v)}" for seed, v in kept) or "—"
            ci = t_interval(values)
            interval = "—" if ci is None else f"[{_pct(ci[0])}, {_pct(ci[1])}]"
            rows.append(f"| {problem} | {budget} | {method} | {len(values)} | {_pct(_mean(values))} | {interval} "
                        f"| {per} |")
    return rows


def _pct(value: float | None) -> str:
    return "—" if value is None else f"{100.0 * value:.1f} %"


def _results(study: dict[str, Any], runs: list[dataset.Run]) -> list[str]:
    blocks = _blocks(study, runs)
    units = {u for r in runs if (u := _unit(r))}
    unit = f" ({units.pop()})" if len(units) == 1 else ""
    grounds = grounds_of(study)
    lines: list[str] = []
    for ground in grounds:
        lines += [f"## Held out on {ground_label(ground)}", "", *_held_out_rows(study, blocks, ground, unit), ""]
    names = list(grounds)
    for ground in names[1:]:
        lines += [f"## Retention on {ground} ({ground} / {names[0]} held-out speed, each run's)", "",
                  *_retention_rows(blocks, ground, names[0]), ""]
    return lines


def _unit(run: dataset.Run) -> str | None:
    from modgait.sim.problem import stored_fitness_unit

    return stored_fitness_unit(run.problem)


def _held_out_note(study: dict[str, Any]) -> list[str]:
    grounds = grounds_of(study)
    own = list(grounds) == [OWN]
    lines = [f"The held-out score of a run is its best vector evaluated {HELD_OUT_EVALUATIONS} more times by the "
             "server's workers " + ("on its own problem," if own else "on each held-out ground below,"),
             "on trial seeds no run used" + ("" if own else " (the same seeds on every ground)")
             + f", each evaluation the study's aggregate ({study['aggregate']}) of its trials;",
             "the scores are stored with the run as its validation. A speed in body lengths per second (BL/s) is",
             "the held-out distance / the trial's duration / the body's largest horizontal extent at rest.", ""]
    if not own:
        lines += ["Held-out grounds, each a patch merged into the run's problem:", ""]
        lines += [f"- `{g}`: `{json.dumps(p, sort_keys=True)}`" for g, p in grounds.items()] + [""]
    return lines


def render(directory: Path, command: str) -> str:
    """The page's Markdown from an exported study folder; `command` recomputes it."""
    from modgait.experiment.coevolution_report import section

    study = json.loads((directory / STUDY_FILE).read_text())
    loaded = dataset.load(directory)
    runs = [r for r in loaded if r.kind == "study"]
    grounds = grounds_of(study)
    lines = [f"# Study {study['name']}", ""]
    if study.get("description"):
        lines += [study["description"], ""]
    lines += [
        "This page is written from the files beside it alone (study.json, evaluations.jsonl.gz, runs.json,",
        "held-out.jsonl): no server, no simulation. Recompute it with",
        "", "```bash", command, "```", "",
        f"Seed{'s' if len(study['seeds']) > 1 else ''} {', '.join(str(s) for s in study['seeds'])}; "
        f"{study['trials']} trial{'s' if study['trials'] > 1 else ''} per evaluation, aggregate {study['aggregate']}.",
        *_held_out_note(study),
        "## Methods", "", *_method_rows(study, runs), "",
        "## Problems", "",
        *(f"- `{p}`: `{json.dumps(doc, sort_keys=True)}`" for p, doc in study["problems"].items()), "",
        *_results(study, runs),
        *section(study, loaded, dataset.read_meta(directory).get("runs", [])),
        "## Runs", "",
        "| run | status | evaluations | best | " + " | ".join(f"held-out on {ground_label(g)}" for g in grounds) + " |",
        "|---|---|---|---|" + "---|" * len(grounds),
        *(f"| {r.name} | {r.status} | {r.done} | {_fmt(r.best)} | "
          + " | ".join(_fmt(ground_mean(r, g)) for g in grounds) + " |" for r in sorted(runs, key=lambda r: r.name)),
    ]
    return "\n".join(lines) + "\n"


def write_study_report(directory: Path, page: Path, command: str) -> Path:
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text(render(directory, command))
    return page
