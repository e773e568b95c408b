"""experiments/results.md from committed data alone: synthetic runs written as the export writes
them (no server, no simulation), then the report read back."""

import json

import pytest
from modgait.sim.problem import parse_problem
from modgait.taskmanager.driver import resolved_options

from modgait.experiment import dataset
from modgait.experiment.grid import GridConfig, TuningConfig, cells, split_prefix_runs, tuning_cells
from modgait.experiment.history import HISTORY
from modgait.experiment.report import AUDIT_COMMAND, REPLAY_COMMAND, REPORT_COMMAND, write_report
from modgait.experiment.validate import write_held_out

CONFIG = GridConfig(controllers=("cpg", "fourier"), methods=("ga-report", "cma-es", "nm-report", "random"),
                    seeds=(0, 1, 2, 3, 4), duration_s=20.0)
TUNING = TuningConfig(controllers=("cpg", "fourier"), seeds=(100, 101), budget=4, duration_s=20.0)


def lines(cell, fitness, kind="grid"):
    problem = parse_problem(cell.problem()).model_dump(mode="json")
    dim = parse_problem(problem).dimension
    out = []
    for k, f in enumerate(fitness):
        out.append({
            "run": cell.name, "kind": kind, "controller": cell.controller, "method": cell.method, "origin": "x",
            "seed": cell.seed, "budget": cell.budget, "robot": cell.robot, "tag": cell.tag,
            "settings": dict(cell.settings), "problem": problem,
            "algorithm": {"name": cell.algorithm, "options": resolved_options(cell.algorithm, cell.options)},
            "trials_per_evaluation": 3, "index": k, "generation": 0, "status": "done",
            "params": [round(k / 100, 3)] * dim, "fitness": f,
            "trials": [{"seed": 10 * k + t, "fitness": f + 0.1 * t, "wall_time_s": 0.3, "worker_id": "h-1-0"}
                       for t in range(3)],
        })
    return out


def held(run_name, fitness, scores, dim):
    best = max(range(len(fitness)), key=lambda k: (fitness[k], -k))
    return {"run": run_name, "params": [round(best / 100, 3)] * dim, "scores": scores, "trials_per_evaluation": 3,
            "computed_on": "local process pool (2 processes)"}


def write_data(tmp_path):
    """The synthetic committed files in `tmp_path`, returned."""
    rows, metas, records = [], [], {}
    grid = {c.name: c for c in cells(CONFIG)}
    for cell in grid.values():
        if cell.controller == "fourier" and cell.method == "nm-report":
            continue  # a cell still to run
        if cell.controller == "fourier" and cell.method == "random" and cell.seed >= 2:
            continue  # a cell half run: 2 of 5 seeds
        budget = 4
        if cell.tag:  # the headline run
            fitness = [1.0, 2.0, 2.5, 2.4]
        elif cell.method == "cma-es":
            fitness = [1.0, 3.0 + cell.seed / 10, 2.0, 3.5 + cell.seed / 10]
        else:
            fitness = [1.0, 2.0 + cell.seed / 10, 1.5, 1.0]
        rows += lines(cell, fitness, "headline" if cell.tag else "grid")
        dim = parse_problem(cell.problem()).dimension
        score = max(fitness) - 0.1
        records[cell.name] = held(cell.name, fitness, [score - 0.1, score, score + 0.1], dim)
        metas.append({"run": cell.name, "kind": "grid", "status": "finished",
                      "created_at": "2026-01-01T00:00:00Z", "updated_at": "2026-01-01T00:10:00Z",
                      "evaluations": budget, "workers": ["h-1-0", "h-1-1"], "computed_on": "test server + 2 workers"})
    for k, cell in enumerate(tuning_cells(TUNING)):
        fitness = [1.0, 1.0 + k / 10]
        rows += lines(cell, fitness, "tuning")
        dim = parse_problem(cell.problem()).dimension
        records[cell.name] = held(cell.name, fitness, [1.0 + k / 10] * 3, dim)
        metas.append({"run": cell.name, "kind": "tuning", "status": "finished", "workers": [],
                      "computed_on": "test server + 2 workers"})
    extra = tuning_cells(TuningConfig(controllers=("cpg",), seeds=(102,), budget=4, duration_s=20.0))[0]
    rows += lines(extra, [1.0, 9.0], "tuning")  # a seed the pass does not use: listed, never counted
    records[extra.name] = held(extra.name, [1.0, 9.0], [9.0] * 3, parse_problem(extra.problem()).dimension)
    metas.append({"run": extra.name, "kind": "tuning", "status": "finished", "workers": []})
    partial = cells(GridConfig(controllers=("lsm",), methods=("ga-report",), seeds=(0,), duration_s=20.0,
                               headline=False))[0]
    rows += lines(partial, [0.5, 0.7])  # a run of another grid: listed as left out
    dataset.write_jsonl_gz(tmp_path / dataset.EVALUATIONS, rows)
    (tmp_path / dataset.RUNS).write_text(json.dumps({"machine": {"cpus": "2", "cpu_model": "Test CPU"},
                                                     "runs": metas}))
    write_held_out(tmp_path / dataset.HELD_OUT, records)
    return tmp_path


