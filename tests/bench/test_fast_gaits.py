"""bench/fast_gaits.py: the figures docs/fast-gaits.md rests on that need no simulation."""

from __future__ import annotations

import importlib.util
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("fast_gaits", ROOT / "bench" / "fast_gaits.py")
assert _spec is not None and _spec.loader is not None
fast_gaits = importlib.util.module_from_spec(_spec)
sys.modules["fast_gaits"] = fast_gaits
_spec.loader.exec_module(fast_gaits)


def test_expected_min_of_three_is_the_order_statistic_mean() -> None:
    # P(min = 1) = 1 - (2/3)^3 = 19/27, P(min = 2) = 7/27, P(min = 3) = 1/27
    assert fast_gaits.expected_min([3.0, 1.0, 2.0]) == pytest.approx((19 * 1 + 7 * 2 + 1 * 3) / 27)
    assert fast_gaits.expected_min([5.0] * 4) == pytest.approx(5.0)
    assert fast_gaits.expected_min([1.0, 9.0], k=1) == pytest.approx(5.0)  # one draw: the mean


def test_the_exploration_asks_what_the_grids_cma_es_run_asked() -> None:
    """docs/fast-gaits.md pairs its exploration seeds with the grid's on the claim that both
    paths run the same optimiser on the same problem: checked on the committed grid data."""
    record = fast_gaits.same_path("cmp-quadruped-cpg-cma-es-s0-b720-d20-t3", ROOT / "experiments", simulate=False)
    assert record["same_problem"] and record["options_equal"] and record["asks_equal"]
    assert record["asks_compared"] == 11


def test_same_path_refuses_a_run_outside_the_cpg_cma_es_cell(tmp_path: Path) -> None:
    from modgait.experiment.dataset import EVALUATIONS, write_jsonl_gz

    name = "cmp-quadruped-cpg-ga-report-s1-b720-d20-t3"
    row = {"run": name, "index": 0, "controller": "cpg", "method": "ga-report", "robot": "quadruped"}
    write_jsonl_gz(tmp_path / EVALUATIONS, [row])
    with pytest.raises(SystemExit, match="not a quadruped cpg/cma-es grid run"):
        fast_gaits.same_path(name, tmp_path, simulate=False)
    with pytest.raises(SystemExit, match="no run"):
        fast_gaits.same_path("cmp-quadruped-cpg-cma-es-s9-b720-d20-t3", tmp_path, simulate=False)


def test_spread_refuses_unknown_labels_and_too_few_trials(tmp_path: Path) -> None:
    out = tmp_path / "x.jsonl"
    out.write_text("")
    with pytest.raises(SystemExit, match="at least 2"):
        fast_gaits.main(["--out", str(out), "spread", "--labels", "cma-es-default", "--n", "1"])
    with pytest.raises(SystemExit, match="no recorded run with label"):
        fast_gaits.main(["--out", str(out), "spread", "--labels", "nope", "--n", "4"])


def test_same_path_refuses_an_unknown_run(tmp_path: Path) -> None:
    from modgait.experiment.dataset import EVALUATIONS, write_jsonl_gz

    write_jsonl_gz(tmp_path / EVALUATIONS, [])
    with pytest.raises(SystemExit, match="no run"):
        fast_gaits.same_path("nope", tmp_path, simulate=False)


def _toy_run(budget: int) -> Any:
    """An empty run record of CMA-ES on the quadruped's CPG (12 parameters, population 11)."""
    from modgait.experiment.dataset import Run
    from taskmanager.optimisers import resolved_options

    return Run(name="toy", kind="grid", controller="cpg", method="cma-es", origin="ours", seed=3, budget=budget,
               robot="quadruped", tag="", settings={}, problem=fast_gaits.quadruped_problem({"type": "cpg"}),
               algorithm={"name": "cma-es", "options": resolved_options("cma-es", {})}, trials_per_evaluation=3)


def _sphere(x: Any) -> float:  # a cheap stand-in for a trial's distance
    return -sum((v - 0.3) ** 2 for v in x)


def _cheap(_indices: Any, xs: Any) -> list[float]:
    return [_sphere(x) for x in xs]


