"""python -m benchmarks.study.reproduce: are two study runs the same study, network by network?

Compares two study folders' results.json: every pretrained network and every trained network
(the chosen and the final checkpoint of each run) by its weights' sha256, and every conclusion of
the paired statistics (pooled and per object, against self-training and against the learned
adversary) by its verdict. Use it for a rerun on another machine, or to check your own run of a
preset against a published one: the networks are bit-identical on every x86-64 CPU with AVX2
(docs/determinism.md), so a difference says the inputs or the code differ.

    python -m benchmarks.study.reproduce RUN_A RUN_B [--json FILE]

Exit status: 0 if every network and conclusion both runs have is the same, 1 if any differs, 2 for
a folder that is not a study run.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from benchmarks.plumbing.cli import OneLineParser, UsageError, run_main
from objects.support.files import write_json

PROG = "python -m benchmarks.study.reproduce"

FAMILIES = ("per_backend", "against_simulated")
"""The paired analyses whose conclusions are compared: against self-training, against the learned adversary."""


def load_results(folder: Path) -> dict:
    """A study folder's results.json.

    Raises:
        UsageError: If the folder holds no readable study results.
    """
    path = folder / "results.json"
    try:
        results = json.loads(path.read_text())
    except (OSError, ValueError):
        raise UsageError(f"{folder} is not a finished study run (no readable results.json)") from None
    if results.get("suite") != "study":
        raise UsageError(f"{folder} is a {results.get('suite')!r} run, not a study")
    return results


def networks(results: dict) -> dict[str, str]:
    """Every network of a study run by name: 'pretrained/ENGINE/seed S' and
    'CONDITION/OBJECT/ENGINE/seed S/chosen|final', each with its weights' sha256."""
    found = {}
    for engine, seeds in results.get("pretrained", {}).items():
        for seed, entry in seeds.items():
            found[f"pretrained/{engine}/seed {seed}"] = entry["weights_sha256"]
    for condition, objects in results.get("conditions", {}).items():
        for obj, engines in objects.items():
            for engine, cell in engines.items():
                for seed, run in cell.get("runs", {}).items():
                    for which, digest in run["weights_sha256"].items():
                        found[f"{condition}/{obj}/{engine}/seed {seed}/{which}"] = digest
    return found


def conclusions(results: dict) -> dict[str, str]:
    """Every verdict of the paired statistics: 'FAMILY/ENGINE/CONDITION' (pooled) and
    'FAMILY/ENGINE/CONDITION/OBJECT', each with its conclusion."""
    found = {}
    statistics = results.get("statistics", {})
    for family in FAMILIES:
        for engine, analysis in statistics.get(family, {}).items():
            for condition, row in analysis.get("overall", {}).items():
                found[f"{family}/{engine}/{condition}"] = row["conclusion"]
            for obj, rows in analysis.get("per_object", {}).items():
                for condition, row in rows.items():
                    found[f"{family}/{engine}/{condition}/{obj}"] = row["conclusion"]
    return found


def compare(a: dict[str, str], b: dict[str, str]) -> dict:
    """What two name -> value maps share and where they differ."""
    shared = sorted(set(a) & set(b))
    differ = [name for name in shared if a[name] != b[name]]
    return {"compared": len(shared), "same": len(shared) - len(differ), "differ": differ,
            "only_in_a": sorted(set(a) - set(b)), "only_in_b": sorted(set(b) - set(a))}


def reproduce(run_a: Path, run_b: Path) -> dict:
    """The networks and the conclusions of two study runs, compared."""
    results_a, results_b = load_results(run_a), load_results(run_b)
    verdicts_a, verdicts_b = conclusions(results_a), conclusions(results_b)
    verdicts = compare(verdicts_a, verdicts_b)
    verdicts["changes"] = [f"{name}: {verdicts_a[name]} -> {verdicts_b[name]}" for name in verdicts["differ"]]
    return {"run_a": str(run_a), "run_b": str(run_b),
            "networks": compare(networks(results_a), networks(results_b)), "conclusions": verdicts}


def _summary(report: dict) -> list[str]:
    lines = []
    for kind in ("networks", "conclusions"):
        part = report[kind]
        line = f"{kind}: {part['same']} of {part['compared']} the same"
        if part["only_in_a"] or part["only_in_b"]:
            line += f" ({len(part['only_in_a'])} only in the first run, {len(part['only_in_b'])} only in the second)"
        lines.append(line)
        shown = part.get("changes", part["differ"])
        lines += [f"  differs: {name}" for name in shown[:20]]
        if len(shown) > 20:
            lines.append(f"  ... and {len(shown) - 20} more")
    return lines


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (1 if anything differs, 2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("run_a", type=Path, help="a study run folder")
    parser.add_argument("run_b", type=Path, help="another study run folder")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the comparison here (atomically)")
    args = parser.parse_args(argv)
    if args.json is not None and not args.json.parent.is_dir():
        raise UsageError(f"the folder of --json {args.json} does not exist")
    report = reproduce(args.run_a, args.run_b)
    for line in _summary(report):
        print(line)
    if args.json is not None:
        write_json(args.json, report)
    differs = any(report[kind]["differ"] for kind in ("networks", "conclusions"))
    return 1 if differs else 0


if __name__ == "__main__":
    sys.exit(main())
