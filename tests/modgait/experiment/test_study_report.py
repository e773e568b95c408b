"""A study's page from an exported folder alone: intervals, the comparison against the first
method, unfinished runs counted apart. The folder is written here by hand, no server."""

from __future__ import annotations

import json

from modgait.experiment import dataset
from modgait.experiment.study import STUDY_FILE
from modgait.experiment.study_report import render

STUDY = {"name": "s", "description": "Two methods.", "problems": {"sph": {"kind": "benchmark"}},
         "methods": {"a": {"algorithm": "random"}, "b": {"recipe": "cma-es-two-descents"}},
         "seeds": [0, 1, 2], "budgets": [2], "trials": 1, "aggregate": "min"}


def _export(directory, held):
    """Runs of methods a and b on seeds 0-2 (2 evaluations each; b's seed 2 unfinished), with
    held-out scores `held[(method, seed)]`."""
    rows, metas, records = [], [], []
    for method in ("a", "b"):
        for seed in (0, 1, 2):
            name = f"s-sph-{method}-s{seed}-b2-t1"
            finished = not (method == "b" and seed == 2)
            for index, fitness in enumerate((-1.0, -0.5) if finished else (-1.0, None)):
                rows.append({"run": name, "kind": "study", "controller": "sphere", "method": method, "origin": "study",
                             "seed": seed, "budget": 2, "robot": "", "tag": "sph", "settings": {},
                             "problem": {"kind": "benchmark"}, "algorithm": {"name": "random", "options": {}},
                             "trials_per_evaluation": 1, "index": index, "generation": index,
                             "status": "done" if fitness is not None else "pending", "params": [0.1 * index],
                             "fitness": fitness, "trials": []})
            metas.append({"run": name, "kind": "study", "status": "finished" if finished else "running"})
            if finished:
                records.append({"run": name, "params": [0.1], "scores": [held[method, seed]]})
    dataset.write_jsonl_gz(directory / dataset.EVALUATIONS, rows)
    (directory / dataset.RUNS).write_text(json.dumps({"runs": metas}))
    (directory / dataset.HELD_OUT).write_text("".join(json.dumps(r) + "\n" for r in records))
    (directory / STUDY_FILE).write_text(json.dumps(STUDY))


def test_the_page_reads_the_export(tmp_path):
    _export(tmp_path, {("a", 0): -0.6, ("a", 1): -0.5, ("a", 2): -0.4, ("b", 0): -0.2, ("b", 1): -0.1})
    page = render(tmp_path, "modgait experiment report s.json")
    assert page.startswith("# Study s\n\nTwo methods.\n")
    assert "modgait experiment report s.json" in page
    row_a, row_b = (line for line in page.splitlines() if line.startswith("| sph | 2 |"))
    # a: mean -0.50, t-interval -0.50 +- 4.303 x 0.1 / sqrt(3)
    assert row_a.startswith("| sph | 2 | a | 3 of 3 | -0.50 | -0.50 | [-0.75, -0.25] | s0 -0.60, s1 -0.50, s2 -0.40 | — |")
    assert "| b | 2 of 3 | -0.50 | -0.15 | [-0.79, 0.49] |" in row_b
    assert "Mann-Whitney U = 6, two-sided p = 0.2, n = 2 vs 3" in row_b and row_b.endswith("[+0.23, +0.47] |")
    assert "| s-sph-b-s2-b2-t1 | running | 1 | -1.00 | — |" in page
    assert render(tmp_path, "modgait experiment report s.json") == page  # the same files, the same page
