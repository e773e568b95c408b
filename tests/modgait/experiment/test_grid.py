import pytest

from modgait.experiment.grid import BASE_METHODS, METHODS, Cell, GridConfig, cells
from sim.problem import parse_problem
from taskmanager.optimisers import make_optimiser


def test_default_grid_is_controllers_x_methods_x_seeds_with_unique_stable_names():
    config = GridConfig(seeds=(0, 1))
    grid = cells(config)
    assert len(grid) == 3 * 4 * 2
    names = [c.name for c in grid]
    assert len(set(names)) == len(names)
    assert names == [c.name for c in cells(GridConfig(seeds=(0, 1)))]
    assert grid[0].name == "cmp-quadruped-fourier-ga-s0-b300-d10-t3"
    # seed-major: every cell's seed 0 comes before any seed 1
    assert {c.seed for c in grid[:12]} == {0}


def test_name_encodes_everything_that_changes_a_result():
    a = Cell("cpg", "ga", 0, 300, 10.0, 3, "quadruped")
    for other in (Cell("cpg", "ga", 1, 300, 10.0, 3, "quadruped"), Cell("cpg", "ga", 0, 301, 10.0, 3, "quadruped"),
                  Cell("cpg", "ga", 0, 300, 7.5, 3, "quadruped"), Cell("cpg", "ga", 0, 300, 10.0, 1, "quadruped"),
                  Cell("lsm", "ga", 0, 300, 10.0, 3, "quadruped"), Cell("cpg", "ga-report", 0, 300, 10.0, 3, "quadruped")):
        assert other.name != a.name
    assert Cell("cpg", "ga", 0, 300, 7.5, 3, "quadruped").name.endswith("-d7p5-t3")


def test_push_variants_are_added_on_the_cpg_only():
    grid = cells(GridConfig(seeds=(0,), push_methods=("ga-report", "cma-es-tuned")))
    extra = grid[12:]
    assert [(c.controller, c.method) for c in extra] == [("cpg", "ga-report"), ("cpg", "cma-es-tuned")]


def test_every_spec_is_a_valid_run_with_valid_options():
    for cell in cells(GridConfig(seeds=(0,), push_methods=("ga-report", "cma-es-tuned"))):
        spec = cell.spec()
        problem = parse_problem(spec["problem"])
        assert problem.model_dump(mode="json")["sim"]["duration_s"] == 10.0
        assert spec["budget"]["max_evaluations"] == 300 and spec["trials"] == 3 and spec["aggregate"] == "min"
        assert spec["seed"] == 0 and spec["name"] == cell.name
        make_optimiser(spec["algorithm"]["name"], problem.dimension, 0, spec["algorithm"]["options"])
    assert set(BASE_METHODS) <= set(METHODS)


@pytest.mark.parametrize("kw", [{"controllers": ("snake",)}, {"methods": ("pso",)}, {"budget": 0},
                                {"seeds": ()}, {"duration_s": 0.0}])
def test_bad_grids_are_refused(kw):
    with pytest.raises(ValueError):
        GridConfig(**kw)


def test_long_push_cells_run_at_their_own_budget_and_are_labelled_with_it():
    from modgait.experiment.grid import label

    config = GridConfig(seeds=(0,), budget=250, push_methods=("ga-report",),
                        long_push=(720, ("ga-report", "cma-es"), (0, 1)))
    grid = cells(config)
    long = [c for c in grid if c.budget == 720]
    assert [(c.method, c.seed) for c in long] == [("ga-report", 0), ("cma-es", 0), ("ga-report", 1), ("cma-es", 1)]
    assert all(c.controller == "cpg" and c.name.endswith("-b720-d10-t3") for c in long)
    assert label(long[1], config) == "cma-es@720" and label(grid[0], config) == "ga"
    # the grid's own cells keep their names whatever push settings are added
    assert [c.name for c in grid[:12]] == [c.name for c in cells(GridConfig(seeds=(0,), budget=250))]
