import gzip
import math
import shutil

import pytest
from click.testing import CliRunner
from modgait.protocol.seeds import derive_seed
from modgait.sim.trial import evaluate

from modgait.cli import main
from modgait.experiment import dataset
from modgait.experiment.audit import audit, draw, replay, stored_trials
from modgait.experiment.validate import held_out

# a real gait simulation, short enough for a unit test: the audit must see the trial seed
PROBLEM = {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"},
           "sim": {"duration_s": 0.5}}
PARAMS = [[0.1 * k - 0.5 for k in range(12)], [0.4] * 12]


def _write_data(directory, trials=2):
    rows = []
    for index, params in enumerate(PARAMS):
        ts = [{"seed": derive_seed(7, index, t), "fitness": evaluate(PROBLEM, params, derive_seed(7, index, t)).fitness}
              for t in range(trials)]
        rows.append({"run": "r", "kind": "grid", "controller": "cpg", "method": "random", "origin": "ours", "seed": 7,
                     "budget": len(PARAMS), "robot": "quadruped", "tag": "", "settings": {}, "problem": PROBLEM,
                     "algorithm": {"name": "random", "options": {}}, "trials_per_evaluation": trials, "index": index,
                     "generation": 0, "status": "done", "params": params, "trials": ts,
                     "fitness": min(t["fitness"] for t in ts)})
    dataset.write_jsonl_gz(directory / dataset.EVALUATIONS, rows)
    held_out([("r", 7, PROBLEM, PARAMS[1])], directory / dataset.HELD_OUT, trials=trials, evaluations=1, procs=1)
    return rows


def _tamper(directory):
    path = directory / dataset.EVALUATIONS
    rows = list(dataset.read_jsonl_gz(path))
    rows[1]["trials"][0]["fitness"] += 1e-12  # one trial, off in the last digits
    dataset.write_jsonl_gz(path, rows)


def test_every_committed_trial_is_a_candidate_and_the_draw_is_reproducible(tmp_path):
    _write_data(tmp_path)
    trials = stored_trials(tmp_path)
    assert len(trials) == 2 * 2 + 2  # the evaluations' trials, then the held-out record's
    assert trials[-1].where.startswith("held-out r")
    assert draw(trials, 3, seed=1) == draw(trials, 3, seed=1)
    assert len(draw(trials, 100, seed=1)) == len(trials)


def test_the_data_made_by_this_simulator_is_reproduced_bit_for_bit(tmp_path):
    _write_data(tmp_path)
    result = audit(tmp_path, sample=100)
    assert result.ok and len(result.checked) == 6


def test_an_edited_fitness_is_found_and_the_command_fails(tmp_path):
    _write_data(tmp_path)
    _tamper(tmp_path)
    result = audit(tmp_path, sample=100)
    assert not result.ok
    assert [m.trial.where for m in result.mismatches] == ["run r evaluation 1 trial 0"]
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--sample", "100"])
    assert out.exit_code == 1
    assert "MISMATCH run r evaluation 1 trial 0" in out.output and "1 differ" in out.output


def test_the_command_passes_on_good_data_and_fails_on_none(tmp_path):
    _write_data(tmp_path)
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--sample", "3"])
    assert out.exit_code == 0, out.output
    assert "3 trials re-simulated, 0 differ (the data is reproduced bit for bit)" in out.output
    empty = tmp_path / "empty"
    empty.mkdir()
    with gzip.open(empty / dataset.EVALUATIONS, "wt") as fh:
        fh.write("")
    assert CliRunner().invoke(main, ["experiment", "audit", "--from", str(empty)]).exit_code == 1


def test_a_wrong_seed_in_the_data_is_a_mismatch(tmp_path):
    rows = _write_data(tmp_path)
    rows[0]["trials"][1]["seed"] += 1  # the fitness no longer belongs to this seed
    dataset.write_jsonl_gz(tmp_path / dataset.EVALUATIONS, rows)
    result = audit(tmp_path, sample=100)
    assert [m.trial.where for m in result.mismatches] == ["run r evaluation 0 trial 1"]
    assert result.mismatches[0].fitness != rows[0]["trials"][1]["fitness"]


