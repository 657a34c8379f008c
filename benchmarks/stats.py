"""Rates with Wilson intervals, and agreement between two engines on paired outcomes.

Every figure comes from statsmodels: Wilson 95% intervals, Cohen's kappa, and the exact
(binomial) McNemar test on the discordant pairs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from statsmodels.stats.contingency_tables import mcnemar
from statsmodels.stats.inter_rater import cohens_kappa
from statsmodels.stats.proportion import proportion_confint


def rate(outcomes: Sequence[bool]) -> dict:
    """{rate, ci95: [lo, hi], n} for a list of binary outcomes (rate None when n = 0)."""
    n = len(outcomes)
    if n == 0:
        return {"rate": None, "ci95": [None, None], "n": 0}
    successes = int(sum(bool(o) for o in outcomes))
    lo, hi = proportion_confint(successes, n, alpha=0.05, method="wilson")
    return {"rate": successes / n, "ci95": [float(lo), float(hi)], "n": n}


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
