"""results.json and results.md, computed from a run's episode records and nothing else.

Definitions:
- grasp_success: over all candidates.
- held_after_push.<direction>: over the grasps that lifted the object, the fraction still held
  after that push.
- robust: over the grasps that lifted the object, the fraction held under all six pushes.
- failure_reasons: per failed grasp, its reason; push_failure_reasons: per push of a lifted
  grasp that was not held, its reason (episodes.jsonl's words, e.g. not_lifted for a drop).
- agreement.*.grasp: paired per candidate. agreement.*.push: paired per (candidate, direction)
  over the candidates that both engines lifted (a grasp disagreement is counted once, by the grasp,
  not again as six pushes). agreement.*.robust: paired per candidate, held through all six pushes
  (a failed grasp is not).
- agreement.*.mechanisms: each disagreement (a candidate's grasp, or a push of a candidate lifted
  in both) counted by its mechanism (benchmarks/protocol_suite/mechanisms.py); mechanisms_by_outcome splits the
  counts into grasp and push disagreements; agreement.<object>.disagreements lists them.
- agreement.*.verdict: whether the engines agree, by the rule of engine_verdict (agreement_rule).
- agreement is the run's first two engines; a run of more engines also has agreement_pairs.<a/b>,
  the same section for every pair of its engines, in the run's engine order.
"""

from __future__ import annotations

import itertools

from backends.protocol.pushes import DIRECTION_NAMES
from benchmarks.plumbing.records import EpisodeRecord
from benchmarks.plumbing.stats import SIGNIFICANCE_ALPHA, agreement, below_floor_p, min_discordant_to_reject, rate
from benchmarks.protocol_suite.mechanisms import MECHANISM_NOTES, MECHANISMS, count_mechanisms, paired_disagreements

# The engines should give the same outcome on at least this share of paired candidates.
AGREEMENT_FLOOR = 0.85
# Fewer paired candidates than this cannot hold enough discordant grasp pairs for the exact
# McNemar test to reject at SIGNIFICANCE_ALPHA whatever the engines do, so a run that small
# gets no verdict. Fixed by this rule before any run is looked at, not tuned to results.
MIN_PAIRED_CANDIDATES = min_discordant_to_reject(SIGNIFICANCE_ALPHA)

# Which (candidate, push) pairs a push agreement is over: those of candidates lifted in both engines
# (results.json, results.md and the regression baseline's cross-engine figure), or every candidate's,
# a failed grasp counting as six pushes not held (the older definition, which repeats a grasp
# disagreement six times; only tests/test_mechanisms.py still asks for it).
LIFTED_IN_BOTH, EVERY_CANDIDATE = "lifted_in_both", "every_candidate"

AGREE, DISAGREE, TOO_FEW = "agree", "disagree", "too_few_episodes"
VERDICT_WORDS = {AGREE: "the engines agree", DISAGREE: "the engines disagree",
                 TOO_FEW: "the engines cannot be compared: too few episodes to tell"}
VERDICT_SHORT = {AGREE: "agree", DISAGREE: "disagree", TOO_FEW: "too few to tell"}

# How a push that was not held reads for a person (results.md, the Rerun viewer); episodes.jsonl
# keeps the protocol's reason. not_lifted is the plain drop; one_finger left the object up but
# on one finger, which the viewer would otherwise show as a drop of an object still in the hand;
# sim_unstable says nothing about the grasp, only that the engine failed.
PUSH_LABELS = {"not_lifted": "dropped", "one_finger": "dropped (left on one finger)",
               "sim_unstable": "simulation unstable"}

# The two paired outcomes per candidate that the verdict tests: (rates differ, agreement) in words.
VERDICT_PARTS = {"grasp": ("grasp success rates differ", "grasp agreement"),
                 "robust": ("rates of holding through all six pushes differ", "all-six-pushes agreement")}