# -- optimiser replay: runs driven through a real server (conftest.exported_grid) ---------


def _copy(src, dst):
    dst.mkdir(exist_ok=True)
    for f in src.iterdir():
        shutil.copy(f, dst / f.name)
    return dst


def _edit(directory, run_method, change):
    """Apply `change(rows)` to the evaluation rows of the run of method `run_method`."""
    path = directory / dataset.EVALUATIONS
    rows = sorted(dataset.read_jsonl_gz(path), key=lambda r: (r["run"], r["index"]))
    mine = [r for r in rows if r["method"] == run_method]
    change(mine)
    dataset.write_jsonl_gz(path, rows)
    return mine[0]["run"]


def _by_method(directory):
    """Each run's replay, by the run's method (one run per method in exported_grid)."""
    method = {r.name: r.method for r in dataset.load(directory)}
    return {method[r.run]: r for r in replay(directory)}


def test_runs_driven_through_a_server_replay_exactly(exported_grid):
    results = _by_method(exported_grid)
    assert set(results) == {"ga-report", "cma-es", "nm-report"}
    for method, budget in (("ga-report", 28), ("cma-es", 20), ("nm-report", 16)):
        r = results[method]
        assert r.ok, r
        assert r.checked == r.evaluations == budget  # the GA's and CMA-ES's cut last batch included
    assert {r.algorithm for r in results.values()} == {"ga", "cma-es", "nelder-mead"}
    runs = {r.method: r for r in dataset.load(exported_grid)}
    assert runs["ga-report"].generations[-1] == 2 and runs["cma-es"].generations[-1] == 2  # both cut a third
    assert max(runs["nm-report"].generations) >= 10  # sequential: (about) one vector per generation
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(exported_grid), "--replay"])
    assert out.exit_code == 0, out.output
    assert "3 runs replayed, 64 of 64 stored vectors asked again, 0 runs differ" in out.output
    assert out.output.count(", ok") == 3


# two vectors of the GA's and CMA-ES's second generation, two points of the simplex's run
@pytest.mark.parametrize(("method", "i", "j"), [("ga-report", 17, 20), ("cma-es", 10, 13), ("nm-report", 6, 9)])
def test_two_swapped_vectors_are_found_at_the_first_of_them(exported_grid, tmp_path, method, i, j):
    data = _copy(exported_grid, tmp_path / "data")

    def swap(rows):
        rows[i]["params"], rows[j]["params"] = rows[j]["params"], rows[i]["params"]

    _edit(data, method, swap)
    r = _by_method(data)[method]
    assert (r.ok, r.mismatch, r.checked) == (False, i, i)
    assert "asks a different vector" in r.why
    assert all(o.ok for m, o in _by_method(data).items() if m != method)


def test_a_vector_off_in_its_last_digit_is_found_and_exact_fails(exported_grid, tmp_path):
    # a last-digit difference is what another CPU's BLAS kernel makes: counted as a match to
    # rounding, and --exact (for the data's own kind of CPU) fails on it
    data = _copy(exported_grid, tmp_path / "data")

    def nudge(rows):
        rows[9]["params"][2] = math.nextafter(rows[9]["params"][2], math.inf)

    name = _edit(data, "cma-es", nudge)
    r = _by_method(data)["cma-es"]
    assert r.ok and not r.exact and r.checked == 20 and 0.0 < r.max_abs_diff < 1e-15
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(data), "--replay"])
    assert out.exit_code == 0, out.output
    assert f"{name} (cma-es): 20/20 vectors asked again, ok to rounding (max |diff| " in out.output
    assert "0 runs differ, 1 match only to rounding" in out.output
    assert "to rounding: this CPU's arithmetic is not the data's" in out.output
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(data), "--replay", "--exact"])
    assert out.exit_code == 1 and "NOT reproduced; --exact demands float for float" in out.output
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(exported_grid), "--replay", "--exact"])
    assert out.exit_code == 0, out.output  # the unedited data, replayed on the arithmetic that made it


