import pytest

from modgait.experiment.stats import compare, holm, holm_family, t_interval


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


def test_holm_adjusts_step_down_and_keeps_the_order_given():
    # m = 4: sorted p 0.01, 0.02, 0.03, 0.04 -> x4, x3, x2, x1 = 0.04, 0.06, 0.06, 0.04 -> monotone 0.04, 0.06, 0.06, 0.06
    assert holm([0.03, 0.01, 0.04, 0.02]) == pytest.approx([0.06, 0.04, 0.06, 0.06])
    assert holm([0.5, 0.9]) == [1.0, 1.0] and holm([0.2]) == [0.2] and holm([]) == []


def test_a_family_of_tests_can_undo_a_lone_tests_verdict():
    # one overlap in 5 vs 5: p = 4/252 = 0.0159 alone, "ahead"; in a family of 4, 0.063: not separated
    near = compare([4.5, 7.0, 8.0, 9.0, 10.0], [1.0, 2.0, 3.0, 4.0, 5.0])
    assert near.p == pytest.approx(4 / 252, rel=1e-6) and near.verdict("a", "b") == "a ahead of b"
    same = compare([1.0, 2.0, 3.0, 4.0, 5.0], [1.0, 2.0, 3.0, 4.0, 5.0])
    family = holm_family([near, same, same, same])
    assert family[0].family == 4 and family[0].p_holm == pytest.approx(4 * 4 / 252)
    assert family[0].verdict("a", "b") == "a and b are not separated"
    assert "Holm-adjusted over the m = 4 planned tests of this list p = 0.0635" in family[0].figures()
    # a planned test still without data counts as p = 1: the family stays 4, not 1
    planned = holm_family([near, None, None, None])
    assert planned[1] is None and planned[0].family == 4 and planned[0].p_holm == pytest.approx(4 * 4 / 252)
    assert not planned[0].significant
    [alone] = holm_family([near])  # a family of one: no adjustment, nothing printed
    assert alone.verdict("a", "b") == "a ahead of b" and "Holm" not in alone.figures()


def test_t_interval():
    low, high = t_interval([1.0, 2.0, 3.0])
    assert (low, high) == pytest.approx((2 - 2.4841, 2 + 2.4841), abs=1e-4)
    assert t_interval([1.0]) is None
