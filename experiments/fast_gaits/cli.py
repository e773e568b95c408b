"""Gaits past 1 body length per second? `python -m experiments.fast_gaits {scan,run,extend,summary,...}`.

Issue 11, point 7: how fast can the quadruped go with these servos, and which controller
and method learn it. Every figure of experiments/fast-gaits.md comes from the JSON-lines file this
script appends to (``--out``, default experiments/fast-gait-exploration.jsonl), one line per
experiment; ``summary`` reprints the tables from it.

* ``scan NAME``: a hand-made grid of CPG gaits in physical terms (frequency, amplitude,
  offset, phase pattern; ``scan_points``), each scored like the server scores a vector:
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

* ``held-out-again``: recorded runs' best vectors simulated again here on their own held-out
  trial seeds: whether a stored held-out score is this machine's too.

* ``extend``: a committed grid run (experiments/, simulated through the server and
  workers) continued to a larger budget here, its optimiser rebuilt and told the stored
  history first (``extend_trace``); its held-out score as ``run`` computes it.

Everything runs in a local process pool (``sim.evaluate`` in-process, no server); the
records say so. Exploration seeds are 200 and up: disjoint from the grid's 0-4 and the
tuning pass's 100-101 (``extend`` continues grid runs, so its seeds are the grid's).
``--lock FILE`` takes an flock on FILE around chunks of at most ``--chunk-s`` seconds of
compute (released between chunks so other users of the lock get in).

Run it from the repository's root. The commands live beside this module in
experiments/fast_gaits/, a module per kind of work (the names above, such as
``scan_points``, ``SCAN_ROOT``, ``POSTURES`` and ``extend_trace``, are theirs).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from .common import OUT, ROOT, TRIALS
from .grid_runs import cmd_extend, cmd_same_path
from .runs import cmd_run
from .scans import (
    POSTURES,
    cmd_held_out_again,
    cmd_lag_screen,
    cmd_phase_scan,
    cmd_probe,
    cmd_scan,
    cmd_servo,
    cmd_spread,
)
from .summary import cmd_summary


def parser() -> argparse.ArgumentParser:
    """The command line of every command (parsing only: tests/docs checks the quoted commands)."""
    ap = argparse.ArgumentParser(prog="python -m experiments.fast_gaits", description=__doc__.splitlines()[0])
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
    ho = sub.add_parser("held-out-again", help="recorded runs' best vectors on their own held-out trial seeds, here")
    ho.add_argument("--lines", required=True, help="comma list of 1-based lines of --out holding run records")
    su = sub.add_parser("summary")
    su.add_argument("--data", default=str(ROOT / "experiments"), help="folder of the committed grid data")
    return ap


def main(argv: Sequence[str] | None = None) -> None:
    args = parser().parse_args(argv)
    {"scan": cmd_scan, "run": cmd_run, "servo": cmd_servo, "probe": cmd_probe, "spread": cmd_spread,
     "same-path": cmd_same_path, "extend": cmd_extend, "phase-scan": cmd_phase_scan,
     "lag-screen": cmd_lag_screen, "held-out-again": cmd_held_out_again, "summary": cmd_summary}[args.cmd](args)
