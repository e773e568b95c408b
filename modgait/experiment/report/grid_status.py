"""The section "Status of the grid": the planned cells, what has finished, and the compute
time as the union of the trials' claim -> result intervals."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

from modgait.experiment.aggregate import busy_seconds
from modgait.experiment.dataset import Run
from modgait.experiment.grid import cells
from modgait.experiment.machine import parse_iso
from modgait.experiment.report.data import ReportData, grid_complete
from modgait.protocol.status import EvalStatus


def compute_spans(runs: Sequence[Run]) -> tuple[list[tuple[float, float]], str]:
    """The intervals the report's compute time is the union of, and what they are: for each
    trial that returned a fitness, its claim -> result stamps (the claim that produced the
    result: a re-claim restamps it, and a cancelled trial, whose span can cover a pause, has
    no fitness), where the export recorded them; a run without them (older exports) counts
    its created -> last-update span, pauses included. (Not result time minus wall time: a
    worker posts a claim's results together, so that would stack a claim's trials on top of
    one another and undercount.)"""
    def stamp(x: str | None) -> float | None:
        t = parse_iso(x)
        return t.timestamp() if t else None

    spans: list[tuple[float, float]] = []
    unstamped = 0
    for r in runs:
        if r.meta.get("derived_from"):
            continue  # its evaluations are another run's
        busy = [(start, end) for ts in r.trials for t in ts
                if t.get("fitness") is not None and (start := stamp(t.get("started_at"))) is not None
                and (end := stamp(t.get("finished_at"))) is not None]
        if busy:
            spans += busy
        elif not any(t.get("fitness") is not None for ts in r.trials for t in ts):
            continue  # nothing computed (a run cancelled before its first result)
        elif (a := stamp(r.meta.get("created_at"))) is not None and (b := stamp(r.meta.get("updated_at"))) is not None:
            spans.append((a, b))
            unstamped += 1
    trial_rule = ("the union of the done trials' claim → result intervals, the time at least one worker process "
                  "held a claim it completed, so pauses between sittings and idle time do not count")
    run_rule = "the union of the runs' created → last-update spans, pauses included"
    if not unstamped:
        return spans, trial_rule
    if not any(t.get("finished_at") for r in runs for ts in r.trials for t in ts):
        return spans, run_rule
    return spans, f"{trial_rule}; {unstamped} run(s) exported without trial stamps count by {run_rule}"


def _utc(epoch: float) -> str:
    return datetime.fromtimestamp(epoch, UTC).strftime("%Y-%m-%d %H:%M UTC")


def status(data: ReportData) -> list[str]:
    planned = [c for c in cells(data.config)]
    by_name = {r.name: r for r in data.runs}
    rows = ["| controller | method | budget | seeds finished | seeds planned | partial (evaluations done) |",
            "|---|---|---|---|---|---|"]
    groups: dict[tuple[str, str, int, str, str], list[Any]] = {}
    for c in planned:
        groups.setdefault((c.controller, c.method, c.budget, c.tag, c.robot), []).append(c)
    done_all = grid_complete(data)
    for (controller, method, budget, tag, robot), members in groups.items():
        fin = [c.seed for c in members if c.name in by_name and by_name[c.name].finished]
        part = [f"s{c.seed}: {by_name[c.name].done}" for c in members
                if c.name in by_name and not by_name[c.name].finished]
        label = method + (f" ({tag})" if tag else "") + (f" on the {robot}" if robot != data.config.robot else "")
        rows.append(f"| {controller} | {label} | {budget} | {len(fin)} ({', '.join(map(str, fin)) or '—'}) "
                    f"| {len(members)} | {', '.join(part) or '—'} |")
    known, basis = compute_spans(data.runs)
    total_evals = sum(r.done for r in data.runs if not r.meta.get("derived_from"))
    out = ["## Status of the grid", "",
           ("Every planned cell is complete." if done_all else
            "**The grid is not complete.** Cells with fewer finished seeds than planned are still to run; "
            "rerun the command of [Reproduce](#reproduce) to continue them (finished runs are reused and "
            "interrupted ones resumed, so no finished evaluation is computed again)."
            + _repeated_note(data.runs)), "", *rows, ""]
    if known:
        wall = busy_seconds(known)
        rate = total_evals / wall if wall > 0 else 0.0
        trials = sum(1 for r in data.runs if not r.meta.get("derived_from")
                     for ts in r.trials for t in ts if t.get("fitness") is not None)
        note = _trials_note(data.runs, trials, total_evals)
        first, last = min(a for a, _ in known), max(b for _, b in known)
        out += [f"{'Compute in all' if done_all else 'Compute so far'}: {total_evals} evaluations ({trials} trials"
                f"{note}) of every run in the data (grid, headline and tuning), in {wall / 60:.1f} min "
                f"({wall / 3600:.1f} h; {basis}): {rate:.2f} evaluations/s on the "
                f"worker processes listed above, on the machine of [Where every figure was computed]"
                f"(#where-every-figure-was-computed). From the first of those intervals to the last "
                f"({_utc(first)} to {_utc(last)}): {(last - first) / 3600:.1f} h, pauses included.",
                ""]
    return out


def _repeated_note(runs: Sequence[Run]) -> str:
    """The evaluations this data did compute twice: the separate runs (grid.split_prefix_runs)."""
    seps = [r for r in runs if r.kind == "separate"]
    if not seps:
        return ""
    each = "; ".join(f"`{r.name}`, {r.done} evaluations that {'repeat' if r.meta.get('repeats_prefix') else 'stand beside'} "
                     f"the first {r.done} of `{r.meta.get('superseded_by')}`" for r in seps)
    return (f" The exception in this data: {each} (from a grid run started without the headline run, then "
            "cancelled; counted in the compute below, used nowhere; see [every run](#every-run-in-the-data)).")


def _trials_note(runs: Sequence[Run], trials: int, evaluations: int) -> str:
    """Why the trial count is not trials-per-evaluation × the done evaluations, in the
    evaluations' own statuses at export (true whether or not the grid is complete)."""
    per = {r.trials_per_evaluation for r in runs}
    if len(per) != 1 or trials == (k := next(iter(per))) * evaluations:
        return ""
    extra: dict[str, list[int]] = {}  # status -> [evaluations, trials] of the evaluations not done
    for r in runs:
        if r.meta.get("derived_from"):
            continue
        for status, fit, ts in zip(r.statuses or [EvalStatus.DONE] * len(r.fitness), r.fitness, r.trials, strict=True):
            n = sum(1 for t in ts if t.get("fitness") is not None)
            if fit is None and n:
                e = extra.setdefault(status, [0, 0])
                e[0], e[1] = e[0] + 1, e[1] + n
    parts = [f"{t} trial(s) of {e} {status} evaluation(s)" for status, (e, t) in sorted(extra.items())]
    short = k * evaluations + sum(t for _, t in extra.values()) - trials  # done evaluations' missing trials
    if short > 0:
        parts.append(f"minus {short} failed trial(s) of done evaluations")
    return (f"; besides the {k} trials of each done evaluation, the trials include "
            + ", ".join(parts) + " at export, so they are not " + f"{k} × the evaluations")
