"""The section "Every run in the data": each run, where it is used or why it is left out."""

from __future__ import annotations

from collections import Counter
from datetime import UTC

from modgait.experiment.dataset import SEPARATE_SUFFIX, Run
from modgait.experiment.grid import cells, tuning_cells
from modgait.experiment.machine import parse_iso
from modgait.experiment.report.data import ReportData, fmt
from modgait.experiment.report.provenance import held_out_pool_short


def _evaluations(run: Run) -> str:
    """The run's evaluations in the data: their number, and how many were done when some were not."""
    if run.done == len(run.fitness):
        return str(run.done)
    others = Counter(s for s, f in zip(run.statuses, run.fitness, strict=True) if f is None)
    return f"{len(run.fitness)}: {run.done} done, " + ", ".join(f"{n} {s}" for s, n in sorted(others.items()))


def runs_list(data: ReportData) -> list[str]:
    used = {c.name for c in cells(data.config)} | {c.name for c in tuning_cells(data.tuning_config)}
    rows = ["| run | kind | status | evaluations | best (m) | held-out (m) | held-out pool | used in |",
            "|---|---|---|---|---|---|---|---|"]
    for r in sorted(data.runs, key=lambda r: (r.kind, r.name)):
        where = {"grid": "main table, verdicts", "headline": "headline", "tuning": "tuning table"}.get(r.kind, "")
        if r.kind == "grid" and r.robot != data.config.robot:
            where = "other bodies"
        if r.kind == "tuning" and r.seed not in data.tuning_config.seeds:
            where = (f"**left out**: seed {r.seed} is not one of the tuning pass's seeds "
                     f"({', '.join(map(str, data.tuning_config.seeds))}; see below the table)")
        elif r.name not in used:
            where = "**left out**: not in the planned grid of this report"
        elif not r.finished:
            where = "left out of tables until finished (counted in the status)"
        if r.kind == "separate":
            same = "are identical to" if r.meta.get("repeats_prefix") else "**differ from**"
            cell = r.meta.get("cell") or r.name.removesuffix(SEPARATE_SUFFIX)
            where = (f"**left out**: the cell `{cell}`'s own unfinished run ({_evaluations(r)}; from a grid run "
                     f"started without the headline run), kept under a name of its own; its vectors and fitnesses "
                     f"{same} the first ones of `{r.meta.get('superseded_by')}`, whose first evaluations stand "
                     "for the cell under the cell's name")
        if r.meta.get("derived_from"):
            where += (f"; = the first {r.budget} evaluations of `{r.meta['derived_from']}` (same problem, options "
                      "and seed; not run twice, see Setup)")
        rows.append(f"| `{r.name}` | {r.kind} | {r.status} | {_evaluations(r)} | {fmt(r.best)} "
                    f"| {fmt(r.held_out_mean)} | {held_out_pool_short(r)} | {where} |")
    earlier = f" {data.history.earlier_data}" if data.history.earlier_data else ""  # the data's history.json
    return ["## Every run in the data", "", f"Every run in `experiments/evaluations.jsonl.gz`, and where it is used.{earlier}",
            "", *rows, "", *_tuning_cut_lines(data)]


def _tuning_cut_lines(data: ReportData) -> list[str]:
    """Why tuning runs of other seeds are in the data and not used: when the cut was made,
    what the running pass did after it (when the data's history records the cut), and whether
    counting the finished ones would change a winner."""
    seeds = data.tuning_config.seeds
    out_runs = [r for r in data.runs if r.kind == "tuning" and r.seed not in seeds]
    if not out_runs:
        return []
    milestone = data.history.tuning_cut
    cut = parse_iso(milestone.at) if milestone else None

    def at(stamp: str | None) -> str:
        t = parse_iso(stamp)
        return f"{t.astimezone(UTC):%H:%M UTC}" if t else "?"

    other = ", ".join(str(x) for x in sorted({r.seed for r in out_runs}))
    planned = ", ".join(map(str, sorted({*seeds, *(r.seed for r in out_runs)})))
    started_after = [r for r in out_runs if cut and (t := parse_iso(r.meta.get("created_at"))) and t > cut]
    finished = sorted((r for r in out_runs if r.finished), key=lambda r: r.meta.get("updated_at") or "")
    stopped = sorted(r.meta.get("updated_at") or "" for r in out_runs if not r.finished)
    if milestone:
        text = (f"*Tuning runs of seed {other}:* the tuning pass was planned on seeds {planned} and cut to "
                f"{', '.join(map(str, seeds))} for compute while it ran: the change (commit {milestone.commit}) was "
                f"made at {at(milestone.at)}, before any run of seed {other} had finished, but the pass already "
                "running kept its plan")
    else:  # no history of this data says when or why: only what the data shows
        text = f"*Tuning runs of seed {other}:* the tuning pass's seeds are {', '.join(map(str, seeds))}"
    if started_after:
        text += f" and started {len(started_after)} more run(s) of seed {other} after it"
    if finished:
        text += (f"; {len(finished)} run(s) of seed {other} finished (" + ", ".join(f"`{r.name}` at {at(r.meta.get('updated_at'))}"
                                                           for r in finished) + ")")
    if stopped:
        text += f" before the others were cancelled (by {at(stopped[-1])})"
    text += ". Those runs are listed above and used nowhere."
    # would counting them change a winner? (held-out means over every finished seed)
    for r in finished:
        if r.held_out_mean is None:
            continue
        entry = (data.tuning.get("controllers") or {}).get(r.controller) or {}
        cand = next((c for c in entry.get("candidates", []) if c.get("tag") == r.tag), None)
        win = next((c for c in entry.get("candidates", []) if c.get("tag") == entry.get("winner")), None)
        if cand is None or win is None:
            continue
        with_it = [*cand["held_out"], r.held_out_mean]
        mean = sum(with_it) / len(with_it)
        verdict = "unchanged" if r.tag == win["tag"] or mean <= win["held_out_mean"] else "changed"
        text += (f" Counting `{r.name}` ({fmt(r.held_out_mean)} m held-out) would give {r.controller} candidate "
                 f"`{r.tag}` a mean of {fmt(mean)} m over {len(with_it)} seeds against the winner `{win['tag']}`'s "
                 f"{fmt(win['held_out_mean'])} m: the winner would be {verdict}.")
    return [text, ""]