def _as_run(run: Any, ext: Any, budget: int) -> Any:
    return replace(run, budget=budget, fitness=list(ext.fitness), params=list(ext.params),
                   statuses=["done"] * len(ext.params))


def test_an_extended_run_asks_and_tells_what_a_run_with_the_larger_budget_would() -> None:
    from modgait.experiment.audit import replay_run

    toy = _toy_run(30)
    stored = _as_run(toy, fast_gaits.extend_trace(toy, 30, 12, _cheap), 30)  # the last generation cut at 22-29
    calls: list[list[int]] = []

    def simulate(indices: Any, xs: Any) -> list[float]:
        calls.append(list(indices))
        return _cheap(indices, xs)

    ext = fast_gaits.extend_trace(stored, 60, 12, simulate)
    assert ext.fitness[:30] == stored.fitness and ext.params[:30] == stored.params
    assert calls[0] == list(range(22, 30)) and ext.verified == 8  # the cut generation's stored part, checked
    assert calls[1] == [30, 31, 32]  # the rest of that generation, then whole ones
    assert sum(len(c) for c in calls[1:]) == 30
    # the audit's independent replay of the task manager's driving accepts the extended history
    replay = replay_run(_as_run(toy, ext, 60))
    assert replay.ok and replay.checked == 60


def test_extend_refuses_a_history_its_optimiser_does_not_ask_again() -> None:
    toy = _toy_run(30)
    stored = _as_run(toy, fast_gaits.extend_trace(toy, 30, 12, _cheap), 30)
    moved = [list(p) for p in stored.params]
    moved[9][2] += 1e-12
    with pytest.raises(SystemExit, match="evaluation 9 asked differs"):
        fast_gaits.extend_trace(replace(stored, params=moved), 60, 12, _cheap)
    with pytest.raises(SystemExit, match="re-simulated stored batch differs"):
        # the simulation no longer gives the stored fitnesses (other physics, other seeds)
        fast_gaits.extend_trace(stored, 60, 12, lambda i, xs: [f + 1e-9 for f in _cheap(i, xs)])
    with pytest.raises(SystemExit, match="still open"):
        fast_gaits.extend_trace(replace(stored, statuses=["done"] * 29 + ["running"]), 60, 12, _cheap)
    with pytest.raises(SystemExit, match="or its generation"):
        fast_gaits.extend_trace(replace(stored, generations=[0] * 30), 60, 12, _cheap)


def test_mirror_images_of_a_quadruped_phase_pattern() -> None:
    fast = (0.5, -0.25, -0.5)  # psi_2..4 / pi of legs left-back, right-front, right-back
    assert fast_gaits.mirrored_phases(fast, fast_gaits.MIRRORS["left-right"]) == (-0.25, 0.25, 0.75)
    assert fast_gaits.mirrored_phases(fast, fast_gaits.MIRRORS["front-back"]) == (-0.5, 1.0, -0.75)
    assert fast_gaits.mirrored_phases(fast, fast_gaits.MIRRORS["both"]) == (0.25, 1.0, 0.5)
    trot = (1.0, 1.0, 0.0)  # diagonal pairs in phase: its own image under both swaps
    assert fast_gaits.mirrored_phases(trot, fast_gaits.MIRRORS["both"]) == trot


def test_the_phase_lattice_covers_each_period_once() -> None:
    lattice = fast_gaits.phase_lattice(8)
    assert len(lattice) == 512 == len(set(lattice))
    axis = sorted({p[0] for p in lattice})
    assert axis[0] == -0.75 and axis[-1] == 1.0  # -1 is the same lag as +1


def test_phase_scan_line_reads_the_own_pattern_and_its_images() -> None:
    points = [{"psi": list(p), "fitness": 1.0} for p in fast_gaits.phase_lattice(4)]
    value = {(0.5, -0.5, -0.5): 9.0, (0.0, 0.5, 1.0): 10.5}
    for p in points:
        p["fitness"] = value.get(tuple(p["psi"]), 1.0)
    points.sort(key=lambda p: -p["fitness"])
    record = {"run": "x:1:2", "steps": 4, "points": points, "params": [0.0] * 9 + [0.45, -0.55, -0.6],
              "rescored": [{"psi": [0.0, 0.5, 1.0], "fitness": 10.1}]}
    line = fast_gaits._phase_scan_line(record)
    assert fast_gaits.lattice_key([-1.0, 0.45, 1 / 3 - 1e-12], 6) == (3, 1, 1)  # -1 is +1; rounding-safe
    assert "64 lattice points" in line and "1 at 10 m or more" in line
    assert "own phases (0.5, -0.5, -0.5) 9.00" in line  # snapped to the lattice
    assert "left-right (0.0, 0.5, 1.0) 10.50" in line
    assert "(min of 3): (0.0, 0.5, 1.0) 10.10" in line


