"""The regression sweep, its committed baseline, and the tolerances the tests hold it to.

A small fixed sweep (every study object, REGRESSION_CANDIDATES seeded candidates, every
installed engine, the Baxter) is run by the tests and compared twice:
- across engines, each pair: agreement and rate difference within CROSS_ENGINE tolerances;
- against benchmarks/baselines/regression.json: per engine, the share of candidates whose
  outcome changed stays within the noise floor (WITHIN_ENGINE tolerances).

Refresh the baseline on purpose, after a change that is meant to move results:

    python -m benchmarks.baseline --refresh

The baseline records the engine versions it was made with (constraints.txt installs them). Where
the installed ones differ, the comparison still runs, since a new engine version that moves no
outcome past the noise floor is no regression; a warning names the difference, and a failure's
message starts with it, since the engine and not the code may be what moved.

Where the tolerances come from (measured with this project's code, standard sweep: 40
candidates x 5 objects, Baxter):
- Within one engine, two converged settings (MuJoCo 2 ms vs 1 ms; PyBullet 1/240 s with 150
  iterations vs 1/480 s with 100) changed 2% (MuJoCo) and 7% (PyBullet) of grasp outcomes and
  2% / 6% of (candidate, push) outcomes. A rerun of unchanged code on the same machine changes
  nothing (the engines are deterministic). So the baseline check allows 15% of candidates to
  change their grasp outcome and 15% of (candidate, push) pairs: twice PyBullet's floor, for
  other machines' floating point and the small sample.
- Across engines, the standard sweep agreed on 89% of grasps and 89% of (candidate, push)
  pairs (90% / 90% on the floating gripper), with an overall success-rate difference of 0.01.
  With the regression sweep's 40 candidates the 95% interval of an agreement near 0.89 is
  about +-0.10, so the test asks for at least 0.70 on both (per-object agreement ranges down
  to 0.82) and a rate difference of at most 0.20.
"""

from __future__ import annotations

import json
import sys
import tempfile
from importlib.metadata import version
from pathlib import Path

from backends import BACKEND_NAMES
from backends import ENGINE_PACKAGES as PACKAGE_OF
from backends.protocol.pushes import DIRECTION_NAMES
from benchmarks.plumbing.cli import OneLineParser, positive_int, run_main
from benchmarks.plumbing.records import EpisodeRecord, read_episodes
from benchmarks.protocol_suite.mechanisms import engine_pairs
from benchmarks.protocol_suite.report import pair_name, paired_agreement, pool_candidates
from benchmarks.protocol_suite.suite import ObjectSource, Task, build_candidates, execute
from objects.catalog import OBJECT_NAMES
from objects.support.files import write_json

BASELINE_PATH = Path(__file__).resolve().parent / "baselines" / "regression.json"
REGRESSION_CANDIDATES = 8
REGRESSION_SEED = 2026
REGRESSION_ROBOT = "baxter"

ENGINE_PACKAGES: tuple[str, ...] = tuple(PACKAGE_OF[b] for b in BACKEND_NAMES)
"""The distributions whose versions the baseline records: each installed backend's engine (PhysX's is
sapien's)."""

CROSS_ENGINE = {"min_grasp_agreement": 0.70, "min_push_agreement": 0.70, "max_rate_delta": 0.20}
WITHIN_ENGINE = {"max_grasp_changed": 0.15, "max_push_changed": 0.15}


def run_sweep(workers: int = 2) -> list[dict]:
    """Run the regression sweep in every installed engine and return its episode records."""
    tasks = []
    for name in OBJECT_NAMES:
        source = ObjectSource(name)
        for candidate in build_candidates(source, REGRESSION_ROBOT, REGRESSION_CANDIDATES, REGRESSION_SEED):
            tasks += [Task(backend, REGRESSION_ROBOT, source, candidate) for backend in BACKEND_NAMES]
    with tempfile.TemporaryDirectory() as scratch:
        execute(tasks, Path(scratch), workers)
        return read_episodes(Path(scratch))


def _outcomes(records: list[dict]) -> dict:
    table: dict = {}
    # In a fixed order (records arrive as workers finish them), so that a refresh diffs cleanly.
    for r in sorted(records, key=lambda r: (r["backend"], OBJECT_NAMES.index(r["object"]), r["candidate"])):
        held = [EpisodeRecord.from_json(r).held(d) for d in DIRECTION_NAMES]
        table.setdefault(r["backend"], {}).setdefault(r["object"], {})[str(r["candidate"])] = {
            "grasp": bool(r["lifted"]),
            "held": held,
        }
    return table


def cross_engine(records: list[dict]) -> dict:
    """Pooled agreement between every pair of engines on the sweep, by pair name ("mujoco/pybullet")."""
    sides = {b: pool_candidates([r for r in records if r["backend"] == b]) for b in BACKEND_NAMES}
    return {pair_name(pair): paired_agreement(sides[pair[0]], sides[pair[1]]) for pair in engine_pairs(BACKEND_NAMES)}


