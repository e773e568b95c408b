"""What seeing a co-evolution costs the task manager: `python bench/coevolution_view.py
[--generations 200] [--max-modules 40] [--seed 0]`.

A MAP-Elites archive on its default grid (10 x 10) is filled by random fitnesses over
--generations generations of 10 children (20 random bodies first, bodies of up to
--max-modules modules), with a told entry per body as the driver keeps them. Prints, after
the last generation:
- the sizes of the document (coevolution.json) and of the dashboard's view
  (coevolution-archive.json) the driver stores after every told generation and held-out score;
- the time to compute the view (every elite matched, described and sketched) and its
  coverage / QD-score point, per store;
- the time per elite to write its export files without the server (genome, problem, URDF).
No simulation and no server: on a shared machine compare ratios, not absolutes.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from modgait.sim.physics.urdf import layout_to_urdf
from modgait.sim.problem import parse_problem
from modgait.sim.robot.layout import build_layout
from modgait.sim.robot.spec import ModuleSpec
from modgait.taskmanager.coevolution import MapElites, MapElitesOptions
from modgait.taskmanager.coevolution.driver import body_problem
from modgait.taskmanager.coevolution.elites import archive_stats, archive_view, body_key, elites

BASE = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}


def filled_document(generations: int, max_modules: int, seed: int) -> dict:
    loop = MapElites(seed, MapElitesOptions(max_modules=max_modules))
    rng = np.random.default_rng(seed)
    told, curve = [], []
    for generation in range(generations + 1):
        bodies = loop.ask()
        fitnesses = [float(f) for f in rng.normal(0.5, 0.3, len(bodies))]
        dimension = 30  # a stored brain's size does not change the view's cost
        payloads = [{"body": b.model_dump(mode="json"), "params": list(rng.uniform(-1, 1, dimension)),
                     "fitness": f} for b, f in zip(bodies, fitnesses, strict=True)]
        loop.tell(bodies, fitnesses, payloads)
        told += [{"generation": generation, "index": k, "run_id": f"{generation:04d}{k:04d}" + "0" * 24,
                  "fitness": f, "evaluations": 160, "body_key": body_key(b)}
                 for k, (b, f) in enumerate(zip(bodies, fitnesses, strict=True))]
        curve.append({"generation": generation, "best": max(fitnesses), **archive_stats(loop)})
    return {"format": "modgait-coevolution", "version": 1,
            "config": {"loop": "map-elites", "budget": 160 * len(told)}, "loop": loop.to_state(),
            "evaluations": 160 * len(told), "told": told, "pending": None, "stop": "budget",
            "curve": curve, "held_out": {}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=200)
    parser.add_argument("--max-modules", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=5, help="timed views (the median is printed)")
    args = parser.parse_args()
    document = filled_document(args.generations, args.max_modules, args.seed)
    rows = elites(document)
    sizes = [len(build_layout(ModuleSpec.model_validate(r["body"])).modules) for r in rows]
    print(f"{len(document['told'])} told bodies over {args.generations + 1} generations; "
          f"{len(rows)} elites of {np.median(sizes):g} modules median ({min(sizes)}-{max(sizes)})")
    text = json.dumps(document, allow_nan=False)
    times = []
    for _ in range(args.repeat):
        start = time.perf_counter()
        view = json.dumps(archive_view(document), allow_nan=False)
        times.append(time.perf_counter() - start)
    print(f"document {len(text) / 1024:.0f} kB, view {len(view) / 1024:.0f} kB; "
          f"view computed and dumped in {np.median(times) * 1e3:.0f} ms (median of {args.repeat})")
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for r in rows:
            problem = body_problem(BASE, ModuleSpec.model_validate(r["body"]))
            layout = parse_problem(problem).layout
            folder = Path(tmp) / f"elite-{r['rank']:03d}"
            folder.mkdir()
            (folder / "body.json").write_text(json.dumps(r["body"]))
            (folder / "problem.json").write_text(json.dumps(problem))
            (folder / "robot.urdf").write_text(layout_to_urdf(layout))
    print(f"export files (genome, problem, URDF) {(time.perf_counter() - start) / len(rows) * 1e3:.1f} ms per elite")


if __name__ == "__main__":
    main()
