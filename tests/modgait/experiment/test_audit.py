import gzip

from click.testing import CliRunner

from modgait.cli import main
from modgait.experiment import dataset
from modgait.experiment.audit import audit, draw, stored_trials
from modgait.experiment.validate import held_out
from protocol.seeds import derive_seed
from sim.trial import evaluate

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
    assert [t.where for t, _ in result.mismatches] == ["run r evaluation 1 trial 0"]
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
    assert [t.where for t, _ in result.mismatches] == ["run r evaluation 0 trial 1"]
    assert result.mismatches[0][1] != rows[0]["trials"][1]["fitness"]