# What a grasp's failure reason means, for the legend under the failure table.
GRASP_REASON_NOTES = {
    "finger_landed": "a finger came down on top of the object, so the grasp was aborted",
    "not_lifted": "the object did not rise 5 cm",
    "one_finger": "the object rose but only one finger touched it",
    "out_of_workspace": "the grasp is out of the arm's reach",
    "ik_failed": "no joint solution for the approach, descent or lift",
    "sim_unstable": "the engine blew up or raised an error",
    "worker_died": "the worker process running the episode died on every attempt",
}


def push_label(push: dict) -> str:
    """One push outcome as a person reads it: held, dropped, or why it was not held."""
    if push["held"]:
        return "held"
    return PUSH_LABELS.get(push["reason"], f"dropped ({push['reason']})")


def _held(record: dict, direction: str) -> bool:
    return EpisodeRecord.from_json(record).held(direction)


def _robust(record: dict) -> bool:
    return bool(record["lifted"]) and all(_held(record, d) for d in DIRECTION_NAMES)


def _count(reasons: list[str]) -> dict[str, int]:
    return {reason: reasons.count(reason) for reason in sorted(set(reasons))}


def object_summary(records: list[dict]) -> dict:
    """One engine's figures for one object."""
    lifted = [r for r in records if r["lifted"]]
    walls = [r["wall_s"] for r in records if r["reason"] != "worker_died"]
    return {
        "candidates": len(records),
        "grasp_success": rate([r["lifted"] for r in records]),
        "held_after_push": {d: rate([_held(r, d) for r in lifted]) for d in DIRECTION_NAMES},
        "robust": rate([_robust(r) for r in lifted]),
        "failure_reasons": _count([r["reason"] for r in records if not r["lifted"]]),
        "push_failure_reasons": _count([p["reason"] for r in lifted for p in r["pushes"].values() if not p["held"]]),
        "episode_seconds": sum(walls) / len(walls) if walls else None,
        "sim_steps": sum(r["sim_steps"] for r in records),
    }


def paired_agreement(a: list[dict], b: list[dict], push_over: str = LIFTED_IN_BOTH) -> dict:
    """Agreement between two engines' records for the same candidates, and the disagreements' mechanisms.

    Args:
        a, b: The two engines' records.
        push_over: The push agreement's pairs: LIFTED_IN_BOTH (what results.json reports) or
            EVERY_CANDIDATE (a failed grasp counting as six pushes not held).

    Returns:
        grasp, push (with "over": push_over), robust: agreement figures (benchmarks.plumbing.stats.agreement);
        by_approach: grasp agreement split by whether a finger starts on the object;
        mechanisms: each mechanism's count of disagreements (benchmarks.protocol_suite.mechanisms), and
        mechanisms_by_outcome: the same split into grasp and push disagreements.
    """
    if push_over not in (LIFTED_IN_BOTH, EVERY_CANDIDATE):
        raise ValueError(f"push_over must be {LIFTED_IN_BOTH!r} or {EVERY_CANDIDATE!r}, got {push_over!r}")
    pairs = paired_records(a, b)
    pushed = [(x, y) for x, y in pairs if push_over == EVERY_CANDIDATE or (x["lifted"] and y["lifted"])]
    grasp = agreement([x["lifted"] for x, _ in pairs], [y["lifted"] for _, y in pairs])
    push = {**agreement(
        [_held(x, d) for x, _ in pushed for d in DIRECTION_NAMES],
        [_held(y, d) for _, y in pushed for d in DIRECTION_NAMES],
    ), "over": push_over}
    robust = agreement([_robust(x) for x, _ in pairs], [_robust(y) for _, y in pairs])
    split = {}
    for label, on in (("finger_on_object", True), ("fingers_clear", False)):
        subset = [(x, y) for x, y in pairs if x.get("finger_on_object") == on]
        split[label] = {
            "n": len(subset),
            "grasp_agreement": agreement([x["lifted"] for x, _ in subset],
                                         [y["lifted"] for _, y in subset])["agreement"],
        }
    disagreements = paired_disagreements(pairs)
    by_outcome = {"grasp": count_mechanisms(d for d in disagreements if d.push is None),
                  "push": count_mechanisms(d for d in disagreements if d.push is not None)}
    return {"grasp": grasp, "push": push, "robust": robust, "by_approach": split,
            "mechanisms": count_mechanisms(disagreements), "mechanisms_by_outcome": by_outcome}


