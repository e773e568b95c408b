"""A study's page, from its exported folder alone (study.json, evaluations.jsonl.gz,
runs.json, held-out.jsonl): no server, no simulation, so the page recomputes from what is
committed and the same files always give the same bytes."""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from modgait.experiment import dataset
from modgait.experiment.stats import compare, t_interval
from modgait.experiment.study import STUDY_FILE
from modgait.experiment.validate import HELD_OUT_EVALUATIONS


def _fmt(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f}"


def _mean(values: Sequence[float]) -> float | None:
    return statistics.fmean(values) if values else None


def _method_rows(study: dict[str, Any], runs: list[dataset.Run]) -> list[str]:
    rows = ["| method | recipe | algorithm | options as stored (resolved) |", "|---|---|---|---|"]
    for name, method in study["methods"].items():
        mine = [r for r in runs if r.method == name]
        stored = mine[0].algorithm if mine else {"name": method.get("algorithm") or "?", "options": {}}
        options = json.dumps(stored.get("options") or {}, sort_keys=True)
        rows.append(f"| {name} | {method.get('recipe') or '—'} | {stored.get('name')} | `{options}` |")
    return rows


def _result_rows(study: dict[str, Any], runs: list[dataset.Run]) -> list[str]:
    rows = ["| problem | budget | method | runs finished | training best, mean | held-out mean | 95 % t-interval "
            "| held-out per seed | against the first method |", "|---|---|---|---|---|---|---|---|---|"]
    methods = list(study["methods"])
    for problem in study["problems"]:
        budgets = sorted({r.budget for r in runs if r.tag == problem})
        for budget in budgets:
            held: dict[str, list[float]] = {}
            for method in methods:
                mine = sorted((r for r in runs if (r.tag, r.budget, r.method) == (problem, budget, method)),
                              key=lambda r: r.seed)
                done = [r for r in mine if r.finished]
                best = [r.best for r in done if r.best is not None]
                scores = [r.held_out_mean for r in done if r.held_out_mean is not None]
                held[method] = scores
                ci = t_interval(scores)
                interval = "—" if ci is None else f"[{ci[0]:.2f}, {ci[1]:.2f}]"
                seeds = ", ".join(f"s{r.seed} {_fmt(r.held_out_mean)}" for r in done) or "—"
                against = "—"
                if method != methods[0] and scores and held.get(methods[0]):
                    against = compare(scores, held[methods[0]]).figures(unit="").rstrip()  # any objective's unit
                rows.append(f"| {problem} | {budget} | {method} | {len(done)} of {len(mine)} | {_fmt(_mean(best))} "
                            f"| {_fmt(_mean(scores))} | {interval} | {seeds} | {against} |")
    return rows


def render(directory: Path, command: str) -> str:
    """The page's Markdown from an exported study folder; `command` recomputes it."""
    study = json.loads((directory / STUDY_FILE).read_text())
    runs = [r for r in dataset.load(directory) if r.kind == "study"]
    name = study["name"]
    lines = [f"# Study {name}", ""]
    if study.get("description"):
        lines += [study["description"], ""]
    lines += [
        "This page is written from the files beside it alone (study.json, evaluations.jsonl.gz, runs.json,",
        "held-out.jsonl): no server, no simulation. Recompute it with",
        "",
        "```bash",
        command,
        "```",
        "",
        f"Seed{'s' if len(study['seeds']) > 1 else ''} {', '.join(str(s) for s in study['seeds'])}; "
        f"{study['trials']} trial{'s' if study['trials'] > 1 else ''} per evaluation, aggregate {study['aggregate']}.",
        f"The held-out score of a run is its best vector evaluated {HELD_OUT_EVALUATIONS} more times on trial seeds "
        "no run used,",
        "each evaluation the minimum of its trials" + (" (not the study's aggregate)" if study["aggregate"] != "min"
                                                       else "") + ".",
        "",
        "## Methods",
        "",
        *_method_rows(study, runs),
        "",
        "## Problems",
        "",
        *(f"- `{p}`: `{json.dumps(doc, sort_keys=True)}`" for p, doc in study["problems"].items()),
        "",
        "## Results (fitness; for the distance objective, metres)",
        "",
        *_result_rows(study, runs),
        "",
        "## Runs",
        "",
        "| run | status | evaluations | best | held-out mean |",
        "|---|---|---|---|---|",
        *(f"| {r.name} | {r.status} | {r.done} | {_fmt(r.best)} | {_fmt(r.held_out_mean)} |"
          for r in sorted(runs, key=lambda r: r.name)),
    ]
    return "\n".join(lines) + "\n"


def write_study_report(directory: Path, page: Path, command: str) -> Path:
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text(render(directory, command))
    return page