@pytest.fixture
def data_dir(tmp_path):
    """The synthetic data, for a test that changes it."""
    return write_data(tmp_path)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """(data folder, report) of the unchanged synthetic data, written once for the tests that
    only read it: each render takes seconds."""
    directory = write_data(tmp_path_factory.mktemp("data"))
    md = write_report(directory, directory / "docs" / "results.md", CONFIG, TUNING, plots=False).read_text()
    return directory, md


def test_the_report_is_written_from_the_committed_files_alone(report):
    _, md = report
    assert REPORT_COMMAND in md and "test server + 2 workers" in md and "local process pool (2 processes)" in md
    assert f"{AUDIT_COMMAND}\n{REPLAY_COMMAND}\n" in md  # both checks of the data, side by side
    # cpg / cma-es: final bests 3.5 .. 3.9 -> mean 3.70; held-out means = final best - 0.1
    assert "| cpg | cma-es | ours | 5 | 3.70 ± 0.16 | 3.50 … 3.90 | 3.60 ± 0.16 |" in md
    # its held-out 95 % interval: 3.60 ± t(0.975, 4) 2.776 × 0.158 / √5
    assert "| 3.60 ± 0.16 | [3.40, 3.80] |" in md
    # a cell half run gets one from its 2 runs: 1.95 ± t(0.975, 1) 12.71 × 0.0707 / √2
    assert "| fourier | random | ours | 2 |" in md and "| 1.95 ± 0.07 | [1.31, 2.59] |" in md
    # held-out speed: 3.60 m / 20 s / 0.5 m body
    assert "| 0.360 |" in md
    assert "| cpg | ga-report | report | 5 | 2.20 ± 0.16 |" in md


def test_verdicts_print_the_test_next_to_them(report):
    _, md = report
    # our two variants on the CPG are one family: cma-es (every seed ahead) stays ahead after Holm's
    # correction over the 2 tests; random has ga-report's values
    assert ("- cpg, cma-es: cma-es 3.60 m vs ga-report 2.10 m (held-out) — **cma-es ahead of ga-report** "
            "(Mann-Whitney U = 25, two-sided p = 0.00794, Holm-adjusted over the m = 2 planned tests of this list "
            "p = 0.0159, n = 5 vs 5; 95 % bootstrap CI") in md
    assert "- cpg, random: random 2.10 m vs ga-report 2.10 m (held-out) — **random and ga-report are not separated**" in md
    # every seed of nm-report equals ga-report's: not separated, with the p-value
    assert "- cpg: ga-report 2.10 m vs nm-report 2.10 m (held-out) — **ga-report and nm-report are not separated**" in md
    assert "- fourier: **not tested yet** (nm-report has no finished run)." in md
    # a partial cell is shown in the table with its n, and not tested until every seed has finished
    assert "| fourier | random | ours | 2 |" in md
    assert "- fourier, random: **not tested yet** (random: 2 of 5 planned seeds finished)." in md
    # Holm over the planned family: fourier's missing test counts as p = 1, so cpg's lone test is adjusted
    ga_nm = next(x for x in md.splitlines() if x.startswith("- cpg: ga-report 2.10 m vs nm-report"))
    assert "Holm-adjusted over the m = 2 planned tests of this list" in ga_nm
    assert "over the m planned tests" in md and "counts as p = 1" in md
    assert "one-standard" not in md and "clearly ahead" not in md
    # every family says its bootstrap intervals are not its verdict
    assert md.count("unadjusted percentile intervals and too narrow at n = 5") >= 5