def paired_records(a: list[dict], b: list[dict]) -> list[tuple[dict, dict]]:
    """The records of the candidates both sides ran, paired, in a's order."""
    by_candidate_b = {r["candidate"]: r for r in b}
    return [(r, by_candidate_b[r["candidate"]]) for r in a if r["candidate"] in by_candidate_b]


def engine_verdict(entry: dict) -> dict:
    """Whether two engines agree, from paired_agreement's figures, by a rule fixed in advance.

    Two outcomes per candidate are tested, each pair independent of the others: whether the grasp
    lifted (entry["grasp"]) and whether it held through all six pushes (entry["robust"], a failed
    grasp counting as not held). The per-(candidate, push) figures are not tested: a candidate's six
    pushes share one grasp, and a grasp that fails in one engine only would count six times.
    At SIGNIFICANCE_ALPHA, for both outcomes alike:
    - fewer than MIN_PAIRED_CANDIDATES paired candidates: too few episodes to tell;
    - disagree if the exact McNemar test rejects equal success rates, or the exact one-sided
      binomial test rejects "the engines give the same outcome at least AGREEMENT_FLOOR of the time";
    - agree if neither test rejects and both agreements are at least AGREEMENT_FLOOR;
    - otherwise (an agreement below the floor, but not significantly) too few episodes to tell.
    The floor is tested rather than compared: 5 of 6 candidates alike is under 0.85, yet engines
    that agree on 85% show 5 or fewer of 6 alike 62% of the time.

    Returns:
        verdict: AGREE, DISAGREE or TOO_FEW; reasons: what decided it, in words;
        grasp_below_floor_p, robust_below_floor_p: the binomial tests' p-values (None below the minimum).
    """
    n = entry["grasp"]["n"]
    if n < MIN_PAIRED_CANDIDATES:
        return {"verdict": TOO_FEW, "reasons": [f"{n} paired candidates, fewer than the {MIN_PAIRED_CANDIDATES} "
                                                f"a verdict needs"],
                "grasp_below_floor_p": None, "robust_below_floor_p": None}
    rejected, undecided, floor_p = [], [], {}
    for part, (rates_differ, agreement_word) in VERDICT_PARTS.items():
        figures = entry[part]
        (both, _), (_, neither) = figures["table"]
        floor_p[part] = below_floor_p(both + neither, figures["n"], AGREEMENT_FLOOR)
        if figures["mcnemar_p"] < SIGNIFICANCE_ALPHA:
            rejected.append(f"{rates_differ} (McNemar p = {figures['mcnemar_p']:.3g})")
        below = f"{agreement_word} {figures['agreement']:.2f} is below {AGREEMENT_FLOOR:.2f}"
        if floor_p[part] < SIGNIFICANCE_ALPHA:
            rejected.append(f"{below} (binomial p = {floor_p[part]:.3g})")
        elif figures["agreement"] < AGREEMENT_FLOOR:
            undecided.append(f"{below}, but not significantly (binomial p = {floor_p[part]:.3g})")
    verdict = DISAGREE if rejected else TOO_FEW if undecided else AGREE
    agreed = [f"no test rejects at alpha {SIGNIFICANCE_ALPHA:g}; the same outcome on at least "
              f"{AGREEMENT_FLOOR:.0%} of candidates for grasps and for all six pushes"]
    return {"verdict": verdict, "reasons": rejected or undecided or agreed,
            "grasp_below_floor_p": floor_p["grasp"], "robust_below_floor_p": floor_p["robust"]}


