"""bench/fast_gaits.py: the figures docs/fast-gaits.md rests on that need no simulation."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("fast_gaits", ROOT / "bench" / "fast_gaits.py")
assert _spec is not None and _spec.loader is not None
fast_gaits = importlib.util.module_from_spec(_spec)
sys.modules["fast_gaits"] = fast_gaits
_spec.loader.exec_module(fast_gaits)


def test_expected_min_of_three_is_the_order_statistic_mean() -> None:
    # P(min = 1) = 1 - (2/3)^3 = 19/27, P(min = 2) = 7/27, P(min = 3) = 1/27
    assert fast_gaits.expected_min([3.0, 1.0, 2.0]) == pytest.approx((19 * 1 + 7 * 2 + 1 * 3) / 27)
    assert fast_gaits.expected_min([5.0] * 4) == pytest.approx(5.0)
    assert fast_gaits.expected_min([1.0, 9.0], k=1) == pytest.approx(5.0)  # one draw: the mean


def test_the_exploration_asks_what_the_grids_cma_es_run_asked() -> None:
    """docs/fast-gaits.md pairs its exploration seeds with the grid's on the claim that both
    paths run the same optimiser on the same problem: checked on the committed grid data."""
    record = fast_gaits.same_path("cmp-quadruped-cpg-cma-es-s0-b720-d20-t3", ROOT / "experiments", simulate=False)
    assert record["same_problem"] and record["options_equal"] and record["asks_equal"]
    assert record["asks_compared"] == 11


def test_same_path_refuses_a_run_outside_the_cpg_cma_es_cell() -> None:
    with pytest.raises(SystemExit, match="not a quadruped cpg/cma-es grid run"):
        fast_gaits.same_path("cmp-quadruped-cpg-ga-report-s1-b720-d20-t3", ROOT / "experiments", simulate=False)


def test_spread_refuses_unknown_labels_and_too_few_trials(tmp_path: Path) -> None:
    out = tmp_path / "x.jsonl"
    out.write_text("")
    with pytest.raises(SystemExit, match="at least 2"):
        fast_gaits.main(["--out", str(out), "spread", "--labels", "cma-es-default", "--n", "1"])
    with pytest.raises(SystemExit, match="no recorded run with label"):
        fast_gaits.main(["--out", str(out), "spread", "--labels", "nope", "--n", "4"])


def test_same_path_refuses_an_unknown_run(tmp_path: Path) -> None:
    from modgait.experiment.dataset import EVALUATIONS, write_jsonl_gz

    write_jsonl_gz(tmp_path / EVALUATIONS, [])
    with pytest.raises(SystemExit, match="no run"):
        fast_gaits.same_path("nope", tmp_path, simulate=False)
