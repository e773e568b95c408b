"""bench/fast_gaits.py: the command line of the fast-gait study."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench import fast_gaits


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