def make_baseline(records: list[dict]) -> dict:
    return {
        "sweep": {"objects": list(OBJECT_NAMES), "candidates": REGRESSION_CANDIDATES, "seed": REGRESSION_SEED,
                  "robot": REGRESSION_ROBOT},
        "versions": installed_engine_versions(),
        "outcomes": _outcomes(records),
        "cross_engine": cross_engine(records),
    }


def installed_engine_versions() -> dict[str, str]:
    """The installed version of each of ENGINE_PACKAGES."""
    return {name: version(name) for name in ENGINE_PACKAGES}


def version_mismatches(baseline: dict, installed: dict[str, str]) -> list[str]:
    """Each engine whose installed version is not the one the baseline was made with.

    Args:
        baseline: The baseline (its "versions" maps each of ENGINE_PACKAGES to a version).
        installed: The installed versions (installed_engine_versions()).

    Returns:
        One phrase per differing engine, e.g. "installed mujoco 4.1.0 differs from the baseline's 4.0.1";
        empty when they all match.
    """
    recorded = baseline.get("versions", {})
    mismatches = []
    for name in installed:
        if name not in recorded:
            mismatches.append(f"installed {name} {installed[name]} differs from the baseline's (none recorded)")
        elif recorded[name] != installed[name]:
            mismatches.append(f"installed {name} {installed[name]} differs from the baseline's {recorded[name]}")
    return mismatches


def baseline_failure(problems: list[str], mismatches: list[str]) -> str:
    """The message of a failed check against the baseline: any engine version that differs from the
    baseline's first, then what moved past the noise floor."""
    moved = "; ".join(problems)
    if not mismatches:
        return moved
    return f"{'; '.join(mismatches)}; so the engine, not the code, may have moved these outcomes: {moved}"


def cross_engine_violations(records: list[dict]) -> list[str]:
    """What in the sweep's cross-engine agreement, pair by pair, is outside CROSS_ENGINE."""
    problems = []
    for pair, section in cross_engine(records).items():
        grasp, push = section["grasp"], section["push"]
        if grasp["agreement"] < CROSS_ENGINE["min_grasp_agreement"]:
            problems.append(f"{pair}: grasp agreement {grasp['agreement']:.2f} < {CROSS_ENGINE['min_grasp_agreement']}")
        if push["agreement"] < CROSS_ENGINE["min_push_agreement"]:
            problems.append(f"{pair}: push agreement {push['agreement']:.2f} < {CROSS_ENGINE['min_push_agreement']}")
        if abs(grasp["rate_delta"]) > CROSS_ENGINE["max_rate_delta"]:
            problems.append(f"{pair}: grasp rate delta {grasp['rate_delta']:+.2f} beyond "
                            f"±{CROSS_ENGINE['max_rate_delta']}")
    return problems


def baseline_violations(records: list[dict], baseline: dict) -> list[str]:
    """Per engine, what moved past the noise floor against the baseline."""
    now, then = _outcomes(records), baseline["outcomes"]
    problems = []
    for backend in BACKEND_NAMES:
        if backend not in then:
            problems.append(f"{backend}: the baseline has no outcomes for it (refresh it with the engine installed)")
            continue
        pairs = [
            (then[backend][obj][cand], now[backend][obj][cand])
            for obj in then[backend]
            for cand in then[backend][obj]
        ]
        grasp_changed = sum(a["grasp"] != b["grasp"] for a, b in pairs) / len(pairs)
        push_changed = sum(x != y for a, b in pairs for x, y in zip(a["held"], b["held"], strict=True)) / (
            len(pairs) * len(DIRECTION_NAMES)
        )
        if grasp_changed > WITHIN_ENGINE["max_grasp_changed"]:
            problems.append(f"{backend}: {grasp_changed:.0%} of grasp outcomes changed since the baseline")
        if push_changed > WITHIN_ENGINE["max_push_changed"]:
            problems.append(f"{backend}: {push_changed:.0%} of push outcomes changed since the baseline")
    return problems


PROG = "python -m benchmarks.baseline"


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns 0, 1 if the sweep broke a tolerance, 2 for a user's mistake."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("--refresh", action="store_true", help=f"rerun the sweep and rewrite {BASELINE_PATH.name}")
    parser.add_argument("--workers", type=positive_int, default=2)
    args = parser.parse_args(argv)
    records = run_sweep(args.workers)
    problems = cross_engine_violations(records)
    if args.refresh:
        write_json(BASELINE_PATH, make_baseline(records))
        print(f"wrote {BASELINE_PATH}")
    else:
        baseline = json.loads(BASELINE_PATH.read_text())
        # Printed first: a differing engine version is the first suspect for any outcome that moved.
        for mismatch in version_mismatches(baseline, installed_engine_versions()):
            print(f"regression: warning: {mismatch}", file=sys.stderr)
        problems += baseline_violations(records, baseline)
    for problem in problems:
        print(f"regression: {problem}", file=sys.stderr)
    return 1 if problems and not args.refresh else 0


if __name__ == "__main__":
    sys.exit(main())
