"""The section on the report's headline experiment (40 generations of its GA through the
server and workers), its wall time next to the report's 12 hours."""

from __future__ import annotations

from modgait.experiment.grid import HEADLINE_GENERATIONS
from modgait.experiment.machine import parse_iso
from modgait.experiment.quotes import REPORT_CLAIMS
from modgait.experiment.report.data import ReportData, duration, fmt, speed
from modgait.protocol.status import RunStatus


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
    state = RunStatus.FINISHED.value if r.finished else f"**not finished** ({r.done} of {r.budget} evaluations so far)"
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
