"""docs/results.md, written from the committed data alone (modgait.experiment.dataset):
the grid's status, the main table, every verdict with its test (modgait.experiment.verdicts),
the headline run, the tuning pass and the deviations from the report. `render_markdown` is
pure; `write_report` reads the files, draws the learning curves and writes the report and
tuning-pass.json."""

from __future__ import annotations

import json
import os
import re
from collections import Counter
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from modgait.experiment.aggregate import CellStats, busy_seconds, cell_stats
from modgait.experiment.dataset import SEPARATE_SUFFIX, Run
from modgait.experiment.grid import (
    BUDGETS,
    HEADLINE_GENERATIONS,
    METHODS,
    GridConfig,
    TuningConfig,
    cells,
    tuning_cells,
)
from modgait.experiment.machine import parse_iso
from modgait.experiment.quotes import DEVIATIONS, REPORT_CLAIMS
from modgait.experiment.report_data import (
    ReportData,
    duration,
    find_cell,
    fmt,
    grid_complete,
    grid_runs,
    histories,
    mean_of_known,
    plus_minus,
    problem_dimension,
    speed,
)
from modgait.experiment.stats import compare
from modgait.experiment.verdicts import verdicts

REPORT_COMMAND = "modgait experiment report --from experiments/"
AUDIT_PER_RUN, AUDIT_SAMPLE = 2, 200  # the Reproduce audit: trials of every run, and a random sample more
AUDIT_COMMAND = (f"modgait experiment audit --from experiments/ --per-run {AUDIT_PER_RUN} --sample {AUDIT_SAMPLE} "
                 "--procs 2 --out experiments/audit.json")
REPLAY_COMMAND = "modgait experiment audit --from experiments/ --replay --out experiments/audit.json"


def robot_runs(data: ReportData) -> list[Run]:
    """The finished runs on the other bodies (GridConfig.robots)."""
    planned = {c.name for c in cells(data.config) if c.robot != data.config.robot}
    return [r for r in data.runs if r.name in planned and r.finished]


def robots_section(data: ReportData) -> list[str]:
    c = data.config
    if not c.robots:
        return ["## Other bodies", "", "Not run in this grid: the best method on the snake, the cross and the hexapod "
                "(`GridConfig.robots`) is still to do.", ""]
    rows = ["| robot | method | n | final best (m), mean ± std | held-out (m), mean ± std | held-out speed (BL/s) |",
            "|---|---|---|---|---|---|"]
    runs = robot_runs(data)
    for robot in c.robots:
        mine = [r for r in runs if r.robot == robot]
        stats = cell_stats(histories(mine))
        if not stats:
            rows.append(f"| {robot} | {c.robot_method} | 0 | — | — | — |")
            continue
        s = stats[0]
        rows.append(f"| {robot} | {s.method} | {s.n} | {plus_minus(s.final_mean, s.final_std)} "
                    f"| {plus_minus(s.held_out_mean, s.held_out_std) if s.held_out else '—'} "
                    f"| {fmt(speed(s.held_out_mean, mine[0]), 3)} |")
    return ["## Other bodies", "", f"`{c.robot_method}` on the CPG of each body, the CPG budget, seeds "
            f"{', '.join(map(str, c.seeds))}; speeds in that body's lengths per second. "
            + _robot_method_text(data, runs), "", *rows, "",
            *_fragile_lines(runs, c.robots)]


# When the other bodies' method was fixed in the grid plan (GridConfig.robot_method; git log)
ROBOT_METHOD_CHOSEN = ("cbcd3d7", "2026-12-16T07:51:47Z")


