"""modgait.offline: a vector's trials simulated here as workers simulate them."""

from __future__ import annotations

import pytest
from modgait.protocol.seeds import derive_seed
from modgait.sim.gaits import quadruped_cpg_walk

from modgait import offline, sim

WALK = quadruped_cpg_walk()
SHORT = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
         "sim": {"duration_s": 1.0}}


def test_score_trials_is_the_aggregate_of_its_trials_in_seed_order() -> None:
    seen: list[int] = []
    scored = offline.score_trials(SHORT, WALK, [1, 2, 3], progress=lambda i, _r: seen.append(i))
    fits = [r.fitness for r in scored.results]
    assert seen == [0, 1, 2] and scored.seeds == [1, 2, 3]
    assert fits == [sim.evaluate(SHORT, WALK, s).fitness for s in (1, 2, 3)]
    assert scored.fitness == min(fits) and len(set(fits)) == 3  # distinct trials: min is not a copy
    assert offline.score_trials(SHORT, WALK, [1, 2, 3], "max").fitness == max(fits)
    with pytest.raises(ValueError):
        offline.score_trials(SHORT, WALK, [])


def test_evaluation_seeds_are_the_servers() -> None:
    assert offline.evaluation_seeds(7, 12, 3) == [derive_seed(7, 12, t) for t in range(3)]


def test_the_pool_gives_the_stored_evaluation_fitness_and_reports_progress() -> None:
    done: list[tuple[int, int]] = []
    other = [0.1] * len(WALK)
    with offline.TrialPool(1, progress=lambda k, n: done.append((k, n))) as pool:
        got = pool.fitnesses(SHORT, [WALK, other], run_seed=5, indices=[3, 4], trials=2)
    expected = [min(sim.evaluate(SHORT, x, derive_seed(5, i, t)).fitness for t in range(2))
                for i, x in ((3, WALK), (4, other))]
    assert got == expected and done == [(1, 2), (2, 2)]


def test_a_pool_with_nothing_to_do_starts_no_process(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*_a: object, **_k: object) -> None:
        raise AssertionError("a process pool was started")

    monkeypatch.setattr(offline, "ProcessPoolExecutor", boom)
    with offline.TrialPool(2) as pool:
        assert pool.map([]) == [] and pool.trials(SHORT, WALK, []) == []
