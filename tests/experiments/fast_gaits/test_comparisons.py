"""experiments/fast_gaits/comparisons.py: the held-out comparisons and their tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from experiments.fast_gaits import common, comparisons
from modgait.experiment.aggregate import body_lengths_per_s


def test_speeds_are_quoted_in_each_robots_own_body_lengths() -> None:
    """The continued runs of other bodies quote BL/s as results.md does: the run's own body
    (the 4-segment snake is 0.9 m long, the quadruped 0.5 m) and its own trial length."""
    quadruped = common.quadruped_problem({"type": "cpg"})
    snake = {**quadruped, "robot": {"preset": "snake", "joint": "hinge", "segments": 4},
             "sim": {"duration_s": 10.0}}
    assert body_lengths_per_s(quadruped, 10.0) == pytest.approx(1.0)
    assert body_lengths_per_s(snake, 9.0) == pytest.approx(1.0)


def test_the_mean_interval_and_the_paired_test_of_the_continued_runs() -> None:
    low, high = comparisons.mean_interval([1.0, 2.0, 3.0])
    assert (low, high) == pytest.approx((2.0 - 4.3027 / 3**0.5, 2.0 + 4.3027 / 3**0.5), abs=1e-3)
    line = comparisons.paired_line({s: 1.0 + s for s in range(5)}, {s: 0.5 for s in range(5)})
    # five rises of five: the exact two-sided signed-rank test's smallest p, 2 / 2^5
    assert line == "higher on 5 of 5 seeds, mean difference +2.50 m, Wilcoxon signed-rank two-sided p = 0.0625"
    assert "higher on 1 of 3 seeds" in comparisons.paired_line({0: 2.0, 1: 0.0, 2: 0.0, 9: 5.0}, {0: 1.0, 1: 1.0, 2: 2.0})


def test_continued_runs_are_tabled_and_tested_per_robot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two bodies' continued runs: each body's rows apart, the methods compared only on the
    body that has two, each continued budget paired seed by seed with the grid's."""
    import json

    from modgait.experiment.dataset import HELD_OUT

    quadruped = common.quadruped_problem({"type": "cpg"})
    problems = {"quadruped": quadruped, "snake": {**quadruped, "robot": {"preset": "snake", "segments": 4}}}
    recs, held = [], []
    for robot, method, base in (("quadruped", "cma-es", 6.0), ("quadruped", "ga-report", 5.0), ("snake", "cma-es", 3.0)):
        for seed in range(3):
            grid_run = f"cmp-{robot}-cpg-{method}-s{seed}"
            held.append({"run": grid_run, "params": [], "scores": [base + seed] * 3})
            recs.append({"kind": "run", "robot": robot, "method": method, "seed": seed, "budget": 1440,
                         "problem": problems[robot], "held_out": base + seed + 1.0,
                         "reused": {"grid_run": grid_run, "evaluations": 720}})
    (tmp_path / HELD_OUT).write_text("".join(json.dumps(h) + "\n" for h in held))
    comparisons.extended_tables(recs, tmp_path)
    out = capsys.readouterr().out
    assert "| quadruped | cma-es | 720 | 0, 1, 2 | 6.00, 7.00, 8.00 | 7.00 |" in out
    assert "| snake | cma-es | 1440 | 0, 1, 2 | 4.00, 5.00, 6.00 | 5.00 |" in out
    assert "snake cma-es: higher on 3 of 3 seeds, mean difference +1.00 m" in out
    assert out.count("cma-es vs ga-report at") == 2 and "quadruped: cma-es vs ga-report at 720" in out  # not the snake
    rows = [line.split(" | ")[0] for line in out.splitlines() if line.startswith("| ") and "---" not in line]
    assert rows[1:] == ["| quadruped"] * 4 + ["| snake"] * 2  # header first, then body by body


