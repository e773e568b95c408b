"""The section "Where every figure was computed": the runs' and held-out scores' pools, the
machine, and what the committed audit record checked."""

from __future__ import annotations

import re
from collections import Counter
from typing import Any

from modgait.experiment.dataset import Run
from modgait.experiment.report.data import ReportData


def held_out_pool(run: Run) -> str:
    """Where the run's held-out score was computed, as its record says (grammar mended)."""
    note = str((run.held_out or {}).get("computed_on", "") or "not recorded")
    return note.replace("(1 processes", "(1 process")


def held_out_pool_short(run: Run) -> str:
    if not run.held_out:
        return "—"
    m = re.search(r"\((\d+) process", held_out_pool(run))
    return f"local, {m.group(1)} proc." if m else held_out_pool(run)


def provenance(data: ReportData) -> list[str]:
    learned = [r for r in data.runs]
    workers = sorted({w for r in learned for w in r.meta.get("workers", [])})
    notes = sorted({r.meta.get("computed_on", "") for r in learned if r.meta.get("computed_on")})
    by_pool: dict[str, list[Run]] = {}
    for r in data.runs:
        if r.held_out:
            by_pool.setdefault(held_out_pool(r), []).append(r)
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


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _made_at(part: dict[str, Any]) -> str:
    """Which code (commit, clean or not) and CPU made one part of the audit record."""
    code = part.get("code") or {}
    commit = str(code.get("commit") or "")
    if not commit:
        return "made at an unrecorded commit"
    if commit == "unknown":
        return "made outside a git checkout (commit unknown)"
    changed = list(code.get("changed") or [])
    state = ("dirty: " + _plural(len(changed), "changed tracked file") + " of the packages"
             + (f" ({', '.join(changed[:3])}{', …' if len(changed) > 3 else ''})" if changed else "")
             if code.get("dirty") else "clean" if code.get("dirty") is False else "clean state unknown")
    where = part.get("platform")  # records made before it was recorded name no CPU
    on = f" on {where['cpu']} (BLAS kernel {where.get('blas_core') or 'unknown'})" if where else ""
    return f"made at commit {commit[:10]} ({state}){on}"


def _resimulation_part(r: dict[str, Any]) -> str:
    """The re-simulation's line: how many trials, drawn how, and how many differ."""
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
        what.append(f"{_plural(k, 'trial')} of {each}"
                    + (f" (all trials of the {_plural(fewer, 'run')} with fewer)" if fewer else ""))
    if sampled or not per_run:
        what.append(f"{'plus ' if per_run else ''}{len(sampled)} drawn at random from the "
                    + ("rest" if per_run else "evaluations and held-out records")
                    + f" ({held} of them held-out)")
    return (f"{s['trials']} trials re-simulated, {_made_at(r)}, {s['differ']} differ"
            + (" (bit for bit)" if s["differ"] == 0 else "") + f" — {', '.join(what)}")


def _replay_part(r: dict[str, Any]) -> str:
    """The optimiser replay's line: vectors asked again, runs that differ, to what precision."""
    s = r["summary"]
    exactness = ("" if "rounding" not in s or (s["differ"] and not s["rounding"]) else
                 " (float for float)" if not s["rounding"] else
                 f" ({s['exact']} float for float, {s['rounding']} only to rounding: that CPU's arithmetic is not "
                 "the data's)")
    return (f"the optimiser replay, {_made_at(r)}, asked again {s['vectors']} vectors of {s['runs']} runs, "
            f"{s['differ']} runs differ{exactness}")


def _audit_line(data: ReportData) -> str:
    """What the committed audit record (experiments/audit.json) checked and at which commit,
    or that none is committed. Everything comes from the record (no git: the report must
    regenerate byte for byte anywhere)."""
    rec = data.audit
    head = "- **Audit of the data against this code** (`modgait experiment audit`, [Reproduce](#reproduce)): "
    if not rec:
        return head + ("**no audit record is committed** (`experiments/audit.json`), so the audits the learning "
                       "runs' note cites are not checkable here.")
    parts = []
    stale = False
    if (r := rec.get("resimulation")):
        parts.append(_resimulation_part(r))
        stale |= r.get("data") != data.fingerprint
    if (r := rec.get("replay")):
        parts.append(_replay_part(r))
        stale |= r.get("data") != data.fingerprint
    note = (" **The record was made on other data than the committed inputs** (its sha256 differ): rerun the "
            "audit.") if stale else ""
    return head + "; ".join(parts) + " (`experiments/audit.json`)." + note