def test_the_cpg_claim_is_tested_on_pairs_fixed_in_advance(report):
    _, md = report
    claim = md[md.index("**Claim: the CPG learns best"):md.index("**Past the report")]
    # the report's own method on both controllers, although cma-es is the CPG's best cell
    tested, equal_budget, exploratory = claim.split("\n\n- ")[1:4]
    assert tested.startswith("cpg vs fourier: cpg/ga-report 2.10 m vs fourier/ga-report 2.10 m (held-out)")
    # the CPG runs 720 evaluations and Fourier 600: the same pair again at 600
    assert "(cpg 720, fourier 600)" in claim
    assert equal_budget.startswith("cpg vs fourier at 600: cpg/ga-report 2.20 m vs fourier/ga-report 2.20 m "
                                   "(best within 600 evaluations)")
    assert exploratory.startswith("cpg vs fourier: cpg/cma-es 3.60 m vs fourier/cma-es 3.60 m (held-out)")
    assert "p-values are optimistic" in claim
    # one primary test, declared; the others labelled secondary and not changing its verdict
    assert "**Primary test of this claim**" in claim and claim.count("*Secondary") == 2
    assert "**The claim by its primary test: not shown** (vs fourier: not separated (p = 1))" in claim


def test_only_complete_cells_compete_for_a_controllers_best(report, data_dir, tmp_path):
    _, md = report
    assert "- cpg vs fourier: cpg/cma-es 3.60 m vs fourier/cma-es 3.60 m (held-out)" in md
    # with four of its five seeds gone, fourier's cma-es cell (still the highest mean) no longer competes
    rows = [r for r in dataset.read_jsonl_gz(data_dir / dataset.EVALUATIONS)
            if not (r["controller"] == "fourier" and r["method"] == "cma-es" and r["seed"] > 0)]
    dataset.write_jsonl_gz(data_dir / dataset.EVALUATIONS, rows)
    md = write_report(data_dir, tmp_path / "r.md", CONFIG, TUNING, plots=False).read_text()
    assert "- cpg vs fourier: cpg/cma-es 3.60 m vs fourier/ga-report 2.10 m (held-out)" in md


def test_the_speed_goal_is_judged_on_the_fastest_cell_held_out(report, data_dir, tmp_path):
    _, md = report
    # cpg / cma-es: held-out 3.60 m / 20 s / 0.5 m = 0.360 BL/s, the fastest cell
    assert ("**not met** by the grid so far: the fastest cell, cpg/cma-es, 0.360 BL/s held-out (5 seeds; "
            "finished cells only).\n") in md  # nothing beyond the grid without a history saying so
    (data_dir / HISTORY).write_text(json.dumps({"beyond_grid": "See the other study."}))
    md = write_report(data_dir, tmp_path / "r.md", CONFIG, TUNING, plots=False).read_text()
    assert "0.360 BL/s held-out (5 seeds; finished cells only). See the other study.\n" in md
    records = {r["run"]: r for r in map(json.loads, (data_dir / dataset.HELD_OUT).read_text().splitlines())}
    for name, record in records.items():
        if "-cpg-cma-es-" in name:
            record["scores"] = [10.5] * 3  # 10.5 m / 20 s / 0.5 m = 1.05 BL/s
    write_held_out(data_dir / dataset.HELD_OUT, records)
    md = write_report(data_dir, tmp_path / "r.md", CONFIG, TUNING, plots=False).read_text()
    assert "**met** by the grid so far: the fastest cell, cpg/cma-es, 1.050 BL/s held-out" in md


def test_missing_cells_and_foreign_runs_are_said(report, data_dir, tmp_path):
    _, md = report
    assert "**The grid is not complete.**" in md
    assert "| fourier | nm-report | 600 | 0 (—) | 5 | — |" in md
    assert "| cpg | ga-report | 720 | 5 (0, 1, 2, 3, 4) | 5 | — |" in md
    assert "not in the planned grid of this report" in md  # the lsm run of another grid
    assert ("| finished | 2 | 9.00 | 9.00 | local, 2 proc. | **left out**: seed 102 is not one of the tuning pass's "
            "seeds (100, 101; see below the table) |") in md
    cut = next(x for x in md.splitlines() if x.startswith("*Tuning runs of seed 102:*"))
    assert "the tuning pass's seeds are 100, 101" in cut and "commit" not in cut  # no history: no when or why
    (data_dir / HISTORY).write_text(json.dumps({"tuning_cut": {"commit": "abc1234", "at": "2026-01-01T00:05:00Z"}}))
    md = write_report(data_dir, tmp_path / "r.md", CONFIG, TUNING, plots=False).read_text()
    cut = next(x for x in md.splitlines() if x.startswith("*Tuning runs of seed 102:*"))
    assert "the tuning pass was planned on seeds 100, 101, 102 and cut to 100, 101" in cut
    assert "the change (commit abc1234) was made at 00:05 UTC" in cut
    # the fixture's seed-102 run (9.0 m held-out) would lift its candidate past the winner: said
    assert "1 run(s) of seed 102 finished" in cut and "the winner would be changed." in cut
    assert "modgait experiment run --server http://127.0.0.1:8642 --seeds 5 -j 3" in md


