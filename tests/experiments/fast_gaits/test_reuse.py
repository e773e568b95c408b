"""experiments/fast_gaits/reuse.py: what ``run --reuse`` takes from a recorded run, and how it checks it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from experiments.fast_gaits import common, reuse


def test_reuse_takes_a_screened_runs_descent_from_a_recorded_cma_es_run(tmp_path: Path) -> None:
    import argparse
    import json

    problem = common.quadruped_problem({"type": "cpg", "shared_offset": True})
    source = {"kind": "run", "label": "cma-es-shared-offset", "problem": problem, "seed": 4, "trials": 3,
              "around": None, "algorithm": {"name": "cma-es", "options": {}}, "optimiser": {"restarts": 0},
              "reused": None, "budget": 720, "fitness": [1.0] * 720, "best_params": [0.0] * 9}
    out = tmp_path / "runs.jsonl"
    out.write_text(json.dumps(source) + "\n")

    def prefix(seed: int, options: dict[str, Any]) -> tuple[list[float], dict[str, Any] | None]:
        args = argparse.Namespace(algorithm="screened-cma-es", around=None, out=str(out), seed=seed, trials=3)
        return reuse.reusable_prefix(args, problem, options)

    fitness, origin = prefix(4, {"coordinates": [6, 7, 8], "refine_sigma": 0.05})
    assert len(fitness) == 720 and origin is not None and origin["from_label"] == "cma-es-shared-offset"
    with pytest.raises(SystemExit, match="no recorded run"):
        prefix(4, {"coordinates": [6, 7, 8], "sigma0": 0.6})  # another descent
    with pytest.raises(SystemExit, match="no recorded run"):
        prefix(5, {})  # another seed


def test_reuse_matches_a_problem_stored_resolved(tmp_path: Path) -> None:
    """A grid run continued by `extend` stores its problem resolved (every default written out);
    `run` builds the same problem from its few settings: the two are one problem."""
    import argparse
    import json

    from modgait.sim.problem import parse_problem

    problem = common.quadruped_problem({"type": "cpg"}, "cross")
    resolved = parse_problem(problem).model_dump(mode="json")
    assert resolved != problem
    source = {"kind": "run", "label": "grid-cma-es-cross", "problem": resolved, "seed": 0, "trials": 3,
              "algorithm": {"name": "cma-es", "options": {"popsize": None, "sigma0": 0.4}},
              "optimiser": {"restarts": 0}, "budget": 1440, "fitness": [1.0] * 1440, "best_params": [0.0] * 12}
    out = tmp_path / "runs.jsonl"
    out.write_text(json.dumps(source) + "\n")
    args = argparse.Namespace(algorithm="cma-es", around=None, out=str(out), seed=0, trials=3)
    fitness, origin = reuse.reusable_prefix(args, problem, {"maxfevals": 1440, "max_restarts": 1})
    assert len(fitness) == 1440 and origin is not None and origin["from_label"] == "grid-cma-es-cross"
    with pytest.raises(SystemExit, match="no recorded run"):
        reuse.reusable_prefix(args, common.quadruped_problem({"type": "cpg"}, "snake"), {})


def test_reuse_takes_a_ga_runs_evaluations_from_a_recorded_ga_run(tmp_path: Path) -> None:
    import argparse
    import json

    problem = common.quadruped_problem({"type": "cpg", "shared_offset": True})
    report = {"min_sigma": 0.0, "elitism": 0}
    short = {"kind": "run", "label": "ga-report-shared-offset", "problem": problem, "seed": 2, "trials": 3,
             "around": None, "algorithm": {"name": "ga", "options": report}, "optimiser": {},
             "reused": None, "budget": 720, "fitness": [1.0] * 720, "best_params": [0.0] * 9}
    longer = {**short, "budget": 1440, "fitness": [1.0] * 1440, "reused": {"from_line": 1}}  # itself reused
    out = tmp_path / "runs.jsonl"
    out.write_text(json.dumps(short) + "\n" + json.dumps(longer) + "\n")

    def prefix(algorithm: str, seed: int, options: dict[str, Any]) -> tuple[list[float], dict[str, Any] | None]:
        args = argparse.Namespace(algorithm=algorithm, around=None, out=str(out), seed=seed, trials=3)
        return reuse.reusable_prefix(args, problem, options)

    fitness, origin = prefix("ga", 2, {"elitism": 0, "min_sigma": 0.0})
    assert len(fitness) == 1440 and origin is not None and origin["from_line"] == 2  # the longest trace
    with pytest.raises(SystemExit, match="no recorded run"):
        prefix("ga", 2, {})  # our GA's mutation floor and elitism ask other vectors
    with pytest.raises(SystemExit, match="no recorded run"):
        prefix("cma-es", 2, {})  # a GA's trace is no CMA-ES's
    with pytest.raises(SystemExit, match="no recorded run"):
        prefix("ga", 3, report)  # another seed


def test_a_ga_always_asks_what_its_source_asked_and_a_cma_es_only_before_a_restart() -> None:
    from modgait.taskmanager.optimisers import make_optimiser

    assert reuse.asks_what_the_source_asked(make_optimiser("ga", 9, 0, {}))
    cma = make_optimiser("cma-es", 9, 0, {})
    assert reuse.asks_what_the_source_asked(cma)
    cma.restarts = 1
    assert not reuse.asks_what_the_source_asked(cma)
    screened = make_optimiser("screened-cma-es", 9, 0, {})
    assert reuse.asks_what_the_source_asked(screened)
    screened.stage = "refine"
    assert not reuse.asks_what_the_source_asked(screened)
    assert not reuse.asks_what_the_source_asked(make_optimiser("random", 9, 0, {}))


def test_the_sampling_options_leave_out_exactly_the_stop_options() -> None:
    from modgait.taskmanager.optimisers.cmaes import CMAESOptions

    plain = CMAESOptions(popsize=6)
    scheduled = CMAESOptions(popsize=6, maxfevals=30, max_restarts=2, incpopsize=1, tolx=1e-6, tolfun=1e-6)
    assert reuse.sampling_options(plain) == reuse.sampling_options(scheduled)
    assert not set(reuse.STOP_OPTIONS) & set(reuse.sampling_options(plain))
    assert set(reuse.STOP_OPTIONS) <= set(CMAESOptions.model_fields)  # no name of an option cma-es lost
    assert reuse.sampling_options(plain) != reuse.sampling_options(CMAESOptions(popsize=6, sigma0=0.2))


def _prefix(best_at: int = 5) -> Any:
    source = {"from_line": 7, "from_label": "src", "from_budget": 8, "from_options": {},
              "from_best_evaluation": best_at, "from_best_params": [0.5, -0.5]}
    return reuse.ReusedPrefix([float(i) for i in range(8)], source)


def _asks(base: int, best_at: int = 5, off: float = 0.0) -> list[list[float]]:
    """A batch of two asks from `base`; the one at `best_at` is the source's best, `off` away."""
    return [[0.5 + off, -0.5] if base + i == best_at else [0.1, 0.1] for i in range(2)]


