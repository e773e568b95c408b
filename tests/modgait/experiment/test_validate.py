
import pytest
from modgait.protocol.seeds import derive_seed
from modgait.sim.trial import evaluate

from modgait import offline
from modgait.experiment.validate import held_out, held_out_score, held_out_seeds, read_held_out

SPHERE = {"kind": "benchmark", "function": "sphere", "dimension": 2}


def test_held_out_seeds_are_disjoint_per_run_seed_and_far_from_run_seeds():
    a, b = held_out_seeds(0, 9), held_out_seeds(1, 9)
    assert len(a) == 9 == len(set(a)) and not set(a) & set(b)
    # never a seed the runs of the grid (seeds 0..999, 1000 evaluations, 3 trials) used
    used = {derive_seed(s, i, t) for s in range(5) for i in range(1000) for t in range(3)}
    assert not used & set(a)


def test_held_out_score_is_the_mean_of_min_of_n_evaluations():
    assert held_out_score([3.0, 1.0, 2.0, 5.0, 4.0, 6.0], 3) == 2.5  # (1 + 4) / 2
    assert held_out_score([2.0, 4.0], 1) == 3.0
    with pytest.raises(ValueError):
        held_out_score([1.0, 2.0], 3)


def test_records_are_computed_once_then_read_from_the_file(tmp_path, monkeypatch):
    path = tmp_path / "held-out.jsonl"
    items = [("run-a", 0, SPHERE, [0.5, 0.5]), ("run-b", 1, SPHERE, [0.0, 1.0])]
    got = held_out(items, path, trials=3, procs=1)
    # a benchmark ignores the trial seed: every held-out score is its one fitness
    assert got["run-a"]["scores"] == [evaluate(SPHERE, [0.5, 0.5], 0).fitness] * 3
    assert got["run-b"]["trial_seeds"] == held_out_seeds(1, 9) and len(got["run-b"]["trial_fitness"]) == 9
    assert "local process pool" in got["run-a"]["computed_on"]
    assert read_held_out(path) == got and len(path.read_text().splitlines()) == 2

    def boom(*a, **k):
        raise AssertionError("simulated again although recorded")

    monkeypatch.setattr(offline, "ProcessPoolExecutor", boom)
    assert held_out(items, path, trials=3) == got
    # other params of the same run are re-evaluated
    monkeypatch.undo()
    again = held_out([("run-a", 0, SPHERE, [1.0, 0.0])], path, trials=3, procs=1)
    assert again["run-a"]["scores"] == [evaluate(SPHERE, [1.0, 0.0], 0).fitness] * 3
    assert read_held_out(path)["run-b"] == got["run-b"]
