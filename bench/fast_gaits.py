"""Gaits past 1 body length per second? `python bench/fast_gaits.py {scan,run,extend,summary,...}`.

Issue 11, point 7: how fast can the quadruped go with these servos, and which controller
and method learn it. Every figure of docs/fast-gaits.md comes from the JSON-lines file this
script appends to (``--out``, default experiments/fast-gait-exploration.jsonl), one line per
experiment; ``summary`` reprints the tables from it.

* ``scan NAME``: a hand-made grid of CPG gaits in physical terms (frequency, amplitude,
  offset, phase pattern; ``SCANS`` below), each scored like the server scores a vector:
  the min of 3 trials of 20 s, trial seeds ``derive_seed(SCAN_ROOT, i, t)``.
* ``run``: one optimiser run, as the task manager drives it (ask/tell, one evaluation =
  min of ``--trials`` trials with seeds ``derive_seed(seed, index, t)``), then its best
  vector's held-out score exactly as ``modgait.experiment.validate`` computes it (3 fresh
  min-of-3 evaluations on ``held_out_seeds(seed, 9)``, trial seeds no run uses).

* ``spread``: the best vectors of recorded runs (``--labels``), each simulated in ``--n``
  single trials on the same trial seeds ``derive_seed(SPREAD_ROOT, i, 0)``: the
  distribution a min-of-3 score is drawn from, and the expected min of 3 trials under it.

* ``same-path``: the check that this script runs what the grid runs: its optimiser, built
  as ``run`` builds it, asks exactly the first population of a committed grid run, the two
  problems parse equal, and (unless ``--no-sim``) the first vector simulated on the
  server's trial seeds gives that run's stored trial fitnesses bit for bit.

* ``phase-scan``: a recorded quadruped CPG run's best vector with its phase lags on a
  lattice (one trial per pattern, seeds ``derive_seed(PHASE_ROOT, i, 0)``; the best
  rescored as min of 3): how many phase patterns walk at that posture, and where.

* ``lag-screen``: a posture (a named one of ``POSTURES``, or a recorded run's best vector
  without its lags) with ``--n`` uniformly drawn phase-lag patterns, one trial each (the
  same draws and trial seeds for every posture, ``LAG_ROOT``): how often a random lag
  pattern walks fast at that posture, the screen ``screened-cma-es`` makes.

* ``extend``: a committed grid run (experiments/, simulated through the server and
  workers) continued to a larger budget here, its optimiser rebuilt and told the stored
  history first (``extend_trace``); its held-out score as ``run`` computes it.

Everything runs in a local process pool (``sim.evaluate`` in-process, no server); the
records say so. Exploration seeds are 200 and up: disjoint from the grid's 0-4 and the
tuning pass's 100-101 (``extend`` continues grid runs, so its seeds are the grid's).
``--lock FILE`` takes an flock on FILE around chunks of at most ``--chunk-s`` seconds of
compute (released between chunks so other users of the lock get in).
"""

from __future__ import annotations

import argparse
import fcntl
import itertools
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from modgait.experiment.aggregate import body_lengths_per_s  # noqa: E402
from modgait.experiment.validate import held_out_score, held_out_seeds, pool_note  # noqa: E402
from protocol.seeds import derive_seed  # noqa: E402
from protocol.status import OPEN_STATUSES  # noqa: E402
from taskmanager.optimisers.base import SAME_VECTOR_ATOL, max_abs_diff  # noqa: E402

if TYPE_CHECKING:
    from modgait.experiment.dataset import Run

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "experiments" / "fast-gait-exploration.jsonl"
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
TRIALS = 3
HELD_OUT_EVALS = 3
PAIR_WITH = "cma-es-default"  # summary: every other run is paired with this one (same seed, budget)
# point 7's comparison: methods on one problem (the CPG with one offset for every leg), the grid's
# seeds 0-4, one budget; summary tables them and tests each pair (results.md's rule)
COMPARED = ("screened-cma-es-shared-offset", "cma-es-shared-offset", "ga-report-shared-offset",
            "cma-es-2x1440-shared-offset")
COMPARED_SEEDS = (0, 1, 2, 3, 4)
# point 7's second half: the quadruped's two-descent method run on the other bodies, each on its
# default CPG; summary tables them and pairs each run with the one it took its first descent from
OTHER_BODIES = ("cross", "snake", "hexapod")
BODY_LABEL = "cma-es-2x1440-{robot}"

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


def quadruped_problem(controller: dict[str, Any], robot: str = "quadruped",
                      duration_s: float = 20.0) -> dict[str, Any]:
    return {"kind": "locomotion", "robot": {"preset": robot}, "controller": controller,
            "sim": {"duration_s": duration_s}}


def _evaluation(args: tuple[dict[str, Any], list[float], list[int]]) -> list[float]:
    """Trial fitnesses of one evaluation (a picklable pool task)."""
    from sim import evaluate

    problem, params, seeds = args
    return [float(evaluate(problem, params, s).fitness) for s in seeds]


class Compute:
    """A local process pool with an optional flock held in bounded chunks."""

    def __init__(self, procs: int, lock: str | None, chunk_s: float) -> None:
        self.pool = ProcessPoolExecutor(max_workers=procs)
        self.lock_path, self.chunk_s = lock, chunk_s
        self._fd: int | None = None
        self._since = 0.0
        self.procs = procs

    def _hold(self) -> None:
        if self.lock_path is None:
            return
        if self._fd is not None and time.monotonic() - self._since > self.chunk_s:
            self.release()
            time.sleep(2.0)  # let a waiting user of the lock in
        if self._fd is None:
            self._fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o666)
            fcntl.flock(self._fd, fcntl.LOCK_EX)
            self._since = time.monotonic()

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def map(self, jobs: Sequence[tuple[dict[str, Any], list[float], list[int]]]) -> list[list[float]]:
        self._hold()
        return list(self.pool.map(_evaluation, jobs))

    def close(self) -> None:
        self.release()
        self.pool.shutdown()


