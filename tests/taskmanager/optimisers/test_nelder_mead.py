"""Batched Nelder-Mead: batch shapes, the simplex rules, restarts."""

from __future__ import annotations

import numpy as np
import pytest
from modgait.taskmanager.optimisers import OptimiserDoneError, make_optimiser
from modgait.taskmanager.optimisers.nelder_mead import NelderMead, NelderMeadOptions


def _start(n: int, fitness, **options) -> tuple[NelderMead, np.ndarray]:
    opt = NelderMead(n, 0, NelderMeadOptions(**options))
    simplex = np.array(opt.ask())
    opt.tell(simplex, [fitness(x) for x in simplex])
    return opt, simplex


def test_initial_simplex_is_one_batch_of_n_plus_1() -> None:
    opt = make_optimiser("nelder-mead", 4, seed=0, options={"start": "center", "step": 0.5})
    simplex = np.array(opt.ask())
    assert simplex.shape == (5, 4)
    assert np.array_equal(simplex[0], np.zeros(4))
    edges = simplex[1:] - simplex[0]
    # a regular corner: orthogonal edges of length `step`
    assert np.allclose(edges @ edges.T, 0.25 * np.eye(4), atol=1e-12)


def test_speculative_iteration_is_one_batch_of_four(bench) -> None:
    opt, simplex = _start(3, bench.sphere)
    order = np.argsort([-bench.sphere(x) for x in simplex], kind="stable")
    best, worst = simplex[order[0]], simplex[order[-1]]
    xg = simplex[order[:-1]].mean(axis=0)
    batch = np.array(opt.ask())
    expected = np.clip(
        [2 * xg - worst, 3 * xg - 2 * worst, 1.5 * xg - 0.5 * worst, 0.5 * xg + 0.5 * worst],
        -1,
        1,
    )
    assert np.allclose(batch, expected, atol=1e-12)
    assert opt.state_summary()["phase"] == "iterate"
    assert np.array_equal(opt._x[0], best)


def test_expansion_accepted_when_better_than_reflection() -> None:
    def uphill(x: np.ndarray) -> float:
        return float(x @ np.array([1.0, 0.5]))

    opt, _ = _start(2, uphill, start="center", step=0.1)
    r, e, oc, ic = opt.ask()
    opt.tell([r, e, oc, ic], [uphill(r), uphill(e), uphill(oc), uphill(ic)])
    assert any(np.array_equal(v, e) for v in opt._x)
    assert not any(np.array_equal(v, r) for v in opt._x)


def test_shrink_is_one_batch_of_n_towards_the_best(bench) -> None:
    opt, simplex = _start(3, bench.sphere)
    x0 = opt._x[0].copy()
    others = opt._x[1:].copy()
    candidates = opt.ask()
    opt.tell(candidates, [-1e9] * 4)  # every candidate worse than the worst vertex
    shrink = np.array(opt.ask())
    assert opt.state_summary()["phase"] == "shrink"
    assert np.allclose(shrink, x0 + 0.5 * (others - x0), atol=1e-12)
    opt.tell(shrink, [bench.sphere(x) for x in shrink])
    assert len(opt.ask()) == 4


def test_sequential_mode_asks_one_point_then_at_most_one(bench) -> None:
    opt, _ = _start(3, bench.rosenbrock, speculative=False)
    sizes = []
    for _ in range(60):
        batch = opt.ask()
        sizes.append(len(batch))
        opt.tell(batch, [bench.rosenbrock(x) for x in batch])
    assert set(sizes) <= {1, 3, 4}  # 3 = shrink, 4 = restart simplex (n + 1)
    assert sizes.count(1) > 40


def test_sequential_and_speculative_take_the_same_path(bench) -> None:
    # Same decisions, different batching: until the first restart, the accepted
    # simplices are identical.
    spec, _ = _start(3, bench.rosenbrock, patience=1000)
    seq, _ = _start(3, bench.rosenbrock, speculative=False, patience=1000)
    for _ in range(30):
        batch = spec.ask()
        spec.tell(batch, [bench.rosenbrock(x) for x in batch])
        # the sequential optimiser needs one or two round trips for the same step
        for _ in range(2):
            batch = seq.ask()
            seq.tell(batch, [bench.rosenbrock(x) for x in batch])
            if seq._phase == spec._phase and np.array_equal(seq._x, spec._x):
                break
        assert seq._phase == spec._phase
        assert np.array_equal(seq._x, spec._x)


@pytest.mark.parametrize(("restart", "size"), [("best", 3), ("random", 4)])
def test_restart_when_the_simplex_collapses(bench, restart: str, size: int) -> None:
    opt = make_optimiser(
        "nelder-mead", 3, seed=1, options={"xtol": 1e-3, "ftol": 0.0, "restart": restart}
    )
    sizes = []
    while opt.restarts == 0:
        batch = opt.ask()
        sizes.append(len(batch))
        opt.tell(batch, [bench.sphere(x) for x in batch])
    restart_batch = np.array(opt.ask())
    assert len(restart_batch) == size
    if restart == "best":
        edges = restart_batch - opt.best[0]
        assert np.allclose(np.linalg.norm(edges, axis=1), 0.5, atol=1e-9)


def test_restart_on_a_flat_plateau() -> None:
    opt = make_optimiser("nelder-mead", 2, seed=2)
    batch = opt.ask()
    opt.tell(batch, [0.0] * len(batch))  # the robot never moved
    assert opt.restarts == 1
    assert len(opt.ask()) == 2


def test_restart_after_patience_without_improvement() -> None:
    opt = make_optimiser("nelder-mead", 2, seed=3, options={"patience": 5, "ftol": 0.0})
    batch = opt.ask()
    opt.tell(batch, [0.0, -1.0, -2.0])
    while opt.restarts == 0 and opt.generation < 50:
        batch = opt.ask()
        opt.tell(batch, [-10.0] * len(batch))  # never better than the best vertex
    # the start plus 5 steps (each a shrink here) without improvement
    assert opt.restarts == 1 and opt.iterations == 6


def test_done_after_max_restarts(bench) -> None:
    opt = make_optimiser("nelder-mead", 2, seed=4, options={"max_restarts": 1, "xtol": 1e-4})
    bench.drive(opt, bench.sphere, 5000)
    assert opt.done and opt.restarts == 1
    assert opt.best[1] > -1e-6
    with pytest.raises(OptimiserDoneError):
        opt.ask()


def test_one_dimension_works(bench) -> None:
    opt = make_optimiser("nelder-mead", 1, seed=0)
    bench.drive(opt, bench.sphere, 200)
    assert opt.best[1] > -1e-8