def test_point_7s_comparison_is_tabled_and_tested(capsys: pytest.CaptureFixture[str]) -> None:
    problem = common.quadruped_problem({"type": "cpg", "shared_offset": True})

    def run(label: str, seed: int, held_out: float) -> dict[str, Any]:
        return {"kind": "run", "label": label, "seed": seed, "budget": 1440, "problem": problem,
                "held_out": held_out, "optimiser": {"stage_starts": {"descent": 0, "screen": 720, "refine": 1080}}}

    screened, ga = comparisons.COMPARED[0], comparisons.COMPARED[2]
    recs = [run(screened, s, 10.0 + 0.1 * s) for s in range(5)] + [run(ga, s, 6.0 + 0.1 * s) for s in range(5)]
    recs.append(run(screened, 200, 3.0))  # an exploration seed: not in the comparison
    comparisons.compared_table(recs)
    out = capsys.readouterr().out
    assert f"| {screened} | 1440 | 0, 1, 2, 3, 4 | 10.00, 10.10, 10.20, 10.30, 10.40 | 10.20 |" in out
    assert "| 1.020 |" in out  # 10.2 m in 20 s of a 0.5 m body
    assert f"{screened} vs {ga} at 1440 evaluations, held-out: {screened} ahead of {ga}" in out
    assert "U = 25, two-sided p = 0.00794" in out
    plain = comparisons.COMPARED[1]  # a third label: three pairs, each verdict Holm-adjusted over them
    comparisons.compared_table(recs + [run(plain, s, 10.0 + 0.1 * s) for s in range(5)])
    out = capsys.readouterr().out
    assert f"{screened} vs {ga} at 1440 evaluations, held-out: {screened} ahead of {ga}" in out  # 0.024
    assert "Holm-adjusted over the m = 3 planned tests of this list p = 0.0238" in out
    longer = [{**run(plain, s, 10.5 + 0.1 * s), "budget": 2880} for s in range(5)]  # the runs continued
    comparisons.compared_table(recs + [run(plain, s, 10.0 + 0.1 * s) for s in range(5)] + longer)
    out = capsys.readouterr().out
    assert f"| {plain} | 2880 | 0, 1, 2, 3, 4 | 10.50, 10.60, 10.70, 10.80, 10.90 | 10.70 |" in out
    assert (f"{plain} at 2880 against 1440 evaluations, held-out, paired by seed: higher on 5 of 5 seeds, "
            "mean difference +0.50 m, Wilcoxon signed-rank two-sided p = 0.0625") in out
    assert "at 2880 evaluations, held-out:" not in out  # one label at 2880: no pair to test
    comparisons.compared_table(recs + longer + [{**run(ga, s, 7.0), "budget": 2880} for s in range(2)])
    out = capsys.readouterr().out
    assert f"{ga} at 2880 evaluations: 2 of 5 seeds, not tested" in out
    assert "at 2880 evaluations, held-out:" not in out  # the GA's two seeds are no test


def test_the_other_bodies_two_descent_runs_are_tabled_against_their_sources(
        capsys: pytest.CaptureFixture[str]) -> None:
    snake = {**common.quadruped_problem({"type": "cpg"}), "robot": {"preset": "snake", "segments": 4}}

    def run(label: str, seed: int, budget: int, held_out: float, **extra: Any) -> dict[str, Any]:
        return {"kind": "run", "label": label, "robot": "snake", "seed": seed, "budget": budget,
                "problem": snake, "held_out": held_out, **extra}

    label = comparisons.BODY_LABEL.format(robot="snake")
    reused = {"from_label": "grid-cma-es-snake", "from_budget": 1440}
    recs = ([run("grid-cma-es-snake", s, 1440, 6.0 + s) for s in range(4)]
            + [run("grid-cma-es-snake", 0, 720, 1.0)]  # another budget of the source label: not the source
            + [run(label, s, 2880, 6.5 + s, reused=reused) for s in range(3)])
    comparisons.bodies_table(recs)
    out = capsys.readouterr().out
    # 9 m in 20 s of the 4-segment snake (0.9 m): its own body lengths
    assert f"| snake | {label} | 2880 | 0, 1, 2 | 6.50, 7.50, 8.50 | 7.50 |" in out and "| 0.417 |" in out
    assert (f"snake: {label} at 2880 against grid-cma-es-snake at 1440 evaluations (its first descents' source), "
            "held-out, paired by seed: higher on 3 of 3 seeds, mean difference +0.50 m") in out
    comparisons.bodies_table([r for r in recs if r["label"] != label])
    assert capsys.readouterr().out == ""  # no two-descent run of another body: no table