def test_a_vector_off_past_rounding_is_a_mismatch_and_the_command_fails(exported_grid, tmp_path):
    data = _copy(exported_grid, tmp_path / "data")

    def nudge(rows):
        rows[9]["params"][2] += 1e-8  # past SAME_VECTOR_ATOL: no CPU's rounding

    name = _edit(data, "cma-es", nudge)
    assert _by_method(data)["cma-es"].mismatch == 9
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(data), "--replay"])
    assert out.exit_code == 1
    assert f"{name} (cma-es): 9/20 vectors asked again, MISMATCH at evaluation 9" in out.output
    assert "1 runs differ" in out.output and "NOT reproduced" in out.output
    assert "agreed only to rounding" not in out.output  # the earlier asks were float for float


def test_a_nan_vector_is_a_mismatch(exported_grid, tmp_path):
    data = _copy(exported_grid, tmp_path / "data")

    def spoil(rows):
        rows[9]["params"][2] = math.nan

    _edit(data, "cma-es", spoil)
    assert _by_method(data)["cma-es"].mismatch == 9


def test_exact_is_for_the_replay_only(exported_grid):
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(exported_grid), "--exact"])
    assert out.exit_code == 2 and "--exact is for --replay" in out.output


def test_a_replay_that_left_the_stored_run_after_rounding_says_so() -> None:
    from modgait.taskmanager.replay import differs as _differs

    assert "after earlier asks that agreed only to rounding (max |diff| 7e-11)" in _differs([0.5], [0.2], 7e-11)
    assert "rounding" not in _differs([0.5], [0.2])


def test_an_edited_fitness_changes_what_the_optimiser_asks_next(exported_grid, tmp_path):
    # the stored fitnesses are what is told: the GA's selection after its first generation
    # depends on them, so the vectors of the second no longer fit
    data = _copy(exported_grid, tmp_path / "data")

    def best_becomes_worst(rows):
        first = rows[:16]
        best = max(first, key=lambda r: r["fitness"])
        best["fitness"] = min(r["fitness"] for r in first) - 1.0

    _edit(data, "ga-report", best_becomes_worst)
    r = _by_method(data)["ga-report"]
    assert not r.ok and 16 <= r.mismatch < 24


def test_a_wrong_seed_fails_at_the_first_vector(exported_grid, tmp_path):
    data = _copy(exported_grid, tmp_path / "data")

    def reseed(rows):
        for row in rows:
            row["seed"] += 1

    _edit(data, "ga-report", reseed)
    r = _by_method(data)["ga-report"]
    assert (r.ok, r.mismatch, r.checked) == (False, 0, 0)


def test_a_vector_moved_to_another_generation_or_past_the_budget_is_found(exported_grid, tmp_path):
    data = _copy(exported_grid, tmp_path / "data")

    def regenerate(rows):
        rows[16]["generation"] = 0  # same vector, claimed posted with the first population

    _edit(data, "ga-report", regenerate)
    r = _by_method(data)["ga-report"]
    assert r.mismatch == 16 and "generation" in r.why
    data2 = _copy(exported_grid, tmp_path / "data2")

    def lower_budget(rows):
        for row in rows:
            row["budget"] = 24  # the third generation would not have been posted at all

    _edit(data2, "ga-report", lower_budget)
    assert _by_method(data2)["ga-report"].mismatch == 24