def _robot_method_text(data: ReportData, runs: Sequence[Run]) -> str:
    """How and when the other bodies' method was chosen, against this grid's fastest CPG cell,
    and the controller settings the bodies ran with."""
    c = data.config

    def span(rs: Sequence[Run]) -> str:
        a = [t.astimezone(UTC) for r in rs if (t := parse_iso(r.meta.get("created_at")))]
        b = [t.astimezone(UTC) for r in rs if (t := parse_iso(r.meta.get("updated_at")))]
        if not (a and b):
            return "at unrecorded times"
        first, last = min(a), max(b)
        same_day = first.date() == last.date()
        return f"{first:%H:%M}-{last:%H:%M} UTC" if same_day else f"{first:%Y-%m-%d %H:%M} to {last:%Y-%m-%d %H:%M} UTC"

    starts = [t for r in data.runs if (t := parse_iso(r.meta.get("created_at")))]
    chosen = parse_iso(ROBOT_METHOD_CHOSEN[1])
    out = [f"`{c.robot_method}` was fixed as the other bodies' method when they were added to the grid plan "
           f"(`GridConfig.robot_method`, commit {ROBOT_METHOD_CHOSEN[0]}, {chosen:%Y-%m-%d %H:%M UTC})"
           + (", before this data's first run started, so it was not picked from this grid's results"
              if chosen and starts and chosen < min(starts) else "")
           + f"; the body runs ran {span(runs)}."]
    stats = [s for s in main_stats(data) if s.controller == "cpg" and s.n == len(c.seeds)
             and len(s.held_out) == s.n]
    mine = find_cell(stats, "cpg", c.robot_method)
    best = max(stats, key=lambda s: s.held_out_mean or 0.0, default=None)
    if mine is not None and best is not None and best is not mine:
        cmp = compare(best.held_out, mine.held_out)
        best_runs = [r for r in grid_runs(data) if r.controller == "cpg" and r.method == best.method]
        out.append(f"On the quadruped's CPG the fastest complete cell is `{best.method}` ({best.held_out_mean:.2f} m "
                   f"held-out, its runs {span(best_runs)}), not `{c.robot_method}` ({mine.held_out_mean:.2f} m); "
                   f"the two are not told apart by the test of the verdicts (Mann-Whitney U, two-sided p = "
                   f"{cmp.p:.2g}, n = {cmp.n_a} vs {cmp.n_b}; one test, not adjusted): neither is shown the better."
                   if cmp.p is not None and not cmp.significant else
                   f"On the quadruped's CPG the fastest complete cell is `{best.method}` ({best.held_out_mean:.2f} m "
                   f"held-out), ahead of `{c.robot_method}` ({mine.held_out_mean:.2f} m; {cmp.figures()}; one test, "
                   "not adjusted, on a cell chosen by the same scores).")
    from sim.problem import parse_problem

    # the stored problems may leave defaults out: read the ranges off the parsed controller
    controllers = [parse_problem(r.problem).controller for r in runs]
    ranges = {(ct.freq_min_hz, ct.freq_max_hz) for ct in controllers if hasattr(ct, "freq_min_hz")}
    if len(ranges) == 1 and all(hasattr(ct, "freq_min_hz") for ct in controllers):
        lo, hi = next(iter(ranges))
        won = ((data.tuning.get("controllers") or {}).get("cpg") or {}).get("settings") or {}
        whose = (", the tuning pass's winner" if (won.get("freq_min_hz"), won.get("freq_max_hz")) == (lo, hi)
                 else "")
        out.append(f"Every body runs the CPG with the frequency range tuned on the quadruped ({lo:g}-{hi:g} Hz"
                   f"{whose}), not tuned per body.")
    return " ".join(out)


FRAGILE = 0.85  # held-out mean below this fraction of the final best: say the gaits do not hold up


def _fragile_lines(runs: Sequence[Run], robots: Sequence[str]) -> list[str]:
    out = []
    for robot in robots:
        mine = [r for r in runs if r.robot == robot and r.best is not None and r.held_out_mean is not None]
        if not mine:
            continue
        final = sum(r.best for r in mine) / len(mine)  # type: ignore[misc]
        held = sum(r.held_out_mean for r in mine) / len(mine)  # type: ignore[misc]
        if held >= FRAGILE * final:
            continue
        worst = max(mine, key=lambda r: r.best - r.held_out_mean)  # type: ignore[operator]
        trials = [float(t) for r in mine for t in (r.held_out or {}).get("trial_fitness", [])]
        spread = f"; its held-out trials range {min(trials):.2f}-{max(trials):.2f} m" if trials else ""
        out.append(f"The {robot}'s gaits are fragile under the held-out perturbations: final best {final:.2f} m "
                   f"against held-out {held:.2f} m on average, seed {worst.seed} {worst.best:.2f} → "
                   f"{worst.held_out_mean:.2f} m{spread}.")
    return out + ([""] if out else [])


def main_stats(data: ReportData) -> list[CellStats]:
    order = {(c, m): k for k, (c, m) in enumerate((c, m) for c in data.config.controllers
                                                  for m in data.config.methods)}
    stats = cell_stats(histories(grid_runs(data)))
    return sorted(stats, key=lambda s: order.get((s.controller, s.method), len(order)))


# -- sections -------------------------------------------------------------------------------


def _pool(run: Run) -> str:
    """Where the run's held-out score was computed, as its record says (grammar mended)."""
    note = str((run.held_out or {}).get("computed_on", "") or "not recorded")
    return note.replace("(1 processes", "(1 process")


def _pool_short(run: Run) -> str:
    if not run.held_out:
        return "—"
    m = re.search(r"\((\d+) process", _pool(run))
    return f"local, {m.group(1)} proc." if m else _pool(run)


