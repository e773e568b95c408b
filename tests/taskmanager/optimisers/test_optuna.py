"""Optuna's samplers as optimisers: known optima, the ask/tell contract, replay."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from modgait.taskmanager.optimisers import (
    OptionsError,
    algorithm_names,
    make_optimiser,
    replay,
    validate_options,
)

if importlib.util.find_spec("optuna") is None:  # the test extra installs it
    pytest.skip("optuna is not installed (pip install 'modgait[optuna]')", allow_module_level=True)

SAMPLERS = ["optuna-tpe", "optuna-cmaes"]
# (function, dimension, budget) -> largest acceptable f(best); measured worst over seeds
# 0-1: TPE 0.003 / 0.004, CMA-ES 4e-7 / 1.4e-4, so each bound has room for other seeds
CASES = {
    "optuna-tpe": {("sphere", 2, 200): 0.05, ("rosenbrock", 2, 400): 0.05},
    "optuna-cmaes": {("sphere", 2, 200): 1e-4, ("rosenbrock", 2, 400): 0.01},
}


def test_registered_through_entry_points() -> None:
    assert {"optuna-tpe", "optuna-cmaes", "optuna-gp"} <= set(algorithm_names())


@pytest.mark.parametrize("name", SAMPLERS)
@pytest.mark.parametrize("seed", [0, 1])
def test_reaches_the_known_optimum(bench, name: str, seed: int) -> None:
    for (fn_name, n, budget), bound in CASES[name].items():
        fn = getattr(bench, fn_name)
        opt = make_optimiser(name, n, seed)
        bench.drive(opt, fn, budget)
        x, f = opt.best
        assert -f < bound, f"{name} seed {seed} on {fn_name}: f(best) = {-f}"
        optimum = bench.rosenbrock_optimum(n) if fn_name == "rosenbrock" else np.zeros(n)
        assert np.max(np.abs(x - optimum)) < 0.2


@pytest.mark.parametrize("name", SAMPLERS)
def test_replay_through_a_fresh_instance_asks_the_same(bench, name: str) -> None:
    original = make_optimiser(name, 3, seed=5)
    history = bench.drive(original, bench.sphere, 60)
    told = {tuple(np.round(x, 15)): bench.sphere(x) for batch in history for x in batch}

    fresh = make_optimiser(name, 3, seed=5)
    replayed = replay(fresh, lambda batch: [told[tuple(np.round(x, 15))] for x in batch] if all(tuple(np.round(x, 15)) in told for x in batch) else None)
    assert replayed == len(history)
    nxt_original, nxt_fresh = original.ask(), fresh.ask()
    assert all(np.array_equal(a, b) for a, b in zip(nxt_original, nxt_fresh, strict=True))


@pytest.mark.parametrize("name", SAMPLERS)
def test_failed_evaluations_and_bounds(name: str) -> None:
    opt = make_optimiser(name, 2, seed=0, options={"batch_size": 6})
    for _ in range(4):
        batch = opt.ask()
        assert len(batch) == 6 and all(np.all(np.abs(x) <= 1.0) for x in batch)
        assert all(np.array_equal(a, b) for a, b in zip(batch, opt.ask(), strict=True))  # ask is idempotent
        opt.tell(batch, [None if i % 2 else -float(x @ x) for i, x in enumerate(batch)])
    assert opt.best is not None and opt.generation == 4


def test_options_are_validated_without_optuna_being_used() -> None:
    with pytest.raises(OptionsError, match="optuna-tpe: option 'turbo': unknown option"):
        validate_options("optuna-tpe", {"turbo": 1})
    with pytest.raises(OptionsError, match="'sigma0'"):
        validate_options("optuna-cmaes", {"sigma0": -1})
    assert validate_options("optuna-gp", {"batch_size": 4}).batch_size == 4


def test_gp_sampler_needs_torch_or_runs() -> None:
    if importlib.util.find_spec("torch") is None:
        with pytest.raises(OptionsError, match="torch"):
            make_optimiser("optuna-gp", 2, seed=0)
        pytest.skip("torch is not installed: optuna-gp refuses clearly (checked); its search is not run")
    opt = make_optimiser("optuna-gp", 2, seed=0, options={"batch_size": 4, "n_startup_trials": 4})
    for _ in range(5):
        batch = opt.ask()
        opt.tell(batch, [-float(x @ x) for x in batch])
    assert -opt.best[1] < 0.5