def test_a_run_whose_optimiser_cannot_be_rebuilt_is_a_mismatch_not_a_crash(exported_grid, tmp_path):
    data = _copy(exported_grid, tmp_path / "data")

    def unknown_option(rows):
        for row in rows:
            row["algorithm"] = {**row["algorithm"], "options": {**row["algorithm"]["options"], "nope": 1}}

    _edit(data, "cma-es", unknown_option)
    r = _by_method(data)["cma-es"]
    assert (r.ok, r.checked, r.mismatch) == (False, 0, 0) and "cannot be rebuilt" in r.why and "nope" in r.why
    assert _by_method(data)["ga-report"].ok  # the other runs are still replayed


def test_an_export_in_the_middle_of_a_generation_checks_the_stored_prefix(exported_grid, tmp_path):
    data = _copy(exported_grid, tmp_path / "data")
    path = data / dataset.EVALUATIONS
    rows = sorted(dataset.read_jsonl_gz(path), key=lambda r: (r["run"], r["index"]))
    cma = [r for r in rows if r["method"] == "cma-es"]
    for row in cma[8:12]:  # the second population half evaluated, half open
        row["status"], row["fitness"] = "pending", None
    keep = [r for r in rows if r["method"] != "cma-es" or r["index"] < 12]  # and only 12 stored
    dataset.write_jsonl_gz(path, keep)
    r = _by_method(data)["cma-es"]
    assert (r.ok, r.checked, r.evaluations) == (True, 12, 12)
    # an evaluation stored after a generation still open cannot have been asked
    dataset.write_jsonl_gz(path, [r for r in rows if r["method"] != "cma-es" or r["index"] < 17])
    assert _by_method(data)["cma-es"].mismatch == 16


def test_replay_fails_on_no_data_and_refuses_the_sampling_options(tmp_path):
    with gzip.open(tmp_path / dataset.EVALUATIONS, "wt") as fh:
        fh.write("")
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--replay"])
    assert out.exit_code == 1 and "0 runs replayed" in out.output
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--replay", "--sample", "5"])
    assert out.exit_code == 2 and "--sample" in out.output


def test_a_failed_evaluation_is_told_as_the_worst_possible(exported_grid, tmp_path):
    # the GA selects by rank: the first generation's worst stored as failed (told -inf, as
    # the driver tells it) leaves every later ask the same; its best stored as failed does not
    for which, ok in ((min, True), (max, False)):
        data = _copy(exported_grid, tmp_path / which.__name__)

        def fail(rows, which=which):
            row = which(rows[:16], key=lambda row: row["fitness"])
            row["status"], row["fitness"] = "failed", None

        _edit(data, "ga-report", fail)
        r = _by_method(data)["ga-report"]
        assert r.ok is ok and (ok or 16 <= r.mismatch < 24), r


# -- stratified sample and the committed record (a benchmark problem: no pybullet) ----------

BENCH = {"kind": "benchmark", "function": "sphere", "dimension": 3}


def _write_runs(directory, names=("a", "b", "c"), evaluations=4):
    rows = []
    for r, name in enumerate(names):
        for index in range(evaluations):
            params = [0.1 * (index + r), -0.2, 0.3]
            ts = [{"seed": derive_seed(r, index, t), "fitness": evaluate(BENCH, params, derive_seed(r, index, t)).fitness}
                  for t in range(2)]
            rows.append({"run": name, "kind": "grid", "controller": "cpg", "method": "random", "origin": "ours",
                         "seed": r, "budget": evaluations, "robot": "quadruped", "tag": "", "settings": {},
                         "problem": BENCH, "algorithm": {"name": "random", "options": {}}, "trials_per_evaluation": 2,
                         "index": index, "generation": 0, "status": "done", "params": params, "trials": ts,
                         "fitness": min(t["fitness"] for t in ts)})
    dataset.write_jsonl_gz(directory / dataset.EVALUATIONS, rows)


