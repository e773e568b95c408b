"""The tests behind every verdict of the report: a two-sided Mann-Whitney U test of two
samples (one value per run) and a bootstrap confidence interval of the difference of
their means. Both are printed next to each verdict. Verdicts come in families (one claim
tested on several controllers, or several methods against one reference): a verdict says
"ahead" only when the family's Holm-adjusted p-value is below ALPHA, so that the chance
of any false "ahead" in a family stays at most ALPHA however many tests it holds."""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

ALPHA = 0.05
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0  # fixed, so the report's intervals recompute exactly


@dataclass(frozen=True)
class Comparison:
    n_a: int
    n_b: int
    mean_a: float
    mean_b: float
    u: float | None
    p: float | None  # two-sided Mann-Whitney U p-value; None with fewer than 2 values a side
    ci_low: float | None  # 95 % bootstrap CI of mean(a) - mean(b)
    ci_high: float | None
    p_holm: float | None = None  # Holm-adjusted p within its family (see `holm_family`)
    family: int = 1  # tests in that family
    ties: bool = False  # two equal values anywhere in the pooled sample: scipy's p is then the asymptotic one

    @property
    def p_verdict(self) -> float | None:
        """The p-value the verdict rests on: the family's adjusted one when there is a family."""
        return self.p if self.family == 1 else self.p_holm

    @property
    def significant(self) -> bool:
        return self.p_verdict is not None and self.p_verdict < ALPHA

    def verdict(self, a: str, b: str) -> str:
        """`a` ahead of `b`, behind, or not separated, by the U test at ALPHA."""
        if self.p is None:
            return f"not tested ({min(self.n_a, self.n_b)} run(s) a side; at least 2 each are needed)"
        if not self.significant:
            return f"{a} and {b} are not separated"
        return f"{a} ahead of {b}" if self.mean_a > self.mean_b else f"{b} ahead of {a}"

    def figures(self, unit: str = "m") -> str:
        """'Mann-Whitney U = 25.0, p = 0.008; 95 % bootstrap CI of the difference [0.41, 0.97] m'."""
        if self.p is None:
            return f"n = {self.n_a} vs {self.n_b}"
        ci = "" if self.ci_low is None else f"; 95 % bootstrap CI of the difference of means [{self.ci_low:+.2f}, {self.ci_high:+.2f}] {unit}"
        holm = "" if self.family == 1 else (f", Holm-adjusted over the m = {self.family} planned tests of this list "
                                            f"p = {self.p_holm:.3g}")
        kind = " (asymptotic: tied values)" if self.ties else ""
        return (f"Mann-Whitney U = {self.u:g}, two-sided p = {self.p:.3g}{kind}{holm}, n = {self.n_a} vs {self.n_b}"
                f"{ci}")


def compare(a: Sequence[float], b: Sequence[float]) -> Comparison:
    from scipy.stats import mannwhitneyu

    xa, xb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    mean_a = float(xa.mean()) if xa.size else float("nan")
    mean_b = float(xb.mean()) if xb.size else float("nan")
    if xa.size < 2 or xb.size < 2:
        return Comparison(len(xa), len(xb), mean_a, mean_b, None, None, None, None)
    res = mannwhitneyu(xa, xb, alternative="two-sided", method="auto")
    low, high = bootstrap_ci(xa, xb)
    ties = np.unique(np.concatenate([xa, xb])).size < xa.size + xb.size
    return Comparison(len(xa), len(xb), mean_a, mean_b, float(res.statistic), float(res.pvalue), low, high,
                      ties=bool(ties))


def bootstrap_ci(a: np.ndarray, b: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of mean(a) - mean(b), each sample resampled on its own."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    da = rng.choice(a, size=(BOOTSTRAP_RESAMPLES, a.size)).mean(axis=1)
    db = rng.choice(b, size=(BOOTSTRAP_RESAMPLES, b.size)).mean(axis=1)
    diff = da - db
    tail = (1.0 - level) / 2.0 * 100.0
    return float(np.percentile(diff, tail)), float(np.percentile(diff, 100.0 - tail))


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values (Holm 1979), in the order given: the k-th
    smallest p is multiplied by (m - k + 1), made monotone, capped at 1."""
    order = sorted(range(len(pvalues)), key=lambda i: pvalues[i])
    adjusted = [1.0] * len(pvalues)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(pvalues) - rank) * pvalues[i]))
        adjusted[i] = running
    return adjusted


def holm_family(comparisons: Sequence[Comparison | None]) -> list[Comparison | None]:
    """The family's comparisons with their Holm-adjusted p-values. The family is every
    PLANNED test of the list, run or not: a test still without data (None, or p None)
    counts as p = 1, which can only raise the others' adjusted p (conservative), so a
    verdict cannot turn "ahead" only because fewer of its family's tests have run yet.
    The untested entries are returned unchanged."""
    adjusted = holm([1.0 if c is None or c.p is None else c.p for c in comparisons])
    out = list(comparisons)
    for i, c in enumerate(comparisons):
        if c is not None and c.p is not None:
            out[i] = replace(c, p_holm=adjusted[i], family=len(comparisons))
    return out


def t_interval(values: Sequence[float], level: float = 0.95) -> tuple[float, float] | None:
    """The t-interval of the mean (Student's t, n - 1 degrees of freedom), or None with fewer
    than 2 values. Unlike the percentile bootstrap it does not under-cover at n = 5, but it
    assumes roughly normal values, which so few cannot check."""
    if len(values) < 2:
        return None
    from scipy import stats

    mean = statistics.fmean(values)
    half = stats.t.ppf(0.5 + level / 2, len(values) - 1) * statistics.stdev(values) / math.sqrt(len(values))
    return mean - half, mean + half
