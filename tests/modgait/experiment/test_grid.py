import pytest
from modgait.sim.problem import parse_problem
from modgait.taskmanager.optimisers import make_optimiser

from modgait.experiment.grid import (
    BUDGETS,
    GRID_SEEDS,
    METHODS,
    TUNING_CANDIDATES,
    TUNING_SEEDS,
    Cell,
    GridConfig,
    TuningConfig,
    cells,
    generations_budget,
    headline_cell,
    tuning_cells,
)


def test_default_grid_runs_every_method_on_one_problem_per_controller():
    config = GridConfig(duration_s=20.0)
    grid = cells(config)
    assert grid[0] == headline_cell(config)  # the headline run first
    main = [c for c in grid if not c.tag]
    assert len(main) == 3 * len(METHODS) * len(GRID_SEEDS) and len(GRID_SEEDS) >= 5
    names = [c.name for c in grid]
    assert len(set(names)) == len(names)
    for controller in ("cpg", "fourier", "lsm"):
        mine = [c for c in main if c.controller == controller]
        # same problem and budget for every method of a controller: no per-method settings
        assert len({str(parse_problem(c.problem()).model_dump(mode="json")) for c in mine}) == 1
        assert {c.budget for c in mine} == {BUDGETS[controller]}
    assert BUDGETS["cpg"] == 720 and BUDGETS["fourier"] >= 400 and BUDGETS["lsm"] >= 400


def test_cells_run_the_report_methods_first_over_all_seeds():
    grid = [c for c in cells(GridConfig(duration_s=20.0, seeds=(0, 1))) if not c.tag]
    assert [(c.controller, c.method, c.seed) for c in grid[:4]] == [
        ("cpg", "ga-report", 0), ("cpg", "nm-report", 0), ("cpg", "ga-report", 1), ("cpg", "nm-report", 1)]
    assert grid[0].name == "cmp-quadruped-cpg-ga-report-s0-b720-d20-t3"


def test_the_report_methods_are_the_reports_and_labelled_so():
    assert METHODS["ga-report"].origin == "report" and METHODS["nm-report"].origin == "report"
    assert METHODS["ga-report"].options == {"min_sigma": 0.0, "elitism": 0}
    assert METHODS["nm-report"].options == {"speculative": False}
    assert METHODS["nm-spec"].options == {"speculative": True}
    assert {k for k, m in METHODS.items() if m.origin == "ours"} == {"cma-es", "ga-floor", "nm-spec", "random"}
    assert METHODS["ga-report"].unspecified and METHODS["nm-report"].unspecified


def test_headline_is_40_generations_of_the_report_ga():
    config = GridConfig(duration_s=20.0)
    cell = headline_cell(config)
    assert cell.method == "ga-report" and cell.controller == "cpg" and cell.tag == "40gen"
    # 12 CPG parameters: population 48, then 24 children per generation
    assert cell.budget == generations_budget(cell.problem(), "ga-report", 40) == 48 + 39 * 24
    assert "-cpg-40gen-ga-report-s0-b984-" in cell.name


def test_name_encodes_everything_that_changes_a_result():
    a = Cell("cpg", "ga-report", 0, 300, 10.0, 3, "quadruped")
    for other in (Cell("cpg", "ga-report", 1, 300, 10.0, 3, "quadruped"),
                  Cell("cpg", "ga-report", 0, 301, 10.0, 3, "quadruped"),
                  Cell("cpg", "ga-report", 0, 300, 7.5, 3, "quadruped"),
                  Cell("cpg", "ga-report", 0, 300, 10.0, 1, "quadruped"),
                  Cell("lsm", "ga-report", 0, 300, 10.0, 3, "quadruped"),
                  Cell("cpg", "nm-report", 0, 300, 10.0, 3, "quadruped"),
                  Cell("cpg", "ga-report", 0, 300, 10.0, 3, "quadruped", tag="x")):
        assert other.name != a.name
    assert Cell("cpg", "ga-report", 0, 300, 7.5, 3, "quadruped").name.endswith("-d7p5-t3")


