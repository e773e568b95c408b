"""The Setup section's pieces: each controller's stored problem forms, and the values an
optimiser used for options stored as null."""

from modgait.sim.problem import parse_problem

from modgait.experiment import dataset
from modgait.experiment.grid import GridConfig, cells
from modgait.experiment.report.problem_setup import problem_lines, used_values


def test_stored_problem_forms_and_null_options_are_resolved():
    problem = parse_problem(cells(GridConfig(controllers=("cpg",), methods=("ga-report",), seeds=(0,)))[0].problem()).model_dump(mode="json")
    bare = {k: v for k, v in problem.items() if k != "objective"}

    def run(p):
        return dataset.Run("r", "grid", "cpg", "ga-report", "report", 0, 4, "quadruped", "", {}, p, {}, 3)

    [line] = problem_lines("cpg", [run(bare), run(bare), run(problem)])
    assert line.startswith('  - cpg: `{"controller": ') and '"kind": "locomotion"' in line and '"robot": ' in line
    assert 'stored in 2 forms (2 run(s) as printed; 1 run(s) with `objective` {"name": "distance"' in line
    assert "the same problem once parsed" in line
    other = dict(problem, objective={"name": "distance-per-joule", "options": {}})
    assert "**different problems**" in problem_lines("cpg", [run(problem), run(other)])[0]
    used = used_values("ga", {"population_size": None, "neighbours": None, "elitism": 0}, {"cpg": 12, "lsm": 20})
    assert "neighbours 13 (cpg, n = 12), 21 (lsm, n = 20); population_size 48 (cpg, n = 12), 80 (lsm, n = 20)" in used
    assert "popsize 11 (cpg, n = 12)" in used_values("cma-es", {"popsize": None}, {"cpg": 12})
    assert "max_restarts no limit" in used_values("nelder-mead", {"max_restarts": None}, {"cpg": 12})