def test_speeds_are_quoted_in_each_robots_own_body_lengths() -> None:
    """The continued runs of other bodies quote BL/s as results.md does: the run's own body
    (the 4-segment snake is 0.9 m long, the quadruped 0.5 m) and its own trial length."""
    quadruped = fast_gaits.quadruped_problem({"type": "cpg"})
    snake = {**quadruped, "robot": {"preset": "snake", "joint": "hinge", "segments": 4},
             "sim": {"duration_s": 10.0}}
    assert fast_gaits.body_lengths_per_s(quadruped, 10.0) == pytest.approx(1.0)
    assert fast_gaits.body_lengths_per_s(snake, 9.0) == pytest.approx(1.0)


def test_the_mean_interval_and_the_paired_test_of_the_continued_runs() -> None:
    low, high = fast_gaits.mean_interval([1.0, 2.0, 3.0])
    assert (low, high) == pytest.approx((2.0 - 4.3027 / 3**0.5, 2.0 + 4.3027 / 3**0.5), abs=1e-3)
    line = fast_gaits.paired_line({s: 1.0 + s for s in range(5)}, {s: 0.5 for s in range(5)})
    # five rises of five: the exact two-sided signed-rank test's smallest p, 2 / 2^5
    assert line == "higher on 5 of 5 seeds, mean difference +2.50 m, Wilcoxon signed-rank two-sided p = 0.0625"
    assert "higher on 1 of 3 seeds" in fast_gaits.paired_line({0: 2.0, 1: 0.0, 2: 0.0, 9: 5.0}, {0: 1.0, 1: 1.0, 2: 2.0})


def test_continued_runs_are_tabled_and_tested_per_robot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two bodies' continued runs: each body's rows apart, the methods compared only on the
    body that has two, each continued budget paired seed by seed with the grid's."""
    import json

    from modgait.experiment.dataset import HELD_OUT

    quadruped = fast_gaits.quadruped_problem({"type": "cpg"})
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
    fast_gaits._extended_tables(recs, tmp_path)
    out = capsys.readouterr().out
    assert "| quadruped | cma-es | 720 | 0, 1, 2 | 6.00, 7.00, 8.00 | 7.00 |" in out
    assert "| snake | cma-es | 1440 | 0, 1, 2 | 4.00, 5.00, 6.00 | 5.00 |" in out
    assert "snake cma-es: higher on 3 of 3 seeds, mean difference +1.00 m" in out
    assert out.count("cma-es vs ga-report at") == 2 and "quadruped: cma-es vs ga-report at 720" in out  # not the snake
    rows = [line.split(" | ")[0] for line in out.splitlines() if line.startswith("| ") and "---" not in line]
    assert rows[1:] == ["| quadruped"] * 4 + ["| snake"] * 2  # header first, then body by body


def test_a_run_record_says_when_it_was_made() -> None:
    out = fast_gaits._outcome(fast_gaits.quadruped_problem({"type": "cpg"}), [1.0, 2.0], 2.0, [0.0], [7],
                              [5.0, 6.0, 7.0], 3, 1_700_000_000.0)
    assert out["started_utc"] == "2023-11-14T22:13:20+00:00"
    assert out["finished_utc"] > out["started_utc"] and out["held_out"] == 5.0 and out["held_out_bl_s"] == 0.5