def test_per_run_draws_from_every_run_reproducibly(tmp_path):
    from modgait.experiment.audit import choose, draw_per_run

    _write_runs(tmp_path)
    trials = stored_trials(tmp_path)
    picked = draw_per_run(trials, 3, seed=4)
    assert sorted(t.run for t in picked) == ["a"] * 3 + ["b"] * 3 + ["c"] * 3
    assert len({(t.run, t.evaluation, t.trial) for t in picked}) == 9  # distinct within a run
    assert picked == draw_per_run(trials, 3, seed=4) and picked != draw_per_run(trials, 3, seed=5)
    assert len(draw_per_run(trials, 100, seed=0)) == len(trials)  # a run with fewer: all of it
    both = choose(trials, sample=2, per_run=1, seed=0)
    assert len(both) == 5 and {t.run for t in both[:3]} == {"a", "b", "c"}
    assert len({id(t) for t in both}) == 5  # the random part never repeats a per-run pick


def test_the_record_says_what_was_checked_and_the_report_cites_it(tmp_path):
    import json

    from modgait.experiment.audit import RECORD
    from modgait.experiment.report.data import ReportData
    from modgait.experiment.report.provenance import _audit_line

    _write_runs(tmp_path)
    out = tmp_path / RECORD
    cli = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--per-run", "2", "--sample", "1",
                                    "--seed", "3", "--out", str(out)])
    assert cli.exit_code == 0, cli.output
    rec = json.loads(out.read_text())["resimulation"]
    assert rec["options"] == {"sample": 1, "per_run": 2, "seed": 3}
    assert rec["summary"] == {"trials": 7, "differ": 0, "runs": 3, "runs_in_data": 3, "held_out_trials": 0}
    first = rec["trials"][0]
    assert set(first) == {"run", "evaluation", "trial", "seed", "stored", "resimulated", "equal", "drawn"}
    assert [t["drawn"] for t in rec["trials"]] == ["per-run"] * 6 + ["sample"]
    assert first["equal"] and first["stored"] == first["resimulated"]
    assert {t["run"] for t in rec["trials"]} == {"a", "b", "c"}
    cli = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--replay", "--out", str(out)])
    record = json.loads(out.read_text())
    assert set(record) == {"resimulation", "replay"}  # the replay kept the re-simulation's part
    assert record["replay"]["summary"]["runs"] == 3
    summary = record["replay"]["summary"]
    assert summary["exact"] + summary["differ"] == 3 and summary["rounding"] == 0
    assert set(record["replay"]["platform"]) == {"machine", "cpu", "numpy", "blas_core"}  # which arithmetic
    assert record["replay"]["options"] == {"exact": False}
    from modgait.experiment.audit import data_fingerprint
    from modgait.experiment.grid import GridConfig, TuningConfig

    data = ReportData(GridConfig(), TuningConfig(), [], audit=record, fingerprint=data_fingerprint(tmp_path))
    line = _audit_line(data)
    assert "7 trials re-simulated, " + _made_at(rec["code"]) in line
    assert "0 differ (bit for bit) — 2 trials of each of the 3 runs, plus 1 drawn at random from the rest (0 of " \
           "them held-out)" in line
    assert f"the optimiser replay, {_made_at(record['replay']['code'])}" in line
    assert f" on {record['replay']['platform']['cpu']} (BLAS kernel " in line  # the CPU the replay ran on
    assert f"3 runs, {summary['differ']} runs differ" + ("" if summary["differ"] else " (float for float)") in line
    assert "other data" not in line
    _write_runs(tmp_path, evaluations=3)  # a new export, not audited
    data.fingerprint = data_fingerprint(tmp_path)
    assert "**The record was made on other data than the committed inputs**" in _audit_line(data)
    assert "**no audit record is committed**" in _audit_line(ReportData(GridConfig(), TuningConfig(), []))


def test_an_edited_trial_is_found_by_the_per_run_draw(tmp_path):
    _write_runs(tmp_path)
    path = tmp_path / dataset.EVALUATIONS
    rows = list(dataset.read_jsonl_gz(path))
    for row in rows:
        if row["run"] == "c":
            for t in row["trials"]:
                t["fitness"] += 1e-9
    dataset.write_jsonl_gz(path, rows)
    result = audit(tmp_path, sample=0, per_run=1)
    assert [m.trial.run for m in result.mismatches] == ["c"] and len(result.checked) == 3


