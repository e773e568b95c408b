"""Where do learned optima land in the CPG's box? `python bench/optima_bounds.py --server URL`.

Issue 31, point 4: per parameter of the runs' best vectors, the share of runs whose best
lies within 2 % of the box's width from a bound (|p -+ 1| <= 0.04 in the optimiser's
[-1, 1] coordinates), with the physical value of each bound (sim/controllers/cpg.py:
frequency f_min .. f_max, amplitude 0 .. the joint's half range, offset -+ offset_span x half
range / 2, lag -+ phase_span x pi). A parameter whose optima pile up on a bound is cut off
by the box there; a lag on -+pi is not (both ends are the same lag).

    python bench/optima_bounds.py --server URL [--server URL2] [--prefix headline-] [--json OUT]
    python bench/optima_bounds.py --export experiments/DIR [--json OUT]   # runs.json + evaluations.jsonl.gz
    python bench/optima_bounds.py --from-json OUT                        # reprint

From a server it reads each run's best evaluation (GETs only; a run still going says so),
from an export the best done evaluation of each run. Runs of other controllers than the
CPG are skipped.
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from modgait import sim  # noqa: E402

NEAR = 0.04  # 2 % of the box's width (2) in the optimiser's coordinates


def from_server(url: str, prefix: str, finished_only: bool = False) -> list[dict[str, Any]]:
    from modgait.protocol.client import ApiClient

    out = []
    with ApiClient(url) as client:
        for run in client.iter_runs():
            best = run.get("best")
            if not run["name"].startswith(prefix) or not best or run["problem"].get("controller", {}).get("type") != "cpg":
                continue
            if run.get("validates") or (finished_only and run["status"] != "finished"):
                continue  # a held-out validation is no learning run (its best is another run's)
            done = sum(run["counts"].get(k, 0) for k in ("done", "failed", "pruned"))
            out.append({"run": run["name"], "status": run["status"], "evaluations": done,
                        "budget": (run.get("budget") or {}).get("max_evaluations"), "problem": run["problem"],
                        "fitness": best["fitness"], "params": best["params"]})
    return out


def from_export(folder: Path) -> list[dict[str, Any]]:
    best: dict[str, dict[str, Any]] = {}
    with gzip.open(folder / "evaluations.jsonl.gz", "rt") as fh:
        for line in fh:
            e = json.loads(line)
            if e.get("status") != "done" or e.get("fitness") is None:
                continue
            if e["problem"].get("controller", {}).get("type") != "cpg":
                continue
            b = best.get(e["run"])
            if b is None or e["fitness"] > b["fitness"]:
                best[e["run"]] = {"run": e["run"], "status": "exported", "evaluations": None, "budget": e.get("budget"),
                                  "problem": e["problem"], "fitness": e["fitness"], "params": e["params"]}
    return list(best.values())


def bounds_of(problem: dict[str, Any]) -> list[tuple[str, str, float, float]]:
    """Per coordinate: (name, unit, physical value at -1, at +1)."""
    prob = sim.parse_problem(problem)
    spec, layout = prob.controller, prob.layout
    lower, upper = layout.joint_ranges()
    half = (np.asarray(upper) - np.asarray(lower)) / 2.0
    names = [p.name for p in prob.parameters]
    n = layout.n_dofs
    k = 1 if spec.shared_offset else n
    out = [("frequency", "Hz", spec.freq_min_hz, spec.freq_max_hz)]
    out += [(names[1 + i], "rad", 0.0, float(half[i])) for i in range(n)]
    out += [(names[1 + n + i], "rad", -spec.offset_span * float(half[i]) / 2, spec.offset_span * float(half[i]) / 2)
            for i in range(k)]
    out += [(names[1 + n + k + i], "rad", -spec.phase_span * math.pi, spec.phase_span * math.pi) for i in range(n - 1)]
    return out


_ORDER = ["frequency", "amplitude", "offset", "lag"]  # the vector's order


def family(name: str) -> str:
    return name.split(".", 1)[0]


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    rows: dict[str, dict[str, Any]] = {}
    for r in runs:
        for (name, unit, lo, hi), p in zip(bounds_of(r["problem"]), r["params"], strict=True):
            for key in (name, f"{family(name)} (all)") if family(name) != name else (name,):
                row = rows.setdefault(key, {"parameter": key, "unit": unit, "bounds": [lo, hi], "values": []})
                row["values"].append(float(p))
    table = []
    for row in rows.values():
        v = np.asarray(row["values"])
        table.append({**row, "n": len(v), "at_lower": float(np.mean(v <= -1 + NEAR)),
                      "at_upper": float(np.mean(v >= 1 - NEAR)), "median": float(np.median(v))})
    table.sort(key=lambda row: (_ORDER.index(family(row["parameter"].split(" ")[0])), row["parameter"].endswith("(all)")))
    return {"near": NEAR, "runs": runs, "table": table}


def print_table(summary: dict[str, Any]) -> None:
    runs = summary["runs"]
    going = sum(r["status"] not in ("finished", "exported") for r in runs)
    print(f"{len(runs)} runs' best vectors ({going} of them still running); within {100 * summary['near'] / 2:g} % of "
          "the box's width from a bound")
    print("| parameter | bounds | values | at the lower bound | at the upper bound | median p |")
    print("|---|---|---|---|---|---|")
    for row in summary["table"]:
        lo, hi = row["bounds"]
        print(f"| {row['parameter']} | {lo:.3g} .. {hi:.3g} {row['unit']} | {row['n']} | {100 * row['at_lower']:.0f} % "
              f"| {100 * row['at_upper']:.0f} % | {row['median']:+.2f} |")
    print("\nruns:")
    for r in runs:
        done = f"{r['evaluations']}/{r['budget']}" if r["evaluations"] is not None else "exported"
        print(f"  {r['run']}: {r['status']} ({done} evaluations), best {r['fitness']:.3f}, "
              f"params {[round(p, 3) for p in r['params']]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--server", action="append", help="a task server (read with GETs only; repeatable)")
    src.add_argument("--export", type=Path, help="an experiment export folder (evaluations.jsonl.gz)")
    src.add_argument("--from-json", type=Path, help="reprint a summary written with --json")
    ap.add_argument("--prefix", default="", help="only runs whose name starts with this")
    ap.add_argument("--finished", action="store_true", help="only runs that have finished (--server)")
    ap.add_argument("--json", type=Path, help="write the summary (every run's best vector)")
    args = ap.parse_args()
    if args.from_json:
        summary = json.loads(args.from_json.read_text())
    else:
        runs = [r for url in args.server for r in from_server(url, args.prefix, args.finished)] if args.server else from_export(args.export)
        runs = [r for r in runs if r["run"].startswith(args.prefix)]
        summary = summarise(runs)
    print_table(summary)
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1) + "\n")


if __name__ == "__main__":
    main()
