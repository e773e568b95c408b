"""Hand-made gaits and recorded runs' best vectors, scored without an optimiser: the scans,
the servo diagnostic, the frequency probe, the phase scan, the lag screen, the spreads, and
stored held-out scores simulated again."""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from modgait.protocol.aggregates import aggregate
from modgait.protocol.seeds import derive_seed

from modgait.offline import pool_note

from .common import TRIALS, append, compute, quadruped_problem, read

SCAN_ROOT = 300  # scan trial seeds derive_seed(300, i, t): not a grid, tuning or run seed
SPREAD_ROOT = 301  # spread trial seeds derive_seed(301, i, 0): likewise nobody else's
PHASE_ROOT = 302  # phase-scan trial seeds derive_seed(302, i, t): likewise
LAG_ROOT = 303  # lag-screen: its lag draws (Generator 303) and trial seeds derive_seed(303, i, 0)
# lag-screen postures of the default quadruped CPG: f, R_1..4, X_1..4 in box units
# (f 0.8 = 2.85 Hz; R 0 = half the joint's half range; X -1 / 0 / 1 = legs down / level / up)
POSTURES = {
    "legs-down": [0.8, 0.0, 0.0, 0.0, 0.0, -1.0, -1.0, -1.0, -1.0],
    "legs-level": [0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    "legs-up": [0.8, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0],
}

# phase patterns psi_1..4 / pi of the quadruped's legs (DoF order: left-front, left-back,
# right-front, right-back)
PATTERNS: dict[str, tuple[float, float, float, float]] = {
    "walk-ls": (0.0, 0.5, 1.0, -0.5),  # sim.gaits: the hand-made walk
    "walk-rev": (0.0, -0.5, 1.0, 0.5),
    "trot": (0.0, 1.0, 1.0, 0.0),
    "pace": (0.0, 1.0, 0.0, 1.0),
    "bound": (0.0, 0.0, 1.0, 1.0),
    "pronk": (0.0, 0.0, 0.0, 0.0),
}


def _all_patterns() -> dict[str, tuple[float, ...]]:
    """Every pattern with psi_2..4 in multiples of pi/2 (64)."""
    steps = (0.0, 0.5, 1.0, -0.5)
    return {f"q{a:+.1f},{b:+.1f},{c:+.1f}": (0.0, a, b, c) for a, b, c in itertools.product(steps, repeat=3)}


def scan_points(name: str) -> list[dict[str, Any]]:
    """The gaits of scan `name`: dicts of freq (Hz), amp (fraction of the half range),
    offset (p of X = p h / 2), pattern, psi (4 phases / pi)."""
    pts: list[dict[str, Any]] = []
    if name == "phases":  # every pattern at the walk's amplitude and offset, three frequencies
        for f in (1.55, 2.0, 2.5):
            for pat, psi in _all_patterns().items():
                pts.append({"freq": f, "amp": 1.0, "offset": -0.3, "pattern": pat, "psi": psi})
    elif name == "amp-freq":  # the walk's pattern over amplitude x frequency
        for f in (1.0, 1.55, 2.0, 2.5, 3.0, 4.0, 5.0):
            for a in (0.25, 0.4, 0.55, 0.7, 0.85, 1.0):
                for off in (-0.6, -0.3, 0.0):
                    pts.append({"freq": f, "amp": a, "offset": off, "pattern": "walk-ls",
                                "psi": PATTERNS["walk-ls"]})
    elif name == "walk":  # the walk's pattern, a small amplitude x frequency grid (for controller options)
        for f in (1.55, 2.0, 2.5, 3.0):
            for a in (0.55, 0.7, 0.85, 1.0):
                pts.append({"freq": f, "amp": a, "offset": -0.3, "pattern": "walk-ls", "psi": PATTERNS["walk-ls"]})
    else:
        raise SystemExit(f"unknown scan {name!r} (phases, amp-freq, walk)")
    return pts


def scan_vector(pt: dict[str, Any], fmin: float, fmax: float) -> list[float]:
    pf = 2.0 * (pt["freq"] - fmin) / (fmax - fmin) - 1.0
    amp = 2.0 * pt["amp"] - 1.0
    return [pf, *[amp] * 4, *[pt["offset"]] * 4, *pt["psi"][1:]]


# -- scan ---------------------------------------------------------------------------------

def cmd_scan(args: argparse.Namespace) -> None:
    pts = scan_points(args.name)
    controller = {"type": "cpg", "freq_min_hz": 0.5, "freq_max_hz": 6.0, **json.loads(args.controller)}
    problem = quadruped_problem(controller)
    fmin, fmax = controller["freq_min_hz"], controller["freq_max_hz"]
    jobs = [(problem, scan_vector(p, fmin, fmax), [derive_seed(SCAN_ROOT, i, t) for t in range(TRIALS)])
            for i, p in enumerate(pts)]
    t0 = time.time()
    results: list[list[float]] = []
    with compute(args) as c:
        for k in range(0, len(jobs), 8 * args.procs):
            results += c.map(jobs[k:k + 8 * args.procs])
    rows = [{**p, "trials": r, "fitness": aggregate("min", r)} for p, r in zip(pts, results, strict=True)]
    rows.sort(key=lambda r: -r["fitness"])
    record = {"kind": "scan", "scan": args.name, "problem": problem, "trial_seed_root": SCAN_ROOT,
              "points": rows, "wall_s": round(time.time() - t0, 1), "computed_on": pool_note(args.procs)}
    append(Path(args.out), record)
    for r in rows[:15]:
        print(f"{r['fitness']:6.2f}  f={r['freq']:.2f} amp={r['amp']:.2f} off={r['offset']:+.1f} {r['pattern']}")


def _servo_evaluation(args: tuple[float, dict[str, Any], list[float], list[int]]) -> list[float]:
    """An evaluation with the servo's top speed replaced (a diagnostic of what limits the
    gaits, not a setting anything else uses: the robot's servos are 7 rad/s)."""
    import dataclasses

    import modgait.sim.physics.episode as episode
    from modgait.sim import evaluate
    from modgait.sim.defaults import DEFAULTS

    vmax, problem, params, seeds = args
    episode.DEFAULTS = dataclasses.replace(DEFAULTS, servo_max_speed_rad_s=vmax)  # type: ignore[attr-defined]
    try:
        return [float(evaluate(problem, params, s).fitness) for s in seeds]
    finally:
        episode.DEFAULTS = DEFAULTS  # type: ignore[attr-defined]


def cmd_servo(args: argparse.Namespace) -> None:
    """The walk's pattern over frequency x amplitude with faster (hypothetical) servos."""
    controller = {"type": "cpg", "freq_min_hz": 0.5, "freq_max_hz": 6.0}
    problem = quadruped_problem(controller)
    pts = [{"vmax": v, "freq": f, "amp": a, "offset": -0.3, "pattern": "walk-ls", "psi": PATTERNS["walk-ls"]}
           for v in (7.0, 14.0, 28.0) for f in (1.55, 2.0, 2.5, 3.0, 4.0) for a in (0.55, 1.0)]
    jobs = [(p["vmax"], problem, scan_vector(p, 0.5, 6.0), [derive_seed(SCAN_ROOT, i, t) for t in range(TRIALS)])
            for i, p in enumerate(pts)]
    t0 = time.time()
    with compute(args) as c:
        results = c.map(jobs, task=_servo_evaluation)
    rows = [{**p, "trials": r, "fitness": aggregate("min", r)} for p, r in zip(pts, results, strict=True)]
    append(Path(args.out), {"kind": "servo-diagnostic", "problem": problem, "trial_seed_root": SCAN_ROOT,
                            "points": rows, "wall_s": round(time.time() - t0, 1), "computed_on": pool_note(args.procs)})
    for r in rows:
        print(f"vmax {r['vmax']:4.0f}  f={r['freq']:.2f} amp={r['amp']:.2f}: {r['fitness']:6.2f}")


def cmd_probe(args: argparse.Namespace) -> None:
    """A found CPG vector at other frequencies (re-encoded for a 0.5-6 Hz range)."""
    source = json.loads(args.controller)
    x = json.loads(args.params)
    f0 = source.get("freq_min_hz", 1.5) + (x[0] + 1) / 2 * (source.get("freq_max_hz", 3.0) - source.get("freq_min_hz", 1.5))
    controller = {**source, "freq_min_hz": 0.5, "freq_max_hz": 6.0}
    problem = quadruped_problem(controller)
    freqs = [float(f) for f in args.freqs.split(",")]
    jobs = [(problem, [2 * (f - 0.5) / 5.5 - 1, *x[1:]], [derive_seed(SCAN_ROOT, i, t) for t in range(TRIALS)])
            for i, f in enumerate(freqs)]
    with compute(args) as c:
        results = c.map(jobs)
    rows = [{"freq": f, "trials": r, "fitness": aggregate("min", r)} for f, r in zip(freqs, results, strict=True)]
    append(Path(args.out), {"kind": "probe", "label": args.label, "problem": problem, "params": x,
                            "found_at_hz": f0, "trial_seed_root": SCAN_ROOT, "points": rows,
                            "computed_on": pool_note(args.procs)})
    for r in rows:
        print(f"f={r['freq']:.2f}: {r['fitness']:6.2f}  {[round(t, 2) for t in r['trials']]}")


# -- phase scan ---------------------------------------------------------------------------

# leg permutations of the quadruped's DoFs (left-front, left-back, right-front, right-back):
# a gait's mirror images have the same phase lags between the mirrored legs
MIRRORS: dict[str, tuple[int, int, int, int]] = {
    "left-right": (2, 3, 0, 1), "front-back": (1, 0, 3, 2), "both": (3, 2, 1, 0),
}


def mirrored_phases(psi: Sequence[float], perm: Sequence[int]) -> tuple[float, ...]:
    """psi_2..4 (in units of pi, psi_1 = 0) of the gait with its legs permuted by `perm`,
    wrapped to (-1, 1] and made relative to the new first leg."""
    full = [0.0, *psi]
    moved = [full[perm[i]] - full[perm[0]] for i in range(1, 4)]
    return tuple(float(-((-v + 1.0) % 2.0) + 1.0) for v in moved)


def phase_lattice(steps: int) -> list[tuple[float, float, float]]:
    """psi_2..4 on a lattice of `steps` points per period (-1 excluded: it is +1); the
    floats are those ``-1 + 2 (k + 1) / steps`` gives, so look points up by lattice_key."""
    axis = [-1.0 + 2.0 * (k + 1) / steps for k in range(steps)]
    return list(itertools.product(axis, repeat=3))


def recorded_quadruped_cpg_run(args: argparse.Namespace, command: str) -> dict[str, Any]:
    """The recorded run ``--run LABEL:SEED:BUDGET`` names, which must be a quadruped CPG run."""
    label, seed, budget = args.run.split(":")
    src = next((r for r in read(Path(args.out)) if r["kind"] == "run" and r["label"] == label
                and r["seed"] == int(seed) and r["budget"] == int(budget)), None)
    if src is None or src["robot"] != "quadruped" or src["problem"]["controller"].get("type") != "cpg":
        raise SystemExit(f"{command}: no recorded quadruped CPG run {args.run!r}")
    return src


def cmd_phase_scan(args: argparse.Namespace) -> None:
    """A recorded quadruped CPG run's best vector with its phases psi_2..4 replaced by every
    point of a lattice, one trial each (seeds derive_seed(PHASE_ROOT, i, 0)); the best
    ``--rescore`` points then scored as an evaluation is (min of 3, fresh trial seeds)."""
    src = recorded_quadruped_cpg_run(args, "phase-scan")
    if src["problem"]["controller"].get("phase_span", 1.0) != 1.0:
        raise SystemExit("phase-scan: the lattice is in lags of one period (phase_span 1 only)")
    if args.steps < 2 or args.steps % 2:
        raise SystemExit("phase-scan: --steps must be even (so lags 0 and pi are lattice points)")
    problem, base = src["problem"], src["best_params"]
    lattice = phase_lattice(args.steps)
    jobs = [(problem, [*base[:-3], *psi], [derive_seed(PHASE_ROOT, i, 0)]) for i, psi in enumerate(lattice)]
    t0 = time.time()
    with compute(args) as c:
        single = [r[0] for r in c.map(jobs)]
        order = sorted(range(len(lattice)), key=lambda i: -single[i])[:args.rescore]
        again = c.map([(problem, [*base[:-3], *lattice[i]],
                        [derive_seed(PHASE_ROOT, len(lattice) + k, t) for t in range(TRIALS)])
                       for k, i in enumerate(order)])
    points = sorted(({"psi": list(psi), "fitness": f} for psi, f in zip(lattice, single, strict=True)),
                    key=lambda p: -p["fitness"])
    record = {"kind": "phase-scan", "run": args.run, "problem": problem, "params": base, "steps": args.steps,
              "trial_seed_root": PHASE_ROOT, "points": points,
              "rescored": [{"psi": list(lattice[i]), "trials": t, "fitness": aggregate("min", t)}
                           for i, t in zip(order, again, strict=True)],
              "wall_s": round(time.time() - t0, 1), "computed_on": pool_note(args.procs)}
    append(Path(args.out), record)
    print(phase_scan_line(record))


def cmd_lag_screen(args: argparse.Namespace) -> None:
    """--posture NAME or --run LABEL:SEED:BUDGET, with --n random lag patterns (one trial each)."""
    if (args.posture is None) == (args.run is None):
        raise SystemExit("lag-screen: give one of --posture and --run")
    if args.run is not None:
        src = recorded_quadruped_cpg_run(args, "lag-screen")
        name, problem, posture = args.run, src["problem"], src["best_params"][:-3]
    elif args.posture in POSTURES:
        name, problem, posture = args.posture, quadruped_problem({"type": "cpg"}), POSTURES[args.posture]
    else:
        raise SystemExit(f"lag-screen: unknown posture {args.posture!r} (known: {', '.join(POSTURES)})")
    lags = np.random.default_rng(LAG_ROOT).uniform(-1.0, 1.0, size=(args.n, 3)).tolist()
    t0 = time.time()
    with compute(args) as c:
        fits = [r[0] for r in c.map([(problem, [*posture, *psi], [derive_seed(LAG_ROOT, i, 0)])
                                     for i, psi in enumerate(lags)])]
    points = sorted(({"psi": psi, "fitness": f} for psi, f in zip(lags, fits, strict=True)),
                    key=lambda p: -p["fitness"])
    record = {"kind": "lag-screen", "name": name, "problem": problem, "posture": posture,
              "trial_seed_root": LAG_ROOT, "points": points, "wall_s": round(time.time() - t0, 1),
              "computed_on": pool_note(args.procs)}
    append(Path(args.out), record)
    print(lag_screen_line(record))


def lag_screen_line(r: dict[str, Any]) -> str:
    fits = np.array([p["fitness"] for p in r["points"]])
    shares = ", ".join(f">= {t} m: {int(np.sum(fits >= t))}" for t in (6, 8, 9, 10))
    top = "; ".join(f"{p['fitness']:.2f} m at ({', '.join(f'{v:.2f}' for v in p['psi'])})" for p in r["points"][:3])
    return (f"lag-screen {r['name']} (posture {', '.join(f'{v:.2f}' for v in r['posture'])}): {len(fits)} lag "
            f"patterns, one trial each: median {np.median(fits):.2f} m, 90th percentile "
            f"{np.percentile(fits, 90):.2f} m; {shares}; best {top}")


def lattice_key(psi: Sequence[float], steps: int) -> tuple[int, ...]:
    """The lattice point nearest to lags `psi` (units of pi), as integers k with lag
    2k/steps in (-1, 1]: exact keys, where float lags of one point can differ by rounding."""
    half = steps // 2
    return tuple((round(v * half) + half - 1) % steps - half + 1 for v in psi)


def phase_scan_line(r: dict[str, Any]) -> str:
    """One line per scan: its own lags' point, the best points, and the mirror images of its
    own lags (the phases permuted; each leg's amplitude and offset stay where they are)."""
    steps = r["steps"]
    value = {lattice_key(p["psi"], steps): p["fitness"] for p in r["points"]}

    def lags(key: tuple[int, ...]) -> tuple[float, ...]:
        return tuple(2.0 * k / steps for k in key)

    own = lattice_key(r["params"][-3:], steps)
    fits = [p["fitness"] for p in r["points"]]
    images = ", ".join(f"{name} {lags(k)} {value[k]:.2f}" for name, perm in MIRRORS.items()
                       for k in [lattice_key(mirrored_phases(lags(own), perm), steps)])
    top = ", ".join(f"{tuple(p['psi'])} {p['fitness']:.2f}" for p in r["points"][:5])
    rescored = ", ".join(f"{tuple(p['psi'])} {p['fitness']:.2f}" for p in r["rescored"])
    return (f"phase-scan {r['run']}: {len(fits)} lattice points (one trial each), "
            f"median {statistics.median(fits):.2f} m, {sum(f >= 10.0 for f in fits)} at 10 m or more; "
            f"own phases {lags(own)} {value[own]:.2f}; mirror images: {images}; best: {top}; "
            f"best rescored (min of 3): {rescored}")


def expected_min(values: Sequence[float], k: int = TRIALS) -> float:
    """E[min of k draws with replacement] from the empirical distribution of `values`:
    the i-th smallest of n is the minimum with probability ((n-i+1)/n)^k - ((n-i)/n)^k."""
    xs, n = sorted(values), len(values)
    return sum(x * (((n - i) / n) ** k - ((n - i - 1) / n) ** k) for i, x in enumerate(xs))


def cmd_spread(args: argparse.Namespace) -> None:
    """Single-trial distances of the best vectors of the recorded runs with these labels
    (each run once: one already spread with the same trials is skipped)."""
    if args.n < 2:
        raise SystemExit("spread: --n must be at least 2 (quantiles need two trials)")
    labels = args.labels.split(",")
    recs = read(Path(args.out))
    runs = [r for r in recs if r["kind"] == "run" and r["label"] in labels]
    if missing := sorted(set(labels) - {r["label"] for r in runs}):
        raise SystemExit(f"spread: no recorded run with label(s) {', '.join(missing)}")
    done = {(r["label"], r["seed"], r["budget"]) for r in recs if r["kind"] == "spread" and len(r["trials"]) == args.n}
    seeds = [derive_seed(SPREAD_ROOT, i, 0) for i in range(args.n)]
    with compute(args) as c:
        for r in runs:
            if (r["label"], r["seed"], r["budget"]) in done:
                print(f"{r['label']} seed {r['seed']} budget {r['budget']}: already spread, skipped")
                continue
            t0 = time.time()
            trials = c.trials(r["problem"], r["best_params"], seeds, per_task=4)
            record = {"kind": "spread", "label": r["label"], "seed": r["seed"], "budget": r["budget"],
                      "problem": r["problem"], "params": r["best_params"], "held_out": r["held_out"],
                      "trial_seed_root": SPREAD_ROOT, "trials": trials, "wall_s": round(time.time() - t0, 1),
                      "computed_on": pool_note(args.procs)}
            append(Path(args.out), record)
            print(spread_row(record))


def spread_row(r: dict[str, Any]) -> str:
    t = r["trials"]
    q = statistics.quantiles(t, n=10)
    below = sum(1 for x in t if x < 10.0)
    return (f"| {r['label']} | {r['seed']} | {r['budget']} | {len(t)} | {min(t):.2f} | {q[0]:.2f} | "
            f"{statistics.median(t):.2f} | {max(t):.2f} | {statistics.fmean(t):.2f} | {below} | "
            f"{expected_min(t):.2f} | {r['held_out']:.2f} |")


# -- held-out again -----------------------------------------------------------------------

def cmd_held_out_again(args: argparse.Namespace) -> None:
    """The best vectors of the run records at ``--lines`` (1-based lines of ``--out``),
    each simulated again here on its own held-out trial seeds: whether a stored held-out
    score is this machine's too, so that a difference between two records' scores can be
    put on their vectors or on the physics' arithmetic."""
    recs = read(Path(args.out))
    try:
        lines = [int(v) for v in args.lines.split(",")]
    except ValueError:
        raise SystemExit(f"held-out-again: --lines wants a comma list of line numbers, not {args.lines!r}") from None
    if bad := [n for n in lines if not (1 <= n <= len(recs) and recs[n - 1]["kind"] == "run")]:
        raise SystemExit(f"held-out-again: no run record at line(s) {', '.join(map(str, bad))}")
    with compute(args) as c:
        for n in lines:
            r = recs[n - 1]
            t0 = time.time()
            again = c.trials(r["problem"], r["best_params"], r["held_out_trial_seeds"])
            record = {"kind": "held-out-again", "line": n, "label": r["label"], "seed": r["seed"],
                      "budget": r["budget"], "stored": r["held_out_trial_fitness"], "trials": again,
                      "stored_platform": r.get("platform"), "wall_s": round(time.time() - t0, 1),
                      "computed_on": pool_note(args.procs)}
            append(Path(args.out), record)
            print(held_out_again_line(record))


def held_out_again_line(r: dict[str, Any]) -> str:
    diffs = [abs(a - b) for a, b in zip(r["trials"], r["stored"], strict=True)]
    where = "a machine not recorded" if r["stored_platform"] is None else json.dumps(r["stored_platform"], sort_keys=True)
    return (f"held-out-again line {r['line']} ({r['label']} seed {r['seed']} budget {r['budget']}, stored on {where}): "
            f"{diffs.count(0.0)} of {len(diffs)} held-out trials bit for bit; max difference {max(diffs):.3g} m")