@contextmanager
def compute(args: argparse.Namespace) -> Iterator[Compute]:
    c = Compute(args.procs, args.lock, args.chunk_s)
    try:
        yield c
    finally:
        c.close()


def append(path: Path, record: dict[str, Any]) -> None:
    """Add `record` to the JSON-lines file, with the CPU and BLAS kernel it was computed on:
    Fourier and LSM trials and every optimiser's asks depend on the kernel
    (docs/optimisers.md, "On another CPU")."""
    from modgait.experiment.audit import platform_identity

    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:
        fh.write(json.dumps({**record, "platform": platform_identity()}, sort_keys=True) + "\n")


def read(path: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()] if path.exists() else []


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
    rows = [{**p, "trials": r, "fitness": min(r)} for p, r in zip(pts, results, strict=True)]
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

    import sim.physics.episode as episode
    from sim import evaluate
    from sim.defaults import DEFAULTS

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
        c._hold()
        results = list(c.pool.map(_servo_evaluation, jobs))
    rows = [{**p, "trials": r, "fitness": min(r)} for p, r in zip(pts, results, strict=True)]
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
    rows = [{"freq": f, "trials": r, "fitness": min(r)} for f, r in zip(freqs, results, strict=True)]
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
              "rescored": [{"psi": list(lattice[i]), "trials": t, "fitness": min(t)}
                           for i, t in zip(order, again, strict=True)],
              "wall_s": round(time.time() - t0, 1), "computed_on": pool_note(args.procs)}
    append(Path(args.out), record)
    print(_phase_scan_line(record))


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
    print(_lag_screen_line(record))


def _lag_screen_line(r: dict[str, Any]) -> str:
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


def _phase_scan_line(r: dict[str, Any]) -> str:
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
            chunks = [seeds[k:k + 4] for k in range(0, len(seeds), 4)]
            trials = [f for fs in c.map([(r["problem"], r["best_params"], ch) for ch in chunks]) for f in fs]
            record = {"kind": "spread", "label": r["label"], "seed": r["seed"], "budget": r["budget"],
                      "problem": r["problem"], "params": r["best_params"], "held_out": r["held_out"],
                      "trial_seed_root": SPREAD_ROOT, "trials": trials, "wall_s": round(time.time() - t0, 1),
                      "computed_on": pool_note(args.procs)}
            append(Path(args.out), record)
            print(_spread_row(record))


def _spread_row(r: dict[str, Any]) -> str:
    t = r["trials"]
    q = statistics.quantiles(t, n=10)
    below = sum(1 for x in t if x < 10.0)
    return (f"| {r['label']} | {r['seed']} | {r['budget']} | {len(t)} | {min(t):.2f} | {q[0]:.2f} | "
            f"{statistics.median(t):.2f} | {max(t):.2f} | {statistics.fmean(t):.2f} | {below} | "
            f"{expected_min(t):.2f} | {r['held_out']:.2f} |")


# -- run ----------------------------------------------------------------------------------

# the CMA-ES options that act only in pycma's stop() or after it (restarts): two runs whose
# options differ only in these ask the same vectors until the first stop fires
STOP_OPTIONS = ("tolx", "tolfun", "maxfevals", "max_restarts", "incpopsize")


def _reusable_prefix(args: argparse.Namespace, problem: dict[str, Any],
                     options: dict[str, Any]) -> tuple[list[float], dict[str, Any] | None]:
    """``--reuse``: the longest recorded fitness trace of a run that asked the same vectors
    as this one does, and where it came from. For cma-es that is before its first restart,
    for screened-cma-es during its descent (same problem, seed, trials, CMA-ES options equal
    but for STOP_OPTIONS, no restart of its own); for ga the whole run, since a GA's asks
    never depend on its budget (same problem, seed, trials and resolved options). A record
    that itself reused holds its whole trace, the reused part verified, so it is a source too."""
    from taskmanager.optimisers import resolved_options

    if args.algorithm not in ("cma-es", "screened-cma-es", "ga") or args.around:
        raise SystemExit("--reuse is for cma-es, screened-cma-es and ga runs without --around")

    def sampling(o: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in resolved_options("cma-es", o).items() if k not in STOP_OPTIONS}

    if args.algorithm == "screened-cma-es":  # its descent is a cma-es run: compare those options
        from taskmanager.optimisers import validate_options

        options = validate_options("screened-cma-es", options).descent_options().model_dump()

    def asks_the_same(r: dict[str, Any]) -> bool:
        name, recorded = r["algorithm"]["name"], r["algorithm"]["options"]
        if args.algorithm == "ga":
            return name == "ga" and resolved_options("ga", recorded) == resolved_options("ga", options)
        return (name == "cma-es" and sampling(recorded) == sampling(options)
                and r.get("optimiser", {}).get("restarts") == 0)

    from sim.problem import resolved_problem

    wanted = resolved_problem(problem)  # a grid run's record stores its problem resolved
    best: tuple[list[float], dict[str, Any] | None] = ([], None)
    for line, r in enumerate(read(Path(args.out)), start=1):
        if (r["kind"] == "run" and r.get("fitness") and resolved_problem(r["problem"]) == wanted and r["seed"] == args.seed
                and r["trials"] == args.trials and r.get("around") is None and asks_the_same(r)
                and len(r["fitness"]) > len(best[0])):
            best = (r["fitness"], {"from_line": line, "from_label": r["label"], "from_budget": r["budget"],
                                   "from_options": r["algorithm"]["options"],
                                   "from_best_evaluation": int(np.argmax(r["fitness"])),
                                   "from_best_params": r["best_params"]})
    if best[1] is None:
        raise SystemExit("--reuse: no recorded run with a fitness trace matches this one")
    return best


