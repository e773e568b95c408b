"""The tuning pass behind the "push past the report" rows of docs/results.md.

Runs candidate settings (CPG parameterisation + optimiser options) on the quadruped's
CPG at one evaluation budget, in-process on a pool of processes (no server: this is a
search over settings, not a measurement of the system), and prints one line per
candidate: the mean final best of its runs and the mean *held-out* distance of each run's
best vector (three more min-of-three evaluations on trial seeds no run ever saw, so a
lucky min-of-three does not count). Tuning seeds (default 100-102) are disjoint from the grid's seeds (0-4), so
the settings picked here are confirmed on runs they were not picked on.

Evaluations use the server's trial-seed derivation (modgait/seeds.derive_seed), so
a candidate run here is bit-identical to the same run through `modgait experiment`.

    python bench/tune_push.py                     # every candidate, 3 seeds, 250 evals
    python bench/tune_push.py --only cma-es,cma-es-f13 --seeds 100,101 --budget 100
    python bench/tune_push.py --json experiments/tuning.json   # also keep the figures
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from modgait.experiment.grid import METHODS, REPORT_ERA_CPG, Method  # noqa: E402
from modgait.experiment.validate import (  # noqa: E402
    HELD_OUT_EVALUATIONS,
    held_out_score,
    held_out_seeds,
    trial_fitness,
)
from protocol.seeds import derive_seed  # noqa: E402
from sim.problem import parse_problem  # noqa: E402
from taskmanager.optimisers import make_optimiser  # noqa: E402

# label -> Method (optimiser, options, CPG settings over the library defaults). Labels of
# the grid's METHODS are taken from there, so an entry there is exactly what ran here.
F13 = {"cpg": {"freq_min_hz": 1.0, "freq_max_hz": 3.0}}
CANDIDATES: dict[str, Method] = {
    "ga-report": METHODS["ga-report"],
    "ga-f022": Method("ga", {}, {"cpg": REPORT_ERA_CPG}),
    "cma-es-f022": Method("cma-es", {}, {"cpg": REPORT_ERA_CPG}),
    "cma-es-f13": Method("cma-es", {}, F13),
    "cma-es-f125": Method("cma-es", {}, {"cpg": {"freq_min_hz": 1.0, "freq_max_hz": 2.5}}),
    "cma-es-f13-s06": Method("cma-es", {"sigma0": 0.6}, F13),
    "cma-es-f13-p8": Method("cma-es", {"popsize": 8}, F13),
    "ga-f13": Method("ga", {}, F13),
    "cma-es-f125-s06": Method("cma-es", {"sigma0": 0.6}, {"cpg": {"freq_min_hz": 1.0, "freq_max_hz": 2.5}}),
    "cma-es-f125-p8": Method("cma-es", {"popsize": 8}, {"cpg": {"freq_min_hz": 1.0, "freq_max_hz": 2.5}}),
    "cma-es-f1525": Method("cma-es", {}, {"cpg": {"freq_min_hz": 1.5, "freq_max_hz": 2.5}}),
}


def problem(cpg: dict[str, Any], duration_s: float) -> dict[str, Any]:
    return {
        "kind": "locomotion",
        "robot": {"preset": "quadruped"},
        "controller": {"type": "cpg", **cpg},
        "sim": {"duration_s": duration_s},
    }


def run_one(
    pool: Any, label: str, seed: int, budget: int, trials: int, duration_s: float
) -> dict[str, Any]:
    method = CANDIDATES[label]
    algorithm, options = method.algorithm, method.options
    prob = problem(method.controller.get("cpg", {}), duration_s)
    opt = make_optimiser(algorithm, parse_problem(prob).dimension, seed, options)
    index, best, best_x, curve = 0, -float("inf"), None, []
    while index < budget and not opt.done:
        batch = [np.asarray(v, dtype=float) for v in opt.ask()]
        batch_fits = batch[: budget - index]
        jobs = [(prob, list(map(float, x)), derive_seed(seed, index + i, t))
                for i, x in enumerate(batch_fits) for t in range(trials)]  # fmt: skip
        trial_fits = pool.map(trial_fitness, jobs, chunksize=trials)
        fits = [min(trial_fits[i * trials : (i + 1) * trials]) for i in range(len(batch_fits))]
        for x, f in zip(batch_fits, fits, strict=True):
            index += 1
            if f > best:
                best, best_x = f, x
            curve.append(best)
        if len(batch_fits) < len(batch):
            break  # the budget cut the last population: it is never told
        opt.tell(batch, fits)
    record = {"label": label, "seed": seed, "best": best, "params": [float(v) for v in best_x],
              "evaluations": index, "curve": curve, "problem": prob, "trials": trials}  # fmt: skip
    rescore(pool, record)
    return record


def rescore(pool: Any, record: dict[str, Any]) -> None:
    """The held-out score of a record's best vector, as the report computes it
    (modgait/experiment/validate.py): HELD_OUT_EVALUATIONS fresh min-of-N evaluations."""
    n = record["trials"] * HELD_OUT_EVALUATIONS
    seeds = held_out_seeds(record["seed"], n)
    fits = pool.map(trial_fitness, [(record["problem"], record["params"], s) for s in seeds])
    record["held_out_trials"] = fits
    record["held_out_mean"] = held_out_score(fits, record["trials"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=",".join(CANDIDATES),
                    help="comma-separated candidate labels ('none' with --markdown: only write the table)")
    ap.add_argument("--seeds", default="100,101,102")
    ap.add_argument("--budget", type=int, default=250)
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--procs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--json", type=Path, help="keep every run's figures in this JSON file (reused on rerun)")
    ap.add_argument("--markdown", type=Path, help="write the table of every candidate in --json here")
    args = ap.parse_args()
    labels = [s for s in args.only.split(",") if s] if args.only != "none" else []
    for name in labels:
        if name not in CANDIDATES:
            ap.error(f"unknown candidate {name!r} (choose from {', '.join(CANDIDATES)})")
    seeds = [int(s) for s in args.seeds.split(",")]
    done: list[dict[str, Any]] = []
    if args.json and args.json.exists():
        done = json.loads(args.json.read_text())
    print(f"{len(labels)} candidates x seeds {seeds}, budget {args.budget} evaluations of "
          f"min of {args.trials} x {args.duration:g} s, {args.procs} processes", flush=True)  # fmt: skip
    with mp.get_context("spawn").Pool(args.procs) as pool:
        stale = [r for r in done if len(r.get("held_out_trials") or ()) != r["trials"] * HELD_OUT_EVALUATIONS]
        for r in stale:  # recorded before the held-out score was defined as it is now
            r.setdefault("problem", problem(r.get("cpg") or {}, r["duration_s"]))
            rescore(pool, r)
        if stale and args.json:
            args.json.write_text(json.dumps(done, indent=1))
            print(f"re-scored {len(stale)} recorded runs on held-out seeds", flush=True)
        for label in labels:
            t0 = time.perf_counter()
            runs = []
            for seed in seeds:
                key = (label, seed, args.budget, args.trials, args.duration)
                old = [r for r in done if (r["label"], r["seed"], r["budget"], r["trials"],
                                           r["duration_s"]) == key]  # fmt: skip
                if old:
                    runs.append(old[0])
                    continue
                r = run_one(pool, label, seed, args.budget, args.trials, args.duration)
                r.update(budget=args.budget, trials=args.trials, duration_s=args.duration,
                         algorithm=CANDIDATES[label].algorithm, options=CANDIDATES[label].options,
                         cpg=CANDIDATES[label].controller.get("cpg", {}))  # fmt: skip
                runs.append(r)
                done.append(r)
                if args.json:
                    args.json.write_text(json.dumps(done, indent=1))
                print(f"  {label} seed {seed}: best {r['best']:.2f} m, held-out mean "
                      f"{r['held_out_mean']:.2f} m", flush=True)  # fmt: skip
            best = [r["best"] for r in runs]
            held = [r["held_out_mean"] for r in runs]
            print(f"{label:18s} best {statistics.fmean(best):.2f} ± {statistics.pstdev(best):.2f}  "
                  f"held-out {statistics.fmean(held):.2f} ± {statistics.pstdev(held):.2f}  "
                  f"min {min(held):.2f}  ({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
    if args.markdown:
        args.markdown.write_text(markdown(done))
        print(f"wrote {args.markdown}")


def markdown(done: list[dict[str, Any]]) -> str:
    """One row per (candidate, budget): its settings, final best and held-out figures."""
    groups: dict[tuple[str, int, int, float], list[dict[str, Any]]] = {}
    for r in done:
        groups.setdefault((r["label"], r["budget"], r["trials"], r["duration_s"]), []).append(r)
    head = [
        "# Tuning pass: CPG parameterisation and optimiser settings on the quadruped",
        "",
        "Generated by `python bench/tune_push.py --json experiments/tuning.json --markdown docs/tuning.md`;",
        "do not edit by hand. Each candidate ran in-process (no server; the trial seeds are the",
        "server's, so each run is bit-identical to the same run through `modgait experiment`) on the",
        "quadruped's CPG, 10 s trials, one evaluation = the minimum of 3 trials, on tuning seeds",
        "100-102 (the grid in [results.md](results.md) uses seeds 0-4, so the winners are confirmed",
        "on runs they were not picked on). *Final best*: the run's best evaluation (mean ± std over",
        "seeds). *Held-out*: that best vector evaluated 3 more times on trial seeds no run used, each",
        "the min of 3 trials, averaged (the final best is the luckiest of hundreds of noisy",
        "evaluations; this is not). Ranked by held-out mean per budget.",
        "",
    ]
    rows = ["| candidate | algorithm, options | CPG settings | budget | seeds | final best (m) "
            "| held-out (m), mean ± std | worst seed held-out (m) |",
            "|---|---|---|---|---|---|---|---|"]
    ranked = sorted(groups.items(), key=lambda kv: (kv[0][1], -statistics.fmean(r["held_out_mean"] for r in kv[1])))
    for (label, budget, _trials, _duration), runs in ranked:
        best = [r["best"] for r in runs]
        held = [r["held_out_mean"] for r in runs]
        cpg = runs[0]["cpg"] or "defaults"
        rows.append(
            f"| {label} | {runs[0]['algorithm']} {runs[0]['options'] or '(defaults)'} | {cpg} | {budget} "
            f"| {', '.join(str(r['seed']) for r in sorted(runs, key=lambda r: r['seed']))} "
            f"| {statistics.fmean(best):.2f} ± {_std(best):.2f} "
            f"| {statistics.fmean(held):.2f} ± {_std(held):.2f} | {min(held):.2f} |")
    return "\n".join(head + rows + picked(groups)) + "\n"


def _std(values: list[float]) -> float:
    """Sample standard deviation (ddof 1), as in docs/results.md; 0 for one value."""
    return statistics.stdev(values) if len(values) > 1 else 0.0


def picked(groups: dict[tuple[str, int, int, float], list[dict[str, Any]]]) -> list[str]:
    """Which candidate today's defaults are, and how far it is from the report's GA."""
    from sim.controllers import CPGSpec

    spec = CPGSpec(type="cpg")
    default_cpg = {"freq_min_hz": spec.freq_min_hz, "freq_max_hz": spec.freq_max_hz}
    out = ["", "## Picked", ""]
    for (label, budget, _t, _d), runs in groups.items():
        r0 = runs[0]
        if r0["algorithm"] != "cma-es" or r0["options"] or r0["cpg"] != default_cpg:
            continue
        ref = groups.get(("ga-report", budget, _t, _d))
        mine = statistics.fmean(r["held_out_mean"] for r in runs)
        line = (f"- Today's defaults (CMA-ES with its defaults on the default CPG, "
                f"{spec.freq_min_hz:g}-{spec.freq_max_hz:g} Hz) are `{label}`: held-out {mine:.2f} m at {budget} "
                "evaluations")
        if ref:
            theirs = statistics.fmean(r["held_out_mean"] for r in ref)
            line += f", {mine / theirs:.2f}x the report's GA on the report-era CPG ({theirs:.2f} m)"
        out.append(line + ".")
    return out


if __name__ == "__main__":
    main()
