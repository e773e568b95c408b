"""experiments/fast_gaits/cli.py: the command line of the fast-gait study."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from experiments.fast_gaits import cli as fast_gaits


def test_spread_refuses_unknown_labels_and_too_few_trials(tmp_path: Path) -> None:
    out = tmp_path / "x.jsonl"
    out.write_text("")
    with pytest.raises(SystemExit, match="at least 2"):
        fast_gaits.main(["--out", str(out), "spread", "--labels", "cma-es-default", "--n", "1"])
    with pytest.raises(SystemExit, match="no recorded run with label"):
        fast_gaits.main(["--out", str(out), "spread", "--labels", "nope", "--n", "4"])


def test_held_out_again_refuses_a_line_without_a_run_record(tmp_path: Path) -> None:
    out = tmp_path / "x.jsonl"
    out.write_text('{"kind": "scan"}\n')
    for lines in ("1", "2", "0,1"):
        with pytest.raises(SystemExit, match="no run record at line"):
            fast_gaits.main(["--out", str(out), "held-out-again", "--lines", lines])
    with pytest.raises(SystemExit, match="comma list of line numbers"):
        fast_gaits.main(["--out", str(out), "held-out-again", "--lines", "1;2"])


def test_held_out_again_gives_a_records_trials_back_in_their_order(tmp_path: Path) -> None:
    from experiments.fast_gaits.common import quadruped_problem
    from modgait.offline import trial_fitnesses

    problem = quadruped_problem({"type": "cpg"}, duration_s=0.5)  # short trials: the test is the bookkeeping
    params = [0.3 * ((-1) ** i) for i in range(12)]
    seeds = list(range(11, 20))
    stored = trial_fitnesses((problem, params, seeds))
    stored[4] += 1.0  # one stored trial that this machine does not repeat
    run = {"kind": "run", "label": "t", "seed": 0, "budget": 1, "problem": problem, "best_params": params,
           "held_out_trial_seeds": seeds, "held_out_trial_fitness": stored}
    out = tmp_path / "x.jsonl"
    out.write_text(json.dumps(run) + "\n")
    fast_gaits.main(["--out", str(out), "--procs", "2", "held-out-again", "--lines", "1"])
    record = json.loads(out.read_text().splitlines()[1])
    assert record["kind"] == "held-out-again" and record["line"] == 1
    assert record["trials"][:4] == stored[:4] and record["trials"][5:] == stored[5:]
    assert abs(record["trials"][4] - stored[4]) == pytest.approx(1.0)