@dataclass
class ReusedPrefix:
    """``--reuse``'s part of a run: the source run's recorded fitnesses, told for each batch
    whose asks are still the source's, and how that was checked.

    On the source's own arithmetic the asks are the source's bit for bit, and re-simulating
    the last reused batch must give its recorded fitnesses bit for bit. On a CPU whose BLAS
    kernel rounds otherwise the asks are the source's only to rounding, which can grow or
    branch (docs/optimisers.md, "On another CPU"), and a re-simulated trial can move by
    contact chaos. The one stored vector of the source, its best, then is the check: the ask
    at that evaluation must be within SAME_VECTOR_ATOL of it, and nothing after its batch is
    reused, since nothing after it could be checked."""

    fitness: list[float]  # the source's trace, cut after the best's batch when that matched only to rounding
    source: dict[str, Any]  # _reusable_prefix's origin: from_line, ..., from_best_evaluation, from_best_params
    record: dict[str, Any] | None = None  # what the run record says of the reuse; None until a batch is reused
    last: tuple[int, list[list[float]]] | None = None  # the last reused batch: its start and its asks

    def covers(self, base: int, count: int) -> bool:
        return base + count <= len(self.fitness)

    def take(self, base: int, xs: list[list[float]]) -> list[float]:
        """The recorded fitnesses of the batch `xs` asked at evaluation `base`."""
        if self.record is None:
            self.record = {k: v for k, v in self.source.items() if k != "from_best_params"}
        self.record["evaluations"] = base + len(xs)
        self.last = (base, xs)
        k = self.source["from_best_evaluation"]
        if base <= k < base + len(xs):
            diff = max_abs_diff(xs[k - base], self.source["from_best_params"])
            if not diff <= SAME_VECTOR_ATOL:
                raise SystemExit(f"--reuse: evaluation {k} asks a vector {diff:.3g} away from the source run's best")
            self.record["best_vector_max_abs_diff"] = diff
            if diff > 0.0:  # only to rounding: the asks after this batch cannot be checked, so they are simulated
                del self.fitness[base + len(xs):]
        return self.fitness[base:base + len(xs)]

    @property
    def verified(self) -> bool:
        return self.record is None or "verified_evaluations" in self.record

    def verify(self, simulate: Callable[[int, list[list[float]]], list[float]]) -> None:
        """Re-simulate the last reused batch (``simulate(base, xs)`` -> fitnesses) and record
        how many fitnesses came out bit for bit; on the source's arithmetic all must."""
        assert self.last is not None and self.record is not None
        base, xs = self.last
        again, stored = simulate(base, xs), self.fitness[base:base + len(xs)]
        equal = sum(a == b for a, b in zip(again, stored, strict=True))
        if equal < len(xs) and not self.record.get("best_vector_max_abs_diff", 0.0) > 0.0:
            unchecked = ("" if "best_vector_max_abs_diff" in self.record else
                         " (the source's best evaluation is not among the reused ones, so on another CPU's "
                         "arithmetic its asks cannot be checked)")
            raise SystemExit("--reuse: the re-simulated batch differs from the source run's fitnesses" + unchecked)
        self.record.update(verified_evaluations=len(xs), resimulated_equal=equal,
                           resimulated_max_abs_diff=max(abs(a - b) for a, b in zip(again, stored, strict=True)))


def _asks_what_the_source_asked(opt: Any) -> bool:
    """Whether the optimiser's next asks are still the reused source run's: a GA's always
    are (given the same told fitnesses); a CMA-ES's until its first restart, a screened
    run's during its descent."""
    from taskmanager.optimisers.ga import GeneticAlgorithm

    return bool(getattr(opt, "on_first_descent", isinstance(opt, GeneticAlgorithm)))