def test_headline_wall_time_sits_next_to_the_reports_12_hours(report):
    _, md = report
    line = next(x for x in md.splitlines() if "40 generations" in x and "12 hours" in x)
    assert "**10.0 min (0.17 h) wall**" in line and "The 40 generation took 12 hours on a 8 processor machine" in line


def test_tuning_winner_is_the_best_mean_held_out_and_is_written(report):
    data_dir, md = report
    tuning = json.loads((data_dir / dataset.TUNING).read_text())
    # the last candidate of each controller has the highest held-out scores on both seeds
    assert tuning["controllers"]["cpg"]["winner"] == "f1p5-3"
    assert tuning["controllers"]["fourier"]["winner"] == "f2"
    first = tuning["controllers"]["cpg"]["candidates"][0]  # its seed-102 run (9 m) is not the procedure's
    assert (first["tag"], first["seeds"], first["complete"]) == ("f1-2p5", [100, 101], True)
    assert "| cpg | `f1p5-3` |" in md and "**yes**" in md


def test_deviations_quote_the_report(report):
    _, md = report
    for words in ("a phase bias matrix between nodes", "there is only 9 free parameters",
                  "about 20 sec of simulation", "only keep the minimum of these 3 test samples",
                  "with the same timestep as the simulation", "sin(φ_i − φ_j − φ_ij)",
                  "The angles are scaled so that they initially fit in the range",
                  "A LSM is created from a random recurrent neural network",
                  "The evaluation step is just running the fitness function f over the new elements.",
                  "\\frac{\\dot{\\theta_{reali}} - \\dot{\\theta_i}}{r_i * \\sin(\\phi_i)}"):
        assert words in md
    # the GA's re-evaluation is no longer an unspecified setting: the report speaks to it (twice, inconsistently)
    assert "that survivors keep their fitness (we do not re-evaluate them" not in md


def test_other_bodies_get_a_row_each_and_stay_out_of_the_main_table(tmp_path):
    config = GridConfig(controllers=("cpg",), methods=("cma-es",), seeds=(0, 1), duration_s=20.0, headline=False,
                        robots=("snake", "hexapod"))
    rows, records = [], {}
    for cell in cells(config):
        fitness = [1.0, 4.0 if cell.robot == "snake" else 2.0]
        rows += lines(cell, fitness)
        records[cell.name] = held(cell.name, fitness, [3.0, 3.0, 3.0], parse_problem(cell.problem()).dimension)
    dataset.write_jsonl_gz(tmp_path / dataset.EVALUATIONS, rows)
    (tmp_path / dataset.RUNS).write_text(json.dumps({"runs": [{"run": n, "status": "finished"} for n in records]}))
    write_held_out(tmp_path / dataset.HELD_OUT, records)
    md = write_report(tmp_path, tmp_path / "r.md", config, TUNING, plots=False).read_text()
    assert "| cpg | cma-es | ours | 2 | 2.00 ± 0.00 |" in md  # the quadruped's runs only
    snake = next(x for x in md.splitlines() if x.startswith("| snake |"))
    assert snake.startswith("| snake | cma-es | 2 | 4.00 ± 0.00 | 3.00 ± 0.00 | [3.00, 3.00] |")
    assert "| cpg | cma-es on the hexapod | 720 | 2 (0, 1) | 2 | — |" in md
    listed = {x.split("`")[1]: x.rsplit("|", 2)[-2].strip() for x in md.splitlines() if x.startswith("| `cmp-")}
    assert {where for name, where in listed.items() if "-snake-" in name} == {"other bodies"}
    assert {where for name, where in listed.items() if "-quadruped-" in name} == {"main table, verdicts"}
    assert "`cma-es` is the other bodies' method (`GridConfig.robot_method`); the body runs ran" in md
    assert "was fixed as" not in md  # no history says when
    assert "Every run in `experiments/evaluations.jsonl.gz`, and where it is used.\n" in md  # nor what came before
    (tmp_path / HISTORY).write_text(json.dumps({"robot_method_chosen": {"commit": "abc1234",
                                                                        "at": "2025-12-31T23:00:00Z"},
                                                "earlier_data": "An older grid is superseded."}))
    md = write_report(tmp_path, tmp_path / "r.md", config, TUNING, plots=False).read_text()
    assert "Every run in `experiments/evaluations.jsonl.gz`, and where it is used. An older grid is superseded.\n" in md
    assert ("`cma-es` was fixed as the other bodies' method when they were added to the grid plan "
            "(`GridConfig.robot_method`, commit abc1234, 2025-12-31 23:00 UTC)") in md
    assert "Every body runs the CPG with the frequency range tuned on the quadruped (1.5-3 Hz" in md


