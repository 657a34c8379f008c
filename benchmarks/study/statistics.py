"""Does adversarial training beat self-training? The study's statistics, per engine.

The unit is the trained network, not the episode. Episodes of one network share its weights,
so they are not independent trials: how often a network holds varies from one seed (one
pretraining draw and fine-tuning) to the next far more than its episodes' binomial noise
(intraclass correlations of 0.01 to 0.74 by object in a standard MuJoCo study). And the
conditions are paired: every condition of a seed starts from that seed's pretrained network and
shares its random streams.

The method, a paired seed-level analysis:
- per network (object, condition, seed), its test episodes' held rate after the push;
- per seed, the difference between a condition's network and the reference's network of the
  same seed and object; per object, the mean of those differences over seeds;
- pooled over objects, per seed the mean of its per-object differences, then the mean over seeds;
- a one-sample t test of the seeds' differences against 0 (scipy.stats.ttest_1samp) gives the
  p-value and the t 95% interval; Holm's correction runs within each family (the pooled
  comparisons; the per-object ones).

Why this one: it needs no model of how episodes correlate within a network, and it uses the
pairing (the seeds' differences vary little even where their rates vary much). A GEE clustered
by network has sandwich errors biased low with 5 to 10 clusters, and statsmodels' mixed logistic
models are Bayesian approximations; the t interval of a mean over seeds is exact for normal
differences and close for the means of 20 to 50 episodes. benchmarks.study.coverage checks its
coverage on simulated studies with a known clustered effect and a known null.

Per cell (object, condition): the networks, the episodes per network, the intraclass correlation
(one-way ANOVA estimator, ICC(1), from scipy.stats.f_oneway's F over the cell's networks) and the
design effect 1 + (m - 1) ICC: how many episodes count as one independent trial. Per object, how
much of the networks' variance lies between seeds (each seed its own pretraining draw), from a
two-way ANOVA of the per-network rates on condition and seed (statsmodels).

A cell whose training had no signal (the condition's networks never lifted the object in
training, or its adversary never snatched) is shown as "no training signal" and left out of the
tests.

The earlier, episode-level analysis is kept once beside it (`episode_level`): a binomial GLM
(logit) of held on object and condition over the pooled counts, Type II likelihood-ratio tests,
Wald odds ratios, Newcombe differences and per-object Fisher tests, Holm within each family. It
counts every episode as an independent trial, so its intervals are too narrow.

The human-derived rows (the human-model adversary and the User replays) are also compared with
the simulated adversary (the learned one) directly, the learned row as the reference: a family of
its own.
"""

from __future__ import annotations

import gc
import math
import warnings

import numpy as np
import pandas as pd
import patsy
import statsmodels.api as sm
from scipy import stats as scipy_stats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.power import NormalIndPower, TTestPower
from statsmodels.stats.proportion import confint_proportions_2indep, test_proportions_2indep

from benchmarks.learning.train_suite import PRETRAINED

SIGNIFICANCE = 0.05
"""Family-wise error rate of the Holm-corrected comparisons."""

POWER = 0.8
"""The power at which the design's smallest detectable difference is stated."""

SEPARATION_LOG_ODDS = 15.0
"""A fitted log odds ratio beyond this (an odds ratio over 3 million) means the fit ran off to
infinity because of separation; its Wald interval and p-value mean nothing then."""

UNBOUNDED_LOG_ODDS = 50.0
"""A Wald interval reaching past this log odds ratio (e^50) is unbounded in practice: too few
outcomes to estimate the ratio, even when the estimate itself is moderate."""

REFERENCE = "self-trained"
"""The condition every adversarial condition is compared against."""

SIMULATED = "learned"
"""The simulated adversary, which the human-derived rows are compared with directly."""

Counts = dict[tuple[str, str], tuple[int, int]]
"""(object, condition) -> (episodes held after the push, test episodes)."""


