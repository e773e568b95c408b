import pytest

from modgait.experiment.stats import compare


def test_separated_samples_are_a_verdict_with_their_p_value_and_interval():
    cmp = compare([6.0, 7.0, 8.0, 9.0, 10.0], [1.0, 2.0, 3.0, 4.0, 5.0])
    assert cmp.u == 25.0 and cmp.p == pytest.approx(2 / 252, rel=1e-6)  # exact two-sided p, 5 vs 5
    assert cmp.significant and cmp.verdict("a", "b") == "a ahead of b"
    assert 0 < cmp.ci_low < 5.0 < cmp.ci_high
    assert "two-sided p = 0.00794" in cmp.figures() and "[+" in cmp.figures()
    assert compare([1.0, 2.0, 3.0, 4.0, 5.0], [6.0, 7.0, 8.0, 9.0, 10.0]).verdict("a", "b") == "b ahead of a"


def test_overlapping_or_tiny_samples_are_not_called_ahead():
    cmp = compare([1.0, 3.0, 5.0, 7.0, 9.0], [2.0, 4.0, 6.0, 8.0, 10.0])
    assert cmp.p > 0.5 and cmp.verdict("a", "b") == "a and b are not separated"
    assert cmp.ci_low < 0 < cmp.ci_high
    # two runs a side can never reach p < 0.05 (smallest p = 1/3)
    assert not compare([10.0, 11.0], [1.0, 2.0]).significant
    one = compare([5.0], [1.0, 2.0])
    assert one.p is None and one.verdict("a", "b").startswith("not tested")


def test_the_interval_recomputes_exactly():
    assert compare([1.0, 2.5, 3.0], [0.5, 1.0, 2.0]) == compare([1.0, 2.5, 3.0], [0.5, 1.0, 2.0])
