"""The ask/tell contract, checked identically for every registered algorithm."""

from __future__ import annotations

import importlib.util
import json
import math

import numpy as np
import pytest
from modgait.sim.plugins import optimisers
from modgait.taskmanager.optimisers import (
    Optimiser,
    OptimiserDoneError,
    TellMismatchError,
    algorithm_names,
    make_optimiser,
    replay,
)

# every registered single-objective optimiser: ours and the optuna-* plugins (optuna-gp needs
# torch); the multi-objective ones are told one vector of values per vector, and
# test_nsga2.py checks the same contract for them
NAMES = [n for n in algorithm_names()
         if (n != "optuna-gp" or importlib.util.find_spec("torch")) and not getattr(optimisers.load(n), "multi_objective", False)]


# screened-cma-es with a short descent and screen, so the contract reaches all three stages
SHORT = {"screened-cma-es": {"descent": 20, "screen": 12}}


def make(name: str, dimension: int, seed: int) -> Optimiser:
    return make_optimiser(name, dimension, seed=seed, options=SHORT.get(name))


def budget(name: str, evaluations: int) -> int:
    """The evaluations a test drives `name` for: a third for TPE, whose every ask refits its
    model to all trials so far (the cost grows with the square of the budget); each check
    still reaches far past its 10 random start-up trials."""
    return evaluations // 3 if name == "optuna-tpe" else evaluations


@pytest.fixture(params=NAMES)
def name(request: pytest.FixtureRequest) -> str:
    return request.param


def test_ask_returns_float_vectors_in_bounds(name: str, bench) -> None:
    opt = make(name, 3, seed=1)
    for _ in range(15):
        batch = opt.ask()
        assert isinstance(batch, list) and batch
        for x in batch:
            assert isinstance(x, np.ndarray) and x.dtype == np.float64 and x.shape == (3,)
            assert np.all(x >= -1.0) and np.all(x <= 1.0)
        opt.tell(batch, [bench.rosenbrock(x) for x in batch])
    assert opt.generation == 15


def test_bounds_respected_when_optimum_is_outside_the_box(name: str, bench) -> None:
    # Maximum of this linear function is far outside [-1, 1]^4: every method pushes
    # against the bounds, and none may step over them.
    def outward(x: np.ndarray) -> float:
        return float(np.sum(10.0 * x * np.array([1.0, -1.0, 1.0, -1.0])))

    opt = make(name, 4, seed=2)
    batches = bench.drive(opt, outward, budget(name, 600))
    everything = np.concatenate(batches)
    assert everything.min() >= -1.0 and everything.max() <= 1.0
    if name != "random":
        vector, fitness = opt.best
        assert fitness > 30.0  # 40 at the corner (1, -1, 1, -1)


def test_same_seed_same_fitnesses_same_vectors(name: str, bench) -> None:
    runs = []
    for global_seed in (0, 12345):
        np.random.seed(global_seed)  # the global numpy state must not matter
        opt = make(name, 4, seed=7)
        runs.append(np.concatenate(bench.drive(opt, bench.rosenbrock, budget(name, 300))))
    assert runs[0].shape == runs[1].shape
    assert np.array_equal(runs[0], runs[1])
    other = np.concatenate(bench.drive(make(name, 4, seed=8), bench.rosenbrock, budget(name, 300)))
    assert not np.array_equal(runs[0][:10], other[:10])


def test_global_numpy_random_state_untouched(name: str, bench) -> None:
    np.random.seed(99)
    before = np.random.get_state()
    bench.drive(make(name, 3, seed=0), bench.sphere, 200)
    after = np.random.get_state()
    assert np.array_equal(before[1], after[1]) and before[2] == after[2]


def test_ask_again_before_tell_returns_the_same_batch(name: str, bench) -> None:
    a = make(name, 3, seed=5)
    b = make(name, 3, seed=5)
    for _ in range(10):
        first = a.ask()
        first[0][:] = 0.123  # callers get copies
        again = a.ask()
        assert a.pending
        reference = b.ask()
        assert np.array_equal(np.array(again), np.array(reference))
        fitness = [bench.sphere(x) for x in again]
        a.tell(again, fitness)
        b.tell(reference, fitness)
    assert not a.pending