def agreement_rule() -> dict:
    """The verdict's parameters, as results.json records them."""
    return {"alpha": SIGNIFICANCE_ALPHA, "agreement_floor": AGREEMENT_FLOOR,
            "min_paired_candidates": MIN_PAIRED_CANDIDATES,
            "tests": "exact McNemar (rates), exact one-sided binomial against the floor (agreement)"}


def build_results(run: dict, records: list[dict]) -> dict:
    """The results document for a finished (or partly finished) run."""
    backends, objects = run["backends"], run["objects"]
    grouped: dict[tuple[str, str], list[dict]] = {}
    for record in sorted(records, key=lambda r: (r["backend"], r["object"], r["candidate"])):
        grouped.setdefault((record["object"], record["backend"]), []).append(record)
    results = {
        key: run[key] for key in ("suite", "backends", "robot", "seed", "preset", "settings", "versions")
    }
    sets = run.get("candidate_sets")  # a --grasps run has its own count per object
    results["complete"] = all(
        len(grouped.get((o, b), [])) == (len(sets[o]) if sets else run["candidates"]) for o in objects for b in backends
    )
    if "grasps_file" in run:
        results["grasps_file"] = run["grasps_file"]
    results["objects"] = {
        o: {b: object_summary(grouped.get((o, b), [])) for b in backends} for o in objects
    }
    pairs = list(itertools.combinations(backends, 2))
    if pairs:
        sections = {pair_name(pair): _pair_section(pair, objects, grouped) for pair in pairs}
        results["agreement"] = sections[pair_name(pairs[0])]
        if len(pairs) > 1:
            results["agreement_pairs"] = sections
        results["agreement_rule"] = agreement_rule()
    return results


def pair_name(pair: tuple[str, str]) -> str:
    """The key of a pair of engines in agreement_pairs: "first/second", in the run's engine order."""
    return "/".join(pair)


def _pair_section(pair: tuple[str, str], objects: list[str], grouped: dict) -> dict:
    """agreement.<object|overall> for one pair of engines."""
    first, second = pair
    sides = {o: (grouped.get((o, first), []), grouped.get((o, second), [])) for o in objects}
    sides["overall"] = tuple(
        pool_candidates([r for o in objects for r in grouped.get((o, b), [])]) for b in pair
    )
    section = {}
    for name, (a, b) in sides.items():
        figures = paired_agreement(a, b)
        section[name] = {"pair": [first, second], **figures, "verdict": engine_verdict(figures)}
        if name != "overall":  # the overall list would repeat the objects'
            section[name]["disagreements"] = [d.to_json() for d in paired_disagreements(paired_records(a, b))]
    return section


def pool_candidates(records: list[dict]) -> list[dict]:
    """Records with candidate keys unique across objects, for pooling."""
    return [{**r, "candidate": f"{r['object']}/{r['candidate']}"} for r in records]


def _fmt_rate(entry: dict) -> str:
    if entry["rate"] is None:
        return "- (n=0)"
    lo, hi = entry["ci95"]
    return f"{entry['rate']:.2f} [{lo:.2f}, {hi:.2f}] (n={entry['n']})"


def agreement_sentence(name: str, entry: dict) -> str:
    grasp, robust, push = entry["grasp"], entry["robust"], entry["push"]
    if grasp["n"] == 0:
        return f"- **{name}**: no paired episodes yet."
    verdict = entry["verdict"]
    pushes = (f"same push outcome on {push['agreement']:.0%} of {push['n']} (candidate, push) pairs lifted in both"
              if push["n"] else "no candidate lifted in both, so no push to compare")
    return (
        f"- **{name}**: {VERDICT_WORDS[verdict['verdict']]} ({'; '.join(verdict['reasons'])}): "
        f"same grasp outcome on {grasp['agreement']:.0%} of {grasp['n']} candidates "
        f"(success rates differ by {grasp['rate_delta']:+.2f}, McNemar p = {grasp['mcnemar_p']:.3g}), "
        f"same all-six-pushes outcome on {robust['agreement']:.0%} (McNemar p = {robust['mcnemar_p']:.3g}); "
        f"{pushes}."
    )