def test_an_unfinished_separate_run_of_the_prefix_cell_is_listed_not_counted(tmp_path):
    from modgait.experiment.grid import headline_cell, prefix_cell

    config = GridConfig(controllers=("cpg",), methods=("ga-report",), seeds=(0,), duration_s=20.0)
    head, cell = headline_cell(config), prefix_cell(config)
    fitness = [float(k % 700) for k in range(head.budget)]
    separate = lines(cell, fitness[:80])  # a separate run, stopped with its last 8 evaluations pending
    for row in separate[72:]:
        row.update(fitness=None, trials=[], status="cancelled")
    rows = lines(head, fitness, "headline") + separate
    metas = [{"run": head.name, "kind": "headline", "status": "finished"},
             {"run": cell.name, "kind": "grid", "status": "cancelled"}]

    def export(rows):  # what the export writes: one run per name
        split, split_metas = split_prefix_runs(rows, metas)
        dataset.write_jsonl_gz(tmp_path / dataset.EVALUATIONS, split)
        (tmp_path / dataset.RUNS).write_text(json.dumps({"runs": split_metas}))

    export(rows)
    runs = {r.name: r for r in dataset.load(tmp_path)}
    assert runs[cell.name].finished and runs[cell.name].meta["derived_from"] == head.name
    separate = runs[cell.name + dataset.SEPARATE_SUFFIX]
    assert (separate.kind, separate.done, separate.meta["repeats_prefix"]) == ("separate", 72, True)
    md = write_report(tmp_path, tmp_path / "r.md", config, TUNING, plots=False).read_text()
    assert "| cpg | ga-report | 720 | 1 (0) | 1 | — |" in md  # the prefix counts, the separate run does not
    assert f"**left out**: the cell `{cell.name}`'s own unfinished run (80: 72 done, 8 cancelled;" in md
    assert "its vectors and fitnesses are identical to the first ones of" in md
    rows[-20]["params"] = [9.0] * len(rows[-20]["params"])  # one vector that is not the headline's
    export(rows)
    assert not {r.name: r for r in dataset.load(tmp_path)}[cell.name + dataset.SEPARATE_SUFFIX].meta["repeats_prefix"]


def test_the_export_splits_once_and_the_files_are_read_as_they_are(tmp_path):
    from modgait.experiment.grid import headline_cell, prefix_cell

    config = GridConfig(controllers=("cpg",), methods=("ga-report",), seeds=(0,), duration_s=20.0)
    head, cell = headline_cell(config), prefix_cell(config)
    fitness = [float(k % 700) for k in range(head.budget)]
    separate = lines(cell, fitness[:30])
    for row in separate[20:]:
        row.update(fitness=None, trials=[], status="cancelled")
    rows = lines(head, fitness, "headline") + separate
    unsplit = [{"run": head.name, "kind": "headline", "status": "finished", "evaluations": head.budget},
               {"run": cell.name, "kind": "grid", "status": "cancelled", "evaluations": 30}]
    raw, metas = split_prefix_runs(rows, unsplit)
    assert split_prefix_runs(raw, metas) == (raw, metas)  # idempotent
    dataset.write_jsonl_gz(tmp_path / dataset.EVALUATIONS, raw)
    (tmp_path / dataset.RUNS).write_text(json.dumps({"runs": metas}))
    assert_one_run_per_name(raw)
    mine = [r for r in raw if r["run"] == cell.name]
    assert len(mine) == cell.budget and {r["derived_from"] for r in mine} == {head.name}
    assert len([r for r in raw if r["run"] == cell.name + dataset.SEPARATE_SUFFIX]) == 30
    metas = {m["run"]: m for m in metas}
    assert metas[cell.name]["status"] == "finished"
    assert metas[cell.name + dataset.SEPARATE_SUFFIX]["status"] == "cancelled"
    loaded = {r.name: r for r in dataset.load(tmp_path)}
    assert loaded[cell.name].meta["derived_from"] == head.name and loaded[cell.name].finished
    assert loaded[cell.name + dataset.SEPARATE_SUFFIX].kind == "separate"


