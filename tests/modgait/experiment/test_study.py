"""Studies as data: a study file's cells run through a real server and workers (pybullet,
1 s trials), a second invocation simulates nothing, and the page comes from the export."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from modgait.protocol.client import ApiClient

from modgait.cli import main
from modgait.experiment import dataset
from modgait.experiment.study import StudyError, load_study

# 2 cells x 1 seed: plain CMA-ES and the two-descent recipe with shorter descents (its
# maxfevals given explicitly wins), 8 evaluations of one 1 s trial each
TINY = {
    "name": "tiny",
    "description": "A tiny study for the tests.",
    "problems": {"quad": {"robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
                          "sim": {"duration_s": 1.0, "settle_max_s": 0.5}}},
    "methods": {"cma": {"algorithm": "cma-es", "options": {"popsize": 4}},
                "two": {"recipe": "cma-es-two-descents", "options": {"popsize": 4, "maxfevals": 4}}},
    "seeds": [0],
    "budgets": [8],
    "trials": 1,
}


def invoke(*args: str):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def _trials_on(url: str) -> dict[str, list[tuple[int, str | None]]]:
    """Every stored trial of every run: (trial, finished_at) by evaluation id."""
    with ApiClient(url) as client:
        return {ev["id"]: [(t["trial"], t.get("finished_at")) for t in ev.get("trials") or []]
                for run in client.iter_runs() for ev in client.iter_evaluations(run["id"])}


def test_study_runs_through_workers_reuses_its_runs_and_reports_from_the_export(server, tmp_path):
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(TINY))
    first = invoke("experiment", "run", str(path), "--server", server, "-j", "2")
    assert first.exit_code == 0, first.output
    assert first.output.count(" created ") == 2 and "study tiny done" in first.output
    with ApiClient(server) as client:
        runs = {r["name"]: r for r in client.iter_runs()}
    assert set(runs) == {"tiny-quad-cma-s0-b8-t1", "tiny-quad-two-s0-b8-t1"}
    two = runs["tiny-quad-two-s0-b8-t1"]
    assert two["status"] == "finished" and two["algorithm"]["options"]["max_restarts"] == 1  # the recipe's
    assert two["algorithm"]["options"]["maxfevals"] == 4  # the study's explicit option won
    stored = _trials_on(server)
    assert len(stored) == 16

    again = invoke("experiment", "run", str(path), "--server", server)
    assert again.exit_code == 0, again.output
    assert again.output.count(" reused ") == 2 and "(0 driven now)" in again.output
    assert _trials_on(server) == stored  # not one trial simulated again

    exported = invoke("experiment", "export", str(path), "--server", server, "--procs", "1")
    assert exported.exit_code == 0, exported.output
    data = tmp_path / "tiny"  # beside the study file, named after it
    assert {p.name for p in data.iterdir()} >= {"study.json", dataset.EVALUATIONS, dataset.RUNS, dataset.HELD_OUT}
    assert {m["kind"] for m in json.loads((data / dataset.RUNS).read_text())["runs"]} == {"study"}
    assert all(r.held_out_mean is not None for r in dataset.load(data))

    page = invoke("experiment", "report", str(path))
    assert page.exit_code == 0, page.output
    text = (data / "results.md").read_text()
    assert text.startswith("# Study tiny\n") and "| quad | 8 | two | 1 of 1 |" in text
    assert f"modgait experiment report {path.name}" in text and str(tmp_path) not in text
    path.unlink()  # the page needs the export alone ... (a study file to name the folder)
    (tmp_path / "tiny.json").write_text(json.dumps(TINY))
    (data / "results.md").unlink()
    assert invoke("experiment", "report", str(tmp_path / "tiny.json")).exit_code == 0
    assert (data / "results.md").read_text() == text  # the same files, the same page


def test_a_changed_method_is_not_mistaken_for_the_stored_run(tmp_path):
    base = load_study(_write(tmp_path / "a.json", TINY)).cells()
    changed = dict(TINY, methods={**TINY["methods"], "cma": {"algorithm": "cma-es", "options": {"popsize": 6}}})
    other = load_study(_write(tmp_path / "b.json", changed)).cells()
    assert [c.name for c in base] == [c.name for c in other]
    assert base[0].spec()["algorithm"] != other[0].spec()["algorithm"]  # execute.mismatch tells them apart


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
    assert two.problem()["controller"] == {"type": "cpg", "shared_offset": True}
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
