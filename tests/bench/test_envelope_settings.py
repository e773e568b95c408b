"""bench/envelope_settings.py: a vector is re-simulated under its own problem with only the time
step and the ground changed; runs' best vectors are distinct; the committed study reprints."""

from __future__ import annotations

import json
from pathlib import Path

from bench import envelope_settings as es

ROOT = Path(__file__).resolve().parents[2]


def test_only_the_time_step_and_the_ground_change() -> None:
    vector = {"problem": {**es.LEARN_PROBLEM, "sim": {**es.LEARN_PROBLEM["sim"], "friction": 0.7}}, "params": [0.0] * 9}
    prob = es.problem_for(vector, "1/960 s", "rough")
    assert prob["sim"]["timestep_s"] == 1 / 960 and prob["sim"]["terrain"] == es.ROUGH
    assert prob["sim"]["friction"] == 0.7 and prob["sim"]["servo"] == "envelope"
    assert prob["controller"] == es.LEARN_PROBLEM["controller"]
    assert vector["problem"]["sim"]["timestep_s"] == 1 / 240  # the vector's own problem is untouched


def test_the_best_vectors_of_a_run_are_distinct_and_best_first() -> None:
    evs = [{"status": "done", "fitness": f, "params": p} for f, p in
           [(1.0, [0.1]), (3.0, [0.2]), (3.0, [0.2]), (2.0, [0.3]), (9.0, [0.4])]]
    evs.append({"status": "failed", "fitness": None, "params": [0.5]})
    assert [e["params"] for e in es._top_distinct(evs, 3)] == [[0.4], [0.2], [0.3]]


def test_the_committed_study_reprints(capsys) -> None:
    summary = json.loads((ROOT / "experiments" / "physics-settings-learned.json").read_text())
    es.print_tables(summary)
    out = capsys.readouterr().out
    assert "| flat | all | 49 | 3.47 | 3.49 | 3.48 | 0.996 [0.97, 1.02]" in out
    assert "| rough | all | 49 | 0.90 | 0.87 | 0.83 | 1.084 [0.96, 1.25]" in out and "penalised trials: 0" in out