def test_the_committed_export_holds_its_split_itself():
    # the load does not repair files: the committed runs name the prefix cell and its separate run
    from pathlib import Path

    root = Path(__file__).resolve().parents[4] / "experiments"
    metas = {m["run"]: m for m in dataset.read_meta(root)["runs"]}
    separate = [m for m in metas.values() if m.get("kind") == "separate"]
    assert separate and all(m["run"].endswith(dataset.SEPARATE_SUFFIX) for m in separate)
    for m in separate:
        assert metas[m["cell"]]["derived_from"] == m["superseded_by"]


def assert_one_run_per_name(rows):
    """Every `run` value: one contiguous index sequence 0..n-1 and one (controller, method, seed)."""
    by: dict[str, list] = {}
    for row in rows:
        by.setdefault(row["run"], []).append(row)
    for name, mine in by.items():
        assert sorted(int(r["index"]) for r in mine) == list(range(len(mine))), name
        assert len({(r["controller"], r["method"], r["seed"], r["budget"], r.get("run_id")) for r in mine}) == 1, name


def test_the_committed_data_holds_one_run_per_name():
    from pathlib import Path

    directory = Path(__file__).resolve().parents[4] / "experiments"
    if not (directory / dataset.EVALUATIONS).exists():
        pytest.skip("no committed experiment data")
    raw = list(dataset.read_jsonl_gz(directory / dataset.EVALUATIONS))
    assert_one_run_per_name(raw)
    # the runs the report reads are the rows as committed, name for name (no renaming at load),
    # so recomputing a cell by `run` gives the report's numbers
    from collections import Counter

    runs = dataset.runs_of_rows(list(raw), directory)  # what dataset.load makes of them, read once
    assert {r.name: len(r.fitness) for r in runs} == Counter(row["run"] for row in raw)
    from modgait.experiment.validate import read_held_out

    held = read_held_out(directory / dataset.HELD_OUT)
    assert {r.name for r in runs if r.held_out} == set(held)  # every record is its run's best vector


def test_the_setup_says_whether_the_cpg_coupling_acts(report, data_dir, tmp_path):
    from modgait.experiment.coupling import coupling_check

    _, md = report
    runs = dataset.load(data_dir)
    check = coupling_check(runs)
    # phases start locked at their biases and nothing perturbs them: the coupling term is rounding only
    assert check is not None and check.runs > 0 and check.max_target_diff_rad < 1e-9 and check.weights == (10.0,)
    assert "**the CPG's coupling acts only at rounding level in these runs.**" in md
    assert "**The report's coupling sign was not run**" in md and "the sign is not shown inert" in md
    assert "neither the sign nor the coupling weight changes any result here" not in md
    assert "rounding-level differences. **The report's coupling sign" in md  # no history: no one-off measurement
    (data_dir / HISTORY).write_text(json.dumps({"coupling_single_trials": "one trial gave 1.25 m with both weights"}))
    md = write_report(data_dir, tmp_path / "r.md", CONFIG, TUNING, plots=False).read_text()
    assert "rounding-level differences: one trial gave 1.25 m with both weights. **The report's coupling" in md
    for run in runs:  # with sensory feedback the phases are perturbed: not claimed inert
        run.problem = dict(run.problem, controller=dict(run.problem["controller"], feedback_gain=0.5))
    assert coupling_check([r for r in runs if r.controller == "cpg"]) is None


