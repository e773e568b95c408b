"""Speed and reach of the body genome: `python bench/genome_ops.py [--children 2000] [--seed 0]`.

Prints, for bodies drawn by `random_body` (3-12 modules, the default limits):
- each mutation operator's and crossover's wall time per call and how often it rejects
  (GenomeError: no valid edit), over the same bodies;
- the descriptors' time per body;
- MAP-Elites' reach on its default grid (limbs x length of limbs, 10 x 10) when every
  body scores the same: the cells the operators alone fill after N children, against
  N random bodies. No simulation; on a shared machine compare ratios, not absolutes.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from modgait.sim.robot import descriptors, genome
from modgait.taskmanager.coevolution import MapElites, MapElitesOptions


def per_call(fn, bodies, rng) -> tuple[float, int]:
    rejected = 0
    start = time.perf_counter()
    for body in bodies:
        try:
            fn(body, rng)
        except genome.GenomeError:
            rejected += 1
    return (time.perf_counter() - start) / len(bodies), rejected


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--children", type=int, default=2000, help="children per reach run")
    parser.add_argument("--bodies", type=int, default=300, help="bodies per operator timing")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    bodies = [genome.random_body(rng) for _ in range(args.bodies)]
    sizes = [len(genome.module_paths(b)) for b in bodies]
    print(
        f"{len(bodies)} random bodies, {statistics.median(sizes):g} modules median "
        f"({min(sizes)}-{max(sizes)})"
    )
    print(f"{'operator':20} {'ms/call':>8} {'rejected':>9}")
    partners = bodies[1:] + bodies[:1]
    ops = {**genome.MUTATIONS, "mutate": genome.mutate}
    for name, fn in ops.items():
        seconds, rejected = per_call(fn, bodies, rng)
        print(f"{name:20} {seconds * 1e3:8.2f} {rejected / len(bodies):9.1%}")
    pairs = iter(partners)
    seconds, rejected = per_call(lambda b, r: genome.crossover(b, next(pairs), r), bodies, rng)
    print(f"{'crossover':20} {seconds * 1e3:8.2f} {rejected / len(bodies):9.1%}")
    start = time.perf_counter()
    for body in bodies:
        descriptors.describe(body)
    print(f"{'describe (all six)':20} {(time.perf_counter() - start) / len(bodies) * 1e3:8.2f}")

    options = MapElitesOptions(initial_size=20, batch_size=20)
    loop = MapElites(args.seed, options)
    start = time.perf_counter()
    while loop.evaluations < args.children:
        batch = loop.ask()
        loop.tell(batch, [0.0] * len(batch))
    evolved = time.perf_counter() - start
    cells = {
        loop.cell_of(loop.features(b))
        for b in (genome.random_body(rng) for _ in range(loop.evaluations))
    }
    print(
        f"MAP-Elites, {loop.evaluations} bodies of equal score: {len(loop.elites)} of 100 cells "
        f"filled by its children, {len(cells)} by as many random bodies; "
        f"{evolved / loop.evaluations * 1e3:.2f} ms per ask+tell body"
    )


if __name__ == "__main__":
    main()