def test_reuse_takes_a_screened_runs_descent_from_a_recorded_cma_es_run(tmp_path: Path) -> None:
    import argparse
    import json

    problem = fast_gaits.quadruped_problem({"type": "cpg", "shared_offset": True})
    source = {"kind": "run", "label": "cma-es-shared-offset", "problem": problem, "seed": 4, "trials": 3,
              "around": None, "algorithm": {"name": "cma-es", "options": {}}, "optimiser": {"restarts": 0},
              "reused": None, "budget": 720, "fitness": [1.0] * 720, "best_params": [0.0] * 9}
    out = tmp_path / "runs.jsonl"
    out.write_text(json.dumps(source) + "\n")

    def prefix(seed: int, options: dict[str, Any]) -> tuple[list[float], dict[str, Any] | None]:
        args = argparse.Namespace(algorithm="screened-cma-es", around=None, out=str(out), seed=seed, trials=3)
        return fast_gaits._reusable_prefix(args, problem, options)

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

    from sim.problem import parse_problem

    problem = fast_gaits.quadruped_problem({"type": "cpg"}, "cross")
    resolved = parse_problem(problem).model_dump(mode="json")
    assert resolved != problem
    source = {"kind": "run", "label": "grid-cma-es-cross", "problem": resolved, "seed": 0, "trials": 3,
              "algorithm": {"name": "cma-es", "options": {"popsize": None, "sigma0": 0.4}},
              "optimiser": {"restarts": 0}, "budget": 1440, "fitness": [1.0] * 1440, "best_params": [0.0] * 12}
    out = tmp_path / "runs.jsonl"
    out.write_text(json.dumps(source) + "\n")
    args = argparse.Namespace(algorithm="cma-es", around=None, out=str(out), seed=0, trials=3)
    fitness, origin = fast_gaits._reusable_prefix(args, problem, {"maxfevals": 1440, "max_restarts": 1})
    assert len(fitness) == 1440 and origin is not None and origin["from_label"] == "grid-cma-es-cross"
    with pytest.raises(SystemExit, match="no recorded run"):
        fast_gaits._reusable_prefix(args, fast_gaits.quadruped_problem({"type": "cpg"}, "snake"), {})


def test_reuse_takes_a_ga_runs_evaluations_from_a_recorded_ga_run(tmp_path: Path) -> None:
    import argparse
    import json

    problem = fast_gaits.quadruped_problem({"type": "cpg", "shared_offset": True})
    report = {"min_sigma": 0.0, "elitism": 0}
    short = {"kind": "run", "label": "ga-report-shared-offset", "problem": problem, "seed": 2, "trials": 3,
             "around": None, "algorithm": {"name": "ga", "options": report}, "optimiser": {},
             "reused": None, "budget": 720, "fitness": [1.0] * 720, "best_params": [0.0] * 9}
    longer = {**short, "budget": 1440, "fitness": [1.0] * 1440, "reused": {"from_line": 1}}  # itself reused
    out = tmp_path / "runs.jsonl"
    out.write_text(json.dumps(short) + "\n" + json.dumps(longer) + "\n")

    def prefix(algorithm: str, seed: int, options: dict[str, Any]) -> tuple[list[float], dict[str, Any] | None]:
        args = argparse.Namespace(algorithm=algorithm, around=None, out=str(out), seed=seed, trials=3)
        return fast_gaits._reusable_prefix(args, problem, options)

    fitness, origin = prefix("ga", 2, {"elitism": 0, "min_sigma": 0.0})
    assert len(fitness) == 1440 and origin is not None and origin["from_line"] == 2  # the longest trace
    with pytest.raises(SystemExit, match="no recorded run"):
        prefix("ga", 2, {})  # our GA's mutation floor and elitism ask other vectors
    with pytest.raises(SystemExit, match="no recorded run"):
        prefix("cma-es", 2, {})  # a GA's trace is no CMA-ES's
    with pytest.raises(SystemExit, match="no recorded run"):
        prefix("ga", 3, report)  # another seed


def test_a_ga_always_asks_what_its_source_asked_and_a_cma_es_only_before_a_restart() -> None:
    from taskmanager.optimisers import make_optimiser

    assert fast_gaits._asks_what_the_source_asked(make_optimiser("ga", 9, 0, {}))
    cma = make_optimiser("cma-es", 9, 0, {})
    assert cma.on_first_descent
    assert fast_gaits._asks_what_the_source_asked(cma)
    assert not fast_gaits._asks_what_the_source_asked(make_optimiser("random", 9, 0, {}))