def cmd_run(args: argparse.Namespace) -> None:
    from sim.problem import parse_problem
    from taskmanager.asktell import BudgetLoop
    from taskmanager.optimisers import make_optimiser

    controller = json.loads(args.controller)
    problem = quadruped_problem(controller, args.robot)
    dim = parse_problem(problem).dimension
    options = json.loads(args.options)
    opt = make_optimiser(args.algorithm, dim, args.seed, options)
    # --around: a diagnostic local search, not a learner: the optimiser's x in [-1, 1]^n
    # becomes clip(x0 + scale x) around a given (hand-made) vector
    x0 = np.array(json.loads(args.around)) if args.around else None

    def vec(x: np.ndarray) -> list[float]:
        y = x if x0 is None else np.clip(x0 + args.scale * x, -1.0, 1.0)
        return [float(v) for v in y]
    t0 = time.time()
    fitness: list[float] = []
    best_x: list[float] | None = None
    best_f = -math.inf
    reuse = ReusedPrefix(*_reusable_prefix(args, problem, options)) if args.reuse else None

    def simulate(base: int, xs: list[list[float]]) -> list[float]:
        jobs = [(problem, x, [derive_seed(args.seed, base + i, t) for t in range(args.trials)])
                for i, x in enumerate(xs)]
        return [min(r) for r in c.map(jobs)]

    with compute(args) as c:
        loop = BudgetLoop(opt, max_evaluations=args.budget)  # as the task manager's driver drives it
        while (batch := loop.ask()) is not None:
            base = batch.start
            xs = [vec(x) for x in batch.vectors]
            if reuse is not None and _asks_what_the_source_asked(opt) and reuse.covers(base, len(xs)):
                fits = reuse.take(base, xs)
            else:
                if reuse is not None and not reuse.verified:
                    reuse.verify(simulate)
                fits = simulate(base, xs)
            for x, f in zip(xs, fits, strict=True):
                if f > best_f:
                    best_f, best_x = f, x
            fitness += fits
            loop.tell(fits)
            if not batch.cut:  # a progress line per told batch (the budget's cut last one is not)
                print(f"  {len(fitness):5d} evals  best {best_f:6.2f}", flush=True)
        if reuse is not None and not reuse.verified:
            reuse.verify(simulate)
        assert best_x is not None
        seeds = held_out_seeds(args.seed, args.trials * HELD_OUT_EVALS)
        trials = c.map([(problem, best_x, seeds)])[0]
    record = {
        "kind": "run", "label": args.label, "around": x0.tolist() if x0 is not None else None,
        "around_scale": args.scale if x0 is not None else None, "robot": args.robot, "problem": problem,
        "algorithm": {"name": args.algorithm, "options": options}, "seed": args.seed,
        "budget": args.budget, "trials": args.trials, "computed_on": pool_note(args.procs),
        "optimiser": opt.state_summary(), "reused": reuse.record if reuse is not None else None,
        **_outcome(problem, fitness, best_f, best_x, seeds, trials, args.trials, t0),
    }
    append(Path(args.out), record)
    _print_outcome(record)


def _outcome(problem: dict[str, Any], fitness: list[float], best_f: float, best_x: list[float],
             seeds: list[int], trials: list[float], per_evaluation: int, t0: float) -> dict[str, Any]:
    """The keys every run record shares: its trace, its best and that best's held-out score."""
    held = held_out_score(trials, per_evaluation)
    curve = np.maximum.accumulate(np.array(fitness)).tolist()
    now = time.time()
    return {
        "evaluations": len(fitness), "best": best_f, "best_params": best_x, "held_out_trial_seeds": seeds,
        "held_out_trial_fitness": trials, "held_out": held, "held_out_bl_s": body_lengths_per_s(problem, held),
        "held_out_scores": [min(trials[k:k + per_evaluation]) for k in range(0, len(trials), per_evaluation)],
        "best_so_far": [curve[k - 1] for k in (48, 100, 200, 360, 720, 1000, 1500, 2000, 3000) if k <= len(curve)],
        "started_utc": _utc(t0), "finished_utc": _utc(now), "wall_s": round(now - t0, 1), "fitness": fitness,
    }


def _utc(epoch_s: float) -> str:
    """A record's time stamp: so a document can say when a run was made from its data alone."""
    return datetime.fromtimestamp(epoch_s, UTC).isoformat(timespec="seconds")


def _print_outcome(r: dict[str, Any]) -> None:
    print(f"{r['label']} seed {r['seed']}: best {r['best']:.2f} m, held-out {r['held_out']:.2f} m "
          f"({r['held_out_bl_s']:.3f} BL/s) {r['held_out_scores']}")


# -- extend -------------------------------------------------------------------------------

def extend_trace(run: Run, budget: int, dimension: int,
                 simulate: Callable[[Sequence[int], Sequence[list[float]]], list[float]]) -> Extension:
    """Drive `run`'s optimiser to `budget` evaluations.

    The optimiser is rebuilt from the stored record (``taskmanager.driver.run_optimiser``)
    and driven by the task manager's own loop (``taskmanager.asktell``: ``BudgetLoop``,
    ``told_fitness``): each stored evaluation must be asked again float for float, in the
    generation it was posted in, and is told its stored fitness; the evaluations past the
    stored ones are ``simulate(indices, vectors)``. Before the first new one counts, the last
    stored batch's done evaluations are simulated again and must give the stored fitnesses bit
    for bit. So a run extended from budget B to B' asks and tells exactly what a run with
    budget B' from the start would have (``modgait.experiment.audit.replay_run`` accepts the
    result)."""
    from taskmanager.asktell import BudgetLoop, told_fitness
    from taskmanager.driver import run_optimiser

    if any(s in OPEN_STATUSES for s in run.statuses):
        raise SystemExit(f"extend: {run.name!r} has evaluations still open at export; extend finished runs")
    n = len(run.params)
    opt = run_optimiser({"algorithm": run.algorithm, "dimension": dimension, "seed": run.seed})
    ext = Extension(opt)
    last_stored: list[int] = []
    loop = BudgetLoop(opt, max_evaluations=budget)
    while (step := loop.ask()) is not None:
        batch = [v.tolist() for v in step.vectors]
        base = step.start
        stored = [i for i in range(base, base + len(batch)) if i < n]
        for i in stored:
            if batch[i - base] != run.params[i] or (run.generations and run.generations[i] != step.generation):
                raise SystemExit(f"extend: evaluation {i} asked differs from the stored one (or its generation)")
        fits = [told_fitness({"status": run.statuses[i], "fitness": run.fitness[i]}) for i in stored]
        last_stored = stored or last_stored
        if len(stored) < len(batch):
            if not ext.verified:
                _verify(run, last_stored, simulate)
                ext.verified = len(last_stored)
            fits += simulate(range(base + len(stored), base + len(batch)), batch[len(stored):])
        for x, f in zip(batch, fits, strict=True):
            if f > ext.best:
                ext.best, ext.best_params = f, x
        ext.fitness += fits
        ext.params += batch
        loop.tell(fits)
        if not step.cut:  # a progress line per told batch (the budget's cut last one is not)
            print(f"  {len(ext.fitness):5d} evals  best {ext.best:6.2f}", flush=True)
    if len(ext.fitness) <= n:  # the optimiser stopped by itself before its stored history ran out
        raise SystemExit(f"extend: the optimiser of {run.name!r} stops after {len(ext.fitness)} of its "
                         f"{n} stored evaluations; nothing to extend")
    return ext