def provenance(data: ReportData) -> list[str]:
    learned = [r for r in data.runs]
    workers = sorted({w for r in learned for w in r.meta.get("workers", [])})
    notes = sorted({r.meta.get("computed_on", "") for r in learned if r.meta.get("computed_on")})
    by_pool: dict[str, list[Run]] = {}
    for r in data.runs:
        if r.held_out:
            by_pool.setdefault(_pool(r), []).append(r)
    held = []
    for note, runs in sorted(by_pool.items()):
        kinds = Counter(r.kind for r in runs)
        held.append(f"{note} for {len(runs)} run(s) ("
                    + ", ".join(f"{n} {k}" for k, n in sorted(kinds.items())) + ")")
    m = data.machine
    return [
        "## Where every figure was computed", "",
        f"- **Every learning run** (grid, headline and tuning runs): {'; '.join(notes) or 'no runs yet'}"
        + (f"; {len(workers)} worker process id(s) computed their trials: " + ", ".join(f"`{w}`" for w in workers)
           if workers else "") + ". Every evaluation, with its trial seeds, fitnesses, wall times and worker, is in "
        "`experiments/evaluations.jsonl.gz`; run status and times in `experiments/runs.json`.",
        _audit_line(data),
        f"- **Held-out scores**: {'; '.join(held) or 'none yet'} — not through the server; which run used which "
        "is the column *held-out pool* of [every run in the data](#every-run-in-the-data); the trial seeds and "
        "each record's pool are in `experiments/held-out.jsonl`.",
        f"- **Machine**: {m.get('cpus', '?')} CPUs ({m.get('cpu_model', '?')}), {m.get('system', '?')}, "
        f"Python {m.get('python', '?')}, shared with other jobs; data exported {m.get('date', '?')}.",
        "- **Everything else** (tables, tests, intervals, curves, the CPG coupling check) is computed by this "
        "command from those files, with two marked exceptions: the two single coupling trials quoted in Setup "
        "(run once with sim.evaluate), and the physics study's rank correlations in the deviations (from "
        "`experiments/physics-settings.json`, docs/sim.md).", "",
    ]


def _audit_line(data: ReportData) -> str:
    """What the committed audit record (experiments/audit.json) checked and at which commit,
    or that none is committed. Everything comes from the record (no git: the report must
    regenerate byte for byte anywhere)."""
    rec = data.audit
    head = "- **Audit of the data against this code** (`modgait experiment audit`, [Reproduce](#reproduce)): "
    if not rec:
        return head + ("**no audit record is committed** (`experiments/audit.json`), so the audits the learning "
                       "runs' note cites are not checkable here.")

    def plural(n: int, word: str) -> str:
        return f"{n} {word}{'' if n == 1 else 's'}"

    def made_at(part: dict[str, Any]) -> str:
        code = part.get("code") or {}
        commit = str(code.get("commit") or "")
        if not commit:
            return "made at an unrecorded commit"
        if commit == "unknown":
            return "made outside a git checkout (commit unknown)"
        changed = list(code.get("changed") or [])
        state = ("dirty: " + plural(len(changed), "changed tracked file") + " of the packages"
                 + (f" ({', '.join(changed[:3])}{', …' if len(changed) > 3 else ''})" if changed else "")
                 if code.get("dirty") else "clean" if code.get("dirty") is False else "clean state unknown")
        where = part.get("platform")  # records made before it was recorded name no CPU
        on = f" on {where['cpu']} (BLAS kernel {where.get('blas_core') or 'unknown'})" if where else ""
        return f"made at commit {commit[:10]} ({state}){on}"

    parts = []
    stale = False
    if (r := rec.get("resimulation")):
        s, trials, k = r["summary"], r.get("trials", []), int(r["options"]["per_run"])
        per_run: dict[str, int] = {}
        for t in trials:
            if t.get("drawn") == "per-run":
                per_run[t["run"]] = per_run.get(t["run"], 0) + 1
        sampled = [t for t in trials if t.get("drawn") != "per-run"]
        held = sum(1 for t in sampled if t.get("evaluation") is None)
        what = []
        if per_run:
            each = (f"each of the {s['runs_in_data']} runs" if len(per_run) == s["runs_in_data"]
                    else f"each of {len(per_run)} of the {s['runs_in_data']} runs")
            fewer = sum(1 for n in per_run.values() if n < k)
            what.append(f"{plural(k, 'trial')} of {each}"
                        + (f" (all trials of the {plural(fewer, 'run')} with fewer)" if fewer else ""))
        if sampled or not per_run:
            what.append(f"{'plus ' if per_run else ''}{len(sampled)} drawn at random from the "
                        + ("rest" if per_run else "evaluations and held-out records")
                        + f" ({held} of them held-out)")
        parts.append(f"{s['trials']} trials re-simulated, {made_at(r)}, {s['differ']} differ"
                     + (" (bit for bit)" if s["differ"] == 0 else "") + f" — {', '.join(what)}")
        stale |= r.get("data") != data.fingerprint
    if (r := rec.get("replay")):
        s = r["summary"]
        exactness = ("" if "rounding" not in s or (s["differ"] and not s["rounding"]) else
                     " (float for float)" if not s["rounding"] else
                     f" ({s['exact']} float for float, {s['rounding']} only to rounding: that CPU's arithmetic is not "
                     "the data's)")
        parts.append(f"the optimiser replay, {made_at(r)}, asked again {s['vectors']} vectors of {s['runs']} runs, "
                     f"{s['differ']} runs differ{exactness}")
        stale |= r.get("data") != data.fingerprint
    note = (" **The record was made on other data than the committed inputs** (its sha256 differ): rerun the "
            "audit.") if stale else ""
    return head + "; ".join(parts) + " (`experiments/audit.json`)." + note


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
    """The evaluations this data did compute twice: the separate runs (dataset.split_prefix_runs)."""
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
        for status, fit, ts in zip(r.statuses or ["done"] * len(r.fitness), r.fitness, r.trials, strict=True):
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