def test_every_spec_is_a_valid_run_with_valid_options():
    for cell in cells(GridConfig(seeds=(0,), duration_s=20.0)) + tuning_cells(TuningConfig(seeds=(100,))):
        spec = cell.spec()
        problem = parse_problem(spec["problem"])
        assert spec["trials"] == 3 and spec["aggregate"] == "min" and spec["name"] == cell.name
        make_optimiser(spec["algorithm"]["name"], problem.dimension, 0, spec["algorithm"]["options"])


def test_tuning_gives_every_controller_the_same_effort_on_other_seeds():
    config = TuningConfig(duration_s=20.0)
    grid = tuning_cells(config)
    assert not set(TUNING_SEEDS) & set(GRID_SEEDS)
    for controller, candidates in TUNING_CANDIDATES.items():
        mine = [c for c in grid if c.controller == controller]
        assert len(candidates) == 4 and len(mine) == 4 * len(TUNING_SEEDS)
        assert {c.budget for c in mine} == {config.budget} and {c.method for c in mine} == {"random"}
        # a candidate's settings are in its problem
        for c in mine:
            assert parse_problem(c.problem()).controller.model_dump() | dict(c.settings) == \
                parse_problem(c.problem()).controller.model_dump()
    with pytest.raises(ValueError, match="grid seeds"):
        TuningConfig(seeds=(0, 100))


@pytest.mark.parametrize("kw", [{"controllers": ("snake",)}, {"methods": ("pso",)}, {"budgets": (("cpg", 0),)},
                                {"seeds": ()}, {"duration_s": 0.0}])
def test_bad_grids_are_refused(kw):
    with pytest.raises(ValueError):
        GridConfig(**kw)


def test_the_720_cell_of_the_report_ga_is_the_headline_runs_prefix():
    from modgait.experiment.grid import prefix_cell, split_prefix_runs

    config = GridConfig(duration_s=20.0)
    cell = prefix_cell(config)
    assert (cell.controller, cell.method, cell.seed, cell.budget, cell.tag) == ("cpg", "ga-report", 0, 720, "")
    assert cell in cells(config) and cell not in cells(config, runnable=True)
    assert prefix_cell(GridConfig(duration_s=20.0, budgets=(("cpg", 700),))) is None  # not a generation boundary
    bare = GridConfig(duration_s=20.0, headline=False)  # a grid run without its headline run
    assert prefix_cell(bare) == cell
    assert cell in cells(bare, runnable=True)  # no headline run to take its evaluations from
    assert cell not in cells(bare, runnable=True, headline_finished=True)
    assert headline_cell(bare) not in cells(bare, runnable=True, headline_finished=True)
    head = headline_cell(config)

    def headline_rows(n: int) -> list[dict]:
        return [{"run": head.name, "kind": "headline", "tag": head.tag, "problem": head.problem(), "robot": "quadruped",
                 "trials_per_evaluation": 3, "index": k, "params": [float(k)], "fitness": float(k % 700),
                 "trials": [{"seed": k, "fitness": float(k)}]} for k in range(n)]

    rows, metas = split_prefix_runs(headline_rows(800), [{"run": head.name, "status": "running"}])
    derived = [r for r in rows if r["run"] == cell.name]
    assert len(derived) == 720 and max(r["fitness"] for r in derived) == 699.0
    assert {m["run"]: m for m in metas}[cell.name]["status"] == "finished"
    assert {r["derived_from"] for r in derived} == {head.name}
    rows, _ = split_prefix_runs(headline_rows(719), [{"run": head.name, "status": "running"}])
    assert {r["run"] for r in rows} == {head.name}  # the headline has not got that far yet


def test_other_bodies_run_last_on_the_cpg_at_its_budget():
    grid = cells(GridConfig(duration_s=20.0, seeds=(0, 1), robots=("snake", "hexapod")))
    tail = grid[-4:]
    assert [(c.robot, c.seed) for c in tail] == [("snake", 0), ("snake", 1), ("hexapod", 0), ("hexapod", 1)]
    assert {(c.controller, c.method, c.budget) for c in tail} == {("cpg", "cma-es", 720)}
    assert len({c.name for c in grid}) == len(grid)
