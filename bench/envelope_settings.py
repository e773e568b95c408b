"""Do the default physics settings converge for gaits learned on the envelope servo?

    python bench/envelope_settings.py learn --seeds 50 51 52 53 --budget 360 --out VECTORS
    python bench/envelope_settings.py collect --server URL --out VECTORS [--prefix headline-]
    python bench/envelope_settings.py score VECTORS... --cache CACHE --json OUT
    python bench/envelope_settings.py --from-json OUT        # reprint the tables

Issue 31, point 5, redone with envelope-learned gaits (docs/sim.md, "With the envelope
servo"). The vectors are the quadruped's shared-offset CPG (the headline study's problem)
learned on ``servo: "envelope"``:

- ``learn``: short CMA-ES runs at the default 1/240 s (``modgait.notebook.optimise``: an
  embedded server and local workers, as a user would run them); each run's best
  evaluations (``--top``, distinct vectors) are kept with their run's problem.
- ``collect``: the best evaluations of the runs on a task server (the headline study's,
  learned at 1/480 s), finished or not (each vector says which), read with GETs only.

``score`` re-simulates every vector with new trial seeds (``derive_seed(300, i, t)``, min of
3 trials of 20 s, as the server scores) under each physics setting of ``SETTINGS`` on flat
ground and on the headline's held-out rough ground (2.5 cm, ``ROUGH``), with nothing but
the time step (and the terrain) changed from the vector's own problem. Printed per
terrain and per source of vectors: each setting's mean fitness over the 1/960 s
reference's and over the 1/480 s one's, and Spearman's rho with the reference. A vector
selected as the best of a run is selected on its own setting's noise, so it loses a
little at every other setting (and its own trial seeds are not reused here): compare
1/240 s with 1/960 s for vectors learned at neither, and read each source's own setting
with that in mind. Resumable: every score is appended to ``--cache`` as it arrives.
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

from modgait.offline import TrialPool  # noqa: E402

SEED_ROOT = 300  # trial seeds derive_seed(300, i, t): no run's seeds, no earlier study's
TRIALS = 3
DURATION_S = 20.0
# the time steps compared; everything else is the vector's own problem
SETTINGS: dict[str, float] = {"1/240 s": 1 / 240, "1/480 s": 1 / 480, "1/960 s": 1 / 960}
REFERENCE, FINE = "1/960 s", "1/480 s"
# the headline study's held-out rough ground (issue 31, point 6: 2-3 cm)
ROUGH: dict[str, Any] = {"type": "rough", "height_m": 0.025}
TERRAINS: dict[str, Any] = {"flat": "flat", "rough": ROUGH}
# the headline study's problem (experiments/headline.toml) at the default time step
LEARN_PROBLEM: dict[str, Any] = {
    "kind": "locomotion",
    "robot": {"preset": "quadruped"},
    "controller": {"type": "cpg", "shared_offset": True, "offset_span": 2.0},
    "sim": {"servo": "envelope", "timestep_s": 1 / 240, "terrain": "flat"},
}


# --- vectors ---------------------------------------------------------------------------


def _top_distinct(evaluations: list[dict[str, Any]], top: int) -> list[dict[str, Any]]:
    done = [e for e in evaluations if e.get("status") == "done" and e.get("fitness") is not None]
    done.sort(key=lambda e: -float(e["fitness"]))
    out: list[dict[str, Any]] = []
    for e in done:
        if all(np.max(np.abs(np.subtract(e["params"], o["params"]))) > 1e-6 for o in out):
            out.append(e)
        if len(out) == top:
            break
    return out


def learn(seeds: list[int], budget: int, top: int, procs: int, out_path: Path) -> None:
    """Short CMA-ES runs of the headline problem at the default time step; each run's ``top``
    best distinct vectors, written to ``out_path`` after every run (a run already there is
    not run again)."""
    from modgait.notebook import optimise

    out: list[dict[str, Any]] = json.loads(out_path.read_text()) if out_path.exists() else []
    for seed in seeds:
        if any(v["run"] == f"envelope-settings-s{seed}" for v in out):
            continue
        t0 = time.time()
        name = f"envelope-settings-s{seed}"
        res = optimise(LEARN_PROBLEM, algorithm="cma-es", budget=budget, trials=TRIALS, seed=seed,
                       procs=procs, progress=False, name=name, keep=True)
        try:
            out += collect(str(res.url), name, top, f"cma-es, {budget} evaluations")
        finally:
            res.close()
        print(f"seed {seed}: best {res.best:.3f} m after {res.evaluations} evaluations "
              f"({time.time() - t0:.0f} s)", flush=True)
        out_path.write_text(json.dumps(out, indent=1) + "\n")


def collect(server: str, prefix: str, top: int, label: str, finished_only: bool = False) -> list[dict[str, Any]]:
    """The ``top`` best distinct vectors of every learning run named ``prefix...`` on
    ``server`` (GETs; a run's held-out validations are no learning runs), of the finished
    ones only with ``finished_only``."""
    from modgait.protocol.client import ApiClient

    out = []
    with ApiClient(server) as client:
        for run in client.iter_runs():
            if not run["name"].startswith(prefix) or run["problem"].get("kind") != "locomotion" or run.get("validates"):
                continue
            if finished_only and run["status"] != "finished":
                continue
            evaluations = list(client.iter_evaluations(run["id"], status="done", fields="summary"))
            done = sum(run["counts"].get(k, 0) for k in ("done", "failed", "pruned"))
            for rank, e in enumerate(_top_distinct(evaluations, top)):
                out.append({"source": f"{label} at {_step_name(run['problem'])}",
                            "run": run["name"], "run_id": run["id"], "rank": rank,
                            "finished": run["status"] == "finished", "evaluations": done,
                            "learned_fitness": float(e["fitness"]), "problem": run["problem"],
                            "params": [float(x) for x in e["params"]]})
    return out


def _step_name(problem: dict[str, Any]) -> str:
    dt = float(problem.get("sim", {}).get("timestep_s", 1 / 240))
    return f"1/{round(1 / dt)} s"


# --- scoring ---------------------------------------------------------------------------


def problem_for(vector: dict[str, Any], setting: str, terrain: str) -> dict[str, Any]:
    prob = json.loads(json.dumps(vector["problem"]))
    prob["sim"] = {**prob.get("sim", {}), "timestep_s": SETTINGS[setting], "terrain": TERRAINS[terrain],
                   "duration_s": DURATION_S}
    return prob


def _score(task: tuple[int, dict[str, Any], str, str]) -> dict[str, Any]:
    from modgait import sim

    index, vector, setting, terrain = task
    prob = sim.parse_problem(problem_for(vector, setting, terrain))
    c0 = time.process_time()
    fits = [sim.evaluate(prob, vector["params"], derive_seed(SEED_ROOT, index, t)).fitness for t in range(TRIALS)]
    return {"key": _key(vector, setting, terrain), "setting": setting, "terrain": terrain,
            "fitness": aggregate("min", fits), "mean": float(np.mean(fits)),
            "penalised": sum(f < 0 for f in fits), "cpu_s": time.process_time() - c0}


def _key(vector: dict[str, Any], setting: str, terrain: str) -> str:
    digest = json.dumps([vector["problem"], vector["params"]], sort_keys=True)
    return f"{setting}|{terrain}|{hash_text(digest)}"


def hash_text(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode()).hexdigest()[:16]


def score(vectors: list[dict[str, Any]], cache: Path, procs: int) -> dict[str, dict[str, Any]]:
    done: dict[str, dict[str, Any]] = {}
    if cache.exists():
        for line in cache.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[r["key"]] = r
    tasks = [(i, v, s, t) for i, v in enumerate(vectors) for t in TERRAINS for s in SETTINGS
             if _key(v, s, t) not in done]
    print(f"{len(tasks)} scores to run ({len(done)} cached)", flush=True)
    with TrialPool(procs) as pool, cache.open("a") as fh:
        for r in pool.imap(tasks, task=_score):
            done[r["key"]] = r
            fh.write(json.dumps(r) + "\n")
            fh.flush()
    return done


def summarise(vectors: list[dict[str, Any]], done: dict[str, dict[str, Any]]) -> dict[str, Any]:
    rows = []
    for i, v in enumerate(vectors):
        row = {k: v[k] for k in ("source", "run", "rank", "finished", "learned_fitness", "params")}
        row["index"] = i
        for t in TERRAINS:
            for s in SETTINGS:
                r = done[_key(v, s, t)]
                row[f"{t}|{s}"] = {"fitness": r["fitness"], "mean": r["mean"], "penalised": r["penalised"]}
        rows.append(row)
    return {"trials": TRIALS, "seed_root": SEED_ROOT, "duration_s": DURATION_S, "settings": SETTINGS,
            "terrains": TERRAINS, "reference": REFERENCE, "vectors": rows}


def _ratio(a: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> str:
    """mean(a) / mean(b) with its 95 % bootstrap interval over the vectors."""
    draws = rng.integers(0, len(a), (4000, len(a)))
    boots = a[draws].mean(axis=1) / b[draws].mean(axis=1)
    return f"{a.mean() / b.mean():.3f} [{np.percentile(boots, 2.5):.2f}, {np.percentile(boots, 97.5):.2f}]"


def print_tables(summary: dict[str, Any]) -> None:
    rows = summary["vectors"]
    sources = list(dict.fromkeys(r["source"] for r in rows))
    settings = list(summary["settings"])
    rng = np.random.default_rng(0)  # the bootstrap's draws: a reprint prints the same intervals
    print(f"{len(rows)} vectors, min of {summary['trials']} trials of {summary['duration_s']:g} s, seeds "
          f"derive_seed({summary['seed_root']}, i, t). Per setting the vectors' mean fitness (m); then the "
          f"mean over the {REFERENCE} reference's with a 95 % bootstrap interval over the vectors, the same "
          f"for the trials' mean distance, and Spearman's rho with the reference")
    print("| terrain | vectors | n | " + " | ".join(f"{s}: m" for s in settings)
          + f" | 1/240 s / {REFERENCE} | {FINE} / {REFERENCE} | 1/240 s / {REFERENCE}, trial means | rho 1/240 s |")
    print("|---|---|---|" + "---|" * (len(settings) + 4))
    for terrain in summary["terrains"]:
        for source in [*sources, "all"]:
            sel = [r for r in rows if source in ("all", r["source"])]
            fit = {s: np.array([r[f"{terrain}|{s}"]["fitness"] for r in sel]) for s in settings}
            mean = {s: np.array([r[f"{terrain}|{s}"]["mean"] for r in sel]) for s in settings}
            cells = [f"{fit[s].mean():.2f}" for s in settings]
            cells += [_ratio(fit["1/240 s"], fit[REFERENCE], rng), _ratio(fit[FINE], fit[REFERENCE], rng),
                      _ratio(mean["1/240 s"], mean[REFERENCE], rng)]
            rho = spearmanr(fit["1/240 s"], fit[REFERENCE]).statistic if len(sel) > 2 else float("nan")
            cells.append(f"{rho:.2f}")
            print(f"| {terrain} | {source} | {len(sel)} | " + " | ".join(cells) + " |")
    pen = sum(r[f"{t}|{s}"]["penalised"] for r in rows for t in summary["terrains"] for s in settings)
    print(f"penalised trials: {pen}")


def _read_vectors(paths: list[Path]) -> list[dict[str, Any]]:
    """The vectors of the files, each (problem, params) once (runs that share a first
    population share vectors: the GA's and random search's)."""
    out: list[dict[str, Any]] = []
    seen: set[str] = set()
    for p in paths:
        for v in json.loads(p.read_text()):
            key = _key(v, "", "")
            if key not in seen:
                seen.add(key)
                out.append(v)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from-json", type=Path, help="only reprint the tables of a summary")
    sub = ap.add_subparsers(dest="command")
    lp = sub.add_parser("learn", help="short CMA-ES runs at the default time step")
    lp.add_argument("--seeds", type=int, nargs="+", default=[50, 51, 52, 53])
    lp.add_argument("--budget", type=int, default=360)
    lp.add_argument("--top", type=int, default=3, help="best distinct vectors kept per run")
    lp.add_argument("--procs", type=int, default=2)
    lp.add_argument("--out", type=Path, required=True)
    cp = sub.add_parser("collect", help="the best vectors of a server's runs (GETs only)")
    cp.add_argument("--server", required=True)
    cp.add_argument("--prefix", default="headline-", help="run names that start with this")
    cp.add_argument("--top", type=int, default=3)
    cp.add_argument("--label", default="the headline study", help="the vectors' source in the tables")
    cp.add_argument("--finished", action="store_true", help="only runs that have finished")
    cp.add_argument("--out", type=Path, required=True)
    sp = sub.add_parser("score", help="re-simulate the vectors under each setting and terrain")
    sp.add_argument("vectors", type=Path, nargs="+")
    sp.add_argument("--cache", type=Path, default=Path("envelope-settings.cache.jsonl"))
    sp.add_argument("--json", type=Path, help="write the summary (every vector's scores)")
    sp.add_argument("--procs", type=int, default=2)
    args = ap.parse_args()
    if args.from_json:
        print_tables(json.loads(args.from_json.read_text()))
    elif args.command == "learn":
        learn(args.seeds, args.budget, args.top, args.procs, args.out)
    elif args.command == "collect":
        args.out.write_text(json.dumps(collect(args.server, args.prefix, args.top, args.label, args.finished), indent=1) + "\n")
    elif args.command == "score":
        vectors = _read_vectors(args.vectors)
        summary = summarise(vectors, score(vectors, args.cache, args.procs))
        print_tables(summary)
        if args.json:
            args.json.write_text(json.dumps(summary, indent=1) + "\n")
    else:
        ap.error("give a command (learn, collect, score) or --from-json")


if __name__ == "__main__":
    main()