def setup(data: ReportData) -> list[str]:
    c = data.config
    out = ["## Setup", "",
           f"- robot `{c.robot}`; one evaluation = the **minimum of {c.trials} trials** (the report, ch. 4.1) of "
           f"**{c.duration_s:g} s** simulated after settling, each trial with its own randomised heading, friction, "
           "masses, torques and initial joint angles (docs/sim.md); fitness = planar distance (m) of the core",
           f"- seeds per cell: {', '.join(map(str, c.seeds))} (seed = optimiser seed = trial-seed root); tuning "
           f"seeds {', '.join(map(str, data.tuning_config.seeds))} are disjoint from them",
           "- budgets (evaluations per run): " + ", ".join(f"{k} **{c.budget(k)}**" for k in c.controllers)
           + f". CPG: the report's GA needed 20 generations = {BUDGETS['cpg']} evaluations to converge there "
           "(ch. 5.3.2). Fourier and LSM: the report's simplex converged on Fourier after ~400 evaluations "
           f"(ch. 5.3.1); {BUDGETS['fourier']} is {BUDGETS['fourier'] / 400:g} times that, so a simplex that levels "
           f"off there shows a flat tail after it, and the GA (population 80) gets "
           f"{1 + (BUDGETS['fourier'] - 80) // 40} generations.",
           "- the `ga-report` CPG cell's seed-0 run is the first 720 evaluations of the headline run: same "
           "problem, options and seed, and neither the GA's asks nor the trial seeds (derived from run seed, "
           "evaluation index and trial) depend on the budget; 720 = 48 + 28 × 24 ends on a generation boundary, so "
           "a separate run would repeat them exactly (a test checks this through the server); in "
           "`experiments/evaluations.jsonl.gz` they are written out under the cell's name (key `derived_from` names "
           "the headline run), so every `run` value there is one run",
           *_coupling_lines(data),
           "- **within one controller every method runs on exactly the same problem** (the library defaults "
           "picked by the [tuning pass](#tuning-pass)); the problem of each controller, as stored with its runs:", ""]
    quadruped = [r for r in grid_runs(data) + [r for r in data.runs if r.kind == "headline"]
                 if r.robot == c.robot]
    for controller in c.controllers:
        out += _problem_lines(controller, [r for r in quadruped if r.controller == controller])
    out += ["", "Methods (*report* = as the report describes it; *ours* = a modgait variant):", "",
            "| method | origin | optimiser and options (as stored with the runs: every option, defaults included) | "
            "what it is | settings the report does not specify (what we use) |", "|---|---|---|---|---|"]
    algos = {r.method: r.algorithm for r in data.runs if r.kind != "tuning"}
    dims = {r.controller: problem_dimension(r) for r in quadruped}
    for name in c.methods:
        m = METHODS[name]
        resolved = algos.get(name)
        if resolved:
            shown = (f"`{resolved['name']}` `{json.dumps(resolved.get('options', {}), sort_keys=True)}`"
                     + _used_values(resolved["name"], resolved.get("options", {}), dims))
        else:
            shown = (f"`{m.algorithm}` `{json.dumps(dict(m.options), sort_keys=True)}` (no run yet: the options "
                     "given, every other one the algorithm's default)")
        out.append(f"| `{name}` | {m.origin} | {shown} | {m.note} | {'; '.join(m.unspecified) or '—'} |")
    return out + [""]


