"""Cheaper physics at the same ranking? `python bench/physics_settings.py [--json OUT]`.

For each candidate setting (time step, control rate, solver iterations) every parameter
vector of a fixed set is scored like the server scores it (min of 3 trials, quadruped +
CPG, 20 s) with the same trial seeds per vector in every setting: ``derive_seed(100, i, t)``
(tuning seeds, disjoint from the comparison grid's 0-4). Printed per setting: the Spearman
rank correlation with the default setting's fitness, the wall-time speed-up over the
default (CPU seconds of 20 of the vectors, every setting of a vector run back to back in
one process, see ``_timing_task``), the hand-made walk's mean distance over 6 seeds relative to
the default, and how many vectors were penalised. The row ``default, other seeds`` is the
noise ceiling: the default setting again with different trial seeds (``derive_seed(200,
...)``); no setting can rank closer to the default than the default itself does.

``--trial-length SETTING`` adds the trial-length check for that setting: min-of-3 fitness
with 10 s trials vs 20 s trials, same seeds, Spearman rho.

Vectors (100): 50 uniform random in [-1, 1]^12; the 33 best vectors of the tuning runs in
experiments/tuning.json (optimiser-found gaits; their frequency parameter re-encoded to
the default CPG range so each is the same physical gait); the hand-made walk
(sim.gaits) and 16 perturbations of it (Gaussian, sigma 0.05-0.4, clipped).

``--servo envelope`` (or ``pid``) runs every setting with that servo model instead of the
idealised ``position`` motor the committed study used (docs/sim.md, Servos); its scores are
cached under their own keys, so one cache holds both. The rows ``1/480 s`` and ``1/960 s``
are the fine-step references of a redo (issue 31, point 5).

Resumable: finished (servo, setting, duration, vector) scores are appended to ``--cache``
(JSON lines) and reused. ``--from-json FILE`` reprints the table from a committed output.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import spearmanr

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from modgait.protocol.aggregates import aggregate  # noqa: E402
from modgait.protocol.seeds import derive_seed  # noqa: E402
from modgait.sim.gaits import quadruped_cpg_walk  # noqa: E402

from modgait import sim  # noqa: E402
from modgait.offline import TrialPool  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SEED_ROOT = 100  # trial seeds derive_seed(100, i, t): a tuning seed, not the grid's 0-4
CEILING_ROOT = 200  # the noise-ceiling row's other seeds
TRIALS = 3
WALK_SEEDS = 6
WALK_INDEX = 1000  # derive_seed(SEED_ROOT, WALK_INDEX + k, 0): the walk's own seeds

# The baseline is the default before this study (1/240 s, 100 Hz, 50 solver iterations),
# spelt out so the rows do not move when sim.defaults changes.
BASE = {"timestep_s": 1 / 240, "control_hz": 100.0, "solver_iterations": 50}


def _row(seed_root: int = SEED_ROOT, **overrides: float) -> tuple[dict[str, float], int]:
    return {**BASE, **overrides}, seed_root


# name -> (sim settings, trial seed root)
SETTINGS: dict[str, tuple[dict[str, float], int]] = {
    "default (1/240 s, 100 Hz, 50 it)": _row(),
    "default, other seeds": _row(CEILING_ROOT),
    "1/240 s, 100 Hz, 20 it": _row(solver_iterations=20),
    "1/240 s, 100 Hz, 10 it": _row(solver_iterations=10),
    "1/240 s, 50 Hz": _row(control_hz=50.0),
    "1/180 s, 100 Hz": _row(timestep_s=1 / 180),
    "1/180 s, 100 Hz, 10 it": _row(timestep_s=1 / 180, solver_iterations=10),
    "1/120 s, 100 Hz": _row(timestep_s=1 / 120),
    "1/120 s, 60 Hz": _row(timestep_s=1 / 120, control_hz=60.0),
    "1/100 s, 100 Hz": _row(timestep_s=1 / 100),
    "1/60 s, 60 Hz": _row(timestep_s=1 / 60, control_hz=60.0),
    "1/480 s, 100 Hz, 10 it": _row(timestep_s=1 / 480, solver_iterations=10),
    "1/960 s, 100 Hz, 10 it": _row(timestep_s=1 / 960, solver_iterations=10),
}
SERVOS = ("position", "envelope", "pid")
STUDY_SERVO = "position"  # the committed study's: its cache keys carry no servo
DEFAULT = next(iter(SETTINGS))
TIMING_VECTORS = range(0, 100, 5)  # 20 vectors (random, tuned, walk family) for the speed-up
CEILING = "default, other seeds"


def vectors() -> list[dict[str, Any]]:
    """The fixed vector set, each {"kind", "params"}."""
    from modgait.sim.controllers.spec import CPGSpec

    dim = 12
    out: list[dict[str, Any]] = []
    rng = np.random.default_rng(20261216)
    out += [{"kind": "random", "params": rng.uniform(-1, 1, dim).tolist()} for _ in range(50)]
    spec = CPGSpec(type="cpg")
    lo, hi = spec.freq_min_hz, spec.freq_max_hz
    for entry in json.loads((ROOT / "experiments" / "tuning.json").read_text()):
        p = list(entry["params"])
        flo, fhi = entry["cpg"]["freq_min_hz"], entry["cpg"]["freq_max_hz"]
        f = flo + (p[0] + 1) / 2 * (fhi - flo)
        p[0] = float(np.clip(2 * (f - lo) / (hi - lo) - 1, -1, 1))
        out.append({"kind": "tuned", "params": p})
    walk = np.array(quadruped_cpg_walk(spec))
    out.append({"kind": "walk", "params": walk.tolist()})
    sigmas = (0.05, 0.1, 0.2, 0.4)
    for k in range(16):
        x = np.clip(walk + rng.normal(0, sigmas[k % 4], dim), -1, 1)
        out.append({"kind": "walk-perturbed", "params": x.tolist()})
    return out


def problem(setting: str, duration: float, servo: str = STUDY_SERVO) -> sim.LocomotionProblem:
    overrides = SETTINGS[setting][0]
    return sim.parse_problem(
        {
            "kind": "locomotion",
            "robot": {"preset": "quadruped"},
            "controller": {"type": "cpg"},
            "sim": {"duration_s": duration, "servo": servo, **overrides},
        }
    )


def _score(
    setting: str, duration: float, index: int, params: list[float], servo: str = STUDY_SERVO
) -> dict[str, Any]:
    """Min-of-3 fitness of one vector (index >= WALK_INDEX: the walk, WALK_SEEDS trials)."""
    root = SETTINGS[setting][1]
    prob = problem(setting, duration, servo)
    if index >= WALK_INDEX:
        seeds = [derive_seed(root, WALK_INDEX + k, 0) for k in range(WALK_SEEDS)]
    else:
        seeds = [derive_seed(root, index, t) for t in range(TRIALS)]
    t0, c0 = time.perf_counter(), time.process_time()
    fits = [sim.evaluate(prob, params, s).fitness for s in seeds]
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        **({} if servo == STUDY_SERVO else {"servo": servo}),
        "setting": setting,
        "duration": duration,
        "index": index,
        "fitness": aggregate("min", fits),
        "mean": float(np.mean(fits)),
        "penalised": sum(f < 0 for f in fits),
        "wall_s": wall,
        "cpu_s": cpu,
    }


def _timing_task(index: int, params: list[float], servo: str) -> list[dict[str, Any]]:
    """Every setting on one vector, back to back in one process (the order rotated per
    vector so no setting always runs first): the speed-up is a ratio of CPU seconds
    measured side by side, which other jobs on a shared machine disturb far less than
    wall time."""
    names = list(SETTINGS)
    k = index % len(names)
    out = []
    for setting in names[k:] + names[:k]:
        r = _score(setting, 20.0, index, params, servo)
        r["setting"] = f"timing:{setting}"
        out.append(r)
    return out


def _task(args: tuple[int, list[float], list[tuple[str, float]], str]) -> list[dict[str, Any]]:
    index, params, runs, servo = args
    if runs == [("timing", 0.0)]:
        return _timing_task(index, params, servo)
    return [_score(setting, duration, index, params, servo) for setting, duration in runs]


def _key(setting: str, duration: float, index: int) -> str:
    return f"{setting}|{duration:g}|{index}"


def load_cache(path: Path, servo: str = STUDY_SERVO) -> dict[str, dict[str, Any]]:
    """The cached scores of one servo model (a record without "servo" is the study's)."""
    done: dict[str, dict[str, Any]] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                if r.get("servo", STUDY_SERVO) == servo:
                    done[_key(r["setting"], r["duration"], r["index"])] = r
    return done


def run(
    cache: Path, runs: list[tuple[str, float]], procs: int, servo: str = STUDY_SERVO
) -> dict[str, dict[str, Any]]:
    done = load_cache(cache, servo)
    vecs = vectors()
    walk = next(v["params"] for v in vecs if v["kind"] == "walk")
    jobs = [(i, v["params"]) for i, v in enumerate(vecs)] + [(WALK_INDEX, walk)]
    tasks = []
    for index, params in jobs:
        todo = [(s, d) for s, d in runs if _key(s, d, index) not in done]
        if todo:
            tasks.append((index, params, todo, servo))
    for index in TIMING_VECTORS:
        if not all(_key(f"timing:{s}", 20.0, index) in done for s in SETTINGS):
            tasks.append((index, vecs[index]["params"], [("timing", 0.0)], servo))
    print(f"{len(tasks)} vector tasks to run ({len(done)} scores cached)", flush=True)
    def progress(n: int, total: int) -> None:
        if n % 10 == 0:
            print(f"  {n}/{total} tasks", flush=True)

    # the product's local pool (modgait.offline); each result cached as it arrives, in task order
    with TrialPool(procs, progress=progress) as pool, cache.open("a") as fh:
        for results in pool.imap(tasks, task=_task):
            for r in results:
                done[_key(r["setting"], r["duration"], r["index"])] = r
                fh.write(json.dumps(r) + "\n")
            fh.flush()
    return done


def summarise(
    done: dict[str, dict[str, Any]], length_setting: str | None, servo: str = STUDY_SERVO
) -> dict[str, Any]:
    n = len(vectors())
    kinds = [v["kind"] for v in vectors()]

    def column(setting: str, duration: float = 20.0) -> list[float]:
        return [done[_key(setting, duration, i)]["fitness"] for i in range(n)]

    base = column(DEFAULT)

    def cpu(setting: str) -> float:
        return sum(done[_key(f"timing:{setting}", 20.0, i)]["cpu_s"] for i in TIMING_VECTORS)

    base_walk = done[_key(DEFAULT, 20.0, WALK_INDEX)]["mean"]
    rows = []
    for setting in SETTINGS:
        if not all(_key(setting, 20.0, i) in done for i in [*range(n), WALK_INDEX]):
            continue
        if not all(_key(f"timing:{setting}", 20.0, i) in done for i in TIMING_VECTORS):
            continue
        col = column(setting)
        walk = done[_key(setting, 20.0, WALK_INDEX)]["mean"]
        learned = [i for i, k in enumerate(kinds) if k != "random"]  # the last 50
        rows.append(
            {
                "setting": setting,
                "rho": float(spearmanr(base, col).statistic),
                "rho_random": float(
                    spearmanr([base[i] for i in range(50)], [col[i] for i in range(50)]).statistic
                ),
                "rho_learned": float(
                    spearmanr([base[i] for i in learned], [col[i] for i in learned]).statistic
                ),
                "speedup": cpu(DEFAULT) / cpu(setting),
                "walk_m": walk,
                "walk_rel": walk / base_walk,
                "penalised": sum(done[_key(setting, 20.0, i)]["penalised"] for i in range(n)),
                "fitness": col,
            }
        )
    out: dict[str, Any] = {
        "servo": servo,
        "vectors": n,
        "kinds": kinds,
        "trials": TRIALS,
        "seed_root": SEED_ROOT,
        "rows": rows,
    }
    if length_setting and all(_key(length_setting, 10.0, i) in done for i in range(n)):
        short, long_ = column(length_setting, 10.0), column(length_setting)
        # both durations ran in the same task per vector, back to back
        pairs = [(done[_key(length_setting, 10.0, i)], done[_key(length_setting, 20.0, i)]) for i in range(n)]
        timed = [(a["cpu_s"], b["cpu_s"]) for a, b in pairs if "cpu_s" in a and "cpu_s" in b]
        cpu10, cpu20 = sum(a for a, _ in timed), sum(b for _, b in timed)
        out["trial_length"] = {
            "setting": length_setting,
            "rho_10_vs_20": float(spearmanr(short, long_).statistic),
            "rho_random": float(spearmanr(short[:50], long_[:50]).statistic),
            "rho_learned": float(spearmanr(short[50:], long_[50:]).statistic),
            "speedup": cpu20 / cpu10 if cpu10 > 0 else None,
            "fitness_10": short,
            "fitness_20": long_,
        }
    return out


def print_table(summary: dict[str, Any]) -> None:
    print(
        f"\n{summary['vectors']} vectors, min of {summary['trials']} trials, 20 s, "
        f"seeds derive_seed({summary['seed_root']}, i, t), servo {summary.get('servo', STUDY_SERVO)}"
    )
    print("| setting | rho (all) | rho (random) | rho (learned) | speed-up | walk m | walk vs default | penalised trials |")
    print("|---|---|---|---|---|---|---|---|")
    for r in summary["rows"]:
        print(
            f"| {r['setting']} | {r['rho']:.3f} | {r['rho_random']:.3f} | {r['rho_learned']:.3f} "
            f"| {r['speedup']:.2f} | {r['walk_m']:.2f} | {100 * (r['walk_rel'] - 1):+.1f} % "
            f"| {r['penalised']} |"
        )
    tl = summary.get("trial_length")
    if tl:
        print(
            f"\ntrial length ({tl['setting']}): Spearman rho of min-of-3 fitness, 10 s vs 20 s = "
            f"{tl['rho_10_vs_20']:.3f} (random {tl['rho_random']:.3f}, learned {tl['rho_learned']:.3f})"
            + (f"; 10 s trials are {tl['speedup']:.2f}x faster" if tl["speedup"] else "")
        )


def print_against(summary: dict[str, Any], reference: str) -> None:
    """Each setting against a reference row (issue 31, point 5: the 1/960 s row): per kind of
    vector, Spearman's rho with the reference's fitness and the mean distance over the
    reference's (a setting whose learned gaits walk within 5 % of the reference converged)."""
    from scipy.stats import spearmanr

    rows = {r["setting"]: np.asarray(r["fitness"], dtype=float) for r in summary["rows"]}
    if reference not in rows:
        raise SystemExit(f"no row {reference!r} in the summary; rows: {list(rows)}")
    ref, kinds = rows[reference], np.asarray(summary["kinds"])
    print(f"\nagainst {reference} (servo {summary.get('servo', STUDY_SERVO)}): rho / mean over the reference's")
    print("| setting | " + " | ".join(sorted(set(kinds))) + " | all |")
    print("|---|" + "---|" * (len(set(kinds)) + 1))
    for setting, fit in rows.items():
        if setting == reference:
            continue
        cells = []
        for kind in [*sorted(set(kinds)), None]:
            mask = np.ones(len(kinds), bool) if kind is None else kinds == kind
            rho = spearmanr(fit[mask], ref[mask])[0] if mask.sum() > 2 else float("nan")
            cells.append(f"{rho:.3f} / {fit[mask].mean() / ref[mask].mean():.3f}")
        print(f"| {setting} | " + " | ".join(cells) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path("physics-settings.cache.jsonl"))
    ap.add_argument("--json", type=Path, help="write the summary (with per-vector fitness)")
    ap.add_argument("--from-json", type=Path, help="only reprint the table of a summary")
    ap.add_argument("--against", metavar="SETTING",
                    help="also compare every setting with this row (e.g. '1/960 s, 100 Hz, 10 it')")
    ap.add_argument("--settings", nargs="*", help="subset of the settings (default: all)")
    ap.add_argument("--trial-length", metavar="SETTING", help="also run 10 s trials of SETTING")
    ap.add_argument("--procs", type=int, default=2)
    ap.add_argument("--servo", choices=SERVOS, default=STUDY_SERVO,
                    help="servo model of every setting (default: the committed study's idealised motor)")
    args = ap.parse_args()
    if args.from_json:
        summary = json.loads(args.from_json.read_text())
        print_table(summary)
        if args.against:
            print_against(summary, args.against)
        return
    chosen = args.settings or list(SETTINGS)
    for s in [*chosen, args.trial_length or DEFAULT]:
        if s not in SETTINGS:
            ap.error(f"unknown setting {s!r}; known: {list(SETTINGS)}")
    runs = [(s, 20.0) for s in dict.fromkeys([DEFAULT, *chosen])]
    if args.trial_length:
        runs += [(args.trial_length, 10.0), (args.trial_length, 20.0)]
    done = run(args.cache, list(dict.fromkeys(runs)), args.procs, args.servo)
    summary = summarise(done, args.trial_length, args.servo)
    print_table(summary)
    if args.against:
        print_against(summary, args.against)
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1) + "\n")


if __name__ == "__main__":
    main()
