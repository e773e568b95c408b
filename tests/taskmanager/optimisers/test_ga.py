"""The genetic algorithm's operators, as described in the report (chapter 4.2)."""

from __future__ import annotations

import numpy as np
import pytest
from modgait.taskmanager.optimisers import OptionsError, make_optimiser
from modgait.taskmanager.optimisers.ga import GAOptions, GeneticAlgorithm


@pytest.mark.parametrize(("n", "population"), [(1, 4), (2, 8), (9, 36)])
def test_population_defaults_to_4n(n: int, population: int, bench) -> None:
    opt = make_optimiser("ga", n, seed=0)
    first = opt.ask()
    assert len(first) == population
    opt.tell(first, [bench.sphere(x) for x in first])
    # after generation 0 only the new individuals are asked
    assert len(opt.ask()) == population - population // 2


def test_uniform_initialisation(bench) -> None:
    opt = make_optimiser("ga", 3, seed=1, options={"population_size": 3000})
    first = np.array(opt.ask())
    assert first.min() >= -1 and first.max() <= 1
    assert np.allclose(first.mean(axis=0), 0.0, atol=0.05)
    assert np.allclose(first.std(axis=0), 1 / np.sqrt(3), atol=0.03)


def test_odd_population_is_refilled_exactly(bench) -> None:
    opt = make_optimiser("ga", 2, seed=2, options={"population_size": 7})
    bench.drive(opt, bench.sphere, 7)
    assert len(opt.ask()) == 4  # 3 survivors + 4 children


def _crossover_only(seed: int) -> GeneticAlgorithm:
    options = GAOptions(population_size=20, mutation_rate=0.0, min_sigma=0.0)
    return GeneticAlgorithm(2, seed, options)


def test_survivors_are_half_and_keep_the_best(bench) -> None:
    opt = _crossover_only(3)
    for _ in range(8):
        before = opt.best
        batch = opt.ask()
        if before is not None:
            # survivors are not re-asked, and the best ever is among them
            assert not any(np.array_equal(x, before[0]) for x in batch)
        opt.tell(batch, [bench.rosenbrock(x) for x in batch])
        population = opt._pop
        assert len(population) == 20
        assert any(np.array_equal(x, opt.best[0]) for x in population)


def test_children_are_barycentric_pairs_of_survivors(bench) -> None:
    opt = _crossover_only(4)
    first = opt.ask()
    opt.tell(first, [bench.sphere(x) for x in first])
    parents = np.array(first)
    children = np.array(opt.ask())
    checked = 0
    for c1, c2 in zip(children[0::2], children[1::2], strict=True):
        if np.any(np.abs(np.concatenate([c1, c2])) >= 1.0):
            continue  # clipped children are not exact barycentres
        # c1 + c2 = a + b, and c1 = lam a + (1 - lam) b with lam in [0.5, 1.4]
        matches = []
        for i in range(len(parents)):
            for j in range(len(parents)):
                a, b = parents[i], parents[j]
                if i == j or not np.allclose(c1 + c2, a + b, atol=1e-12):
                    continue
                lam = (c1 - b) / (a - b)
                if np.allclose(lam, lam[0], atol=1e-9) and 0.5 <= lam[0] <= 1.4:
                    matches.append((i, j))
        assert matches, "child pair is not a barycentric cross-over of two parents"
        checked += 1
    assert checked >= 3


@pytest.mark.parametrize("covariance", ["population", "neighbours"])
def test_mutation_follows_the_estimated_covariance(covariance: str) -> None:
    rng = np.random.default_rng(0)
    cov = np.array([[0.04, 0.018], [0.018, 0.01]])
    parents = rng.multivariate_normal([0.1, -0.2], cov, size=400)
    options = GAOptions(
        covariance=covariance, neighbours=400, mutation_rate=1.0, mutation_scale=1.0, min_sigma=0.0
    )
    opt = GeneticAlgorithm(2, 1, options)
    steps = np.array([opt._mutate(np.zeros(2), parents) for _ in range(6000)])
    assert np.allclose(np.cov(steps.T), np.cov(parents.T), rtol=0.1, atol=1e-3)
    assert np.allclose(steps.mean(axis=0), 0.0, atol=0.01)


def test_neighbour_mutation_is_local() -> None:
    # two far-apart clusters: mutation around a child in one cluster uses that
    # cluster's (small) spread, not the population's (large) one
    rng = np.random.default_rng(1)
    left = rng.normal([-0.8, 0.0], 0.01, size=(10, 2))
    right = rng.normal([0.8, 0.0], 0.01, size=(10, 2))
    options = GAOptions(covariance="neighbours", neighbours=5, mutation_rate=1.0, min_sigma=0.0)
    opt = GeneticAlgorithm(2, 2, options)
    steps = np.array([opt._mutate(left[0], np.vstack([left, right])) for _ in range(500)])
    assert np.abs(steps - left[0]).max() < 0.1
    wide = GeneticAlgorithm(2, 2, options.model_copy(update={"covariance": "population"}))
    spread = np.array([wide._mutate(left[0], np.vstack([left, right])) for _ in range(500)])
    assert np.abs(spread - left[0]).max() > 0.5