INERT_RAD = 1e-9  # joint targets closer than this: the coupling changes nothing a servo could follow


def _coupling_lines(data: ReportData) -> list[str]:
    """Whether the CPG's coupling acts in the committed runs (modgait.experiment.coupling)."""
    from modgait.experiment.coupling import coupling_check

    check = coupling_check(data.runs)
    if check is None:
        return []
    weights = ", ".join(f"{w:g}" for w in check.weights)
    if check.max_target_diff_rad >= INERT_RAD:
        return [f"- the CPG's coupling acts: on the first and best vector of each of the {check.runs} finished CPG "
                f"runs, the joint targets of a trial with `coupling_weight` {weights} and with 0 differ by up to "
                f"{check.max_target_diff_rad:.3g} rad (computed by this command, controller only)"]
    return [f"- **the CPG's coupling acts only at rounding level in these runs.** Each trial starts the oscillators locked at their "
            "phase biases (sim/controllers/cpg.py, `reset`: φ(0) = ψ) and with `feedback_gain` 0 nothing perturbs "
            "them, so the coupling term Σ w_ij r_j sin(φ_j − φ_i − φ_ij) stays zero up to rounding: on the first "
            f"and the best vector of each of the {check.runs} finished CPG runs in the data ({check.vectors} "
            f"vectors), the joint targets over a whole trial with `coupling_weight` {weights} and with 0 differ by "
            f"at most {check.max_target_diff_rad:.1e} rad (computed by this command from the committed vectors, "
            "controller only). So under our (attractive) sign, `coupling_weight` changes the joint targets only at "
            "rounding level, and the CPG compared is phase-locked sinusoids with one shared learned frequency, "
            "learned phase lags, amplitudes and offsets, and the smooth onset of the amplitude and offset dynamics. "
            "Single trials can still differ, not systematically but through contact chaos amplifying those "
            "rounding-level differences: two single trials with sim.evaluate (run once on 2026-12-16, not "
            "recomputed by this command) gave 7.0913 m with both weights on the best vector of "
            "`cmp-quadruped-cpg-cma-es-s3-b720-d20-t3` (bit for bit) and 1.388 vs 1.314 m (weight 10 vs 0) on the "
            "first vector of `cmp-quadruped-cpg-ga-report-s1-b720-d20-t3`. **The report's coupling sign was not "
            "run**, and this check says nothing about it: under that sign the locked state is unstable "
            "(two oscillators: d(φ_i − φ_j − φ_ij)/dt = +2 w r sin(·), see the deviations), so the same "
            "rounding-level differences would grow exponentially at a rate of order 2 w r (about 10-30 per second at "
            "weight 10 and amplitudes of 0.5-1.6 rad), from 1e-13 rad to order 1 within a few seconds of a 20 s "
            "trial, instead of being pulled back: the phase-locked pattern would not hold"]


def _problem_lines(controller: str, runs: Sequence[Run]) -> list[str]:
    """The problem of a controller's runs, as stored: every stored form, and whether they are
    one problem once parsed (an absent key is its default)."""
    from sim.problem import resolved_problem

    if not runs:
        return [f"  - {controller}: no run yet"]
    forms: dict[str, list[Run]] = {}
    for r in runs:
        forms.setdefault(json.dumps(r.problem, sort_keys=True), []).append(r)
    first = next(iter(forms))
    out = [f"  - {controller}: `{first}`"]
    if len(forms) > 1:
        parsed = {json.dumps(resolved_problem(json.loads(f)), sort_keys=True) for f in forms}
        counts = "; ".join(f"{len(rs)} run(s) {_form_difference(json.loads(first), json.loads(f))}"
                           for f, rs in forms.items())
        same = ("the same problem once parsed (sim.problem fills an absent key with its default, here "
                f"`{json.dumps(json.loads(next(iter(parsed))).get('objective'), sort_keys=True)}` for `objective`)"
                if len(parsed) == 1 else "**different problems**")
        out[0] += f" — stored in {len(forms)} forms ({counts}): {same}"
    return out


def _form_difference(base: dict[str, Any], other: dict[str, Any]) -> str:
    keys = sorted(k for k in set(base) | set(other) if base.get(k) != other.get(k))
    if not keys:
        return "as printed"
    return ", ".join(f"without `{k}`" if k not in other else f"with `{k}` {json.dumps(other[k], sort_keys=True)}"
                     for k in keys)