def test_point_7s_comparison_is_tabled_and_tested(capsys: pytest.CaptureFixture[str]) -> None:
    problem = fast_gaits.quadruped_problem({"type": "cpg", "shared_offset": True})

    def run(label: str, seed: int, held_out: float) -> dict[str, Any]:
        return {"kind": "run", "label": label, "seed": seed, "budget": 1440, "problem": problem,
                "held_out": held_out, "optimiser": {"stage_starts": {"descent": 0, "screen": 720, "refine": 1080}}}

    screened, ga = fast_gaits.COMPARED[0], fast_gaits.COMPARED[2]
    recs = [run(screened, s, 10.0 + 0.1 * s) for s in range(5)] + [run(ga, s, 6.0 + 0.1 * s) for s in range(5)]
    recs.append(run(screened, 200, 3.0))  # an exploration seed: not in the comparison
    fast_gaits._compared_table(recs)
    out = capsys.readouterr().out
    assert f"| {screened} | 1440 | 0, 1, 2, 3, 4 | 10.00, 10.10, 10.20, 10.30, 10.40 | 10.20 |" in out
    assert "| 1.020 |" in out  # 10.2 m in 20 s of a 0.5 m body
    assert f"{screened} vs {ga} at 1440 evaluations, held-out: {screened} ahead of {ga}" in out
    assert "U = 25, two-sided p = 0.00794" in out
    plain = fast_gaits.COMPARED[1]  # a third label: three pairs, each verdict Holm-adjusted over them
    fast_gaits._compared_table(recs + [run(plain, s, 10.0 + 0.1 * s) for s in range(5)])
    out = capsys.readouterr().out
    assert f"{screened} vs {ga} at 1440 evaluations, held-out: {screened} ahead of {ga}" in out  # 0.024
    assert "Holm-adjusted over the m = 3 planned tests of this list p = 0.0238" in out
    assert fast_gaits._restarts(recs[0]) == "screen 720, refine 1080"
    longer = [{**run(plain, s, 10.5 + 0.1 * s), "budget": 2880} for s in range(5)]  # the runs continued
    fast_gaits._compared_table(recs + [run(plain, s, 10.0 + 0.1 * s) for s in range(5)] + longer)
    out = capsys.readouterr().out
    assert f"| {plain} | 2880 | 0, 1, 2, 3, 4 | 10.50, 10.60, 10.70, 10.80, 10.90 | 10.70 |" in out
    assert (f"{plain} at 2880 against 1440 evaluations, held-out, paired by seed: higher on 5 of 5 seeds, "
            "mean difference +0.50 m, Wilcoxon signed-rank two-sided p = 0.0625") in out
    assert "at 2880 evaluations, held-out:" not in out  # one label at 2880: no pair to test
    fast_gaits._compared_table(recs + longer + [{**run(ga, s, 7.0), "budget": 2880} for s in range(2)])
    out = capsys.readouterr().out
    assert f"{ga} at 2880 evaluations: 2 of 5 seeds, not tested" in out
    assert "at 2880 evaluations, held-out:" not in out  # the GA's two seeds are no test


def test_a_screened_runs_stages_are_tabled(capsys: pytest.CaptureFixture[str]) -> None:
    fitness = [1.0, 5.0, 2.0, 6.0, 7.0, 3.0, 9.0, 8.0]  # descent 0-2, screen 3-5, refinement 6-7
    rec = {"kind": "run", "label": "s", "seed": 3, "budget": 8, "held_out": 8.5, "fitness": fitness,
           "algorithm": {"name": "screened-cma-es"}, "optimiser": {"stage_starts": {"descent": 0, "screen": 3, "refine": 6}}}
    fast_gaits._stages_table([rec, {**rec, "algorithm": {"name": "cma-es"}}])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| s |")]
    assert rows == ["| s | 3 | 8 | 5.00 | 7.00 | 2 of 3 | 9.00 | 8.50 |"]
    cut = {**rec, "fitness": fitness[:5], "optimiser": {"stage_starts": {"descent": 0, "screen": 3}}}
    fast_gaits._stages_table([cut])  # a budget that ends inside the screen: no refinement
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| s |")]
    assert rows == ["| s | 3 | 8 | 5.00 | 7.00 | 2 of 2 | — | 8.50 |"]