def test_mutation_rate_zero_and_one() -> None:
    parents = np.random.default_rng(3).uniform(-1, 1, size=(8, 2))
    child = np.array([0.1, 0.2])
    never = GeneticAlgorithm(2, 0, GAOptions(mutation_rate=0.0))
    assert all(np.array_equal(never._mutate(child, parents), child) for _ in range(50))
    always = GeneticAlgorithm(2, 0, GAOptions(mutation_rate=1.0))
    assert not any(np.array_equal(always._mutate(child, parents), child) for _ in range(50))


def test_elitism_protects_the_top_k(bench) -> None:
    opt = make_optimiser("ga", 2, seed=5, options={"population_size": 12, "elitism": 3})
    first = opt.ask()
    fit = [bench.sphere(x) for x in first]
    opt.tell(first, fit)
    opt.ask()
    top3 = np.array(first)[np.argsort(fit)[::-1][:3]]
    survivors = opt._survivors[0]
    for x in top3:
        assert any(np.array_equal(x, s) for s in survivors)


def test_without_elitism_the_best_still_survives_every_generation(bench) -> None:
    # the report's GA (elitism 0): the best never loses a tournament, so it is kept by
    # construction (experiments/results.md says so of ga-report and of what elitism 1 adds)
    rng = np.random.default_rng(0)
    for seed in range(10):
        opt = make_optimiser("ga", 3, seed=seed, options={"population_size": 12, "elitism": 0})
        asked = opt.ask()
        for _ in range(6):
            opt.tell(asked, [bench.sphere(x) + rng.normal(0.0, 0.1) for x in asked])  # noisy, as the gaits
            best = opt._pop[int(np.argmax(opt._fit))]
            asked = opt.ask()  # selection, then the children
            assert any(np.array_equal(best, s) for s in opt._survivors[0])


def test_invalid_options_are_named() -> None:
    with pytest.raises(OptionsError, match="elitism"):
        make_optimiser("ga", 2, seed=0, options={"population_size": 8, "elitism": 4})
    with pytest.raises(OptionsError, match="lambda_min"):
        make_optimiser("ga", 2, seed=0, options={"lambda_min": 1.5, "lambda_max": 1.0})
    with pytest.raises(OptionsError, match="population_size"):
        make_optimiser("ga", 2, seed=0, options={"population_size": 3})
    with pytest.raises(OptionsError, match="covariance"):
        make_optimiser("ga", 2, seed=0, options={"covariance": "global"})


def test_tuned_mutation_defaults_are_pinned_and_beat_the_reports_bare_operators(bench) -> None:
    """The GA's tuned defaults (docs/optimisers.md): a 0.05 isotropic mutation floor,
    scale 1.5, neighbour covariance, one elite. Without the floor the report's operators
    let the population collapse and stall even on a linear function."""
    defaults = GAOptions()
    assert (defaults.min_sigma, defaults.mutation_scale, defaults.covariance, defaults.elitism) == (
        0.05, 1.5, "neighbours", 1)

    def gap(options: dict) -> float:
        gaps = []
        for seed in range(4):
            opt = make_optimiser("ga", 4, seed=seed, options=options)
            best = -np.inf
            for _ in range(600 // 16):
                batch = opt.ask()
                fits = [float(np.sum(x)) for x in batch]  # optimum 4 in the corner (1, 1, 1, 1)
                best = max(best, *fits)
                opt.tell(batch, fits)
            gaps.append(4.0 - best)
        return float(np.mean(gaps))

    tuned, bare = gap({}), gap({"min_sigma": 0.0, "elitism": 0})
    assert tuned < 0.5 * bare, (tuned, bare)


def test_elitism_one_changes_who_else_survives_not_only_the_draws(bench) -> None:
    # what grid.py says of ga-report vs ga-floor: without elitism the runner-up dies whenever
    # it is drawn against the best; with elitism 1 the best is out of the tournaments, so
    # the runner-up is the best of them and always survives
    lost = 0
    for seed in range(20):
        kept = {}
        for elitism in (0, 1):
            opt = make_optimiser("ga", 2, seed=seed, options={"population_size": 8, "elitism": elitism})
            first = opt.ask()
            fit = [bench.sphere(x) for x in first]
            opt.tell(first, fit)
            opt.ask()  # selection
            order = np.argsort(fit)[::-1]
            best, runner_up = np.array(first)[order[0]], np.array(first)[order[1]]
            survivors = opt._survivors[0]
            assert any(np.array_equal(best, s) for s in survivors)  # kept either way
            kept[elitism] = any(np.array_equal(runner_up, s) for s in survivors)
        assert kept[1]
        lost += not kept[0]
    assert lost > 0  # elitism 0 loses it in some seeds: a different set of survivors