def _used_values(algorithm: str, options: dict[str, Any], dims: dict[str, int]) -> str:
    """The values the optimiser used for the options stored as null (defaults that depend on
    the problem's dimension), read from the optimiser built as the task manager builds it."""
    from taskmanager.optimisers import make_optimiser

    nulls = sorted(k for k, v in options.items() if v is None)
    if not nulls or not dims:
        return ""
    built = {controller: make_optimiser(algorithm, n, 0, options) for controller, n in dims.items()}
    parts = []
    for key in nulls:
        by_value: dict[str, list[str]] = {}
        for controller, n in dims.items():
            opt = built[controller]
            value = getattr(opt, key, None)
            if value is None:
                value = opt.state_summary().get(key)
            shown = "no limit" if value is None and key.startswith("max_") else json.dumps(value)
            by_value.setdefault(shown, []).append(f"{controller}, n = {n}")
        parts.append(f"{key} " + ", ".join(f"{v} ({'; '.join(cs)})" for v, cs in by_value.items()))
    return ("; null = the algorithm's default, resolved per problem when the optimiser is built (values used, "
            "read from the optimiser built as the task manager builds it): " + "; ".join(parts))


def main_table(data: ReportData, stats: Sequence[CellStats]) -> list[str]:
    first = {r.controller: r for r in grid_runs(data)}
    rows = ["| controller | method | origin | n | final best (m), mean ± std | min … max | held-out (m), mean ± std "
            "| held-out speed (BL/s) | evals to 90 % of own final best, mean (per seed) |",
            "|---|---|---|---|---|---|---|---|---|"]
    for s in stats:
        bls = speed(s.held_out_mean, first[s.controller]) if s.controller in first else None
        e90 = s.evals_to_fraction(0.9)
        rows.append(
            f"| {s.controller} | {s.method} | {METHODS[s.method].origin} | {s.n} "
            f"| {plus_minus(s.final_mean, s.final_std if s.n > 1 else None)} "
            f"| {fmt(min(s.finals) if s.finals else None)} … {fmt(max(s.finals) if s.finals else None)} "
            f"| {plus_minus(s.held_out_mean, s.held_out_std if len(s.held_out) > 1 else None) if s.held_out else '—'} "
            f"| {fmt(bls, 3)} "
            f"| {fmt(mean_of_known(e90), 0)} ({', '.join('—' if v is None else str(v) for v in e90)}) |")
    return ["## Final best and held-out scores", "",
            "*Final best* = each run's best `fitness` (the min of its trials); the cell's mean is the mean over "
            "its runs of that value. *Held-out* = that best vector evaluated again 3 times on trial seeds no run "
            "used, each the min of 3 trials; per run the mean, then mean ± std over the cell's runs (the final "
            "best is the luckiest of hundreds of noisy evaluations and biased upwards; the held-out score is not). "
            "*Speed* = held-out mean / trial length / body length. *Evals to 90 %* = evaluations until the run's best "
            "so far reached 90 % of its own final best: a run that stagnates early on a low best also gets a small "
            "count, so the column measures stagnation as much as convergence (see the caveat under its test). "
            "Only finished runs count; the "
            "[status](#status-of-the-grid) says which are missing.", "", *rows, ""]


def headline(data: ReportData) -> list[str]:
    runs = [r for r in data.runs if r.kind == "headline"]
    quote = REPORT_CLAIMS["headline"]
    if not runs:
        return ["## The report's headline experiment: 40 generations", "",
                f"Not run yet. The report: {quote}.", ""]
    r = runs[0]
    a, b = parse_iso(r.meta.get("created_at")), parse_iso(r.meta.get("updated_at"))
    wall = (b - a).total_seconds() if a and b else None
    workers = r.meta.get("workers", [])
    state = "finished" if r.finished else f"**not finished** ({r.done} of {r.budget} evaluations so far)"
    bls = speed(r.held_out_mean, r)
    wall_txt = f"{wall / 60:.1f} min ({wall / 3600:.2f} h) wall" if wall is not None else "an unknown wall time"
    if wall is not None and not r.finished:
        wall_txt += " so far"
    return ["## The report's headline experiment: 40 generations", "",
            f"- {HEADLINE_GENERATIONS} generations of the report's GA (`ga-report`) on the quadruped's CPG, "
            f"{r.budget} evaluations of the min of {r.trials_per_evaluation} trials of {duration(r):g} s, through "
            f"`modgait server` + `modgait worker` on this machine's {data.machine.get('cpus', '?')} cores "
            f"({len(workers)} worker process id(s)): **{wall_txt}**, {state} — the report, {quote} By the "
            "report's own count (every generation evaluated 4n = 36 on its 9 parameters, ch. 5.3.2) its 40 "
            f"generations were 40 × 36 = 1440 evaluations; ours are {r.budget}, on 12 parameters, because "
            "survivors keep their fitness, as the report's ch. 4.2 says (\"The evaluation step is just running the "
            "fitness function f over the new elements.\"), which its own counts of ch. 5.3 contradict (see the "
            "deviations).",
            f"- run `{r.name}`: best evaluation {fmt(r.best)} m; held-out {fmt(r.held_out_mean)} m "
            f"({fmt(bls, 3)} body lengths/s).", ""]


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
    from taskmanager.optimisers import make_optimiser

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


