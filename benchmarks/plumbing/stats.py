"""Rates with Wilson intervals, and agreement between two engines on paired outcomes.

Every figure comes from statsmodels: Wilson 95% intervals, Cohen's kappa, the exact
(binomial) McNemar test on the discordant pairs, and the exact one-sided binomial test of an
agreement against a floor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats as scipy_stats
from statsmodels.stats.contingency_tables import mcnemar
from statsmodels.stats.inter_rater import cohens_kappa
from statsmodels.stats.proportion import binom_test, proportion_confint

# The significance level of every test in results: the Wilson intervals are its 1 - alpha.
SIGNIFICANCE_ALPHA = 0.05


def rate(outcomes: Sequence[bool]) -> dict:
    """{rate, ci95: [lo, hi], n} for a list of binary outcomes (rate None when n = 0)."""
    n = len(outcomes)
    if n == 0:
        return {"rate": None, "ci95": [None, None], "n": 0}
    successes = int(sum(bool(o) for o in outcomes))
    lo, hi = proportion_confint(successes, n, alpha=SIGNIFICANCE_ALPHA, method="wilson")
    return {"rate": successes / n, "ci95": [float(lo), float(hi)], "n": n}


def mean_interval(values: Sequence[float]) -> dict:
    """{mean, ci95: [lo, hi], n}: the mean of independent values, with a Student t 95% interval on
    it (of zero width for one value or where every value is the same; None for none)."""
    n = len(values)
    if n == 0:
        return {"mean": None, "ci95": [None, None], "n": 0}
    data = np.asarray(values, dtype=float)
    mean = float(data.mean())
    if n == 1 or np.all(data == data[0]):
        return {"mean": mean, "ci95": [mean, mean], "n": n}
    half = float(scipy_stats.t.ppf(1.0 - SIGNIFICANCE_ALPHA / 2.0, n - 1) * data.std(ddof=1) / np.sqrt(n))
    return {"mean": mean, "ci95": [mean - half, mean + half], "n": n}


def mean_rate(values: Sequence[float]) -> dict:
    """{rate, ci95: [lo, hi], n} for per-episode shares in [0, 1] (each episode's share of its six
    pushes held): their mean, with a Student t 95% interval on it, clipped to [0, 1] (an
    interval of zero width when every share is the same)."""
    entry = mean_interval(values)
    if entry["n"] == 0:
        return {"rate": None, "ci95": [None, None], "n": 0}
    lo, hi = entry["ci95"]
    return {"rate": entry["mean"], "ci95": [max(0.0, lo), min(1.0, hi)], "n": entry["n"]}


def agreement(a: Sequence[bool], b: Sequence[bool]) -> dict:
    """How well two engines' paired outcomes agree.

    Returns:
        agreement: fraction of pairs with the same outcome;
        kappa: Cohen's kappa (None where it is undefined: both engines constant and equal);
        mcnemar_p: exact McNemar p-value for a difference in rates (1.0 with no discordant pair);
        rate_delta: rate(a) - rate(b);
        n: number of pairs; table: [[both, a only], [b only, neither]].
    """
    if len(a) != len(b):
        raise ValueError(f"paired outcomes differ in length: {len(a)} vs {len(b)}")
    n = len(a)
    if n == 0:
        return {"agreement": None, "kappa": None, "mcnemar_p": None, "rate_delta": None, "n": 0, "table": None}
    x, y = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    table = np.array([[np.sum(x & y), np.sum(x & ~y)], [np.sum(~x & y), np.sum(~x & ~y)]])
    expected = (x.mean() * y.mean()) + ((1 - x.mean()) * (1 - y.mean()))
    kappa = None if math.isclose(expected, 1.0) else float(cohens_kappa(table, return_results=False))
    discordant = table[0, 1] + table[1, 0]
    p_value = 1.0 if discordant == 0 else float(mcnemar(table, exact=True).pvalue)
    return {
        "agreement": float(np.mean(x == y)),
        "kappa": kappa,
        "mcnemar_p": p_value,
        "rate_delta": float(x.mean() - y.mean()),
        "n": n,
        "table": table.tolist(),
    }


def min_discordant_to_reject(alpha: float) -> int:
    """The fewest discordant pairs with which an exact two-sided McNemar test can reject at `alpha`.

    With d discordant pairs the most extreme split (all d one way) has p = min(1, 2 * 0.5**d), so
    with fewer pairs than this no outcome reaches p < alpha (6 at alpha 0.05: p = 0.031; 5 give 0.0625).

    Raises:
        ValueError: alpha is not strictly between 0 and 1.
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be strictly between 0 and 1, got {alpha}")
    discordant = 1
    while mcnemar([[0, discordant], [0, 0]], exact=True).pvalue >= alpha:
        discordant += 1
    return discordant


def below_floor_p(agreed: int, n: int, floor: float) -> float:
    """Exact one-sided binomial p-value that the true agreement is below `floor`, from `agreed` of `n` pairs."""
    if n == 0:
        return 1.0
    return float(binom_test(agreed, n, prop=floor, alternative="smaller"))
