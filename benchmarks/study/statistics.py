"""Does adversarial training beat self-training? The study's statistics, per engine.

The outcome is binary per test episode: did the robot still hold the object after the push. So
the model is a binomial GLM (logit link) of that outcome on object and condition, fitted to the
per-(object, condition) counts, which has the same likelihood as a per-episode logistic
regression. It was preferred to an OLS ANOVA on rates because the rates sit near 0 and 1 (where
their variance shrinks and a linear model predicts impossible values) and the cells differ in
size (three seeds for the non-replay rows, one for the replays); the GLM weights each cell by its
episodes. Type II likelihood-ratio tests: each main effect is tested by dropping it from the
additive model, the interaction by comparing the additive model with the saturated one (its
deviance).

Post-hoc, each adversarial condition against self-trained:
- overall: the condition's odds ratio in the additive model (adjusted for object), Wald 95% CI
  and p-value, plus the pooled difference in success rate with a Newcombe 95% CI;
- per object: Fisher's exact test, the difference in success rate (Newcombe CI) and the sample
  odds ratio.
p-values are Holm-corrected within each family (the overall comparisons; the per-object ones).

The human-derived rows (the human-model adversary and the User replays) are also compared with the
simulated adversary (the learned one) directly, by the same analysis restricted to those rows with
the learned row as the reference: a family of its own, Holm-corrected on its own.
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
from statsmodels.stats.power import NormalIndPower
from statsmodels.stats.proportion import confint_proportions_2indep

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
    frame = pd.DataFrame([{"object": o, "condition": c, "held": k, "n": n} for (o, c), (k, n) in counts.items()])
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


def study_counts(results: dict, backend: str) -> Counts:
    """One engine's (object, condition) -> (held after the push, episodes), pooled over seeds."""
    counts = {}
    for condition, by_object in results["conditions"].items():
        for name, by_backend in by_object.items():
            cell = by_backend.get(backend)
            if cell and cell["after"]["n"]:
                held = round(cell["after"]["rate"] * cell["after"]["n"])
                counts[(name, condition)] = (held, cell["after"]["n"])
    return counts


def analyse_study(results: dict, human_derived: tuple[str, ...] = ()) -> dict:
    """analyse_counts per engine, a sentence per engine, and where the engines disagree; with
    human_derived, also those rows against the simulated adversary (SIMULATED), per engine."""
    analysis = {"per_backend": {b: analyse_counts(study_counts(results, b)) for b in results["backends"]}}
    analysis["summary"] = {b: summary_sentences(a, b) for b, a in analysis["per_backend"].items()}
    against = {}
    for backend in results["backends"]:
        counts = {key: value for key, value in study_counts(results, backend).items()
                  if key[1] in human_derived or key[1] == SIMULATED}
        conditions = {condition for _, condition in counts}
        if SIMULATED in conditions and len(conditions) > 1:
            against[backend] = analyse_counts(counts, reference=SIMULATED)
    if against:
        analysis["against_simulated"] = against
    if len(results["backends"]) == 2:
        names = tuple(results["backends"])
        first, second = (analysis["per_backend"][b] for b in names)
        disagreements = _disagreements(first, second, names)
        if all(b in against for b in names):
            disagreements += _disagreements(against[names[0]], against[names[1]], names)
        for effect in ("condition", "object", "condition:object"):
            tests = [a["anova"][effect]["p"] < SIGNIFICANCE if a["anova"] and a["anova"][effect]["p"] is not None
                     else None for a in (first, second)]
            if tests[0] != tests[1]:
                disagreements.append({"object": "anova", "condition": effect, names[0]: tests[0], names[1]: tests[1]})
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