def deviations() -> list[str]:
    rows = ["| topic | the report says (chapter: words) | modgait does | why |", "|---|---|---|---|"]
    rows += [f"| {d['topic']} | {d['report']} | {d['ours']} | {d['why']} |" for d in DEVIATIONS]
    return ["## Deviations from the report's models and methods", "",
            "Every difference we know of, in one table. Quotes are the report's words "
            "(*Learning walking skills for modular robots*, chapters 3-5).", "", *rows, ""]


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
                    f"| {fmt(r.held_out_mean)} | {_pool_short(r)} | {where} |")
    return ["## Every run in the data", "", "Every run in `experiments/evaluations.jsonl.gz`, and where it is used. "
            "The grids of earlier sessions (10 s trials, a separate report-era CPG range for the report's GA, "
            "250-evaluation cells; in the git history before the committed evaluations) are superseded and used "
            "nowhere here: their problems differ from this grid's and their evaluations were never committed, so "
            "none of their figures could be recomputed. `experiments/tuning.json` is the earlier session's CMA-ES tuning "
            "pass on 10 s trials, kept only because bench/physics_settings.py draws gait vectors from it; this report "
            "does not use it.", "", *rows, "", *_tuning_cut_lines(data)]


# When the tuning pass lost its third seed: the commit that cut TUNING_SEEDS to two (git log:
# author date = when the change was made; it reached main at its commit date, 08:39 UTC)
TUNING_CUT = ("2277fe6", "2026-12-16T08:26:39Z")


def _tuning_cut_lines(data: ReportData) -> list[str]:
    """Why tuning runs of other seeds are in the data and not used: when the cut was made,
    what the running pass did after it, and whether counting the finished ones would change
    a winner."""
    seeds = data.tuning_config.seeds
    out_runs = [r for r in data.runs if r.kind == "tuning" and r.seed not in seeds]
    if not out_runs:
        return []
    cut = parse_iso(TUNING_CUT[1])

    def at(stamp: str | None) -> str:
        t = parse_iso(stamp)
        return f"{t.astimezone(UTC):%H:%M UTC}" if t else "?"

    other = ", ".join(str(x) for x in sorted({r.seed for r in out_runs}))
    planned = ", ".join(map(str, sorted({*seeds, *(r.seed for r in out_runs)})))
    started_after = [r for r in out_runs if cut and (t := parse_iso(r.meta.get("created_at"))) and t > cut]
    finished = sorted((r for r in out_runs if r.finished), key=lambda r: r.meta.get("updated_at") or "")
    stopped = sorted(r.meta.get("updated_at") or "" for r in out_runs if not r.finished)
    text = (f"*Tuning runs of seed {other}:* the tuning pass was planned on seeds {planned} and cut to "
            f"{', '.join(map(str, seeds))} for compute while it ran: the change (commit {TUNING_CUT[0]}) was "
            f"made at {at(TUNING_CUT[1])}, before any run of seed {other} had finished, but the pass already "
            "running kept its plan")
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


def reproduce(data: ReportData) -> list[str]:
    c = data.config
    return ["## Reproduce", "",
            "Rewrite this file, `experiments/tuning-pass.json` and `experiments/curves-*.png` from the committed "
            "inputs (no simulation, no server):", "",
            "```", REPORT_COMMAND, "```", "",
            "Check that the committed trials are what this checkout's simulator gives (re-simulates "
            f"{AUDIT_PER_RUN} trials of every run and a random sample of {AUDIT_SAMPLE} more, problem + params + seed, and compares each fitness bit for bit), and with `--replay` that every "
            "run's vectors are what its optimiser asks (rebuilds each run's optimiser from its algorithm, options and "
            "seed as the task manager does, tells it the stored fitnesses in order and compares every asked vector "
            "with the stored one, float for float on the data's own kind of CPU, to 1e-9 on a CPU whose BLAS kernel rounds "
            "otherwise, which it counts apart and `--exact` refuses (docs/optimisers.md, \"On another CPU\"); all runs, "
            "no simulation, seconds); each exits 1 on any difference and "
            "writes what it checked to `experiments/audit.json`, which the provenance above cites:",
            "", "```", AUDIT_COMMAND, REPLAY_COMMAND, "```", "",
            "Both hold bit for bit only on the kind of arithmetic that made the data: numpy's OpenBLAS picks its "
            "kernel by CPU, and another kernel rounds matrix products otherwise. On another kernel the CPG's trials "
            "still re-simulate bit for bit, the Fourier and LSM trials (whose controllers multiply matrices) differ, "
            "and the optimisers' asks agree only to rounding, or for a few CMA-ES runs not at all. Both audits of "
            "this data on an AMD EPYC machine are committed in `experiments/audit-amd-epyc.json`; "
            "docs/optimisers.md (\"On another CPU\") gives the figures.", "",
            "Continue or redo the measurements (a server and workers, then the runs, then the export; finished runs "
            "are reused, interrupted ones resumed):", "",
            "```",
            "modgait server --port 8642 --data-dir RUN_DATA &",
            "modgait worker --server http://127.0.0.1:8642 --procs 2 &",
            "modgait experiment run --tuning --server http://127.0.0.1:8642",
            f"modgait experiment run --server http://127.0.0.1:8642 --seeds {len(c.seeds)} -j 3",
            "modgait experiment export --server http://127.0.0.1:8642 --tuning --to experiments/",
            REPORT_COMMAND, "```", ""]


