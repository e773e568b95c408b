"""How long does a run's parameter importance take, and does it find the parameter that matters?

Times ``modgait.server.importance.importances`` (Optuna's fANOVA with modgait's forest: 32
trees of depth 6) on synthetic runs of N evaluations of D parameters in [-1, 1] whose score
is ``-|p2| + 0.3 p5`` (so p2 should rank first, p5 second, the rest near 0), and, with
``--default-forest``, Optuna's default forest (64 trees of depth 64) for comparison. The
first line is the import of optuna and scikit-learn (a server pays it once).

    python bench/importance.py                       # 60x4, 1000x12, 1000x30
    python bench/importance.py --sizes 500x12 --default-forest
"""

from __future__ import annotations

import argparse
import random
import time


def synthetic(n: int, d: int, seed: int = 1) -> list[tuple[list[float], float]]:
    rng = random.Random(seed)
    rows = []
    for _ in range(n):
        vec = [rng.uniform(-1.0, 1.0) for _ in range(d)]
        rows.append((vec, -abs(vec[2]) + 0.3 * vec[5 % d]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", default=["60x4", "1000x12", "1000x30"],
                        help="NxD: evaluations x parameters")
    parser.add_argument("--default-forest", action="store_true", help="also time Optuna's default forest (slow)")
    args = parser.parse_args()

    start = time.perf_counter()
    import optuna  # noqa: F401 - timed
    import sklearn.ensemble  # noqa: F401 - timed

    print(f"import optuna + scikit-learn: {time.perf_counter() - start:.2f} s")
    from modgait.server import importance

    forests = [(importance.N_TREES, importance.MAX_DEPTH)] + ([(64, 64)] if args.default_forest else [])
    for size in args.sizes:
        n, d = (int(x) for x in size.split("x"))
        rows = synthetic(n, d)
        names = [{"name": f"p{i}", "unit": None} for i in range(d)]
        for trees, depth in forests:
            importance.N_TREES, importance.MAX_DEPTH = trees, depth
            importance._cache.clear()
            start = time.perf_counter()
            ranked = importance.importances(names, rows, seed=5)
            took = time.perf_counter() - start
            top = ", ".join(f"{p['name']} {p['importance']:.3f}" for p in ranked[:3])
            print(f"{n:>5} evaluations x {d:>2} parameters, {trees} trees of depth {depth}: {took:6.2f} s  top: {top}")


if __name__ == "__main__":
    main()