def _rule_lines(rule: dict) -> list[str]:
    alpha, floor, minimum = rule["alpha"], rule["agreement_floor"], rule["min_paired_candidates"]
    return [
        "The rule, fixed before any run (`benchmarks/protocol_suite/report.py`, `engine_verdict`), "
        f"at alpha = {alpha:g}. It tests "
        "two outcomes per candidate, paired across the engines: whether the grasp lifted the object, and whether "
        "it held through all six pushes (a failed grasp counting as not held). For each:",
        "",
        f"- **too few episodes to tell** below {minimum} paired candidates: {minimum} is the fewest discordant "
        f"pairs with which an exact two-sided McNemar test can reject at alpha {alpha:g} at all (all of them "
        "one way: p = 2 x 0.5^d), and a run with fewer candidates cannot have that many;",
        "- **the engines disagree** if the exact McNemar test finds different rates (p < alpha), or an exact "
        f"one-sided binomial test finds that they give the same outcome on fewer than {floor:.0%} of candidates "
        "(p < alpha);",
        f"- **the engines agree** if no test rejects and they give the same outcome on at least {floor:.0%} "
        "of candidates, for grasps and for all six pushes;",
        f"- otherwise (a share below {floor:.0%}, but not significantly) **too few episodes to tell**.",
        "",
        "Push agreement, per (candidate, push) pair of the candidates lifted in both engines (a grasp that "
        "fails in one engine only is a grasp disagreement, counted once), is shown but not tested: a "
        "candidate's six pushes share one grasp, so they are not independent.",
    ]


def _agreement_lines(section: dict) -> list[str]:
    """The agreement table and sentences of one pair of engines."""
    first, second = next(iter(section.values()))["pair"]
    rows = []
    for name, entry in section.items():
        grasp, robust, push = entry["grasp"], entry["robust"], entry["push"]
        if grasp["n"] > 0:
            rows.append([name, str(grasp["n"]), f"{grasp['agreement']:.2f}", fmt_num(grasp["kappa"]),
                         f"{grasp['mcnemar_p']:.3g}", f"{grasp['rate_delta']:+.2f}", f"{robust['agreement']:.2f}",
                         f"{robust['mcnemar_p']:.3g}", f"{fmt_num(push['agreement'])} (n={push['n']})",
                         fmt_num(push["kappa"]),
                         VERDICT_SHORT[entry["verdict"]["verdict"]]])
    lines = ["", f"### {first} and {second}", ""]
    lines += _table(["object", "candidates", "grasp agreement", "kappa", "grasp McNemar p", "rate delta",
                     "all-six-pushes agreement", "all-six McNemar p", "push agreement (lifted in both)",
                     "push kappa", "verdict"], rows)
    lines += ["", *(agreement_sentence(name, entry) for name, entry in section.items())]
    return lines


def _mechanism_lines(section: dict) -> list[str]:
    entries = [(name, entry) for name, entry in section.items() if entry["grasp"]["n"] > 0]
    if not entries:
        return []
    first, second = entries[0][1]["pair"]
    lines = ["", f"## Why {first} and {second} disagree", "",
             f"Each disagreement between {first} and {second}, classified by its mechanism from the engines' own "
             "motion of the object in the hand (rules fixed in advance: `benchmarks/protocol_suite/mechanisms.py`). "
             "A cell counts "
             "grasp disagreements / push disagreements (pushes of candidates lifted in both).", ""]
    rows = []
    for name, entry in entries:
        grasp, push = entry["mechanisms_by_outcome"]["grasp"], entry["mechanisms_by_outcome"]["push"]
        rows.append([name, f"{sum(grasp.values())} / {sum(push.values())}",
                     *(f"{grasp[m]} / {push[m]}" for m in MECHANISMS)])
    lines += _table(["object", "disagreements", *MECHANISMS], rows)
    lines += ["", *(f"- `{m}`: {MECHANISM_NOTES[m]}" for m in MECHANISMS), "",
              "Both engines are given one described system (the scene, the robot and the object, described once); "
              "where they are also given the same models of it, a disagreement that remains is a genuine "
              "difference between the engines' physics (their contact, friction and solvers), not between what "
              "they were asked to simulate."]
    return lines


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(r) + " |" for r in rows)]