def _fit(frame: pd.DataFrame, formula: str):
    design = patsy.dmatrix(formula, frame, return_type="dataframe")
    endog = np.column_stack([frame["held"], frame["n"] - frame["held"]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # separation warnings: a cell at 0% or 100% is expected
        return sm.GLM(endog, design, family=sm.families.Binomial()).fit()


def _saturated_llf(frame: pd.DataFrame) -> float:
    return float(sum(scipy_stats.binom.logpmf(k, n, k / n) for k, n in zip(frame["held"], frame["n"], strict=True)))


def _lr(full_llf: float, reduced_llf: float, df: int) -> dict:
    """A likelihood-ratio test; p is None with no degree of freedom (e.g. one object only)."""
    statistic = max(0.0, 2.0 * (full_llf - reduced_llf))
    return {"chi2": statistic, "df": df, "p": float(scipy_stats.chi2.sf(statistic, df)) if df > 0 else None}


def _p(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3g}"


def _difference(held_a: int, n_a: int, held_b: int, n_b: int) -> dict:
    lo, hi = confint_proportions_2indep(held_a, n_a, held_b, n_b, method="newcomb", compare="diff")
    return {"diff": held_a / n_a - held_b / n_b, "ci95": [float(lo), float(hi)]}


def episode_difference(held_a: int, n_a: int, held_b: int, n_b: int) -> dict:
    """The episode-level pooled difference of two rates: Newcombe's 95% interval, and the two-sided
    p of a z test of two proportions (statsmodels), every episode counted as independent."""
    _, p = test_proportions_2indep(held_a, n_a, held_b, n_b, method="score", compare="diff")
    return {**_difference(held_a, n_a, held_b, n_b), "p": float(p)}


def _conclusion(p_holm: float | None, diff: float) -> str:
    if p_holm is None or p_holm >= SIGNIFICANCE:
        return "no difference detected"
    return "better" if diff > 0 else "worse"


def analyse_counts(counts: Counts, reference: str = "self-trained") -> dict:
    """The two-way analysis and the post-hoc comparisons on one engine's counts.

    Args:
        counts: (object, condition) -> (held after the push, episodes); every object must have
            the reference condition.
        reference: The condition the others are compared against.

    Returns:
        anova: Type II likelihood-ratio tests of condition, object and their interaction;
        overall: per condition, its odds ratio against the reference adjusted for object (Wald CI,
            p, Holm p), pooled rates and their difference (Newcombe CI), and a conclusion;
        per_object: per object and condition, rates, difference, sample odds ratio, Fisher p and
            Holm p, and a conclusion.
    """
    # The columns named: every cell may have been left out (no training signal), and the tables are then empty.
    frame = pd.DataFrame([{"object": o, "condition": c, "held": k, "n": n} for (o, c), (k, n) in counts.items()],
                         columns=["object", "condition", "held", "n"])
    objects = list(dict.fromkeys(frame["object"]))
    others = [c for c in dict.fromkeys(frame["condition"]) if c != reference]
    term = f"C(condition, Treatment(reference={reference!r}))"
    result: dict = {"model": f"binomial GLM (logit): held_after ~ C(object) + {term}", "reference": reference}
    total_held, total_n = int(frame["held"].sum()), int(frame["n"].sum())
    if 0 < total_held < total_n:
        additive = _fit(frame, f"C(object) + {term}")
        condition_only = _fit(frame, term)
        object_only = _fit(frame, "C(object)")
        n_cond, n_obj = frame["condition"].nunique(), len(objects)
        result["anova"] = {
            "condition": _lr(additive.llf, object_only.llf, n_cond - 1),
            "object": _lr(additive.llf, condition_only.llf, n_obj - 1),
            "condition:object": _lr(_saturated_llf(frame), additive.llf,
                                    len(frame) - (n_obj + n_cond - 1)),
        }
        params, conf = additive.params, additive.conf_int()
        pvalues = additive.pvalues
    else:
        result["anova"] = None
        result["anova_note"] = "every test outcome is the same, so the model is undefined"
        params = conf = pvalues = None

    overall = {}
    for condition in others:
        mine = frame[frame["condition"] == condition]
        ref = frame[(frame["condition"] == reference) & frame["object"].isin(mine["object"])]
        entry = {"rate": mine["held"].sum() / mine["n"].sum(), "reference_rate": ref["held"].sum() / ref["n"].sum(),
                 **_difference(int(mine["held"].sum()), int(mine["n"].sum()), int(ref["held"].sum()),
                               int(ref["n"].sum()))}
        name = f"{term}[T.{condition}]"
        if params is not None and name in params.index and (
                abs(params[name]) > SEPARATION_LOG_ODDS or not np.all(np.abs(conf.loc[name]) < UNBOUNDED_LOG_ODDS)):
            entry["odds_ratio"] = entry["p"] = None
            entry["note"] = ("odds ratio not estimable (separation, or too few outcomes: the condition's or the "
                             "reference's cells are at 0% or 100%, or its interval is unbounded); see the "
                             "difference and the per-object Fisher tests")
        elif params is not None and name in params.index:
            entry["odds_ratio"] = float(math.exp(params[name]))
            entry["odds_ratio_ci95"] = [float(math.exp(conf.loc[name, 0])), float(math.exp(conf.loc[name, 1]))]
            entry["p"] = float(pvalues[name])
        else:
            entry["odds_ratio"] = entry["p"] = None
        overall[condition] = entry
    _holm(list(overall.values()))

    per_object: dict[str, dict] = {}
    for name in objects:
        if (name, reference) not in counts:
            continue
        held_ref, n_ref = counts[(name, reference)]
        per_object[name] = {}
        for condition in others:
            if (name, condition) not in counts:
                continue
            held, n = counts[(name, condition)]
            odds, p = scipy_stats.fisher_exact([[held, n - held], [held_ref, n_ref - held_ref]])
            per_object[name][condition] = {"rate": held / n, "reference_rate": held_ref / n_ref,
                                           **_difference(held, n, held_ref, n_ref),
                                           "odds_ratio": float(odds) if math.isfinite(odds) else None,
                                           "p": float(p)}
    _holm([entry for by_condition in per_object.values() for entry in by_condition.values()])
    power = {}
    for name, by_condition in per_object.items():
        held_ref, n_ref = counts[(name, reference)]
        sizes = sorted({counts[(name, c)][1] for c in by_condition})
        power[name] = {"reference_rate": held_ref / n_ref, "n_reference": n_ref,
                       "by_n": {str(n): detectable_difference(held_ref / n_ref, n_ref, n) for n in sizes}}
    result["power"] = {"alpha": SIGNIFICANCE, "power": POWER, "per_object": power}
    result["overall"] = overall
    result["per_object"] = per_object
    return result


def detectable_difference(reference_rate: float, n_reference: int, n_condition: int,
                          alpha: float = SIGNIFICANCE, power: float = POWER) -> dict:
    """The smallest difference from the reference rate that a two-sided test of two proportions
    at `alpha` detects with probability `power`, given the two arms' sizes.

    The effect is solved on Cohen's arcsine scale h = 2 asin(sqrt(p1)) - 2 asin(sqrt(p0)) (the
    normal approximation, statsmodels' NormalIndPower), then turned back into rates above and
    below the reference; a direction that would leave [0, 1] is None.
    """
    if n_reference < 1 or n_condition < 1:
        return {"up": None, "down": None, "h": None}
    h = float(NormalIndPower().solve_power(effect_size=None, nobs1=n_condition, alpha=alpha, power=power,
                                            ratio=n_reference / n_condition, alternative="two-sided"))
    phi = 2.0 * math.asin(math.sqrt(min(max(reference_rate, 0.0), 1.0)))
    up = phi + h
    down = phi - h
    return {"h": h,
            "up": None if up > math.pi else math.sin(up / 2.0) ** 2 - reference_rate,
            "down": None if down < 0.0 else reference_rate - math.sin(down / 2.0) ** 2}


def _holm_corrected(p_values: list[float]) -> np.ndarray:
    """Holm's step-down correction of `p_values` (statsmodels' multipletests).

    multipletests calls gc.collect(), which walks every object of the process: 0.3 s a call in a
    process that holds torch and the engines, 2.4 s of a small study's report. The objects that
    exist before the call are frozen out of that walk (none of them is this call's garbage) and
    given back to the collector after it; the p-values are the same."""
    gc.freeze()
    try:
        return multipletests(p_values, alpha=SIGNIFICANCE, method="holm")[1]
    finally:
        gc.unfreeze()


def _holm(entries: list[dict]) -> None:
    """Add Holm-corrected p-values and a conclusion to each entry (in place)."""
    tested = [entry for entry in entries if entry.get("p") is not None]
    if tested:
        corrected = _holm_corrected([entry["p"] for entry in tested])
        for entry, p_holm in zip(tested, corrected, strict=True):
            entry["p_holm"] = float(p_holm)
    for entry in entries:
        entry.setdefault("p_holm", None)
        entry["conclusion"] = _conclusion(entry["p_holm"], entry["diff"])


def study_counts(results: dict, backend: str, excluded: frozenset = frozenset()) -> Counts:
    """One engine's (object, condition) -> (held after the push, episodes), pooled over seeds;
    the `excluded` (object, condition) cells left out."""
    counts = {}
    for condition, by_object in results["conditions"].items():
        for name, by_backend in by_object.items():
            cell = by_backend.get(backend)
            if cell and cell["after"]["n"] and (name, condition) not in excluded:
                held = round(cell["after"]["rate"] * cell["after"]["n"])
                counts[(name, condition)] = (held, cell["after"]["n"])
    return counts


# -- the network as the unit ------------------------------------------------------------------

Networks = dict[tuple[str, str, str], list[bool]]
"""(object, condition, seed) -> that network's test episodes, held after the push or not."""

NO_SIGNAL = "no training signal"
"""The verdict of a cell whose training could not teach anything: no lift, or no snatch."""

NOT_TESTABLE = "not testable"
"""The verdict of a comparison with fewer than two paired networks (or no spread between them)."""


def study_networks(results: dict, backend: str) -> Networks:
    """One engine's networks and their test outcomes (after the push), from results.json's runs."""
    networks = {}
    for condition, by_object in results["conditions"].items():
        for name, by_backend in by_object.items():
            for seed, run in (by_backend.get(backend) or {}).get("runs", {}).items():
                if run.get("after"):
                    networks[(name, condition, str(seed))] = [bool(o) for o in run["after"]]
    return networks


def no_signal_cells(results: dict, backend: str, untrained: tuple[str, ...] = (PRETRAINED,),
                    unpushed: tuple[str, ...] = ("self-trained",)) -> dict[tuple[str, str], str]:
    """The cells whose training had no signal, with the reason: no network of the cell lifted the
    object in training, or (for an adversarial row) its adversary never snatched."""
    found = {}
    for condition, by_object in results["conditions"].items():
        if condition in untrained:
            continue
        for name, by_backend in by_object.items():
            runs = list((by_backend.get(backend) or {}).get("runs", {}).values())
            if not runs:
                continue
            lifted = any(row.get("grasp_success") for run in runs for row in run.get("training_curve", []))
            if not lifted:
                found[(name, condition)] = "never lifted the object in training"
            elif condition not in unpushed and not any(run["training"]["snatches"] for run in runs):
                found[(name, condition)] = "its adversary never snatched in training"
    return found


def _rate(outcomes: list[bool]) -> float:
    return sum(outcomes) / len(outcomes)


def _mean_rate(rate: dict, objects: list[str], condition: str, seeds: list[str]) -> float | None:
    return float(np.mean([rate[(o, condition, s)] for o in objects for s in seeds])) if seeds else None


def paired_test(differences: list[float]) -> dict:
    """The mean of per-seed paired differences, its t 95% interval and two-sided p (scipy).

    The differences are rounded to 12 decimals first: they are differences of ratios of episode
    counts, and float noise would otherwise pass for a spread among equal ones."""
    differences = [round(d, 12) for d in differences]
    entry: dict = {"networks": len(differences), "diff": float(np.mean(differences)) if differences else None,
                   "ci95": None, "p": None}
    if len(differences) < 2:
        entry["note"] = "fewer than two paired networks"
        return entry
    entry["sd"] = float(np.std(differences, ddof=1))
    if entry["sd"] == 0.0:
        entry["ci95"] = [entry["diff"], entry["diff"]]
        if entry["diff"] == 0.0:
            entry["p"] = 1.0
        else:
            entry["note"] = "every seed differs by the same amount: no spread to test against"
        return entry
    test = scipy_stats.ttest_1samp(differences, 0.0)
    interval = test.confidence_interval(0.95)
    entry["ci95"] = [float(interval.low), float(interval.high)]
    entry["p"] = float(test.pvalue)
    return entry


def intraclass_correlation(groups: list[list[bool]]) -> dict:
    """ICC(1) of binary outcomes grouped by network (one-way ANOVA: F from scipy.stats.f_oneway),
    and the design effect 1 + (m - 1) max(ICC, 0) at the mean group size m."""
    sizes = [len(g) for g in groups]
    m = float(np.mean(sizes)) if sizes else 0.0
    entry = {"networks": len(groups), "episodes_per_network": m, "icc": None, "design_effect": None}
    values = [o for g in groups for o in g]
    if len(groups) < 2 or m < 2 or len(set(values)) < 2:
        return entry
    within = [g for g in groups if len(set(g)) > 1]
    if not within:  # every network always or never holds: all the variance is between networks
        entry["icc"] = 1.0
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            f = float(scipy_stats.f_oneway(*[np.asarray(g, dtype=float) for g in groups]).statistic)
        entry["icc"] = (f - 1.0) / (f + m - 1.0) if math.isfinite(f) else None
    if entry["icc"] is not None:
        entry["design_effect"] = 1.0 + (m - 1.0) * max(entry["icc"], 0.0)
    return entry


def seed_variance(rates: dict[tuple[str, str], float]) -> dict | None:
    """How much of one object's per-network rates lies between seeds: a two-way ANOVA of rate on
    condition and seed (statsmodels OLS, Type II), the seed's variance component
    max(0, (MS_seed - MS_residual) / conditions) against the residual's."""
    frame = pd.DataFrame([{"condition": c, "seed": s, "rate": r} for (c, s), r in rates.items()])
    if frame["seed"].nunique() < 2 or frame["condition"].nunique() < 2 or len(frame) <= (
            frame["seed"].nunique() + frame["condition"].nunique() - 1):
        return None
    fit = sm.OLS.from_formula("rate ~ C(condition) + C(seed)", frame).fit()
    # Where a term explains nothing (every seed's rates alike, as on an object no network lifts),
    # its F test is undefined and statsmodels says so with warnings; the sums of squares read
    # here are still defined (zero), and the share is then None below.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table = sm.stats.anova_lm(fit, typ=2)
    ms = table["sum_sq"] / table["df"]
    conditions = frame["condition"].nunique()
    between = max(0.0, float(ms["C(seed)"] - ms["Residual"]) / conditions)
    residual = float(ms["Residual"])
    total = between + residual
    return {"between_seeds": between, "within_seed": residual,
            "share_between_seeds": between / total if total > 0 else None}


def analyse_networks(networks: Networks, reference: str = "self-trained",
                     excluded: dict[tuple[str, str], str] | None = None, details: bool = True) -> dict:
    """The paired seed-level analysis of one engine's networks (see the module's docstring).

    Args:
        networks: (object, condition, seed) -> test outcomes.
        reference: The condition the others are compared against.
        excluded: (object, condition) -> why the cell has no training signal; those cells are
            shown with that verdict and left out of every test.
        details: Also the cells' clustering, the seeds' variance share and the power (False: the
            comparisons only, as benchmarks.study.coverage's thousands of simulated studies need).

    Returns:
        method; overall: per condition, the pooled paired difference over seeds (networks, diff,
        ci95, p, p_holm, conclusion, the objects pooled); per_object: the same per object and
        condition, with the mean rates; cells: per object and condition, networks, episodes per
        network, ICC and design effect; seed_variance per object; power: per object, the smallest
        paired difference a t test over its seeds detects with 80% power.
    """
    excluded = excluded or {}
    objects = list(dict.fromkeys(o for o, _, _ in networks))
    conditions = list(dict.fromkeys(c for _, c, _ in networks))
    others = [c for c in conditions if c != reference]
    rate = {key: _rate(outcomes) for key, outcomes in networks.items() if outcomes}
    seeds_of = {}
    for o, c, seed in rate:
        seeds_of.setdefault((o, c), []).append(seed)

    def usable(name: str, condition: str) -> bool:
        return (name, condition) not in excluded and (name, reference) not in excluded

    per_object: dict[str, dict] = {}
    differences: dict[tuple[str, str], dict[str, float]] = {}
    for name in objects:
        if (name, reference) not in seeds_of:
            continue
        per_object[name] = {}
        for condition in others:
            if (name, condition) not in seeds_of:
                continue
            paired = [s for s in seeds_of[(name, condition)] if (name, reference, s) in rate]
            if not usable(name, condition):
                why = excluded.get((name, condition)) or f"{reference}: {excluded[(name, reference)]}"
                per_object[name][condition] = {"networks": len(paired), "diff": None, "ci95": None, "p": None,
                                               "excluded": why}
                continue
            differences[(name, condition)] = {s: rate[(name, condition, s)] - rate[(name, reference, s)]
                                              for s in paired}
            per_object[name][condition] = {
                "rate": float(np.mean([rate[(name, condition, s)] for s in paired])) if paired else None,
                "reference_rate": float(np.mean([rate[(name, reference, s)] for s in paired])) if paired else None,
                **paired_test(list(differences[(name, condition)].values()))}
    overall = {}
    for condition in others:
        pooled = [o for o in per_object if (o, condition) in differences]
        seeds = sorted(set.intersection(*[set(differences[(o, condition)]) for o in pooled]) if pooled else set())
        by_seed = [float(np.mean([differences[(o, condition)][s] for o in pooled])) for s in seeds]
        overall[condition] = {
            "objects": pooled,
            "rate": _mean_rate(rate, pooled, condition, seeds),
            "reference_rate": _mean_rate(rate, pooled, reference, seeds),
            **paired_test(by_seed)}
        if not pooled:
            overall[condition]["excluded"] = "no object with a training signal"
    _holm_paired(list(overall.values()))
    _holm_paired([e for by_condition in per_object.values() for e in by_condition.values()])
    result = {"method": "paired seed-level analysis: per-seed differences of per-network held rates, one-sample "
                        "t test over seeds (scipy.stats.ttest_1samp), t 95% interval, Holm within each family",
              "reference": reference, "overall": overall, "per_object": per_object,
              "excluded": {f"{o}/{c}": why for (o, c), why in excluded.items()}}
    if not details:
        return result
    cells = {name: {c: intraclass_correlation([networks[(name, c, s)] for s in seeds_of[(name, c)]])
                    for c in conditions if (name, c) in seeds_of} for name in objects}
    variance = {name: seed_variance({(c, s): rate[(name, c, s)] for c in conditions
                                     for s in seeds_of.get((name, c), [])}) for name in objects}
    power = {}
    for name, by_condition in per_object.items():
        spreads = [e["sd"] for e in by_condition.values() if e.get("sd")]
        n = max((e["networks"] for e in by_condition.values()), default=0)
        power[name] = {"networks": n, "sd_of_differences": float(np.median(spreads)) if spreads else None,
                       "detectable_difference": (detectable_paired_difference(float(np.median(spreads)), n)
                                                 if spreads and n >= 2 else None)}
    return {**result, "cells": cells, "seed_variance": variance,
            "power": {"alpha": SIGNIFICANCE, "power": POWER, "per_object": power}}


def detectable_paired_difference(sd: float, networks: int, alpha: float = SIGNIFICANCE,
                                 power: float = POWER) -> float:
    """The smallest mean paired difference a two-sided one-sample t test over `networks` seeds at
    `alpha` detects with probability `power`, when the seeds' differences have standard deviation
    `sd` (statsmodels' TTestPower)."""
    effect = TTestPower().solve_power(effect_size=None, nobs=networks, alpha=alpha, power=power,
                                      alternative="two-sided")
    return float(effect) * sd


def _holm_paired(entries: list[dict]) -> None:
    """Holm-corrected p-values and a verdict for each paired comparison (in place)."""
    _holm(entries)
    for entry in entries:
        if entry.get("excluded"):
            entry["conclusion"] = NO_SIGNAL
        elif entry["p"] is None:
            entry["conclusion"] = NOT_TESTABLE


def _with_reference(counts: Counts, reference: str) -> Counts:
    """The cells of the objects whose reference cell is there (not excluded)."""
    return {key: value for key, value in counts.items() if (key[0], reference) in counts}


def analyse_study(results: dict, human_derived: tuple[str, ...] = ()) -> dict:
    """The paired seed-level analysis per engine (and the episode-level one beside it), a sentence
    per engine, and where the engines disagree; with human_derived, also those rows against the
    simulated adversary (SIMULATED), per engine."""
    analysis: dict = {"per_backend": {}, "episode_level": {"per_backend": {}}}
    against, against_episodes = {}, {}
    for backend in results["backends"]:
        networks = study_networks(results, backend)
        excluded = no_signal_cells(results, backend)
        analysis["per_backend"][backend] = analyse_networks(networks, excluded=excluded)
        counts = study_counts(results, backend, frozenset(excluded))
        analysis["episode_level"]["per_backend"][backend] = analyse_counts(_with_reference(counts, REFERENCE))
        mine = {key: value for key, value in networks.items() if key[1] in human_derived or key[1] == SIMULATED}
        if SIMULATED in {c for _, c, _ in mine} and len({c for _, c, _ in mine}) > 1:
            against[backend] = analyse_networks(mine, reference=SIMULATED, excluded=excluded)
            mine_counts = {key: value for key, value in counts.items()
                           if key[1] in human_derived or key[1] == SIMULATED}
            against_episodes[backend] = analyse_counts(_with_reference(mine_counts, SIMULATED), reference=SIMULATED)
    analysis["summary"] = {b: summary_sentences(a, b) for b, a in analysis["per_backend"].items()}
    if against:
        analysis["against_simulated"] = against
        analysis["episode_level"]["against_simulated"] = against_episodes
    if len(results["backends"]) == 2:
        names = tuple(results["backends"])
        first, second = (analysis["per_backend"][b] for b in names)
        disagreements = _disagreements(first, second, names)
        if all(b in against for b in names):
            disagreements += _disagreements(against[names[0]], against[names[1]], names)
        analysis["disagreements"] = disagreements
    return analysis


def _disagreements(first: dict, second: dict, names: tuple[str, str]) -> list[dict]:
    """The comparisons of one family (pooled, then per object) whose conclusions differ between
    two engines' analyses."""
    found = []
    reference = first["reference"]
    for condition, entry in first["overall"].items():
        other = second["overall"].get(condition)
        if other and other["conclusion"] != entry["conclusion"]:
            found.append({"object": "all", "condition": condition, "reference": reference,
                          names[0]: entry["conclusion"], names[1]: other["conclusion"]})
    for name, by_condition in first["per_object"].items():
        for condition, entry in by_condition.items():
            other = second["per_object"].get(name, {}).get(condition)
            if other and other["conclusion"] != entry["conclusion"]:
                found.append({"object": name, "condition": condition, "reference": reference,
                              names[0]: entry["conclusion"], names[1]: other["conclusion"]})
    return found


def _points(value: float | None) -> str:
    return "n/a" if value is None else f"{value * 100:+.0f}"


def _interval(entry: dict) -> str:
    ci = entry.get("ci95")
    return "" if not ci else f" [{_points(ci[0])}, {_points(ci[1])}]"


def summary_sentences(analysis: dict, backend: str) -> list[str]:
    """What the paired analysis means, in words."""
    lines = []
    reference = analysis["reference"]
    better = [k for k, v in analysis["overall"].items() if v["conclusion"] == "better"]
    worse = [k for k, v in analysis["overall"].items() if v["conclusion"] == "worse"]
    for condition, entry in analysis["overall"].items():
        if entry.get("excluded") or entry["rate"] is None:
            lines.append(f"{condition}: {entry.get('excluded') or 'no paired networks'}; not tested.")
            continue
        p_holm = _p(entry["p_holm"])
        lines.append(
            f"{condition}: held after the push in {entry['rate']:.0%} of test episodes against "
            f"{entry['reference_rate']:.0%} {reference} on the same seeds "
            f"(paired difference {_points(entry['diff'])} points"
            f"{_interval(entry)} over {entry['networks']} seed(s), {len(entry['objects'])} object(s)); "
            f"Holm p = {p_holm}: {entry['conclusion']}.")
    if better:
        lines.append(f"So in {backend}, {_what(better)} gave more robust grasps than self-training, beyond what the "
                     "networks' spread explains.")
    elif not worse:
        lines.append(f"So in {backend}, no adversarial condition beat self-training by more than the networks' spread "
                     "explains at this number of seeds.")
    if worse:
        lines.append(f"In {backend}, {_what(worse)} gave less robust grasps than self-training.")
    significant = [f"{c} on {o} ({_points(v['diff'])} points, Holm p = {v['p_holm']:.3g})"
                   for o, by_c in analysis["per_object"].items() for c, v in by_c.items()
                   if v["conclusion"] in ("better", "worse")]
    lines.append("Per object, the comparisons that survive the Holm correction: "
                 + ("; ".join(significant) if significant else "none") + ".")
    return lines


def _paired_tables(result: dict) -> list[str]:
    """One family's pooled table and per-object table (paired over seeds, Holm)."""
    reference = result["reference"]
    lines = [f"| condition vs {reference} | seeds | rate | {reference} | paired difference [95% CI] | p | Holm p "
             "| conclusion |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for condition, e in result["overall"].items():
        rate = "n/a" if e["rate"] is None else f"{e['rate']:.0%}"
        ref = "n/a" if e["reference_rate"] is None else f"{e['reference_rate']:.0%}"
        lines.append(f"| {condition} | {e['networks']} | {rate} | {ref} | {_points(e['diff'])}{_interval(e)} "
                     f"| {_p(e['p'])} | {_p(e['p_holm'])} | {e['conclusion']} |")
    lines += ["", "Per object (paired over seeds, Holm over all object-condition pairs; difference in points "
              "[95% CI], Holm p):", "", "| condition | " + " | ".join(result["per_object"]) + " |",
              "| --- |" + " --- |" * len(result["per_object"])]
    for condition in result["overall"]:
        cells = []
        for by_condition in result["per_object"].values():
            e = by_condition.get(condition)
            if e is None:
                cells.append("n/a")
            elif e.get("excluded"):
                cells.append(NO_SIGNAL)
            elif e["p_holm"] is None:
                cells.append(f"{_points(e['diff'])} ({NOT_TESTABLE})")
            else:
                passes = ", passes Holm" if e["p_holm"] < SIGNIFICANCE else ""
                cells.append(f"{_points(e['diff'])}{_interval(e)} (p {e['p_holm']:.2g}{passes})")
        lines.append(f"| {condition} | " + " | ".join(cells) + " |")
    return lines


def _clustering_lines(result: dict) -> list[str]:
    """Per cell: networks x episodes per network, ICC and design effect; per object, the seeds' share."""
    objects = list(result["cells"])
    conditions = list(dict.fromkeys(c for by_condition in result["cells"].values() for c in by_condition))
    lines = ["Clustering: per cell, networks x test episodes per network, the intraclass correlation of "
             "episodes within a network (ICC) and the design effect (how many episodes count as one independent "
             "trial):", "", "| condition | " + " | ".join(objects) + " |", "| --- |" + " --- |" * len(objects)]
    for condition in conditions:
        cells = []
        for name in objects:
            e = result["cells"][name].get(condition)
            if e is None:
                cells.append("n/a")
                continue
            icc = "n/a" if e["icc"] is None else f"{e['icc']:.2f}"
            effect = "n/a" if e["design_effect"] is None else f"{e['design_effect']:.1f}"
            cells.append(f"{e['networks']}x{e['episodes_per_network']:.0f}, ICC {icc}, DE {effect}")
        lines.append(f"| {condition} | " + " | ".join(cells) + " |")
    shares = [f"{name} {v['share_between_seeds']:.0%}" for name, v in result["seed_variance"].items()
              if v and v["share_between_seeds"] is not None]
    lines += ["", "Share of the per-network rates' variance that lies between seeds (each seed its own "
              "pretraining draw and random streams; two-way ANOVA on condition and seed): "
              + (", ".join(shares) if shares else "n/a (fewer than two seeds)") + "."]
    power = result["power"]
    detectable = [f"{name} {_points(v['detectable_difference'])[1:]} points ({v['networks']} seeds, sd of the "
                  f"differences {v['sd_of_differences'] * 100:.0f})"
                  for name, v in power["per_object"].items() if v["detectable_difference"] is not None]
    lines += ["", f"Power: the smallest paired difference a t test over the seeds detects at alpha = "
              f"{power['alpha']:g} with {power['power']:.0%} power, per object, at the measured spread of the "
              "seeds' differences: " + ("; ".join(detectable) if detectable else "n/a") + "."]
    if result["excluded"]:
        lines += ["", "No training signal, left out of the tests: "
                  + "; ".join(f"{key} ({why})" for key, why in result["excluded"].items()) + "."]
    return lines


def _power_lines(power: dict) -> list[str]:
    """The smallest detectable difference per object, as a table."""
    lines = ["", f"Power: the smallest difference from self-trained that a two-sided test at alpha = "
             f"{power['alpha']:g} detects with {power['power']:.0%} power, given each arm's test episodes "
             "(normal approximation on the arcsine scale), in points up / down:", "",
             "| object | self-trained (n) | condition n | detectable difference up / down |",
             "| --- | --- | --- | --- |"]
    for name, entry in power["per_object"].items():
        for n, d in entry["by_n"].items():
            up = "beyond 100%" if d["up"] is None else f"+{d['up'] * 100:.0f}"
            down = "below 0%" if d["down"] is None else f"-{d['down'] * 100:.0f}"
            lines.append(f"| {name} | {entry['reference_rate']:.0%} ({entry['n_reference']}) | {n} | {up} / {down} |")
    return lines


def _comparison_tables(result: dict) -> list[str]:
    """One family's overall table (adjusted odds ratios) and per-object table (Fisher, Holm)."""
    reference = result["reference"]
    lines = [f"| condition vs {reference} | rate | {reference} | difference [95% CI] | OR (adj.) [95% CI] "
             "| p | Holm p | conclusion |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for condition, e in result["overall"].items():
        odds = "n/a" if e.get("odds_ratio") is None else (
            f"{e['odds_ratio']:.2f} [{e['odds_ratio_ci95'][0]:.2f}, {e['odds_ratio_ci95'][1]:.2f}]")
        lines.append(f"| {condition} | {e['rate']:.0%} | {e['reference_rate']:.0%} | {e['diff'] * 100:+.0f} "
                     f"[{e['ci95'][0] * 100:+.0f}, {e['ci95'][1] * 100:+.0f}] | {odds} | {_p(e['p'])} "
                     f"| {_p(e['p_holm'])} | {e['conclusion']} |")
    lines += ["", "Per object (Fisher's exact test, Holm over all object-condition pairs; difference in "
              "points, Holm p):", "", "| condition | " + " | ".join(result["per_object"]) + " |",
              "| --- |" + " --- |" * len(result["per_object"])]
    for condition in result["overall"]:
        cells = []
        for by_condition in result["per_object"].values():
            e = by_condition.get(condition)
            passes = e is not None and e["p_holm"] is not None and e["p_holm"] < SIGNIFICANCE
            cells.append("n/a" if e is None else
                         f"{e['diff'] * 100:+.0f} (p {e['p_holm']:.2g}{', passes Holm' if passes else ''})")
        lines.append(f"| {condition} | " + " | ".join(cells) + " |")
    return lines


def against_simulated_sentence(result: dict, backend: str) -> str:
    """In words: do the human-derived rows beat the simulated adversary in this engine?"""
    better = [c for c, e in result["overall"].items() if e["conclusion"] == "better"]
    worse = [c for c, e in result["overall"].items() if e["conclusion"] == "worse"]
    verdict = (f"{', '.join(better)} beat the {result['reference']} adversary" if better else
               f"no human-derived row beat the {result['reference']} adversary by more than chance explains")
    return (f"In {backend}, {verdict}" + (f"; {', '.join(worse)} did worse than it" if worse else "")
            + " (pooled over objects, Holm over the human-derived rows).")


def statistics_markdown(analysis: dict) -> list[str]:
    """The statistics section of results.md: the paired analysis, then the episode-level figures once."""
    lines = ["## Statistics: adversarial training against self-training (held after the push)", "",
             "The unit is the trained network: per seed, each condition's network is compared with the self-trained "
             "network of the same seed and object (a paired seed-level analysis, t test over seeds, Holm within "
             "each family; docs/study-design.md#the-statistics-in-resultsmd).", ""]
    for backend, result in analysis["per_backend"].items():
        lines += [f"### {backend}", "", *_paired_tables(result), "", *_clustering_lines(result), "",
                  *analysis["summary"][backend], ""]
    if analysis.get("against_simulated"):
        lines += ["## Statistics: the human-derived adversaries against the simulated one (held after the push)", ""]
    for backend, result in analysis.get("against_simulated", {}).items():
        lines += [f"### {backend}: the human-derived adversaries against the simulated ({result['reference']}) one",
                  "", f"The same paired analysis on the {result['reference']} and human-derived rows only, the "
                  f"{result['reference']} row as the reference (a family of its own for Holm).", ""]
        lines += _paired_tables(result)
        lines += ["", against_simulated_sentence(result, backend), ""]
    if "disagreements" in analysis:
        if analysis["disagreements"]:
            lines += ["## Where the engines disagree", ""]
            for d in analysis["disagreements"]:
                engines = [k for k in d if k not in ("object", "condition", "reference")]
                lines.append(f"- {d['condition']} against {d['reference']} on {d['object']}: "
                             + "; ".join(f"{k}: {d[k]}" for k in engines))
        else:
            lines += ["The engines reach the same conclusion on every comparison."]
        lines.append("")
    episodes = analysis.get("episode_level")
    if episodes:
        lines += ["## Episode-level figures (the earlier analysis, for comparison)", "",
                  "The analysis of earlier results: every test episode counted as an independent trial (a binomial "
                  "GLM on the pooled counts, Newcombe differences, Fisher tests per object). Episodes of one network "
                  "are not independent, so these intervals are too narrow and their verdicts too confident; the "
                  "paired figures above replace them.", ""]
        for backend, result in episodes["per_backend"].items():
            lines += [f"### {backend} (episode-level)", "", f"Model: {result['model']}.", ""]
            if result["anova"]:
                lines += ["| effect (Type II LR test) | chi2 | df | p |", "| --- | --- | --- | --- |"]
                lines += [f"| {k} | {v['chi2']:.2f} | {v['df']} | {_p(v['p'])} |" for k, v in result["anova"].items()]
                lines.append("")
            lines += _comparison_tables(result)
            if result.get("power"):
                lines += _power_lines(result["power"])
            lines.append("")
        for backend, result in episodes.get("against_simulated", {}).items():
            lines += [f"### {backend} (episode-level): against the {result['reference']} adversary", "",
                      *_comparison_tables(result), ""]
    return lines


def _what(conditions: list[str]) -> str:
    """The rows named as what produced their grasps: the pretrained row was not trained at all."""
    trained = [c for c in conditions if c != PRETRAINED]
    parts = ([f"training against {', '.join(trained)}"] if trained else []) + (
        ["the pretrained network with no fine-tuning"] if PRETRAINED in conditions else [])
    return " and ".join(parts)