def _verify(run: Run, indices: Sequence[int],
            simulate: Callable[[Sequence[int], Sequence[list[float]]], list[float]]) -> None:
    """The stored evaluations `indices` that finished, simulated again: the stored fitnesses
    bit for bit, or the physics, problem or trial seeds here are not the grid's."""
    done = [i for i in indices if run.statuses[i] == "done"]
    if simulate(done, [run.params[i] for i in done]) != [run.fitness[i] for i in done]:
        raise SystemExit("extend: the re-simulated stored batch differs from the stored fitnesses")


@dataclass
class Extension:
    """What ``extend_trace`` drove: the optimiser, every evaluation's vector and fitness
    (stored ones first), the best, and how many stored evaluations were simulated again."""

    optimiser: Any
    fitness: list[float] = field(default_factory=list)
    params: list[list[float]] = field(default_factory=list)
    best: float = -math.inf
    best_params: list[float] | None = None
    verified: int = 0


def cmd_extend(args: argparse.Namespace) -> None:
    """A committed grid run continued to ``--budget`` evaluations in the local pool
    (``extend_trace``), on the server's trial seeds, then its best vector held out."""
    from modgait.experiment import dataset
    from sim.problem import parse_problem

    run = next((r for r in dataset.load(Path(args.data)) if r.name == args.grid_run), None)
    if run is None:
        raise SystemExit(f"extend: no run {args.grid_run!r} in {args.data}")
    if args.budget <= len(run.params):
        raise SystemExit(f"extend: {args.grid_run!r} already holds {len(run.params)} evaluations")
    problem, per = run.problem, run.trials_per_evaluation
    t0 = time.time()
    with compute(args) as c:
        def simulate(indices: Sequence[int], xs: Sequence[list[float]]) -> list[float]:
            jobs = [(problem, x, [derive_seed(run.seed, i, t) for t in range(per)])
                    for i, x in zip(indices, xs, strict=True)]
            return [min(r) for r in c.map(jobs)]

        ext = extend_trace(run, args.budget, parse_problem(problem).dimension, simulate)
        assert ext.best_params is not None
        seeds = held_out_seeds(run.seed, per * HELD_OUT_EVALS)
        trials = c.map([(problem, ext.best_params, seeds)])[0]
    record = {
        "kind": "run", "label": args.label, "around": None, "around_scale": None, "robot": run.robot,
        "problem": problem, "algorithm": run.algorithm, "method": run.method, "seed": run.seed,
        "budget": args.budget, "trials": per, "optimiser": ext.optimiser.state_summary(),
        "computed_on": f"evaluations 1-{len(run.params)}: the committed grid run {run.name} (server + "
                       f"workers); the rest and the held-out trials: {pool_note(args.procs)}",
        "reused": {"grid_run": run.name, "evaluations": len(run.params), "verified_evaluations": ext.verified},
        **_outcome(problem, ext.fitness, ext.best, ext.best_params, seeds, trials, per, t0),
    }
    append(Path(args.out), record)
    _print_outcome(record)


# -- same path ----------------------------------------------------------------------------

def same_path(grid_run: str, data_dir: Path, simulate: bool) -> dict[str, Any]:
    """Compare this script's run path with a committed grid run of the CPG's cma-es cell (see
    the module docstring); returns the record ``cmd_same_path`` appends."""
    from modgait.experiment.dataset import EVALUATIONS, read_jsonl_gz
    from sim.problem import parse_problem, resolved_problem
    from taskmanager.optimisers import make_optimiser, resolved_options

    rows = sorted((r for r in read_jsonl_gz(data_dir / EVALUATIONS) if r["run"] == grid_run),
                  key=lambda r: int(r["index"]))
    if not rows:
        raise SystemExit(f"same-path: no run {grid_run!r} in {data_dir / EVALUATIONS}")
    first = rows[0]
    if (first["controller"], first["method"], first.get("robot")) != ("cpg", "cma-es", "quadruped"):
        # `run` with its defaults is the quadruped's CPG with CMA-ES's default options
        raise SystemExit(f"same-path: {grid_run!r} is not a quadruped cpg/cma-es grid run")
    seed, options = int(first["seed"]), dict(first["algorithm"]["options"])
    problem = quadruped_problem({"type": "cpg"})  # what `run` builds with its defaults
    same_problem = resolved_problem(problem) == resolved_problem(first["problem"])
    opt = make_optimiser(first["algorithm"]["name"], parse_problem(problem).dimension, seed, {})
    batch = [[float(v) for v in x] for x in opt.ask()]
    stored = [r["params"] for r in rows[:len(batch)]]
    record: dict[str, Any] = {
        "kind": "same-path", "grid_run": grid_run, "seed": seed, "stored_options": options,
        # both sides resolved by today's schema: an option added since (at its default) changes nothing
        "same_problem": same_problem,
        "options_equal": resolved_options(first["algorithm"]["name"], {}) == resolved_options(first["algorithm"]["name"], options),
        "asks_compared": len(batch), "asks_equal": batch == stored,
    }
    if simulate:
        seeds = [derive_seed(seed, 0, t) for t in range(len(first["trials"]))]
        stored_trials = [t["fitness"] for t in first["trials"]]
        again = _evaluation((problem, batch[0], seeds))
        record.update({"trial_seeds_equal": seeds == [t["seed"] for t in first["trials"]],
                       "trials": again, "stored_trials": stored_trials, "trials_equal": again == stored_trials,
                       "computed_on": pool_note(1)})
    return record


