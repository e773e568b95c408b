"""CMA-ES through pycma: popsize, sigma0, silence, stop and IPOP restarts."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from modgait.taskmanager.optimisers import OptionsError, make_optimiser, replay, resolved_options
from modgait.taskmanager.optimisers.cmaes import CMAES, CMAESOptions


def test_popsize_and_sigma0_options(bench) -> None:
    default = make_optimiser("cma-es", 9, seed=0)
    assert len(default.ask()) == 4 + int(3 * math.log(9))  # pycma's default
    opt = make_optimiser("cma-es", 3, seed=0, options={"popsize": 12, "sigma0": 0.1})
    assert len(opt.ask()) == 12
    assert opt.state_summary()["sigma"] == 0.1


def test_center_start_samples_around_zero() -> None:
    opt = make_optimiser(
        "cma-es", 3, seed=0, options={"start": "center", "sigma0": 0.05, "popsize": 200}
    )
    batch = np.array(opt.ask())
    assert np.allclose(batch.mean(axis=0), 0.0, atol=0.02)
    assert np.allclose(batch.std(axis=0), 0.05, rtol=0.2)


def test_x0_option_is_the_first_mean_and_overrides_start() -> None:
    x0 = [0.5, -0.25, 0.75]
    opt = make_optimiser(
        "cma-es", 3, seed=0, options={"x0": x0, "start": "center", "sigma0": 0.05, "popsize": 200}
    )
    assert np.allclose(np.array(opt.ask()).mean(axis=0), x0, atol=0.02)


def test_x0_is_stored_only_when_given_and_checked_against_the_dimension() -> None:
    # a run without x0 stores the options it stored before x0 existed
    assert "x0" not in resolved_options("cma-es", {})
    assert resolved_options("cma-es", {"x0": [0.5, 0.0]})["x0"] == [0.5, 0.0]
    with pytest.raises(OptionsError, match="'x0': 2 values for a problem of dimension 3"):
        make_optimiser("cma-es", 3, seed=0, options={"x0": [0.5, 0.0]})
    with pytest.raises(OptionsError, match="x0 must have 3 coordinates"):  # built by hand
        CMAES(3, 0, CMAESOptions(x0=[0.5, 0.0]))
    with pytest.raises(OptionsError, match="x0"):
        resolved_options("cma-es", {"x0": [1.5]})
    with pytest.raises(OptionsError, match="x0"):
        resolved_options("cma-es", {"x0": []})


def test_silent_and_writes_no_files(bench, tmp_path, monkeypatch, capfd) -> None:
    monkeypatch.chdir(tmp_path)
    opt = make_optimiser("cma-es", 3, seed=0, options={"tolx": 1e-4})
    bench.drive(opt, bench.sphere, 3000)
    assert opt.done
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert os.listdir(tmp_path) == []


def test_stop_makes_it_done_with_reasons(bench) -> None:
    opt = make_optimiser("cma-es", 2, seed=1, options={"tolx": 1e-5})
    bench.drive(opt, bench.sphere, 5000)
    assert opt.done
    summary = opt.state_summary()
    assert summary["stop"] and summary["restarts"] == 0
    assert opt.best[1] > -1e-6


def test_ipop_restarts_double_the_population(bench) -> None:
    opt = make_optimiser(
        "cma-es", 2, seed=2, options={"tolx": 1e-3, "max_restarts": 2, "popsize": 6}
    )
    sizes = [len(b) for b in bench.drive(opt, bench.rosenbrock, 20000)]
    assert opt.done and opt.restarts == 2
    assert sorted(set(sizes)) == [6, 12, 24]
    assert sizes == sorted(sizes)  # populations only grow


def test_wholly_failed_batch_is_dropped_not_fatal(bench) -> None:
    opt = make_optimiser("cma-es", 3, seed=3)
    for _ in range(5):
        batch = opt.ask()
        opt.tell(batch, [None] * len(batch))
    assert not opt.done and opt.state_summary()["failed_batches"] == 5
    bench.drive(opt, bench.sphere, 600)
    assert opt.best[1] > -1e-3


def test_partly_failed_batches_rank_failures_last(bench) -> None:
    opt = make_optimiser("cma-es", 2, seed=4, options={"popsize": 8})
    for _ in range(60):
        batch = opt.ask()
        fit = [bench.sphere(x) for x in batch]
        fit[::3] = [-math.inf] * len(fit[::3])  # a third of every population fails
        opt.tell(batch, fit)
    assert opt.best[1] > -1e-6


IPOP = {"tolx": 1e-2, "max_restarts": 2, "popsize": 6}


def test_ipop_is_deterministic_per_seed_and_records_each_restart(bench) -> None:
    def run(seed: int):
        opt = make_optimiser("cma-es", 3, seed=seed, options=IPOP)
        return opt, bench.drive(opt, bench.sphere, 3000)

    a, batches = run(5)
    b, again = run(5)
    _, other = run(6)
    assert a.restarts == 2 and a.done  # every restart fired, then the last stop ended it
    assert len(batches) == len(again)
    assert all(np.array_equal(x, y) for x, y in zip(batches, again, strict=True))
    assert a.state_summary()["restarted_at"] == b.state_summary()["restarted_at"]
    assert not np.array_equal(batches[0], other[0])
    sizes = [len(x) for x in batches]
    told = np.cumsum(sizes)
    grew = [int(told[i - 1]) for i in range(1, len(sizes)) if sizes[i] != sizes[i - 1]]
    assert a.state_summary()["restarted_at"] == grew  # a restart is where the population grew
    assert sorted(set(sizes)) == [6, 12, 24]


def test_a_restart_is_a_fresh_strategy_not_a_continuation(bench) -> None:
    opt = make_optimiser("cma-es", 3, seed=8, options=IPOP)
    batches = bench.drive(opt, bench.sphere, 3000)
    sizes = [len(x) for x in batches]
    first = sizes.index(12)
    before, after = batches[first - 1], batches[first]
    # the stopped strategy had shrunk to tolx; the new one samples at sigma0 again, around
    # a new random mean
    assert before.std(axis=0).max() < 0.01
    assert after.std(axis=0).min() > 0.1
    assert opt.state_summary()["stop"]  # the reasons of the last stop are kept


def test_resume_by_replay_across_a_restart_asks_the_same_vectors(bench) -> None:
    """The task manager resumes a run by replaying its stored history through a fresh
    optimiser (``replay``): a history that spans a restart must come back to the same state."""
    reference = make_optimiser("cma-es", 3, seed=9, options=IPOP)
    batches = bench.drive(reference, bench.sphere, 3000)
    sizes = [len(x) for x in batches]
    cut = sizes.index(12) + 2  # two generations into the first restarted strategy
    stored = iter(batches[:cut])

    def lookup(batch: list[np.ndarray]) -> list[float] | None:
        expected = next(stored, None)
        if expected is None:
            return None
        assert np.array_equal(np.array(batch), expected)
        return [bench.sphere(x) for x in batch]

    fresh = make_optimiser("cma-es", 3, seed=9, options=IPOP)
    assert replay(fresh, lookup) == cut
    assert fresh.restarts == 1 and fresh.pending
    rest = bench.drive(fresh, bench.sphere, 3000)
    assert len(rest) == len(batches) - cut
    assert all(np.array_equal(x, y) for x, y in zip(rest, batches[cut:], strict=True))
    assert fresh.state_summary() == reference.state_summary()


def test_maxfevals_restarts_on_a_fixed_schedule_with_the_same_population(bench) -> None:
    """``maxfevals`` with ``incpopsize`` 1: independent descents of one length. The first
    descent asks what a plain run with the same seed asks; each descent stops once it has
    been told more than ``maxfevals`` evaluations (whole generations: 66 = 6 x 11 > 60)."""
    options = {"popsize": 11, "maxfevals": 60, "max_restarts": 2, "incpopsize": 1.0}
    opt = make_optimiser("cma-es", 3, seed=11, options=options)
    batches = bench.drive(opt, bench.sphere, 1000)
    plain = bench.drive(make_optimiser("cma-es", 3, seed=11, options={"popsize": 11}), bench.sphere, 66)
    assert opt.done and opt.restarts == 2
    assert opt.state_summary()["restarted_at"] == [66, 132]
    assert opt.state_summary()["stop"] == {"maxfevals": 60.0}
    assert {len(b) for b in batches} == {11} and len(batches) == 18
    assert all(np.array_equal(x, y) for x, y in zip(batches[:6], plain, strict=True))
    assert not np.allclose(batches[6].mean(axis=0), batches[5].mean(axis=0), atol=0.2)


def test_maxfevals_unset_is_no_stop(bench) -> None:
    with_none = make_optimiser("cma-es", 3, seed=12, options={"maxfevals": None})
    default = make_optimiser("cma-es", 3, seed=12)
    a, b = bench.drive(with_none, bench.sphere, 300), bench.drive(default, bench.sphere, 300)
    assert not with_none.done
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_options_that_act_at_a_stop_leave_the_first_descent_as_it_is() -> None:
    # tolx, tolfun, maxfevals, max_restarts and incpopsize act only in pycma's stop() or
    # after it: until the first restart a run with them asks what a run without them asks
    plain = CMAESOptions(popsize=6)
    scheduled = CMAESOptions(popsize=6, maxfevals=30, max_restarts=2, incpopsize=1, tolx=1e-6, tolfun=1e-6)
    a, b = CMAES(4, seed=3, options=plain), CMAES(4, seed=3, options=scheduled)
    while b.restarts == 0:
        batch = a.ask()
        assert np.array_equal(b.ask(), batch)
        fitness = [-float(np.sum(np.square(x))) for x in batch]
        a.tell(batch, fitness)
        b.tell(batch, fitness)
    assert b.restarts == 1 and a.restarts == 0  # b's schedule restarted it; a goes on