def _inputs(data: ReportData) -> list[str]:
    """The files of experiments/ the report reads (dataset.load, read_meta)."""
    from modgait.experiment import dataset
    from modgait.experiment.audit import RECORD

    return [dataset.EVALUATIONS, dataset.RUNS, dataset.HELD_OUT] + ([RECORD] if data.audit else [])


def render_markdown(data: ReportData) -> str:
    stats = main_stats(data)
    out = ["# Results: models × learning methods on the quadruped (the report's ch. 5.3, redone)", "",
           f"Generated by `{REPORT_COMMAND}` from these committed inputs only: "
           + ", ".join(f"`experiments/{name}`" for name in _inputs(data))
           + ". The same command also writes its outputs, recomputed from those inputs each time: this file, "
           "`experiments/tuning-pass.json` (the tuning pass's summary) and `experiments/curves-*.png` (the learning "
           "curves); do not edit them by hand. Every number below recomputes from the inputs with that one "
           "command.", ""]
    out += provenance(data) + status(data) + headline(data) + setup(data) + main_table(data, stats)
    out += verdicts(data, stats) + robots_section(data)
    if data.plots:
        out += ["## Learning curves", ""]
        for title, path in data.plots.items():
            out += [f"![{title}]({path})", ""]
    out += tuning_section(data) + deviations() + runs_list(data) + reproduce(data)
    return "\n".join(out).rstrip() + "\n"


def write_report(directory: Path, report_path: Path, config: GridConfig | None = None,
                 tuning_config: TuningConfig | None = None, *, plots: bool = True) -> Path:
    """Read the committed files in `directory`, write tuning-pass.json there and the report."""
    from modgait.experiment import dataset
    from modgait.experiment.tuning import summarise

    runs = dataset.load(directory)
    config = config or _config_from(runs)
    tuning_config = tuning_config or TuningConfig(duration_s=config.duration_s)
    data = ReportData(config, tuning_config, runs, dataset.read_meta(directory).get("machine", {}))
    data.tuning = summarise(runs, tuning_config.seeds)
    from modgait.experiment.audit import RECORD, data_fingerprint

    if (directory / RECORD).exists():
        data.audit = json.loads((directory / RECORD).read_text())
    data.fingerprint = data_fingerprint(directory)
    (directory / dataset.TUNING).write_text(json.dumps(data.tuning, indent=1, sort_keys=True) + "\n")
    if plots:
        from modgait.experiment.plots import learning_curves

        rel = Path(os.path.relpath(directory, report_path.parent))
        stats = main_stats(data)
        for controller in config.controllers:
            mine = [s for s in stats if s.controller == controller]
            if mine:
                path = directory / f"curves-{controller}.png"
                learning_curves(controller, mine, path)
                data.plots[f"{controller}: best so far vs evaluations"] = str(rel / path.name)
    report_path.parent.mkdir(parents=True, exist_ok=True)
    report_path.write_text(render_markdown(data))
    return report_path


def _config_from(runs: Sequence[Run]) -> GridConfig:
    """The planned grid of the data: the default grid at the trial length the runs used."""
    durations = {duration(r) for r in runs if r.kind != "tuning"}
    robots = tuple(sorted({r.robot for r in runs if r.kind == "grid" and r.robot != "quadruped"}))
    kw: dict[str, Any] = {"robots": robots}
    if robots:
        kw["robot_method"] = next(r.method for r in runs if r.kind == "grid" and r.robot in robots)
    return GridConfig(duration_s=durations.pop(), **kw) if len(durations) == 1 else GridConfig(**kw)