def test_tell_rejects_anything_but_the_last_batch(name: str, bench) -> None:
    opt = make(name, 3, seed=3)
    with pytest.raises(TellMismatchError, match="without a pending ask"):
        opt.tell([np.zeros(3)], [0.0])
    batch = opt.ask()
    fit = [bench.sphere(x) for x in batch]
    with pytest.raises(TellMismatchError, match="vectors"):
        opt.tell(batch[:-1], fit[:-1])
    with pytest.raises(TellMismatchError, match="fitnesses"):
        opt.tell(batch, fit[:-1])
    wrong = [x.copy() for x in batch]
    wrong[-1][0] = -wrong[-1][0] + 0.5
    with pytest.raises(TellMismatchError, match="vector #"):
        opt.tell(wrong, fit)
    if len(batch) > 1:
        with pytest.raises(TellMismatchError):
            opt.tell(batch[::-1], fit[::-1])
    with pytest.raises(TellMismatchError, match=r"\+inf"):
        opt.tell(batch, [math.inf] + fit[1:])
    with pytest.raises(TellMismatchError, match="not a number"):
        opt.tell(batch, ["fast"] + fit[1:])
    # nothing above changed the optimiser: the right tell still works
    assert opt.generation == 0 and opt.evaluations == 0
    opt.tell([x.tolist() for x in batch], fit)  # lists (as from JSON) are fine
    assert opt.generation == 1 and opt.evaluations == len(batch)
    with pytest.raises(TellMismatchError):
        opt.tell(batch, fit)  # already told


def test_failed_evaluations_count_as_worst(name: str, bench) -> None:
    calls = {"n": 0}

    def flaky(x: np.ndarray) -> float:
        calls["n"] += 1
        kind = calls["n"] % 4
        if kind == 1:
            return -math.inf
        if kind == 2:
            return math.nan
        return bench.sphere(x)

    opt = make(name, 3, seed=4)
    while opt.evaluations < 500 and not opt.done:
        batch = opt.ask()
        fit = [flaky(x) for x in batch]
        if opt.generation == 1:
            fit = [None] * len(batch)  # a whole batch lost
        opt.tell(batch, fit)
    vector, fitness = opt.best
    assert math.isfinite(fitness)
    assert fitness == pytest.approx(bench.sphere(vector))
    assert fitness > -5.0  # still optimising (random points average about -26)
    json.dumps(opt.state_summary(), allow_nan=False)


def test_all_failed_leaves_best_empty(name: str) -> None:
    opt = make(name, 2, seed=0)
    for _ in range(3):
        batch = opt.ask()
        opt.tell(batch, [-math.inf] * len(batch))
    assert opt.best is None
    json.dumps(opt.state_summary(), allow_nan=False)


def test_best_is_the_best_ever_told(name: str, bench) -> None:
    opt = make(name, 2, seed=6)
    seen: list[tuple[float, np.ndarray]] = []
    assert opt.best is None
    for _ in range(12):
        batch = opt.ask()
        fit = [bench.rosenbrock(x) for x in batch]
        seen += list(zip(fit, batch, strict=True))
        opt.tell(batch, fit)
        top_f, top_x = max(seen, key=lambda t: t[0])
        vector, fitness = opt.best
        assert fitness == top_f and np.array_equal(vector, top_x)
    assert opt.evaluations == len(seen)


def test_state_summary_is_small_json(name: str, bench) -> None:
    opt = make(name, 5, seed=0)
    summary = opt.state_summary()
    assert summary["algorithm"] == name and summary["generation"] == 0
    bench.drive(opt, bench.sphere, 100)
    text = json.dumps(opt.state_summary(), allow_nan=False)
    assert len(text) < 1000


def test_replay_rebuilds_the_state_exactly(name: str, bench) -> None:
    original = make(name, 3, seed=11)
    history = bench.drive(original, bench.rosenbrock, budget(name, 250))
    stored = {tuple(np.round(b, 15).ravel()): [bench.rosenbrock(x) for x in b] for b in history}

    def lookup(batch: list[np.ndarray]) -> list[float] | None:
        return stored.get(tuple(np.round(np.array(batch), 15).ravel()))

    rebuilt = make(name, 3, seed=11)
    assert replay(rebuilt, lookup) == len(history)
    assert rebuilt.generation == original.generation
    assert rebuilt.best[1] == original.best[1]
    if not original.done:
        assert np.array_equal(np.array(rebuilt.ask()), np.array(original.ask()))


def test_ask_after_done_raises() -> None:
    opt = make_optimiser("cma-es", 2, seed=0, options={"tolx": 1e-3})
    for _ in range(500):
        if opt.done:
            break
        batch = opt.ask()
        opt.tell(batch, [-float(np.sum(x**2)) for x in batch])
    assert opt.done
    with pytest.raises(OptimiserDoneError):
        opt.ask()


def test_one_dimension_and_numpy_integers(name: str, bench) -> None:
    opt = make(name, np.int64(1), seed=np.int64(3))
    bench.drive(opt, bench.sphere, 300)
    assert opt.dimension == 1 and opt.best[1] > -1e-2