def _summaries(results: dict) -> list[tuple[str, str, dict]]:
    """Each (object, backend, summary) of results["objects"], in its order."""
    return [(name, backend, s) for name, per in results["objects"].items() for backend, s in per.items()]


def _failure_lines(results: dict) -> list[str]:
    summaries = _summaries(results)
    grasp_reasons = sorted({reason for *_, s in summaries for reason in s["failure_reasons"]})
    push_reasons = sorted({reason for *_, s in summaries for reason in s["push_failure_reasons"]})
    lines = ["", "## Why episodes failed", ""]
    if grasp_reasons:
        rows = [[name, backend, f"{sum(s['failure_reasons'].values())} of {s['candidates']}",
                 *(str(s["failure_reasons"].get(reason, 0)) for reason in grasp_reasons)]
                for name, backend, s in summaries]
        lines += _table(["object", "backend", "failed grasps", *grasp_reasons], rows)
        lines += [""] + [f"- `{reason}`: {GRASP_REASON_NOTES[reason]}" for reason in grasp_reasons
                         if reason in GRASP_REASON_NOTES]
    else:
        lines.append("No grasp failed.")
    lines.append("")
    if push_reasons:
        labels = [PUSH_LABELS.get(reason, reason) for reason in push_reasons]
        rows = []
        for name, backend, s in summaries:
            pushes = len(DIRECTION_NAMES) * s["robust"]["n"]
            rows.append([name, backend, f"{sum(s['push_failure_reasons'].values())} of {pushes}",
                         *(str(s["push_failure_reasons"].get(reason, 0)) for reason in push_reasons)])
        lines += _table(["object", "backend", "pushes not held", *labels], rows)
        lines += ["", "Pushes of lifted grasps only. A push the engine could not simulate counts as not held."]
    else:
        lines.append("Every push of a lifted grasp was held.")
    return lines


def results_markdown(results: dict) -> str:
    lines = [
        f"# hagbench results: suite {results['suite']}, robot {results['robot']}, "
        f"preset {results['preset']}, seed {results['seed']}",
        "",
        f"Rates are shares with Wilson {1 - SIGNIFICANCE_ALPHA:.0%} intervals, over n episodes.",
        "",
    ]
    if not results["complete"]:
        lines += ["**This run is incomplete**: resume it with `--resume`.", ""]
    summaries = _summaries(results)
    lines += _table(
        ["object", "backend", "grasp success", "s/episode"],
        [[name, backend, _fmt_rate(s["grasp_success"]), fmt_num(s["episode_seconds"])]
         for name, backend, s in summaries],
    )
    lines += ["", "Grasp success is over all candidates.", "", "## Held after a push", ""]
    lines += _table(
        ["object", "backend", *DIRECTION_NAMES, "robust"],
        [[name, backend, *(_fmt_rate(s["held_after_push"][d]) for d in DIRECTION_NAMES), _fmt_rate(s["robust"])]
         for name, backend, s in summaries],
    )
    lines += [
        "",
        "Each grasp that lifted the object is pushed once in each direction from its saved post-lift state; "
        "a direction's share is over those lifted grasps (n). **Robust**: the share of the lifted grasps "
        "still held after every one of the six pushes.",
    ]
    lines += _failure_lines(results)
    if "agreement" in results:
        lines += ["", "## Do the engines agree?", "", *_rule_lines(results["agreement_rule"])]
        for section in results.get("agreement_pairs", {"": results["agreement"]}).values():
            lines += _agreement_lines(section)
        for section in results.get("agreement_pairs", {"": results["agreement"]}).values():
            lines += _mechanism_lines(section)
    return "\n".join(lines) + "\n"


def fmt_num(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"