def test_held_out_provenance_says_which_run_used_which_pool(data_dir, tmp_path):
    records = {json.loads(x)["run"]: json.loads(x) for x in (data_dir / dataset.HELD_OUT).read_text().splitlines()}
    one = sorted(records)[0]
    records[one]["computed_on"] = "local process pool (1 processes, sim.evaluate in-process, no server)"
    write_held_out(data_dir / dataset.HELD_OUT, records)
    md = write_report(data_dir, tmp_path / "r.md", CONFIG, TUNING, plots=False).read_text()
    pools = next(x for x in md.splitlines() if x.startswith("- **Held-out scores**"))
    assert "local process pool (1 process, sim.evaluate in-process, no server) for 1 run(s)" in pools
    assert f"local process pool (2 processes) for {len(records) - 1} run(s)" in pools
    assert "1 processes" not in md
    row = next(x for x in md.splitlines() if x.startswith(f"| `{one}` |"))
    assert "| local, 1 proc. |" in row



def test_tuning_text_names_edge_winners_and_what_is_not_tuned(report):
    _, md = report
    tuning = md[md.index("## Tuning pass"):md.index("## Deviations")]
    assert "none of the compared learners" not in tuning and "random first generation anyway" not in tuning
    assert "it is also one of the grid's methods, `random`" in tuning
    assert "CMA-ES (population 11) would have told 0 generations" in tuning  # 4 tuning evaluations here
    # the fixture's last candidate of each controller wins (held-out 1 + k/10): on the edge of its grid
    assert "sits on the edge of its tuning grid" in tuning
    assert "the Fourier number of harmonics (2" in tuning


def test_compute_line_and_headline_say_how_their_counts_are_made(report):
    _, md = report
    headline = next(x for x in md.splitlines() if "40 generations" in x and "12 hours" in x)
    assert "40 × 36 = 1440 evaluations" in headline



def test_the_header_says_which_files_are_inputs_and_which_outputs(report):
    _, md = report
    head = md.split("## ", 2)[0]
    inputs, outputs = head.split("The same command also writes its outputs")
    assert "`experiments/evaluations.jsonl.gz`, `experiments/runs.json`, `experiments/held-out.jsonl`." in inputs
    assert "tuning-pass.json" not in inputs and "curves" not in inputs
    assert "`experiments/tuning-pass.json`" in outputs and "`experiments/curves-*.png`" in outputs


def test_the_trial_count_note_names_the_unfinished_evaluations_statuses(data_dir, tmp_path):
    path = data_dir / dataset.EVALUATIONS
    rows = list(dataset.read_jsonl_gz(path))
    row = next(r for r in rows if r["kind"] == "grid")
    row["status"], row["fitness"] = "cancelled", None  # cancelled with two of its trials done
    row["trials"][2]["fitness"] = None
    dataset.write_jsonl_gz(path, rows)
    md = write_report(data_dir, tmp_path / "r.md", CONFIG, TUNING, plots=False).read_text()
    assert ("besides the 3 trials of each done evaluation, the trials include 2 trial(s) of 1 cancelled "
            "evaluation(s) at export, so they are not 3 × the evaluations") in md
    assert "still unfinished at export" not in md


def test_the_speed_goal_drops_so_far_once_the_grid_is_complete(report, data_dir, tmp_path, monkeypatch):
    from modgait.experiment.report import verdicts

    _, md = report
    assert "**not met** by the grid so far:" in md  # the fixture's grid is not complete
    monkeypatch.setattr(verdicts, "grid_complete", lambda data: True)
    md = write_report(data_dir, tmp_path / "r.md", CONFIG, TUNING, plots=False).read_text()
    assert "**not met** by the grid: the fastest cell" in md and "by the grid so far" not in md


def test_the_baseline_in_our_family_is_said_and_the_ties_rule_is_the_pooled_one(report):
    _, md = report
    assert "`random` is not a learning variant but the baseline" in md and "(m = 2)" in md
    assert "when no two of the pooled values are equal (a tie within one sample counts too)" in md
    assert "share no value" not in md


def test_the_report_says_which_motor_its_numbers_assume():
    from types import SimpleNamespace

    from modgait.experiment.report.render import motor

    loco = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}
    stored = SimpleNamespace(runs=[SimpleNamespace(problem=loco)])  # as stored before the envelope servo
    assert motor(stored).startswith('Every run here simulates the idealised motor (`sim.servo: "position"`')
    both = SimpleNamespace(runs=[SimpleNamespace(problem=loco),
                                 SimpleNamespace(problem={**loco, "sim": {"servo": "envelope"}})])
    assert "torque-speed envelope" in motor(both) and "idealised motor" in motor(both)
