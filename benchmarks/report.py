"""results.json and results.md, computed from a run's episode records and nothing else.

Definitions:
- grasp_success: over all candidates.
- held_after_push.<direction>: over the grasps that lifted the object, the fraction still held
  after that push.
- robust: over the grasps that lifted the object, the fraction held under all six pushes.
- agreement.*.grasp: paired per candidate. agreement.*.push: paired per (candidate, direction),
  a failed grasp counting as not held, so both engines contribute every pair.
"""

from __future__ import annotations

from backends.pushes import DIRECTION_NAMES
from benchmarks.stats import agreement, rate

# Below this agreement, or with McNemar p below 0.05, an object's engines are said to disagree.
AGREEMENT_FLOOR = 0.85


def _held(record: dict, direction: str) -> bool:
    push = record.get("pushes", {}).get(direction)
    return bool(record["grasp_success"] and push and push["held"])


def _robust(record: dict) -> bool:
    return bool(record["grasp_success"]) and all(_held(record, d) for d in DIRECTION_NAMES)


def object_summary(records: list[dict]) -> dict:
    """One engine's figures for one object."""
    lifted = [r for r in records if r["grasp_success"]]
    reasons: dict[str, int] = {}
    for r in records:
        if not r["grasp_success"]:
            reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    walls = [r["wall_s"] for r in records if r["reason"] != "worker_died"]
    return {
        "candidates": len(records),
        "grasp_success": rate([r["grasp_success"] for r in records]),
        "held_after_push": {d: rate([_held(r, d) for r in lifted]) for d in DIRECTION_NAMES},
        "robust": rate([_robust(r) for r in lifted]),
        "failure_reasons": dict(sorted(reasons.items())),
        "episode_seconds": sum(walls) / len(walls) if walls else None,
        "sim_steps": sum(r["sim_steps"] for r in records),
    }


def paired_agreement(a: list[dict], b: list[dict]) -> dict:
    """Agreement between two engines' records for the same candidates."""
    by_candidate_b = {r["candidate"]: r for r in b}
    pairs = [(r, by_candidate_b[r["candidate"]]) for r in a if r["candidate"] in by_candidate_b]
    grasp = agreement([x["grasp_success"] for x, _ in pairs], [y["grasp_success"] for _, y in pairs])
    push = agreement(
        [_held(x, d) for x, _ in pairs for d in DIRECTION_NAMES],
        [_held(y, d) for _, y in pairs for d in DIRECTION_NAMES],
    )
    split = {}
    for label, on in (("finger_on_object", True), ("fingers_clear", False)):
        subset = [(x, y) for x, y in pairs if x.get("finger_on_object") == on]
        split[label] = {
            "n": len(subset),
            "grasp_agreement": agreement([x["grasp_success"] for x, _ in subset],
                                         [y["grasp_success"] for _, y in subset])["agreement"],
        }
    return {"grasp": grasp, "push": push, "by_approach": split}


def build_results(run: dict, records: list[dict]) -> dict:
    """The results document for a finished (or partly finished) run."""
    backends, objects = run["backends"], run["objects"]
    grouped: dict[tuple[str, str], list[dict]] = {}
    for record in sorted(records, key=lambda r: (r["backend"], r["object"], r["candidate"])):
        grouped.setdefault((record["object"], record["backend"]), []).append(record)
    results = {
        key: run[key] for key in ("suite", "backends", "robot", "seed", "preset", "settings", "versions")
    }
    results["complete"] = all(
        len(grouped.get((o, b), [])) == run["candidates"] for o in objects for b in backends
    )
    results["objects"] = {
        o: {b: object_summary(grouped.get((o, b), [])) for b in backends} for o in objects
    }
    if len(backends) == 2:
        first, second = backends
        section = {
            o: {"pair": [first, second], **paired_agreement(grouped.get((o, first), []), grouped.get((o, second), []))}
            for o in objects
        }
        pooled = [pool_candidates([r for o in objects for r in grouped.get((o, b), [])]) for b in (first, second)]
        section["overall"] = {"pair": [first, second], **paired_agreement(*pooled)}
        results["agreement"] = section
    return results


def pool_candidates(records: list[dict]) -> list[dict]:
    """Records with candidate keys unique across objects, for pooling."""
    return [{**r, "candidate": f"{r['object']}/{r['candidate']}"} for r in records]


def _fmt_rate(entry: dict) -> str:
    if entry["rate"] is None:
        return "-"
    lo, hi = entry["ci95"]
    return f"{entry['rate']:.2f} [{lo:.2f}, {hi:.2f}] (n={entry['n']})"


def agreement_sentence(name: str, entry: dict) -> str:
    grasp, push = entry["grasp"], entry["push"]
    if grasp["n"] == 0:
        return f"- **{name}**: no paired episodes yet."
    disagree = (
        grasp["agreement"] < AGREEMENT_FLOOR
        or push["agreement"] < AGREEMENT_FLOOR
        or grasp["mcnemar_p"] < 0.05
        or push["mcnemar_p"] < 0.05
    )
    verdict = "the engines disagree" if disagree else "the engines agree"
    return (
        f"- **{name}**: {verdict}: same grasp outcome on {grasp['agreement']:.0%} of candidates "
        f"(success rates differ by {grasp['rate_delta']:+.2f}, McNemar p = {grasp['mcnemar_p']:.3g}), "
        f"same push outcome on {push['agreement']:.0%} of (candidate, push) pairs "
        f"(p = {push['mcnemar_p']:.3g})."
    )


def results_markdown(results: dict) -> str:
    lines = [
        f"# hagbench results: suite {results['suite']}, robot {results['robot']}, "
        f"preset {results['preset']}, seed {results['seed']}",
        "",
        "Rates with Wilson 95% intervals. Held-after-push and robust are over the grasps that lifted the object.",
        "",
    ]
    if not results["complete"]:
        lines += ["**This run is incomplete**: resume it with `--resume`.", ""]
    header = "| object | backend | grasp success | " + " | ".join(DIRECTION_NAMES) + " | robust | s/episode |"
    lines += [header, "|" + "---|" * (5 + len(DIRECTION_NAMES))]
    for name, per_backend in results["objects"].items():
        for backend, summary in per_backend.items():
            held = " | ".join(
                "-" if summary["held_after_push"][d]["rate"] is None else f"{summary['held_after_push'][d]['rate']:.2f}"
                for d in DIRECTION_NAMES
            )
            robust = summary["robust"]["rate"]
            seconds = summary["episode_seconds"]
            lines.append(
                f"| {name} | {backend} | {_fmt_rate(summary['grasp_success'])} | {held} | "
                f"{'-' if robust is None else f'{robust:.2f}'} | {'-' if seconds is None else f'{seconds:.2f}'} |"
            )
    if "agreement" in results:
        lines += ["", "## Do the engines agree?", ""]
        lines += [
            "| object | grasp agreement | kappa | McNemar p | rate delta | push agreement | push kappa | push p |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for name, entry in results["agreement"].items():
            grasp, push = entry["grasp"], entry["push"]
            if grasp["n"] == 0:
                continue
            lines.append(
                f"| {name} | {grasp['agreement']:.2f} | {fmt_num(grasp['kappa'])} | {grasp['mcnemar_p']:.3g} | "
                f"{grasp['rate_delta']:+.2f} | {push['agreement']:.2f} | {fmt_num(push['kappa'])} | "
                f"{push['mcnemar_p']:.3g} |"
            )
        lines.append("")
        lines += [agreement_sentence(name, entry) for name, entry in results["agreement"].items()]
    return "\n".join(lines) + "\n"


def fmt_num(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"