def _made_at(code):
    """The start of what the report prints of a record's code (whatever this checkout is;
    test_the_line_prints_the_recorded_commit_and_state_without_git checks each form whole)."""
    if code["commit"] == "unknown":
        return "made outside a git checkout (commit unknown)"
    return f"made at commit {code['commit'][:10]} ({'dirty' if code['dirty'] else 'clean'}"


def _line(record, tmp_path):
    from modgait.experiment.audit import data_fingerprint
    from modgait.experiment.grid import GridConfig, TuningConfig
    from modgait.experiment.report.data import ReportData
    from modgait.experiment.report.provenance import _audit_line

    return _audit_line(ReportData(GridConfig(), TuningConfig(), [], audit=record,
                                  fingerprint=data_fingerprint(tmp_path)))


def _drop_evaluations(directory, run, keep):
    path = directory / dataset.EVALUATIONS
    dataset.write_jsonl_gz(path, [r for r in dataset.read_jsonl_gz(path) if r["run"] != run or r["index"] < keep])


def test_the_line_says_exactly_what_was_checked(tmp_path):
    import json

    _write_runs(tmp_path)
    _drop_evaluations(tmp_path, "c", 1)  # run c: 1 evaluation, 2 trials
    out = tmp_path / "audit.json"

    def run(*args):
        cli = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--out", str(out), *args])
        assert cli.exit_code == 0, cli.output
        return json.loads(out.read_text())

    record = run("--per-run", "3", "--sample", "2")
    assert record["resimulation"]["summary"]["trials"] == 3 + 3 + 2 + 2
    line = _line(record, tmp_path)
    assert ("10 trials re-simulated, " in line and "0 differ (bit for bit) — 3 trials of each of the 3 runs "
            "(all trials of the 1 run with fewer), plus 2 drawn at random from the rest (0 of them held-out)") in line
    assert "or more" not in line

    record = run("--per-run", "1", "--sample", "0")  # a per-run-only audit
    assert [t["drawn"] for t in record["resimulation"]["trials"]] == ["per-run"] * 3
    line = _line(record, tmp_path)
    assert "0 differ (bit for bit) — 1 trial of each of the 3 runs (`experiments/audit.json`)." in line
    assert "plus" not in line and "fewer" not in line

    record = run("--sample", "4")  # --per-run 0: a random sample only, never "0 or more"
    line = _line(record, tmp_path)
    assert ("— 4 drawn at random from the evaluations and held-out records (0 of them held-out) "
            "(`experiments/audit.json`).") in line
    assert "each of" not in line and "0 or more" not in line


def test_nothing_to_check_and_replay_with_trial_options_are_usage_errors(tmp_path):
    _write_runs(tmp_path)
    cli = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--sample", "0"])
    assert cli.exit_code == 2 and "nothing to check" in cli.output
    for option in ("--per-run", "--sample", "--seed", "--procs"):
        cli = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--replay", option, "1"])
        assert cli.exit_code == 2 and f"{option} cannot be combined with --replay" in cli.output, cli.output
    helptext = CliRunner().invoke(main, ["experiment", "audit", "--help"]).output
    assert "Cannot be combined with --sample, --per-run, --seed or --procs" in " ".join(helptext.split())