def test_the_wall_column_says_how_a_reuse_on_another_cpu_was_checked() -> None:
    same = {"wall_s": 300.4, "reused": {"evaluations": 1440, "from_line": 103, "verified_evaluations": 18,
                                        "resimulated_equal": 18, "best_vector_max_abs_diff": 0.0}}
    assert fast_gaits._wall(same) == "300 (evaluations 1-1440 reused from line 103, its last 18 re-simulated to check)"
    other = {**same, "reused": {**same["reused"], "resimulated_equal": 0, "best_vector_max_abs_diff": 7.5e-15}}
    assert fast_gaits._wall(other) == ("300 (evaluations 1-1440 reused from line 103, asks within 7.5e-15 of the "
                                       "source's best vector; its last 18 re-simulated, 0 bit for bit)")


def _prefix(best_at: int = 5) -> Any:
    source = {"from_line": 7, "from_label": "src", "from_budget": 8, "from_options": {},
              "from_best_evaluation": best_at, "from_best_params": [0.5, -0.5]}
    return fast_gaits.ReusedPrefix([float(i) for i in range(8)], source)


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
    assert fast_gaits._wall({"wall_s": 9.0, "reused": reuse.record}) == (
        "9 (evaluations 1-6 reused from line 7, asks within 1e-13 of the source's best vector; its last 2 "
        "re-simulated, 1 bit for bit)")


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


def test_every_record_names_the_cpu_and_kernel_it_was_computed_on(tmp_path: Path) -> None:
    out = tmp_path / "runs.jsonl"
    fast_gaits.append(out, {"kind": "run", "label": "x"})
    (record,) = fast_gaits.read(out)
    assert record["label"] == "x" and set(record["platform"]) == {"machine", "cpu", "numpy", "blas_core"}


def test_each_descent_of_a_restarting_run_is_tabled(capsys: pytest.CaptureFixture[str]) -> None:
    run = {"kind": "run", "label": "two-descents", "seed": 0, "budget": 6, "algorithm": {"name": "cma-es"},
           "fitness": [1.0, 2.0, 5.0, 4.0, 5.0, 0.0], "optimiser": {"restarted_at": [3]}, "held_out": 4.5}
    plain = {**run, "label": "plain", "optimiser": {"restarted_at": []}}
    fast_gaits._descents_table([run, plain])
    out = capsys.readouterr().out
    # the second descent ties the first's best: the run kept the first (a later equal one does not replace it)
    assert "| two-descents | 0 | 6 | 1-3, 4-6 | 5.00 (3), 5.00 (5) | 1 | 4.50 |" in out
    assert "| plain |" not in out  # no restart, no descents to table


def test_the_other_bodies_two_descent_runs_are_tabled_against_their_sources(
        capsys: pytest.CaptureFixture[str]) -> None:
    snake = {**fast_gaits.quadruped_problem({"type": "cpg"}), "robot": {"preset": "snake", "segments": 4}}

    def run(label: str, seed: int, budget: int, held_out: float, **extra: Any) -> dict[str, Any]:
        return {"kind": "run", "label": label, "robot": "snake", "seed": seed, "budget": budget,
                "problem": snake, "held_out": held_out, **extra}

    label = fast_gaits.BODY_LABEL.format(robot="snake")
    reused = {"from_label": "grid-cma-es-snake", "from_budget": 1440}
    recs = ([run("grid-cma-es-snake", s, 1440, 6.0 + s) for s in range(4)]
            + [run("grid-cma-es-snake", 0, 720, 1.0)]  # another budget of the source label: not the source
            + [run(label, s, 2880, 6.5 + s, reused=reused) for s in range(3)])
    fast_gaits._bodies_table(recs)
    out = capsys.readouterr().out
    # 9 m in 20 s of the 4-segment snake (0.9 m): its own body lengths
    assert f"| snake | {label} | 2880 | 0, 1, 2 | 6.50, 7.50, 8.50 | 7.50 |" in out and "| 0.417 |" in out
    assert (f"snake: {label} at 2880 against grid-cma-es-snake at 1440 evaluations (its first descents' source), "
            "held-out, paired by seed: higher on 3 of 3 seeds, mean difference +0.50 m") in out
    fast_gaits._bodies_table([r for r in recs if r["label"] != label])
    assert capsys.readouterr().out == ""  # no two-descent run of another body: no table
