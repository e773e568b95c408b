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
    assert row_a == "| sph | 2 | a | 3 of 3 | -0.50 | 3 | -0.50 | [-0.75, -0.25] | s0 -0.60, s1 -0.50, s2 -0.40 | — |"
    assert "| b | 2 of 3 | -0.50 | 2 | -0.15 | [-0.79, 0.49] |" in row_b
    assert "b and a are not separated; Mann-Whitney U = 6, two-sided p = 0.2, n = 2 vs 3" in row_b
    assert row_b.endswith("[+0.23, +0.47] |") and "BL/s |" not in page  # no distance: no speed columns
    assert "| s-sph-b-s2-b2-t1 | running | 1 | -1.00 | — |" in page
    assert render(tmp_path, "modgait experiment report s.json") == page  # the same files, the same page


QUAD = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}, "sim": {"duration_s": 20.0}}
GROUNDS_STUDY = {"name": "g", "problems": {"quad": QUAD},
                 "methods": {"a": {"algorithm": "random"}, "b": {"algorithm": "random"}, "c": {"algorithm": "random"}},
                 "seeds": [0, 1, 2], "budgets": [2], "trials": 1, "aggregate": "min",
                 "held_out": {"flat": {}, "rough": {"sim": {"terrain": {"type": "rough", "height_m": 0.025}}}}}
# held-out means (m) by (method, seed): on flat, on rough (None: not validated yet)
GROUND_SCORES = {("a", 0): (10.0, 8.0), ("a", 1): (11.0, 9.9), ("a", 2): (12.0, 6.0),
                 ("b", 0): (4.0, 2.0), ("b", 1): (5.0, 5.0), ("b", 2): (6.0, None),
                 ("c", 0): (20.0, 10.0), ("c", 1): (21.0, 10.5), ("c", 2): (22.0, 11.0)}


def _ground_export(directory):
    rows, metas, records = [], [], []
    for (method, seed), (flat, rough) in GROUND_SCORES.items():
        name = f"g-quad-{method}-s{seed}-b2-t1"
        for index, fitness in enumerate((flat + 1.0, flat + 2.0)):  # training best: held-out + 2
            rows.append({"run": name, "kind": "study", "controller": "cpg", "method": method, "origin": "study",
                         "seed": seed, "budget": 2, "robot": "quadruped", "tag": "quad", "settings": {},
                         "problem": QUAD, "algorithm": {"name": "random", "options": {}}, "trials_per_evaluation": 1,
                         "index": index, "generation": 0, "status": "done", "params": [0.1 * index],
                         "fitness": fitness, "trials": []})
        metas.append({"run": name, "kind": "study", "status": "finished"})
        # three held-out evaluations around each mean: the page reads their mean
        grounds = {"flat": {"scores": [flat - 1.0, flat, flat + 1.0]}}
        if rough is not None:
            grounds["rough"] = {"scores": [rough, rough, rough]}
        records.append({"run": name, "params": [0.1], "scores": grounds["flat"]["scores"], "grounds": grounds})
    dataset.write_jsonl_gz(directory / dataset.EVALUATIONS, rows)
    (directory / dataset.RUNS).write_text(json.dumps({"runs": metas}))
    (directory / dataset.HELD_OUT).write_text("".join(json.dumps(r) + "\n" for r in records))
    (directory / STUDY_FILE).write_text(json.dumps(GROUNDS_STUDY))


def _rows(page, heading):
    section = page.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    return {line.split(" | ")[2]: line for line in section.splitlines() if line.startswith("| quad |")}


def test_the_page_per_ground_in_body_lengths_with_holm_verdicts_and_retention(tmp_path):
    _ground_export(tmp_path)
    page = render(tmp_path, "modgait experiment report g.json")
    flat = _rows(page, "Held out on flat")
    # a: 10, 11, 12 m -> mean 11, sd 1, t(0.975, 2) = 4.3027: 11 -+ 4.3027 / sqrt(3) = [8.52, 13.48];
    # in BL/s (/ 20 s / 0.5 m, the quadruped's largest horizontal extent at rest): 1.0, 1.1, 1.2
    assert flat["a"] == ("| quad | 2 | a | 3 of 3 | 13.00 | 3 | 11.00 | [8.52, 13.48] | 1.100 | [0.852, 1.348] "
                         "| s0 10.00, s1 11.00, s2 12.00 | — |")
    # b below a on all three seeds: U = 0, exact p = 2 / C(6, 3) = 0.1; c above: U = 9, p = 0.1;
    # Holm over the block's two tests: 2 x 0.1 = 0.2 for both
    assert "| 5.00 | [2.52, 7.48] | 0.500 | [0.252, 0.748] |" in flat["b"]
    assert ("b and a are not separated; Mann-Whitney U = 0, two-sided p = 0.1, Holm-adjusted over the m = 2 planned "
            "tests of this list p = 0.2, n = 3 vs 3") in flat["b"]
    assert "c and a are not separated; Mann-Whitney U = 9, two-sided p = 0.1, Holm-adjusted" in flat["c"]
    rough = _rows(page, "Held out on rough")
    assert "| quad | 2 | b | 3 of 3 | 7.00 | 2 | 3.50 |" in rough["b"] and "s0 2.00, s1 5.00 |" in rough["b"]
    retention = _rows(page, "Retention on rough (rough / flat held-out speed, each run's)")
    # a: 8/10, 9.9/11, 6/12 = 0.8, 0.9, 0.5: mean 0.7333, sd 0.20817, half 4.3027 x 0.20817 / sqrt(3) = 0.5171
    assert retention["a"] == "| quad | 2 | a | 3 | 73.3 % | [21.6 %, 125.0 %] | s0 80.0 %, s1 90.0 %, s2 50.0 % |"
    assert retention["b"] == "| quad | 2 | b | 2 | 75.0 % | [-242.7 %, 392.7 %] | s0 50.0 %, s1 100.0 % |"
    assert retention["c"].startswith("| quad | 2 | c | 3 | 50.0 % | [")  # 10/20, 10.5/21, 11/22: all exactly 0.5
    assert "| g-quad-b-s2-b2-t1 | finished | 2 | 8.00 | 6.00 | — |" in page
    assert "- `rough`: `{\"sim\": {\"terrain\": {\"height_m\": 0.025, \"type\": \"rough\"}}}`" in page
