"""bench/optima_bounds.py: per CPG parameter, the share of runs' best vectors on a bound, with
the physical value of each bound; the committed table reprints from its JSON."""

from __future__ import annotations

import json
import math
from pathlib import Path

from bench import optima_bounds as ob

ROOT = Path(__file__).resolve().parents[2]
PROBLEM = {"kind": "locomotion", "robot": {"preset": "quadruped"},
           "controller": {"type": "cpg", "shared_offset": True, "offset_span": 2.0}}


def _run(name: str, params: list[float]) -> dict:
    return {"run": name, "status": "finished", "evaluations": 10, "budget": 10, "problem": PROBLEM,
            "fitness": 1.0, "params": params}


def test_a_best_on_a_bound_counts_and_one_inside_does_not() -> None:
    # frequency on its upper bound in one run of two (0.97: within 2 % of the width), offset on
    # the lower bound in both, everything else inside
    runs = [_run("a", [0.97, 0, 0, 0, 0, -1.0, 0, 0, 0]), _run("b", [0.9, 0, 0, 0, 0, -0.97, 0, 0, 0.5])]
    rows = {r["parameter"]: r for r in ob.summarise(runs)["table"]}
    assert rows["frequency"]["at_upper"] == 0.5 and rows["frequency"]["at_lower"] == 0.0
    assert rows["frequency"]["bounds"] == [1.5, 3.0]
    assert rows["offset"]["at_lower"] == 1.0
    assert math.isclose(rows["offset"]["bounds"][0], -math.pi / 2)  # span 2: the whole joint range
    assert rows["lag (all)"]["n"] == 6 and rows["lag (all)"]["at_upper"] == 0.0
    assert math.isclose(rows["amplitude (all)"]["bounds"][1], math.pi / 2)


def test_the_committed_table_reprints(capsys) -> None:
    summary = json.loads((ROOT / "experiments" / "optima-bounds.json").read_text())
    ob.print_table(summary)
    out = capsys.readouterr().out
    assert "| frequency | 1.5 .. 3 Hz | 8 | 0 % | 0 % |" in out and "| offset | -1.57 .. 1.57 rad | 8 | 12 % | 0 % |" in out