def _git(root, *args):
    import subprocess

    subprocess.run(["git", "-C", str(root), "-c", "user.name=t", "-c", "user.email=t@example.org", *args],
                   check=True, capture_output=True)


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_code_identity_is_the_commit_and_the_packages_tracked_changes(tmp_path):
    import subprocess

    from modgait.experiment.audit import code_identity

    repo = tmp_path / "repo"
    (repo / "sim").mkdir(parents=True)
    (repo / "docs").mkdir()
    (repo / "sim" / "a.py").write_text("x = 1\n")
    (repo / "docs" / "d.md").write_text("d\n")
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "commit", "-q", "-m", "one")
    head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    assert code_identity(repo) == {"commit": head, "dirty": False, "changed": []}
    (repo / "docs" / "d.md").write_text("edited\n")  # not code
    (repo / "sim" / "new.py").write_text("untracked\n")  # not tracked
    assert code_identity(repo)["dirty"] is False
    (repo / "sim" / "a.py").write_text("x = 2\n")
    assert code_identity(repo) == {"commit": head, "dirty": True, "changed": ["sim/a.py"]}
    _git(repo, "mv", "sim/a.py", "sim/b.py")  # a staged rename: one entry, the new path
    assert code_identity(repo) == {"commit": head, "dirty": True, "changed": ["sim/b.py"]}
    # a copy of the package inside another repository (a venv in a checkout) is not that repository's code
    assert code_identity(repo / "sim") == {"commit": "unknown"}


def test_code_identity_outside_a_checkout_is_unknown_and_the_record_stores_it(tmp_path, monkeypatch):
    import json
    import subprocess

    from modgait.experiment.audit import code_identity

    assert code_identity(tmp_path) == {"commit": "unknown"}  # no repository (or no git) there
    _write_runs(tmp_path)
    out = tmp_path / "audit.json"

    def no_git(*args, **kwargs):
        raise FileNotFoundError("git")

    real_run = subprocess.run
    monkeypatch.setattr(subprocess, "run", no_git)  # git not installed: no crash
    cli = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--sample", "2", "--out", str(out)])
    assert cli.exit_code == 0, cli.output
    record = json.loads(out.read_text())
    assert record["resimulation"]["code"] == {"commit": "unknown"}
    # the report prints the recorded commit without git
    assert "2 trials re-simulated, made outside a git checkout (commit unknown), 0 differ" in _line(record, tmp_path)
    monkeypatch.setattr(subprocess, "run", real_run)
    cli = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--sample", "2", "--out", str(out)])
    assert json.loads(out.read_text())["resimulation"]["code"] == code_identity()  # this checkout's


def test_the_line_prints_the_recorded_commit_and_state_without_git(tmp_path, monkeypatch):
    import subprocess

    _write_runs(tmp_path)
    summary = {"trials": 1, "differ": 0, "runs": 1, "runs_in_data": 3, "held_out_trials": 0}
    trial = {"run": "a", "evaluation": 0, "trial": 0, "seed": 1, "stored": 1.0, "resimulated": 1.0, "equal": True,
             "drawn": "sample"}

    def record(code):
        part = {"options": {"sample": 1, "per_run": 0, "seed": 0}, "trials": [trial], "summary": summary}
        return {"resimulation": part | ({"code": code} if code is not None else {})}

    def forbidden(*args, **kwargs):
        raise AssertionError("the report must not run git")

    monkeypatch.setattr(subprocess, "run", forbidden)
    commit = "0123456789abcdef0123456789abcdef01234567"
    assert "made at commit 0123456789 (clean)" in _line(record({"commit": commit, "dirty": False, "changed": []}),
                                                        tmp_path)
    dirty = _line(record({"commit": commit, "dirty": True, "changed": ["sim/a.py", "worker/b.py"]}), tmp_path)
    assert "made at commit 0123456789 (dirty: 2 changed tracked files of the packages (sim/a.py, worker/b.py))" \
        in dirty
    assert "made outside a git checkout (commit unknown)" in _line(record({"commit": "unknown"}), tmp_path)
    assert "made at an unrecorded commit" in _line(record(None), tmp_path)


def test_the_readme_gives_the_reproduce_commands():
    from pathlib import Path

    from modgait.experiment.report import AUDIT_COMMAND, REPLAY_COMMAND

    readme = (Path(__file__).resolve().parents[3] / "README.md").read_text()
    assert AUDIT_COMMAND in readme and REPLAY_COMMAND in readme
    assert "audit --from experiments/ --sample 200 " not in readme  # the old command


