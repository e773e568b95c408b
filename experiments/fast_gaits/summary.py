"""``summary``: every table and one-line result of experiments/fast-gaits.md, reprinted from the
records."""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from modgait.experiment.aggregate import body_lengths_per_s

from .common import BEST_SO_FAR_AT, read
from .comparisons import bodies_table, compared_table, extended_tables, grid_run_of
from .scans import held_out_again_line, lag_screen_line, phase_scan_line, spread_row

PAIR_WITH = "cma-es-default"  # every other run is paired with this one (same seed, budget)


def _restarts(r: dict[str, Any]) -> str:
    """Evaluations at which the optimiser restarted (older records did not keep it: —), or
    for screened-cma-es where its screen and refinement began."""
    summary = r.get("optimiser", {})
    if "stage_starts" in summary:
        starts = sorted(summary["stage_starts"].items(), key=lambda kv: kv[1])  # in stage order
        return ", ".join(f"{k} {v}" for k, v in starts if k != "descent")
    at = summary.get("restarted_at", [] if summary.get("restarts") == 0 else None)
    if at is None:
        return "—"
    return ", ".join(str(k) for k in at) if at else "none"


def _wall(r: dict[str, Any]) -> str:
    """Wall time of the compute this record did; a --reuse run did not simulate its prefix."""
    reused = r.get("reused")
    if not reused:
        return f"{r['wall_s']:.0f}"
    if "grid_run" in reused:
        return (f"{r['wall_s']:.0f} (evaluations 1-{reused['evaluations']} from the grid run, "
                f"its last {reused['verified_evaluations']} re-simulated to check)")
    if reused.get("best_vector_max_abs_diff", 0.0) > 0.0:  # reused on another CPU's arithmetic
        checked = (f"asks within {reused['best_vector_max_abs_diff']:.2g} of the source's best vector; its last "
                   f"{reused['verified_evaluations']} re-simulated, {reused['resimulated_equal']} bit for bit")
    else:
        checked = f"its last {reused['verified_evaluations']} re-simulated to check"
    return (f"{r['wall_s']:.0f} (evaluations 1-{reused['evaluations']} reused from line {reused['from_line']}, "
            f"{checked})")


TOLX = (0.2, 0.15, 0.1, 0.07, 0.05, 0.03, 0.02)
TOLFUN = (2.0, 1.0, 0.7, 0.5, 0.3)


def _stop_table(r: dict[str, Any]) -> None:
    """Where pycma's tolx / tolfun would have fired in a recorded restart-free CMA-ES run:
    its fitness trace replayed through the optimiser (no simulation; before the first stop
    the asks are the recorded run's, as for --reuse), and its step sizes on the way."""
    from modgait.taskmanager.optimisers import make_optimiser

    fit = r["fitness"]

    def replay(options: dict[str, Any], each: Any = None) -> Any:
        opt = make_optimiser("cma-es", len(r["best_params"]), r["seed"], {**r["algorithm"]["options"], **options})
        told = 0
        while not opt.done:
            batch = opt.ask()
            if told + len(batch) > len(fit):
                break
            opt.tell(batch, fit[told:told + len(batch)])
            told += len(batch)
            if each is not None:
                each(opt, told)
        return opt, told

    steps: dict[int, tuple[float, float]] = {}

    def step(opt: Any, told: int) -> None:
        es = opt._es  # the pycma strategy: its step per coordinate, as tolx reads it
        sx = es.sigma * es.sigma_vec.scaling * np.sqrt(es.dC)
        pc = np.abs(es.sigma * es.sigma_vec.scaling * es.pc)
        steps[told] = (float(es.sigma), float(max(sx.max(), pc.max())))

    replay({}, step)
    print(f"\n{r['label']} seed {r['seed']} ({len(fit)} evaluations): sigma / tolx's max step at")
    print("| evaluations | " + " | ".join(str(k) for k in sorted(steps) if k % 110 == 0) + " |")
    print("|---|" + "---|" * sum(1 for k in steps if k % 110 == 0))
    print("| sigma / max step | " + " | ".join(f"{steps[k][0]:.3f} / {steps[k][1]:.3f}"
                                              for k in sorted(steps) if k % 110 == 0) + " |")
    curve = np.maximum.accumulate(np.array(fit))
    print("\n| stop | fires after (evaluations) | best so far then (m) |")
    print("|---|---|---|")
    for key, values in (("tolx", TOLX), ("tolfun", TOLFUN)):
        for v in values:
            opt, told = replay({key: v})
            fired = f"{told}" if opt.done else f"not within {len(fit)}"
            print(f"| {key} {v:g} | {fired} | {curve[told - 1]:.2f} |")


