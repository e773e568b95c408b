"""Studies as data: a study file's cells run through a real server and workers (pybullet,
1 s trials), a second invocation simulates nothing, and the page comes from the export."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from modgait.protocol.client import ApiClient
from modgait.sim import evaluate

from modgait.cli import main
from modgait.experiment import dataset
from modgait.experiment.audit import audit, stored_trials
from modgait.experiment.study import StudyError, load_study

# 2 cells x 1 seed: plain CMA-ES and the two-descent recipe with shorter descents (its
# maxfevals given explicitly wins), 2 generations of 2 evaluations of one 1 s trial each
TINY = {
    "name": "tiny",
    "description": "A tiny study for the tests.",
    "problems": {"quad": {"robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
                          "sim": {"duration_s": 1.0, "settle_max_s": 0.5}}},
    "methods": {"cma": {"algorithm": "cma-es", "options": {"popsize": 2}},
                "two": {"recipe": "cma-es-two-descents", "options": {"popsize": 2, "maxfevals": 2}}},
    "seeds": [0],
    "budgets": [4],
    "trials": 1,
}


def invoke(*args: str):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def _trials_on(url: str) -> dict[str, list[tuple[int, str | None]]]:
    """Every stored trial of every run: (trial, finished_at) by evaluation id."""
    with ApiClient(url) as client:
        return {ev["id"]: [(t["trial"], t.get("finished_at")) for t in ev.get("trials") or []]
                for run in client.iter_runs() for ev in client.iter_evaluations(run["id"])}


def test_study_runs_through_workers_reuses_its_runs_and_reports_from_the_export(robot_server, tmp_path):
    server = robot_server
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(TINY))
    first = invoke("experiment", "run", str(path), "--server", server, "-j", "2")
    assert first.exit_code == 0, first.output
    assert first.output.count(" created ") == 2 and "study tiny done" in first.output
    with ApiClient(server) as client:
        runs = {r["name"]: r for r in client.iter_runs()}
    assert {n for n, r in runs.items() if not r.get("validates")} == {"tiny-quad-cma-s0-b4-t1", "tiny-quad-two-s0-b4-t1"}
    two = runs["tiny-quad-two-s0-b4-t1"]
    assert two["status"] == "finished" and two["algorithm"]["options"]["max_restarts"] == 1  # the recipe's
    assert two["algorithm"]["options"]["maxfevals"] == 2  # the study's explicit option won
    stored = _trials_on(server)
    # 2 runs x 4 evaluations, and each run's best held out on its own problem: 3 evaluations of 1 trial
    assert len(stored) == 8 + 2 * 3 and first.output.count("held-out own ") == 2

    again = invoke("experiment", "run", str(path), "--server", server)
    assert again.exit_code == 0, again.output
    assert again.output.count(" reused ") == 2 and "(0 driven now)" in again.output
    assert _trials_on(server) == stored  # not one trial simulated again

    exported = invoke("experiment", "export", str(path), "--server", server)
    assert exported.exit_code == 0, exported.output
    assert _trials_on(server) == stored  # the held-out scores are read, not simulated
    data = tmp_path / "tiny"  # beside the study file, named after it
    assert {p.name for p in data.iterdir()} >= {"study.json", dataset.EVALUATIONS, dataset.RUNS, dataset.HELD_OUT}
    assert {m["kind"] for m in json.loads((data / dataset.RUNS).read_text())["runs"]} == {"study"}
    assert all(r.held_out_mean is not None for r in dataset.load(data))
    checked = audit(data, sample=0, per_run=1)  # what the workers stored is what sim.evaluate gives
    assert checked.ok and len(checked.checked) == 2, checked.mismatches

    page = invoke("experiment", "report", str(path))
    assert page.exit_code == 0, page.output
    text = (data / "results.md").read_text()
    assert text.startswith("# Study tiny\n") and "| quad | 4 | two | 1 of 1 |" in text
    assert f"modgait experiment report {path.name}" in text and str(tmp_path) not in text
    path.unlink()  # the page needs the export alone ... (a study file to name the folder)
    (tmp_path / "tiny.json").write_text(json.dumps(TINY))
    (data / "results.md").unlink()
    assert invoke("experiment", "report", str(tmp_path / "tiny.json")).exit_code == 0
    assert (data / "results.md").read_text() == text  # the same files, the same page


SPHERE = dict(TINY, problems={"sphere": {"kind": "benchmark", "function": "sphere", "dimension": 4}},
              budgets=[6])


def test_an_interrupted_study_run_is_resumed_and_a_changed_method_gets_a_new_run(make_client, tmp_path):
    from modgait.taskmanager.optimisers import make_optimiser

    from modgait.experiment.execute import GridExecutor

    cma, two = load_study(_write(tmp_path / "s.json", SPHERE)).cells()
    with make_client() as client:  # what a task manager killed after its first generation leaves
        run = client.create_run(cma.spec())
        batch = make_optimiser("cma-es", 4, 0, cma.options).ask()
        first = client.post_evaluations(run["id"], 0, "g0", [v.tolist() for v in batch])
    outcomes = GridExecutor(make_client).run([cma, two])
    assert [o.action for o in outcomes] == ["resumed", "created"] and outcomes[0].run_id == run["id"]
    with make_client() as client:
        evaluations = list(client.iter_evaluations(run["id"]))
    assert len(evaluations) == 6 and [e["id"] for e in evaluations[:2]] == first  # nothing evaluated twice
    changed = dict(SPHERE, methods={**SPHERE["methods"], "cma": {"algorithm": "cma-es", "options": {"popsize": 6}}})
    cma6, two_again = load_study(_write(tmp_path / "t.json", changed)).cells()
    assert cma6.name == cma.name
    again = GridExecutor(make_client).run([cma6, two_again])
    assert [o.action for o in again] == ["created", "reused"]  # same name, other options: not that run
    assert again[0].run_id != run["id"]


@pytest.mark.parametrize(("change", "message"), [
    ({"seeds": []}, "seeds"),
    ({"methods": {"x": {}}}, "algorithm or a recipe"),
    ({"methods": {"x": {"recipe": "nope"}}}, "unknown recipe 'nope'"),
    ({"methods": {"x": {"algorithm": "cma-es", "options": {"turbo": 1}}}}, "turbo"),
    ({"methods": {"x": {"recipe": "fast-gait"}}, "problems": {"f": {"controller": {"type": "fourier"}}}},
     "fourier controller"),
    ({"problems": {"Bad Name": {}}}, "problems"),
    ({"budgets": None, "methods": {"x": {"algorithm": "random"}}}, "no budget"),
    ({"problems": {"p": {"controller": {"type": "cpg", "gain": 1}}}}, "gain"),
    ({"extra": 1}, "extra"),
    ({"methods": {"x": {"algorithm": "random", "budgets": [0]}}}, r"methods\.x\.budgets\.0"),
    ({"methods": {"x": {"algorithm": "random", "budgets": [4, 4]}}}, r"methods\.x\.budgets repeat"),
    ({"methods": {"x": {"algorithm": "random", "problems": ["nope"]}}}, r"methods\.x\.problems: 'nope' is none"),
    ({"methods": {"x": {"algorithm": "random", "runs_on": ["quad"]}}}, r"methods\.x\.runs_on: Extra inputs"),
    ({"cells": {"nope": {"methods": ["cma"]}}}, r"cells\.nope: 'nope' is none of the study's problems"),
    ({"cells": {"quad": {"methods": ["nope"]}}}, r"cells\.quad\.methods: 'nope' is none"),
    ({"cells": {"quad": {"budgets": [99]}}}, r"cells\.quad\.budgets: no method of it runs at \[99\]"),
    ({"cells": {"quad": {"seeds": [0]}}}, r"cells\.quad\.seeds: Extra inputs"),
    ({"problems": {**TINY["problems"], "other": TINY["problems"]["quad"]},
      "methods": {"cma": {"algorithm": "cma-es", "problems": ["quad"]}}}, r"problems\.other: no method runs on it"),
    ({"held_out": {}}, "held_out"),
    ({"held_out": {"Rough": {}}}, "held_out"),
    ({"held_out": {"rough": {"sim": {"terrain": {"type": "rough", "height_m": -1}}}}},
     r"held_out\.rough: on problem 'quad': .*sim\.terrain\.height_m"),
    ({"held_out": {"ice": {"sim": {"friction": None}}}}, r"held_out\.ice: .*sim\.friction: null"),
    ({"held_out": {"wide": {"controller": {"shared_offset": True}}}}, r"held_out\.wide: .*dimension"),
])
def test_a_bad_study_is_refused_before_any_run_exists(tmp_path, change, message):
    with pytest.raises(StudyError, match=message):
        load_study(_write(tmp_path / "s.json", dict(TINY, **change)))


def test_toml_and_the_example_study(tmp_path):
    example = load_study(Path(__file__).resolve().parents[3] / "examples" / "studies" / "two-descents.toml")
    cells = example.cells()
    assert len(cells) == 10 and {c.budget for c in cells} == {2880}
    two = next(c for c in cells if c.method == "two-descents")
    assert (two.options["maxfevals"], two.options["max_restarts"]) == (1440, 1)
    controller = two.problem()["controller"]
    assert (controller["type"], controller["shared_offset"]) == ("cpg", True)
    # a study's problem is a new one: the defaults of new runs, written out as the server stores them
    assert two.problem()["sim"]["servo"] == "envelope"
    bad = tmp_path / "s.toml"
    bad.write_text("name = ")
    with pytest.raises(StudyError, match="not valid TOML"):
        load_study(bad)
    with pytest.raises(StudyError, match=".json or .toml"):
        load_study(_write(tmp_path / "s.yaml", TINY))


def test_grid_options_do_not_apply_to_a_study(tmp_path):
    path = _write(tmp_path / "tiny.json", TINY)
    out = CliRunner().invoke(main, ["experiment", "run", str(path), "--methods", "cma-es"])
    assert out.exit_code == 2 and "a study file declares its own" in out.output
    out = CliRunner().invoke(main, ["experiment", "report", str(path)])
    assert out.exit_code == 2 and "holds no exported study" in out.output


def _write(path: Path, study: dict) -> Path:
    path.write_text(json.dumps(study))
    return path


def test_options_that_fail_only_against_the_problem_are_refused_when_the_study_is_read(tmp_path):
    # an x0 of the wrong length or a GA elitism past its survivors passed the file check, and
    # `experiment run` then left runs on the server that failed at every rerun
    for method in ({"algorithm": "cma-es", "options": {"x0": [0.0, 0.0]}},
                   {"algorithm": "ga", "options": {"elitism": 100}}):
        study = {**TINY, "methods": {"bad": method}}
        with pytest.raises(StudyError, match="bad"):
            load_study(_write(tmp_path / "bad.json", study)).cells()


ROUGH = {"type": "rough", "height_m": 0.025}
QUAD_SHORT = {"robot": {"preset": "quadruped"}, "controller": {"type": "cpg", "shared_offset": True},
           "sim": {"duration_s": 0.5, "settle_max_s": 0.25}}
# 2 seeds x (CMA-ES on flat, CMA-ES on rough), 2 evaluations of one 0.5 s trial each; every run
# held out on flat and on rough ground (3 evaluations of 1 trial each)
GROUNDS = {
    "name": "grounds",
    "problems": {"flat": QUAD_SHORT, "rough": {**QUAD_SHORT, "sim": {**QUAD_SHORT["sim"], "terrain": ROUGH}}},
    "methods": {"cma": {"algorithm": "cma-es", "options": {"popsize": 2}}},
    "seeds": [0, 1],
    "budgets": [2],
    "trials": 1,
    "held_out": {"flat": {"sim": {"terrain": "flat"}}, "rough": {"sim": {"terrain": ROUGH}}},
}


def test_a_study_is_held_out_on_each_ground_by_the_workers_and_its_page_reads_them(robot_server, tmp_path):
    server = robot_server
    path = _write(tmp_path / "grounds.json", GROUNDS)
    first = invoke("experiment", "run", str(path), "--server", server, "-j", "2")
    assert first.exit_code == 0, first.output
    assert first.output.count(" created ") == 4 and first.output.count("held-out flat ") == 4
    stored = _trials_on(server)
    assert len(stored) == 4 * 2 + 4 * 2 * 3  # each run's 2 evaluations, then 3 held-out ones per ground
    with ApiClient(server) as client:
        runs = {r["name"]: r for r in client.iter_runs() if not r.get("validates")}
        by_ground = {}
        for name, run in runs.items():
            for v in client.validations(run["id"]):
                terrain = client.get_run(v["id"])["problem"]["sim"]["terrain"]
                by_ground[name, "flat" if terrain == "flat" else terrain["type"]] = v
    flat_run, rough_run = "grounds-flat-cma-s0-b2-t1", "grounds-rough-cma-s0-b2-t1"
    # the ground a run was trained on is its own problem: the validation `modgait validate` makes
    assert by_ground[flat_run, "flat"]["problem_patch"] == {} and by_ground[rough_run, "rough"]["problem_patch"] == {}
    assert by_ground[rough_run, "flat"]["problem_patch"] == {"sim": {"terrain": "flat"}}
    assert by_ground[flat_run, "rough"]["vectors"][0]["trial_seeds"] == by_ground[flat_run, "flat"]["vectors"][0]["trial_seeds"]

    again = invoke("experiment", "run", str(path), "--server", server)
    assert again.exit_code == 0 and again.output.count(" reused ") == 4, again.output
    assert _trials_on(server) == stored  # the stored validations are found, nothing simulated again

    exported = invoke("experiment", "export", str(path), "--server", server)
    assert exported.exit_code == 0 and "held-out records for 4 runs" in exported.output, exported.output
    assert _trials_on(server) == stored
    data = tmp_path / "grounds"
    records = {json.loads(line)["run"]: json.loads(line) for line in (data / dataset.HELD_OUT).read_text().splitlines()}
    for (name, ground), v in by_ground.items():
        assert records[name]["grounds"][ground]["scores"] == v["vectors"][0]["scores"]
        assert records[name]["grounds"][ground]["validation"] == v["id"]
    # the record's own-problem fields are the ground it was trained on, as the grid's records are
    assert records[rough_run]["scores"] == records[rough_run]["grounds"]["rough"]["scores"]
    assert records[flat_run]["scores"] == records[flat_run]["grounds"]["flat"]["scores"]
    # the audit lists the held-out trials on the patched grounds too, and each is what sim.evaluate
    # gives on the run's problem patched so (one per run re-simulated here, bit for bit)
    patched = [t for t in stored_trials(data) if " on rough trial " in t.where or " on flat trial " in t.where]
    assert len(patched) == 4 * 3
    for trial in patched[::3]:
        assert evaluate(trial.problem, trial.params, trial.seed).fitness == trial.fitness, trial.where
    bad = CliRunner().invoke(main, ["experiment", "export", str(path), "--server", server, "--procs", "2"])
    assert bad.exit_code == 2 and "simulates nothing" in bad.output

    assert invoke("experiment", "report", str(path)).exit_code == 0
    page = (data / "results.md").read_text()
    run = next(r for r in dataset.load(data) if r.name == rough_run)
    flat, rough = (sum(records[rough_run]["grounds"][g]["scores"]) / 3 for g in ("flat", "rough"))
    assert f"| {rough_run} | finished | 2 | {run.best:.2f} | {flat:.2f} | {rough:.2f} |" in page
    assert "## Retention on rough (rough / flat held-out speed, each run's)" in page
    assert flat <= 0 or "| rough | 2 | cma | 2 | " in page and f"s0 {100 * rough / flat:.1f} %" in page


def test_methods_and_problems_choose_their_cells_and_the_headline_keeps_its_run_names():
    headline = load_study(Path(__file__).resolve().parents[3] / "experiments" / "headline.toml")
    cells = headline.cells()
    count: dict[tuple[str, int, str], int] = {}
    for c in cells:
        count[c.tag, c.budget, c.method] = count.get((c.tag, c.budget, c.method), 0) + 1
    assert count == {(p, b, m): 10 for p, b, m in [
        ("quadruped-flat", 720, "cma-es"), ("quadruped-flat", 720, "ga-report"), ("quadruped-flat", 720, "random"),
        ("quadruped-flat", 720, "optuna-tpe"), ("quadruped-flat", 2880, "cma-es"),
        ("quadruped-flat", 2880, "two-descents"), ("quadruped-rough", 720, "cma-es")]}
    # the 720 cells of the study started before these keys: the same names, run first, seed by seed
    assert [c.name for c in cells[:5]] == [f"headline-quadruped-flat-{m}-s10-b720-t3" for m in
                                           ("cma-es", "ga-report", "random", "optuna-tpe")] + [
        "headline-quadruped-flat-cma-es-s11-b720-t3"]
    two = next(c for c in cells if c.method == "two-descents")
    assert two.budget == 2880 and two.options["max_restarts"] == 1
    rough = next(c for c in cells if c.tag == "quadruped-rough")
    assert rough.problem()["sim"]["terrain"] == {**rough.problem()["sim"]["terrain"], "type": "rough", "height_m": 0.025}
    assert set(rough.held_out_grounds) == {"flat", "rough", "rough-960"}
    # the rough ground again at the 1/960 s reference step (docs/sim.md: 1/240 s not shown converged there)
    assert rough.held_out_grounds["rough-960"]["sim"]["timestep_s"] == 1 / 960
