import json

import pytest

from modgait.experiment import validate
from modgait.experiment.validate import held_out_means, held_out_score, held_out_seeds
from protocol.seeds import derive_seed
from sim.trial import evaluate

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


def test_means_are_computed_once_then_read_from_the_cache(tmp_path, monkeypatch):
    cache = tmp_path / "held-out.json"
    items = [("run-a", 0, SPHERE, [0.5, 0.5]), ("run-b", 1, SPHERE, [0.0, 1.0])]
    got = held_out_means(items, cache, trials=3, procs=1)
    # a benchmark ignores the trial seed: the mean is its one fitness
    assert got == {"run-a": evaluate(SPHERE, [0.5, 0.5], 0).fitness, "run-b": evaluate(SPHERE, [0.0, 1.0], 0).fitness}
    assert got["run-a"] < 0
    assert len(json.loads(cache.read_text())) == 2

    def boom(*a, **k):
        raise AssertionError("simulated again although cached")

    monkeypatch.setattr(validate, "ProcessPoolExecutor", boom)
    assert held_out_means(items, cache, trials=3) == got
    # other params of the same run are a different key: not served from the cache
    monkeypatch.undo()
    again = held_out_means([("run-a", 0, SPHERE, [1.0, 0.0])], cache, trials=3, procs=1)
    assert again == {"run-a": evaluate(SPHERE, [1.0, 0.0], 0).fitness}
