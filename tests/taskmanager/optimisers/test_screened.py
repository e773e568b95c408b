"""Screened CMA-ES: its three stages, its descent = cma-es, the screen, the refinement."""

from __future__ import annotations

import numpy as np
import pytest
from modgait.taskmanager.optimisers import OptionsError, make_optimiser, replay


def _needle(x: np.ndarray) -> float:
    """A broad bowl in coordinates 0-1 times a narrow peak in coordinate 2: a descent
    settles on the bowl's floor but rarely on the needle, which a screen of coordinate 2
    finds (width 0.05 of the box: about 1 draw in 20)."""
    bowl = -float(np.sum((x[:2] - 0.3) ** 2))
    return bowl + (5.0 if abs(x[2] - 0.7) < 0.05 else 0.0)


def test_descent_asks_exactly_what_cma_es_asks(bench) -> None:
    screened = make_optimiser("screened-cma-es", 4, seed=5, options={"descent": 40})
    plain = make_optimiser("cma-es", 4, seed=5)
    while screened.state_summary()["stage"] == "descent":
        batch, same = screened.ask(), plain.ask()
        assert all(np.array_equal(a, b) for a, b in zip(batch, same, strict=True))
        fitnesses = [bench.rosenbrock(x) for x in batch]
        screened.tell(batch, fitnesses)
        plain.tell(same, fitnesses)
    # whole generations of 8 (4 + floor(3 ln 4)) until at least 40 evaluations
    assert screened.state_summary()["stage_starts"]["screen"] == 40


def test_screen_redraws_only_the_named_coordinates(bench) -> None:
    opt = make_optimiser(
        "screened-cma-es", 5, seed=1, options={"descent": 10, "screen": 30, "coordinates": [1, 3]}
    )
    bench.drive(opt, bench.sphere, 10)
    assert opt.state_summary()["stage"] == "screen"
    base, _ = opt.best
    batch = np.array(opt.ask())
    assert batch.shape == (30, 5)
    assert np.array_equal(batch[:, [0, 2, 4]], np.tile(base[[0, 2, 4]], (30, 1)))
    assert batch[:, [1, 3]].std(axis=0).min() > 0.3  # uniform on [-1, 1]: std 0.58


def test_refinement_starts_from_the_best_so_far_with_its_step(bench) -> None:
    opt = make_optimiser(
        "screened-cma-es", 3, seed=2, options={"descent": 14, "screen": 50, "refine_sigma": 0.02}
    )
    bench.drive(opt, _needle, 14 + 50)
    summary = opt.state_summary()
    assert summary["stage"] == "refine" and summary["stage_starts"]["refine"] == 64
    assert summary["sigma"] == 0.02
    start, _ = opt.best
    first = np.array(opt.ask())
    assert np.allclose(first.mean(axis=0), start, atol=0.05)


def test_the_screen_finds_a_needle_the_descent_misses(bench) -> None:
    found = {"cma-es": 0, "screened-cma-es": 0}
    for seed in range(6):
        for name, options in (
            ("cma-es", {}),
            ("screened-cma-es", {"descent": 200, "screen": 100, "coordinates": [2]}),
        ):
            opt = make_optimiser(name, 3, seed=seed, options=options)
            bench.drive(opt, _needle, 400)
            found[name] += opt.best[1] > 4.0
    assert found["screened-cma-es"] == 6
    assert found["cma-es"] < 6


def test_replay_rebuilds_every_stage(bench) -> None:
    options = {"descent": 20, "screen": 15, "coordinates": [0]}
    first = make_optimiser("screened-cma-es", 3, seed=9, options=options)
    history = [(np.array(b), [bench.sphere(x) for x in b]) for b in bench.drive(first, bench.sphere, 80)]
    again = make_optimiser("screened-cma-es", 3, seed=9, options=options)
    stored = iter(history)

    def lookup(batch: list[np.ndarray]) -> list[float] | None:
        step = next(stored, None)
        if step is None:
            return None
        assert np.array_equal(np.array(batch), step[0])
        return step[1]

    assert replay(again, lookup) == len(history)
    assert again.state_summary() == first.state_summary()
    assert np.array_equal(np.array(again.ask()), np.array(first.ask()))


def test_every_failed_descent_screens_around_the_centre() -> None:
    opt = make_optimiser("screened-cma-es", 2, seed=0, options={"descent": 6, "screen": 4, "coordinates": [1]})
    while opt.state_summary()["stage"] == "descent":
        batch = opt.ask()
        opt.tell(batch, [None] * len(batch))
    assert np.array_equal(np.array(opt.ask())[:, 0], np.zeros(4))


@pytest.mark.parametrize("coordinates", [[3], [-1], [0, 0], []])
def test_bad_coordinates_are_refused_naming_the_option(coordinates: list[int]) -> None:
    with pytest.raises(OptionsError, match="screened-cma-es: option 'coordinates'"):
        make_optimiser("screened-cma-es", 3, seed=0, options={"coordinates": coordinates})


def test_the_refinement_is_not_taken_for_a_cma_es_run(bench) -> None:
    opt = make_optimiser("screened-cma-es", 2, seed=0, options={"descent": 6, "screen": 4})
    bench.drive(opt, bench.sphere, 20)
    assert opt.state_summary()["stage"] == "refine"