def cmd_same_path(args: argparse.Namespace) -> None:
    record = same_path(args.grid_run, Path(args.data), simulate=not args.no_sim)
    record["checked_at"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    append(Path(args.out), record)
    print(json.dumps({k: v for k, v in record.items() if k not in ("trials", "stored_trials")}, sort_keys=True))
    ok = (record["same_problem"] and record["options_equal"] and record["asks_equal"] and record.get("trials_equal", True)
          and record.get("trial_seeds_equal", True))
    if not ok:
        raise SystemExit("same-path: the two paths differ")


# -- summary ------------------------------------------------------------------------------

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
    from taskmanager.optimisers import make_optimiser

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
            print(_phase_scan_line(r))
        elif r["kind"] == "lag-screen":
            print(_lag_screen_line(r))
        elif r["kind"] in ("probe", "servo-diagnostic"):
            pts = ", ".join(f"{'v' + str(int(p['vmax'])) + ' ' if 'vmax' in p else ''}"
                            f"{p['freq']:g} Hz{' a' + str(p['amp']) if 'amp' in p else ''}: {p['fitness']:.2f}"
                            for p in r["points"])
            print(f"{r['kind']} {r.get('label', '')} {json.dumps(r['problem']['controller'])}: {pts}")
    marks = (48, 100, 200, 360, 720, 1000, 1500, 2000, 3000)  # cmd_run's best_so_far checkpoints
    print("\n| run | controller | algorithm | seed | budget | best so far at 360 / 720 / 1000 (m) | restarts at "
          "| final best (m) | held-out scores (m) | held-out (m) | BL/s | wall (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in recs:
        if r["kind"] != "run":
            continue
        at = dict(zip(marks, r["best_so_far"], strict=False))
        ctl = {k: v for k, v in r["problem"]["controller"].items() if k != "type"}
        shown = "the grid run's" if _grid_run(r) else f"`{json.dumps(ctl)}`" if ctl else "`defaults`"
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
            print(_spread_row(r))
    _extended_tables(recs, Path(args.data))
    _compared_table(recs)
    _descents_table(recs)
    _bodies_table(recs)
    _stages_table(recs)
    for r in recs:
        if (r["kind"] == "run" and r.get("fitness") and r["algorithm"]["name"] == "cma-es" and not _grid_run(r)
                and r.get("optimiser", {}).get("restarts") == 0 and r.get("around") is None):
            _stop_table(r)


def _grid_run(r: dict[str, Any]) -> str | None:
    """The committed grid run an ``extend`` record continues (None for the others)."""
    return (r.get("reused") or {}).get("grid_run")


def mean_interval(values: Sequence[float], level: float = 0.95) -> tuple[float, float]:
    """Student's t interval of the mean of `values` (one held-out score per seed); NaN
    with fewer than two values."""
    from scipy import stats

    if len(values) < 2:
        return math.nan, math.nan
    mean, sem = statistics.fmean(values), statistics.stdev(values) / math.sqrt(len(values))
    half = float(stats.t.ppf(0.5 + level / 2, len(values) - 1)) * sem
    return mean - half, mean + half


def paired_line(after: dict[int, float], before: dict[int, float]) -> str:
    """`after` against `before` on the seeds both have: how many seeds rose, and the exact
    two-sided Wilcoxon signed-rank test of the paired differences (scipy)."""
    from scipy.stats import wilcoxon

    seeds = sorted(set(after) & set(before))
    diff = [after[s] - before[s] for s in seeds]
    if len(seeds) < 2:
        return f"{len(seeds)} seed(s) in both, not tested"
    p = float(wilcoxon(diff, alternative="two-sided").pvalue)
    return (f"higher on {sum(d > 0 for d in diff)} of {len(seeds)} seeds, mean difference "
            f"{statistics.fmean(diff):+.2f} m, Wilcoxon signed-rank two-sided p = {p:.3g}")


def _held_out_cells(held: dict[int, float], problem: dict[str, Any]) -> str:
    """A held-out table row's cells: seeds, held-out score per seed, their mean, the mean's
    95 % t-interval and the mean in body lengths per second."""
    seeds = sorted(held)
    mean = statistics.fmean(held.values())
    low, high = mean_interval(list(held.values()))
    interval = "—" if math.isnan(low) else f"{low:.2f}-{high:.2f}"
    return (f"{', '.join(map(str, seeds))} | {', '.join(f'{held[s]:.2f}' for s in seeds)} | {mean:.2f} "
            f"| {interval} | {body_lengths_per_s(problem, mean):.3f}")


def _extended_tables(recs: Sequence[dict[str, Any]], data: Path) -> None:
    """Grid runs continued (``extend``): each body's seeds' held-out scores at the grid's budget
    (experiments/held-out.jsonl) and at the continued one, and, where a body has two methods
    continued, the methods compared at each budget by the grid's test
    (``modgait.experiment.stats.compare``)."""
    from modgait.experiment.dataset import HELD_OUT
    from modgait.experiment.stats import compare
    from modgait.experiment.validate import read_held_out

    ext = [r for r in recs if r["kind"] == "run" and _grid_run(r)]
    if not ext:
        return
    grid = {run: statistics.fmean(h["scores"]) for run, h in read_held_out(data / HELD_OUT).items()}
    by: dict[tuple[str, str, int], dict[int, float]] = {}
    problem: dict[str, dict[str, Any]] = {}
    for r in ext:
        problem[r["robot"]] = r["problem"]
        by.setdefault((r["robot"], r["method"], r["budget"]), {})[r["seed"]] = r["held_out"]
        by.setdefault((r["robot"], r["method"], r["reused"]["evaluations"]), {})[r["seed"]] = grid[_grid_run(r)]
    robots = list(problem)  # in the order the records were made: the quadruped first
    order = sorted(by, key=lambda k: (robots.index(k[0]), k))
    print("\n| robot | method | budget | seeds | held-out per seed (m) | held-out mean (m) "
          "| 95 % t-interval of the mean (m) | BL/s |")
    print("|---|---|---|---|---|---|---|---|")
    for robot, method, budget in order:
        print(f"| {robot} | {method} | {budget} | {_held_out_cells(by[(robot, method, budget)], problem[robot])} |")
    for robot, method, budget in order:  # each continued budget against the grid's, seed by seed
        grid_budget = min(b for r, m, b in by if (r, m) == (robot, method))
        if budget != grid_budget:
            print(f"{robot} {method}: {paired_line(by[(robot, method, budget)], by[(robot, method, grid_budget)])} "
                  f"({budget} against {grid_budget} evaluations, held-out)")
    for robot in robots:
        methods = sorted({m for r, m, _ in by if r == robot})
        for budget in sorted({b for r, _, b in by if r == robot}):
            if len(methods) == 2 and all((robot, m, budget) in by for m in methods):
                a, b = (by[(robot, m, budget)] for m in methods)
                c = compare(list(a.values()), list(b.values()))
                print(f"{robot}: {methods[0]} vs {methods[1]} at {budget} evaluations, held-out: "
                      f"{c.verdict(*methods)}; {c.figures()}")


def _compared_table(recs: Sequence[dict[str, Any]]) -> None:
    """Point 7's comparison: each COMPARED label's held-out scores on COMPARED_SEEDS per
    budget, and every pair of labels tested by the grid's rule (``stats.compare``, Holm-adjusted
    over the pairs of a budget)."""
    from modgait.experiment.stats import compare, holm_family

    by: dict[tuple[int, str], dict[int, dict[str, Any]]] = {}
    for r in recs:
        if r["kind"] == "run" and r["label"] in COMPARED and r["seed"] in COMPARED_SEEDS:
            by.setdefault((r["budget"], r["label"]), {})[r["seed"]] = r
    if not by:
        return
    held = {key: {seed: r["held_out"] for seed, r in runs.items()} for key, runs in by.items()}
    print("\n| label | budget | seeds | held-out per seed (m) | held-out mean (m) "
          "| 95 % t-interval of the mean (m) | BL/s |")
    print("|---|---|---|---|---|---|---|")
    for budget, label in sorted(by, key=lambda k: (k[0], COMPARED.index(k[1]))):
        problem = next(iter(by[(budget, label)].values()))["problem"]
        print(f"| {label} | {budget} | {_held_out_cells(held[(budget, label)], problem)} |")
    for label in COMPARED:  # a label's runs at a larger budget continue its runs at the smaller (--reuse)
        budgets = sorted(b for b, lab in by if lab == label)
        for low, high in itertools.pairwise(budgets):
            print(f"{label} at {high} against {low} evaluations, held-out, paired by seed: "
                  f"{paired_line(held[(high, label)], held[(low, label)])}")
    for budget in sorted({b for b, _ in by}):
        # every pair of one budget is one family: each verdict on its Holm-adjusted p; a label
        # without all COMPARED_SEEDS at this budget is not tested (a test needs the 5 seeds)
        labels = [lab for lab in COMPARED if len(held.get((budget, lab), {})) == len(COMPARED_SEEDS)]
        for lab in COMPARED:
            if (budget, lab) in held and lab not in labels:
                print(f"{lab} at {budget} evaluations: {len(held[(budget, lab)])} of {len(COMPARED_SEEDS)} seeds, "
                      "not tested")
        pairs = [(a, b) for i, a in enumerate(labels) for b in labels[i + 1:]]
        if not pairs:
            continue
        family = holm_family([compare(list(held[(budget, a)].values()), list(held[(budget, b)].values()))
                              for a, b in pairs])
        for (a, b), c in zip(pairs, family, strict=True):
            assert c is not None
            print(f"{a} vs {b} at {budget} evaluations, held-out: {c.verdict(a, b)}; {c.figures()}")


def _descents_table(recs: Sequence[dict[str, Any]]) -> None:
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


def _bodies_table(recs: Sequence[dict[str, Any]]) -> None:
    """Point 7's second half: each other body's BODY_LABEL runs, their held-out scores per
    seed, and the runs paired by seed with the runs their first descents were reused from
    (``reused``: from_label at from_budget), so what the second descents bought is tested."""
    labels = {BODY_LABEL.format(robot=robot): robot for robot in OTHER_BODIES}
    by: dict[tuple[str, int], dict[int, dict[str, Any]]] = {}
    for r in recs:
        if r["kind"] == "run" and r["label"] in labels:
            by.setdefault((labels[r["label"]], r["budget"]), {})[r["seed"]] = r
    if not by:
        return
    print("\n| robot | label | budget | seeds | held-out per seed (m) | held-out mean (m) "
          "| 95 % t-interval of the mean (m) | BL/s |")
    print("|---|---|---|---|---|---|---|---|")
    order = sorted(by, key=lambda k: (OTHER_BODIES.index(k[0]), k[1]))
    for robot, budget in order:
        runs = by[(robot, budget)]
        held = {seed: r["held_out"] for seed, r in runs.items()}
        label = BODY_LABEL.format(robot=robot)
        print(f"| {robot} | {label} | {budget} | {_held_out_cells(held, next(iter(runs.values()))['problem'])} |")
    for robot, budget in order:
        sources = {(r["reused"]["from_label"], r["reused"]["from_budget"])
                   for r in by[(robot, budget)].values() if r.get("reused")}
        for source, source_budget in sorted(sources):
            before = {r["seed"]: r["held_out"] for r in recs if r["kind"] == "run" and r["label"] == source
                      and r["budget"] == source_budget and r.get("robot") == robot}
            after = {seed: r["held_out"] for seed, r in by[(robot, budget)].items()
                     if (r.get("reused") or {}).get("from_label") == source}
            print(f"{robot}: {BODY_LABEL.format(robot=robot)} at {budget} against {source} at {source_budget} "
                  f"evaluations (its first descents' source), held-out, paired by seed: {paired_line(after, before)}")


def _stages_table(recs: Sequence[dict[str, Any]]) -> None:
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


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--procs", type=int, default=2)
    ap.add_argument("--lock", default=None, help="flock this file around compute chunks")
    ap.add_argument("--chunk-s", type=float, default=240.0)
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("scan")
    s.add_argument("name")
    s.add_argument("--controller", default="{}", help="extra CPG options (JSON)")
    r = sub.add_parser("run")
    r.add_argument("--label", required=True)
    r.add_argument("--controller", default='{"type": "cpg"}', help="controller spec (JSON)")
    r.add_argument("--robot", default="quadruped")
    r.add_argument("--algorithm", default="cma-es")
    r.add_argument("--options", default="{}", help="optimiser options (JSON)")
    r.add_argument("--seed", type=int, required=True)
    r.add_argument("--budget", type=int, required=True)
    r.add_argument("--trials", type=int, default=TRIALS)
    r.add_argument("--around", default=None, help="diagnostic: search clip(x0 + scale x) around x0 (JSON list)")
    r.add_argument("--scale", type=float, default=0.3)
    r.add_argument("--reuse", action="store_true",
                   help="cma-es: take the evaluations before the first restart (screened-cma-es: its descent) "
                        "from a recorded cma-es run; ga: the evaluations of a recorded ga run, whose asks "
                        "do not depend on its budget (checked at the source's best vector, to rounding on "
                        "another CPU, and by re-simulating the last reused batch)")
    sub.add_parser("servo", help="diagnostic: the walk with faster hypothetical servos")
    pr = sub.add_parser("probe", help="a found vector at other frequencies")
    pr.add_argument("--label", required=True)
    pr.add_argument("--controller", default='{"type": "cpg"}')
    pr.add_argument("--params", required=True)
    pr.add_argument("--freqs", default="2,2.5,3,3.5,4,4.5,5")
    sp = sub.add_parser("spread", help="single-trial distances of recorded runs' best vectors")
    sp.add_argument("--labels", required=True, help="comma list of run labels")
    sp.add_argument("--n", type=int, default=60, help="trials per vector")
    sm = sub.add_parser("same-path", help="check this script's run path against a committed grid run")
    sm.add_argument("--grid-run", default="cmp-quadruped-cpg-cma-es-s0-b720-d20-t3")
    sm.add_argument("--data", default=str(ROOT / "experiments"), help="folder of the committed grid data")
    sm.add_argument("--no-sim", action="store_true", help="compare the asks and problems only")
    ps = sub.add_parser("phase-scan", help="a recorded run's best vector on a lattice of phase patterns")
    ps.add_argument("--run", required=True, help="LABEL:SEED:BUDGET of a recorded run")
    ps.add_argument("--steps", type=int, default=8, help="lattice points per period and phase")
    ps.add_argument("--rescore", type=int, default=4, help="best points scored again as min of 3")
    ls = sub.add_parser("lag-screen", help="random phase-lag patterns at one posture, one trial each")
    ls.add_argument("--posture", default=None, help=f"a named posture: {', '.join(POSTURES)}")
    ls.add_argument("--run", default=None, help="LABEL:SEED:BUDGET: a recorded run's best vector's posture")
    ls.add_argument("--n", type=int, default=300, help="lag patterns")
    ex = sub.add_parser("extend", help="continue a committed grid run to a larger budget")
    ex.add_argument("--grid-run", required=True)
    ex.add_argument("--label", required=True)
    ex.add_argument("--budget", type=int, required=True)
    ex.add_argument("--data", default=str(ROOT / "experiments"), help="folder of the committed grid data")
    su = sub.add_parser("summary")
    su.add_argument("--data", default=str(ROOT / "experiments"), help="folder of the committed grid data")
    args = ap.parse_args(argv)
    {"scan": cmd_scan, "run": cmd_run, "servo": cmd_servo, "probe": cmd_probe, "spread": cmd_spread,
     "same-path": cmd_same_path, "extend": cmd_extend, "phase-scan": cmd_phase_scan,
     "lag-screen": cmd_lag_screen, "summary": cmd_summary}[args.cmd](args)


if __name__ == "__main__":
    main()
