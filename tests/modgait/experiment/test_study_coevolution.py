"""Co-evolution in a study file: a co-evolution cell (one umbrella run, as `modgait coevolve`
makes it) beside a fixed-body cell at the same budget, through a live server and a worker,
reused by a rerun, exported with its body runs and reported per arm."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from modgait.protocol.client import ApiClient
from modgait.sim.problem import parse_problem

from modgait.cli import main
from modgait.experiment import dataset
from modgait.experiment.aggregate import body_lengths_per_s
from modgait.experiment.audit import audit, replay
from modgait.experiment.coevolution_report import Arm, target_lines
from modgait.experiment.execute import runs_by_name
from modgait.experiment.study import StudyError, load_study

SHORT = {"duration_s": 0.3, "settle_max_s": 0.0}
# one co-evolution of 2 bodies (1 random, then 1 child) of 4 evaluations each, against CMA-ES on
# the quadruped at the same 8 evaluations; one 0.3 s trial per evaluation, held out on flat ground
COEVOLUTION = {
    "name": "coevo",
    "problems": {
        "evolved": {"robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}, "sim": SHORT},
        "quadruped": {"robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}, "sim": SHORT},
    },
    "methods": {
        "map-elites": {"coevolve": {"loop": "map-elites", "inner_budget": 4, "lamarckian": True,
                                    "inner_options": {"popsize": 4},
                                    "loop_options": {"initial_size": 1, "batch_size": 1, "bins": [4, 4],
                                                     "max_modules": 5, "max_dofs": 2}},
                       "problems": ["evolved"]},
        "cma-es": {"algorithm": "cma-es", "options": {"popsize": 4}, "problems": ["quadruped"]},
    },
    "seeds": [0],
    "budgets": [8],
    "trials": 1,
    "held_out": {"flat": {"sim": {"terrain": "flat"}}},
}


def invoke(*args: str):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def _write(path: Path, study: dict) -> Path:
    path.write_text(json.dumps(study))
    return path


def _trials_on(url: str) -> dict[str, list[tuple[int, str | None]]]:
    with ApiClient(url) as client:
        return {ev["id"]: [(t["trial"], t.get("finished_at")) for t in ev.get("trials") or []]
                for run in client.iter_runs() for ev in client.iter_evaluations(run["id"])}


def test_a_coevolution_cell_runs_beside_a_fixed_body_cell_and_a_rerun_reuses_both(robot_server, tmp_path):
    from modgait.taskmanager.coevolution.driver import CoevolutionDriver, create_coevolution

    server = robot_server
    path = _write(tmp_path / "coevo.json", COEVOLUTION)
    cell = next(c for c in load_study(path).cells() if c.coevolution is not None)
    with ApiClient(server) as client:  # what a task manager killed after the first outer generation leaves
        crashed = create_coevolution(client, cell.problem(), cell.coevolution, seed=cell.seed, trials=1,
                                     name=cell.name)

        def crash(report):
            raise KeyboardInterrupt

        with pytest.raises(KeyboardInterrupt):
            CoevolutionDriver(client, crashed["id"], wait_s=0.5, on_generation=crash).drive()
    first = invoke("experiment", "run", str(path), "--server", server, "-j", "2")
    assert first.exit_code == 0, first.output
    assert first.output.count(" resumed ") == 1 and first.output.count(" created ") == 1, first.output
    assert first.output.count("held-out flat ") == 2, first.output
    with ApiClient(server) as client:
        runs = {r["name"]: r for r in client.iter_runs() if not r.get("validates")}
        umbrella = runs["coevo-evolved-map-elites-s0-b8-t1"]
        from modgait.taskmanager.coevolution.driver import read_document

        document = read_document(client, umbrella["id"])
        best_body = max(document["told"], key=lambda t: t["fitness"])["run_id"]
        validated = {v["id"]: v for v in client.validations(best_body)}
    assert umbrella["id"] == crashed["id"]  # resumed, not made again
    assert umbrella["status"] == "finished" and umbrella["budget"]["max_evaluations"] == 8
    assert document["config"]["budget"] == 8 and document["evaluations"] == 8  # the cell's budget, all of it
    assert len(document["told"]) == 2 and runs["coevo-quadruped-cma-es-s0-b8-t1"]["status"] == "finished"
    assert len(validated) == 1  # the study's flat ground is the body's own problem: the driver's validation
    stored = _trials_on(server)

    again = invoke("experiment", "run", str(path), "--server", server)
    assert again.exit_code == 0 and again.output.count(" reused ") == 2, again.output
    assert "(0 driven now)" in again.output and _trials_on(server) == stored

    exported = invoke("experiment", "export", str(path), "--server", server)
    assert exported.exit_code == 0, exported.output
    assert "held-out records for 2 runs" in exported.output and _trials_on(server) == stored
    data = tmp_path / "coevo"
    metas = {m["run"]: m for m in json.loads((data / dataset.RUNS).read_text())["runs"]}
    kinds = sorted(m["kind"] for m in metas.values())
    assert kinds == ["body", "body", "study", "umbrella"]
    record = metas[cell.name]
    told = {f"{cell.name}/g{t['generation']}/b{t['index']}": t for t in document["told"]}
    best_name = next(name for name, t in told.items() if t["run_id"] == best_body)
    assert record["coevolution"]["best_body"] == best_name and record["coevolution"]["evaluations"] == 8
    assert all(metas[name]["umbrella"] == cell.name and metas[name]["run_id"] == t["run_id"] for name, t in told.items())
    loaded = {r.name: r for r in dataset.load(data)}
    assert {loaded[name].kind for name in told} == {"body"} and all(loaded[name].done == 4 for name in told)
    (validation,) = validated.values()
    assert loaded[best_name].held_out["grounds"]["flat"]["scores"] == validation["vectors"][0]["scores"]
    assert loaded[best_name].best_params == validation["vectors"][0]["params"]

    # the body runs' rows are what sim.evaluate gives, and what their CMA-ES (a Lamarckian child's x0
    # included) asks when told the stored fitnesses: the export keeps each body run's own settings
    checked = audit(data, sample=0, per_run=1)
    assert checked.ok and len(checked.checked) == 3, checked.mismatches  # one trial of each run
    replayed = replay(data)
    assert len(replayed) == 3 and all(r.ok for r in replayed), replayed

    page = invoke("experiment", "report", str(path))
    assert page.exit_code == 0, page.output
    text = (data / "results.md").read_text()
    metres = sum(validation["vectors"][0]["scores"]) / 3
    modules = len(parse_problem(loaded[best_name].problem).layout.modules)
    row = (f"| map-elites on evolved, 8 evaluations | co-evolved (map-elites) | 5 | s0 {modules} | 1 of 1 | 8 "
           f"| {metres / 0.3:.3f} | — | {body_lengths_per_s(loaded[best_name].problem, metres):.3f} | — |")
    assert row in text, text
    assert "| cma-es on quadruped, 8 evaluations | fixed | 11 | s0 11 | 1 of 1 | 8 |" in text
    assert "**Target** (a co-evolved body at least 15 % faster held out than the best fixed body" in text
    assert "not met: " in text and "fewer than 2 seeds" in text  # one seed: no interval, so no claim

    # the same name with another outer loop's settings is not that co-evolution
    changed = _write(tmp_path / "changed.json", _coevolve(lamarckian=False))
    (changed_cell,) = [c for c in load_study(changed).cells() if c.coevolution is not None]
    assert changed_cell.name == cell.name
    with ApiClient(server) as client:
        assert runs_by_name(client, [changed_cell]) == {}
        assert runs_by_name(client, [cell])[cell.name]["id"] == crashed["id"]


ME = COEVOLUTION["methods"]["map-elites"]


def _coevolve(**change) -> dict:
    return {**COEVOLUTION, "methods": {**COEVOLUTION["methods"], "map-elites": {**ME, "coevolve": {**ME["coevolve"], **change}}}}


@pytest.mark.parametrize(("study", "message"), [
    (_coevolve(loop="cma-me"), r"methods\.map-elites\.coevolve\.loop: Input should be 'map-elites' or 'body-ga'"),
    (_coevolve(inner_budget=0), r"methods\.map-elites\.coevolve\.inner_budget: Input should be greater"),
    (_coevolve(inner_budget=3), r"'map-elites': coevolve\.inner_budget: 3 is smaller than one CMA-ES generation"),
    (_coevolve(turbo=True), r"methods\.map-elites\.coevolve\.turbo: Extra inputs"),
    (_coevolve(loop_options={"bins": [4, 4], "max_modules": 99}), r"coevolve\.loop options: max_modules"),
    (_coevolve(inner_options={"x0": [0.0]}), r"coevolve\.inner_options\.x0: set by the driver"),
    (_coevolve(inner_options={"turbo": 1}), r"coevolve\.inner_options: .*turbo"),
    ({**COEVOLUTION, "budgets": [3]}, r"'map-elites': budget: 3 evaluations do not cover the first generation"),
    ({**COEVOLUTION, "methods": {"map-elites": {**ME, "algorithm": "cma-es"}}},
     r"methods\.map-elites: .*algorithm: a co-evolution method has none"),
    ({**COEVOLUTION, "methods": {"map-elites": {**ME, "options": {"popsize": 4}}}},
     r"options: a co-evolution method has none .*coevolve\.inner_options"),
    ({**COEVOLUTION, "problems": {"evolved": {"kind": "benchmark", "function": "sphere", "dimension": 4}},
      "methods": {"map-elites": {k: v for k, v in ME.items() if k != "problems"}}},
     r"coevolve\.problem: co-evolution needs a locomotion problem"),
])
def test_bad_coevolution_keys_are_refused_naming_the_field(tmp_path, study, message):
    with pytest.raises(StudyError, match=message):
        load_study(_write(tmp_path / "s.json", study))


def _arm(label: str, coevolved: bool, metres: list[float]) -> Arm:
    """An arm of runs held out on flat ground at these distances (1 s trials: m = m/s)."""
    runs = [dataset.Run(f"{label}-s{k}", "study", "cpg", label, "study", k, 4, "quadruped", "", {},
                        {"kind": "locomotion", "sim": {"duration_s": 1.0}}, {}, 1, fitness=[m], params=[[0.0]],
                        meta={"status": "finished"}, held_out={"grounds": {"flat": {"scores": [m, m, m]}}})
            for k, m in enumerate(metres)]
    return Arm(label, coevolved, 11, seeds=list(range(len(metres))), runs=runs, evaluations=[4] * len(metres))


@pytest.mark.parametrize(("coevolved", "verdict"), [
    ([1.00, 1.02, 1.01], "met: "),  # clear of 1.15 x the fixed interval's high end
    ([0.58, 0.59, 0.60], "not met: "),  # 15 % faster on the means, not from the intervals
    ([0.30, 1.00, 0.70], "not met: "),  # 31 % faster on the means, an interval too wide to claim it
])
def test_the_target_is_met_only_from_the_intervals_never_from_the_means(coevolved, verdict):
    fixed = [_arm("spider", False, [0.30, 0.31, 0.29]), _arm("quadruped", False, [0.50, 0.51, 0.52])]
    lines = target_lines([_arm("map-elites", True, coevolved), *fixed], "flat")
    assert lines[1].startswith(verdict) and "against the best fixed, quadruped" in lines[2]
    assert all(len(line) <= 200 for line in lines)


def test_the_committed_study_gives_every_arm_the_same_evaluations_and_module_budget():
    from modgait.taskmanager.coevolution.config import make_loop

    study = load_study(Path(__file__).resolve().parents[3] / "experiments" / "coevolution.toml")
    cells = study.cells()
    assert len(cells) == 5 * 3 and {c.seed for c in cells} == {20, 21, 22} and {c.budget for c in cells} == {4000}
    assert {(c.problem()["sim"]["servo"], c.problem()["sim"]["duration_s"], c.trials) for c in cells} == {
        ("envelope", 20.0, 3)}
    fixed = {c.tag: len(parse_problem(c.problem()).layout.modules) for c in cells if c.coevolution is None}
    assert fixed == {"quadruped": 11, "gecko": 13, "spider": 17}
    for cell in (c for c in cells if c.coevolution is not None):
        config = cell.coevolution
        loop = make_loop(config, cell.seed)
        assert loop.limits.max_modules == max(fixed.values())  # equal module budget: the largest fixed body's
        used = 0
        while used + len(bodies := loop.ask()) * config.inner_budget <= config.budget:  # the driver's stop rule
            used += len(bodies) * config.inner_budget
            loop.tell(bodies, [float(k) for k in range(len(bodies))], [None] * len(bodies))
        assert used == 4000, cell.name  # its bodies use the whole budget, as the fixed bodies' runs do
