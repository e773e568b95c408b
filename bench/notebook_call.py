"""What one ``modgait.notebook.optimise`` call costs beyond its trials.

Times two calls, each on a new temporary data folder: the docs' sphere example (no pybullet
in the trials, so nearly all of its wall time is the fixed cost: the embedded server, the
worker processes' start and warm stop, the tables read back) and a short locomotion run,
then prints each one's wall time, evaluations and best.

    python bench/notebook_call.py                    # 2 worker processes
    python bench/notebook_call.py --procs 1 --duration 1
"""

from __future__ import annotations

import argparse
import tempfile
import time
from typing import Any

from modgait.notebook import optimise


def _timed(label: str, **kw: Any) -> None:
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="modgait-bench-") as folder:
        result = optimise(data_dir=folder, progress=False, **kw)
    print(f"{label:<34} {time.monotonic() - started:6.1f} s wall  {result.evaluations:>3} evaluations  "
          f"{result.generations:>2} generations  best {result.best:.4g}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--procs", type=int, default=2, help="worker processes")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds of a locomotion trial")
    parser.add_argument("--budget", type=int, default=24, help="evaluations of the locomotion run")
    args = parser.parse_args()
    sphere = {"kind": "benchmark", "function": "sphere", "dimension": 4}
    _timed("sphere, 60 x 3 trials, validate 3", problem=sphere, algorithm="cma-es", budget=60, trials=3, seed=7,
           procs=args.procs, validate=3)
    _timed(f"quadruped cpg, {args.budget} x 3 x {args.duration:g} s", robot="quadruped", controller="cpg",
           duration=args.duration, algorithm="cma-es", budget=args.budget, trials=3, seed=7, procs=args.procs)


if __name__ == "__main__":
    main()