def test_the_report_says_which_runs_replayed_only_to_rounding_and_on_which_cpu():
    from modgait.experiment.grid import GridConfig, TuningConfig
    from modgait.experiment.report.data import ReportData
    from modgait.experiment.report.provenance import _audit_line

    replay = {"code": {"commit": "ab" * 20, "dirty": False, "changed": []}, "data": {},
              "platform": {"machine": "x86_64", "cpu": "AMD EPYC", "numpy": "2.4.6", "blas_core": "Haswell"},
              "summary": {"runs": 5, "differ": 0, "exact": 3, "rounding": 2, "vectors": 10}}
    line = _audit_line(ReportData(GridConfig(), TuningConfig(), [], audit={"replay": replay}, fingerprint={}))
    assert ("the optimiser replay, made at commit ababababab (clean) on AMD EPYC (BLAS kernel Haswell), asked again "
            "10 vectors of 5 runs, 0 runs differ (3 float for float, 2 only to rounding: that CPU's arithmetic is "
            "not the data's)") in line
    del replay["platform"], replay["summary"]["exact"], replay["summary"]["rounding"]  # a record from before
    line = _audit_line(ReportData(GridConfig(), TuningConfig(), [], audit={"replay": replay}, fingerprint={}))
    assert "made at commit ababababab (clean), asked again 10 vectors of 5 runs, 0 runs differ (`experiments/audit.json`)." in line


TWO = {**PROBLEM, "objectives": [{"name": "distance"}, {"name": "energy"}]}


def _write_two_objectives(directory):
    ts = []
    for t in range(2):
        result = evaluate(TWO, PARAMS[0], derive_seed(7, 0, t))
        ts.append({"seed": derive_seed(7, 0, t), "fitness": result.fitness, "fitnesses": list(result.fitnesses)})
    row = {"run": "m", "kind": "study", "controller": "cpg", "method": "nsga2", "origin": "ours", "seed": 7, "budget": 1,
           "robot": "quadruped", "tag": "", "settings": {}, "problem": TWO,
           "algorithm": {"name": "optuna-nsga2", "options": {}}, "trials_per_evaluation": 2, "index": 0,
           "generation": 0, "status": "done", "params": PARAMS[0], "trials": ts, "fitness": min(t["fitness"] for t in ts)}
    dataset.write_jsonl_gz(directory / dataset.EVALUATIONS, [row])
    return row


def test_a_multi_objective_trial_is_audited_on_every_objective(tmp_path):
    from modgait.experiment.audit import resimulation_record

    row = _write_two_objectives(tmp_path)
    assert [t.fitnesses for t in stored_trials(tmp_path)] == [tuple(t["fitnesses"]) for t in row["trials"]]
    assert audit(tmp_path, sample=10).ok
    row["trials"][1]["fitnesses"][1] += 1e-9  # energy edited, the fitness (distance) left alone
    dataset.write_jsonl_gz(tmp_path / dataset.EVALUATIONS, [row])
    result = audit(tmp_path, sample=10)
    (m,) = result.mismatches
    assert m.trial.where == "run m evaluation 0 trial 1" and m.fitness == m.trial.fitness
    assert [(name, value) for name, value, _ in m.objectives] == [("energy", row["trials"][1]["fitnesses"][1])]
    record = resimulation_record(tmp_path, result, sample=10, per_run=0, seed=0, code={"commit": "x"})
    assert [t["objectives_differ"] for t in sorted(record["trials"], key=lambda t: t["trial"])][1][0]["objective"] == "energy"
    out = CliRunner().invoke(main, ["experiment", "audit", "--from", str(tmp_path), "--sample", "10"])
    assert out.exit_code == 1 and "MISMATCH run m evaluation 0 trial 1" in out.output and "; energy: committed" in out.output