def cmd_summary(args: argparse.Namespace) -> None:
    recs = read(Path(args.out))
    for r in recs:
        if r["kind"] == "scan":
            top = r["points"][0]
            print(f"scan {r['scan']} ({len(r['points'])} gaits, {json.dumps(r['problem']['controller'])}): best "
                  f"{top['fitness']:.2f} m at f={top['freq']} amp={top['amp']} off={top['offset']} {top['pattern']}")
        elif r["kind"] == "phase-scan":
            print(phase_scan_line(r))
        elif r["kind"] == "lag-screen":
            print(lag_screen_line(r))
        elif r["kind"] == "held-out-again":
            print(held_out_again_line(r))
        elif r["kind"] in ("probe", "servo-diagnostic"):
            pts = ", ".join(f"{'v' + str(int(p['vmax'])) + ' ' if 'vmax' in p else ''}"
                            f"{p['freq']:g} Hz{' a' + str(p['amp']) if 'amp' in p else ''}: {p['fitness']:.2f}"
                            for p in r["points"])
            print(f"{r['kind']} {r.get('label', '')} {json.dumps(r['problem']['controller'])}: {pts}")
    print("\n| run | controller | algorithm | seed | budget | best so far at 360 / 720 / 1000 (m) | restarts at "
          "| final best (m) | held-out scores (m) | held-out (m) | BL/s | wall (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in recs:
        if r["kind"] != "run":
            continue
        at = dict(zip(BEST_SO_FAR_AT, r["best_so_far"], strict=False))
        ctl = {k: v for k, v in r["problem"]["controller"].items() if k != "type"}
        shown = "the grid run's" if grid_run_of(r) else f"`{json.dumps(ctl)}`" if ctl else "`defaults`"
        print(f"| {r['label']} | {shown} | {r['algorithm']['name']} "
              f"`{json.dumps(r['algorithm']['options'])}` | {r['seed']} | {r['budget']} | "
              + " / ".join(f"{at[k]:.2f}" if k in at else "—" for k in (360, 720, 1000))
              + f" | {_restarts(r)} | {r['best']:.2f} | {', '.join(f'{v:.2f}' for v in r['held_out_scores'])} "
              f"| {r['held_out']:.2f} | {r['held_out_bl_s']:.3f} | {_wall(r)} |")
    print()
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in recs:
        if r["kind"] == "run":
            groups.setdefault(f"{r['label']} {r['robot']} b{r['budget']}", []).append(r)
    print("| label | budget | seeds | final best (m) | held-out per seed (m) | held-out mean (m) | BL/s |")
    print("|---|---|---|---|---|---|---|")
    for rs in groups.values():
        held = [r["held_out"] for r in rs]
        print(f"| {rs[0]['label']} | {rs[0]['budget']} | {', '.join(str(r['seed']) for r in rs)} "
              f"| {statistics.fmean(r['best'] for r in rs):.2f} | {', '.join(f'{h:.2f}' for h in held)} "
              f"| {statistics.fmean(held):.2f} | {body_lengths_per_s(rs[0]['problem'], statistics.fmean(held)):.3f} |")
    # paired: the same seed and budget with the library defaults (same first random mean, same
    # trial seeds; a restart variant asks the same vectors as the default until its first restart)
    def key(r: dict[str, Any]) -> tuple[str, int, int]:
        return r["robot"], r["seed"], r["budget"]

    default = {key(r): r for r in recs if r["kind"] == "run" and r["label"] == PAIR_WITH}
    pairs = [(r, default[key(r)]) for r in recs if r["kind"] == "run"
             and r["label"] != PAIR_WITH and key(r) in default]
    print(f"\n| label | seed | budget | held-out (m) | {PAIR_WITH} held-out (m) | difference (m) |")
    print("|---|---|---|---|---|---|")
    for r, d in pairs:
        print(f"| {r['label']} | {r['seed']} | {r['budget']} | {r['held_out']:.2f} | {d['held_out']:.2f} "
              f"| {r['held_out'] - d['held_out']:+.2f} |")
    spreads = [r for r in recs if r["kind"] == "spread"]
    if spreads:
        print("\n| run | seed | budget | trials | min (m) | 10th percentile (m) | median (m) | max (m) | mean (m) "
              "| trials below 10 m | expected min of 3 (m) | held-out (m) |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in spreads:
            print(spread_row(r))
    extended_tables(recs, Path(args.data))
    compared_table(recs)
    descents_table(recs)
    bodies_table(recs)
    stages_table(recs)
    for r in recs:
        if (r["kind"] == "run" and r.get("fitness") and r["algorithm"]["name"] == "cma-es" and not grid_run_of(r)
                and r.get("optimiser", {}).get("restarts") == 0 and r.get("around") is None):
            _stop_table(r)


def descents_table(recs: Sequence[dict[str, Any]]) -> None:
    """What each descent of a restarting cma-es run found (its strategies, split where the
    optimiser recorded each restart): the best fitness told in it and at which evaluation,
    which descent holds the run's best (the vector held out), and the held-out score."""
    runs = [r for r in recs if r["kind"] == "run" and r["algorithm"]["name"] == "cma-es" and r.get("fitness")
            and (r.get("optimiser") or {}).get("restarted_at")]
    if not runs:
        return
    print("\n| run | seed | budget | descents (evaluations) | best of each descent (m, at evaluation) "
          "| descent kept | held-out (m) |")
    print("|---|---|---|---|---|---|---|")
    for r in runs:
        fit = np.array(r["fitness"])
        edges = [0, *r["optimiser"]["restarted_at"], len(fit)]
        spans = [(a, b) for a, b in itertools.pairwise(edges) if b > a]
        bests = [(float(fit[a:b].max()), a + int(np.argmax(fit[a:b])) + 1) for a, b in spans]
        kept = 1 + max(range(len(bests)), key=lambda i: (bests[i][0], -i))  # the first of equal bests, as the run keeps it
        print(f"| {r['label']} | {r['seed']} | {r['budget']} | {', '.join(f'{a + 1}-{b}' for a, b in spans)} "
              f"| {', '.join(f'{f:.2f} ({k})' for f, k in bests)} | {kept} | {r['held_out']:.2f} |")


def stages_table(recs: Sequence[dict[str, Any]]) -> None:
    """What each stage of a screened-cma-es run found: the best fitness told by the end of
    its descent, in its screen (and how many screened vectors beat the descent's best), and
    in its refinement; then its held-out score."""
    runs = [r for r in recs if r["kind"] == "run" and r["algorithm"]["name"] == "screened-cma-es"]
    if not runs:
        return
    print("\n| run | seed | budget | best of the descent (m) | best of the screen (m) | screened above the descent's best "
          "| best of the refinement (m) | held-out (m) |")
    print("|---|---|---|---|---|---|---|---|")
    def best(fit: np.ndarray) -> str:
        return f"{fit.max():.2f}" if fit.size else "—"  # a stage the budget never reached

    for r in runs:
        starts, fit = r["optimiser"]["stage_starts"], np.array(r["fitness"])
        a, b = starts.get("screen", len(fit)), starts.get("refine", len(fit))
        descent, screen, refine = fit[:a], fit[a:b], fit[b:]
        print(f"| {r['label']} | {r['seed']} | {r['budget']} | {best(descent)} | {best(screen)} "
              f"| {int(np.sum(screen > descent.max()))} of {len(screen)} | {best(refine)} | {r['held_out']:.2f} |")