def summary_sentences(analysis: dict, backend: str) -> list[str]:
    """What the analysis means, in words."""
    lines = []
    anova = analysis["anova"]
    if anova is None:
        lines.append(f"In {backend}, {analysis['anova_note']}; nothing can be tested.")
    else:
        c, o, i = anova["condition"], anova["object"], anova["condition:object"]
        verdict = "does" if c["p"] is not None and c["p"] < SIGNIFICANCE else "does not detectably"
        lines.append(
            f"In {backend}, the training condition {verdict} change how often the grasp survives the push, "
            f"once object is accounted for (likelihood-ratio chi2 = {c['chi2']:.2f}, df = {c['df']}, "
            f"p = {_p(c['p'])}); "
            f"objects differ with p = {_p(o['p'])}, and the interaction (a condition helping some objects more "
            f"than others) has p = {_p(i['p'])}.")
    better = [k for k, v in analysis["overall"].items() if v["conclusion"] == "better"]
    worse = [k for k, v in analysis["overall"].items() if v["conclusion"] == "worse"]
    for condition, entry in analysis["overall"].items():
        odds = ("" if entry.get("odds_ratio") is None else
                f", odds ratio adjusted for object {entry['odds_ratio']:.2f} "
                f"[{entry['odds_ratio_ci95'][0]:.2f}, {entry['odds_ratio_ci95'][1]:.2f}]")
        p_holm = "n/a" if entry["p_holm"] is None else f"{entry['p_holm']:.3g}"
        lines.append(
            f"{condition}: held after the push in {entry['rate']:.0%} of test episodes against "
            f"{entry['reference_rate']:.0%} {analysis['reference']} (difference {entry['diff'] * 100:+.0f} points, "
            f"95% CI [{entry['ci95'][0] * 100:+.0f}, {entry['ci95'][1] * 100:+.0f}]){odds}; Holm p = {p_holm}: "
            f"{entry['conclusion']}.")
    if better:
        lines.append(f"So in {backend}, {_what(better)} gave more robust grasps than "
                     "self-training, beyond what chance explains.")
    elif not worse:
        lines.append(f"So in {backend}, no adversarial condition beat self-training by more than chance explains "
                     "at this sample size.")
    if worse:
        lines.append(f"In {backend}, {_what(worse)} gave less robust grasps than self-training.")
    significant = [f"{c} on {o} ({v['diff'] * 100:+.0f} points, Holm p = {v['p_holm']:.3g})"
                   for o, by_c in analysis["per_object"].items() for c, v in by_c.items()
                   if v["conclusion"] != "no difference detected"]
    lines.append("Per object, the comparisons that survive the Holm correction: "
                 + ("; ".join(significant) if significant else "none") + ".")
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
        p = "n/a" if e["p"] is None else f"{e['p']:.3g}"
        p_holm = "n/a" if e["p_holm"] is None else f"{e['p_holm']:.3g}"
        lines.append(f"| {condition} | {e['rate']:.0%} | {e['reference_rate']:.0%} | {e['diff'] * 100:+.0f} "
                     f"[{e['ci95'][0] * 100:+.0f}, {e['ci95'][1] * 100:+.0f}] | {odds} | {p} | {p_holm} "
                     f"| {e['conclusion']} |")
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
    """The statistics section of results.md."""
    lines = ["## Statistics: adversarial training against self-training (held after the push)", ""]
    for backend, result in analysis["per_backend"].items():
        lines += [f"### {backend}", "", f"Model: {result['model']}.", ""]
        if result["anova"]:
            lines += ["| effect (Type II LR test) | chi2 | df | p |", "| --- | --- | --- | --- |"]
            lines += [f"| {k} | {v['chi2']:.2f} | {v['df']} | {_p(v['p'])} |" for k, v in result["anova"].items()]
            lines.append("")
        lines += _comparison_tables(result)
        if result.get("power"):
            lines += _power_lines(result["power"])
        lines += ["", *analysis["summary"][backend], ""]
    if analysis.get("against_simulated"):
        lines += ["## Statistics: the human-derived adversaries against the simulated one (held after the push)", ""]
    for backend, result in analysis.get("against_simulated", {}).items():
        lines += [f"### {backend}: the human-derived adversaries against the simulated ({result['reference']}) one",
                  "", f"The same analysis on the {result['reference']} and human-derived rows only, the "
                  f"{result['reference']} row as the reference (a family of its own for Holm). Model: "
                  f"{result['model']}.", ""]
        lines += _comparison_tables(result)
        lines += ["", against_simulated_sentence(result, backend), ""]
    if "disagreements" in analysis:
        if analysis["disagreements"]:
            lines += ["## Where the engines disagree", ""]
            for d in analysis["disagreements"]:
                engines = [k for k in d if k not in ("object", "condition", "reference")]
                if d["object"] == "anova":
                    verdicts = {True: "significant", False: "not significant", None: "not testable"}
                    lines.append(f"- the {d['condition']} effect (Type II LR test, p < {SIGNIFICANCE}): "
                                 + "; ".join(f"{k}: {verdicts[d[k]]}" for k in engines))
                    continue
                lines.append(f"- {d['condition']} against {d['reference']} on {d['object']}: "
                             + "; ".join(f"{k}: {d[k]}" for k in engines))
        else:
            lines += ["The engines reach the same conclusion on every comparison."]
        lines.append("")
    return lines


def _what(conditions: list[str]) -> str:
    """The rows named as what produced their grasps: the pretrained row was not trained at all."""
    trained = [c for c in conditions if c != PRETRAINED]
    parts = ([f"training against {', '.join(trained)}"] if trained else []) + (
        ["the pretrained network with no fine-tuning"] if PRETRAINED in conditions else [])
    return " and ".join(parts)