def test_a_reuse_on_the_sources_arithmetic_takes_the_whole_trace_and_checks_it_bit_for_bit() -> None:
    reuse = _prefix()
    for base in range(0, 8, 2):
        assert reuse.covers(base, 2) and reuse.take(base, _asks(base)) == [float(base), float(base + 1)]
    assert not reuse.verified and reuse.record is not None and "from_best_params" not in reuse.record
    reuse.verify(lambda base, xs: [float(base), float(base + 1)])
    assert reuse.verified and reuse.record["evaluations"] == 8 and reuse.record["resimulated_equal"] == 2
    assert reuse.record["best_vector_max_abs_diff"] == 0.0
    moved = _prefix()
    for base in range(0, 8, 2):
        moved.take(base, _asks(base))
    with pytest.raises(SystemExit, match="re-simulated batch differs"):  # the asks were exact: another simulator
        moved.verify(lambda base, xs: [0.0, 0.0])


def test_a_reuse_on_another_cpu_stops_after_the_best_and_accepts_moved_trials() -> None:
    reuse = _prefix()
    reuse.take(0, _asks(0, off=1e-13))
    reuse.take(2, _asks(2, off=1e-13))
    reuse.take(4, _asks(4, off=1e-13))  # the best, 1e-13 off: the asks after it are not checked
    assert not reuse.covers(6, 2) and reuse.record is not None and reuse.record["evaluations"] == 6
    reuse.verify(lambda base, xs: [4.25, 5.0])  # contact chaos moved one of the two
    assert reuse.record["resimulated_equal"] == 1 and reuse.record["resimulated_max_abs_diff"] == 0.25


@pytest.mark.parametrize("off", [1e-8, math.nan])
def test_a_reuse_whose_best_is_asked_past_rounding_is_refused(off: float) -> None:
    reuse = _prefix()
    reuse.take(0, _asks(0))
    reuse.take(2, _asks(2))
    with pytest.raises(SystemExit, match="evaluation 5 asks a vector"):
        reuse.take(4, _asks(4, off=off))


def test_a_reuse_that_never_reaches_the_best_needs_bit_for_bit_trials() -> None:
    reuse = _prefix(best_at=7)
    reuse.take(0, _asks(0, best_at=7))
    reuse.take(2, _asks(2, best_at=7))  # a screened run's descent ends here, before the source's best
    with pytest.raises(SystemExit, match="its asks cannot be checked"):
        reuse.verify(lambda base, xs: [2.5, 3.0])
