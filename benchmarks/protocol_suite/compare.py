"""python -m benchmarks.compare: agreement between two sets of episodes on the same candidates.

Pairs two runs' episodes (or two engines within one run) by object and candidate and reports
the same agreement figures as results.json: per object and overall, for grasps and for
(candidate, push) pairs. Use it for the noise floor (one engine at two converged settings) or
to compare a run against a baseline.

    python -m benchmarks.compare RUN_A --backend-a mujoco RUN_B --backend-b mujoco --json FILE
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from benchmarks.plumbing.cli import OneLineParser, run_main
from benchmarks.plumbing.records import RUN_FILE, read_episodes
from benchmarks.protocol_suite.report import fmt_num, paired_agreement, pool_candidates
from objects.support.errors import HagbenchError
from objects.support.files import write_json


class CompareError(HagbenchError, ValueError):
    """Two runs that cannot be paired."""


def load_run(run_dir: Path) -> tuple[dict, list[dict]]:
    """A run's config (run.json) and every record of its episodes.jsonl."""
    try:
        run = json.loads((run_dir / RUN_FILE).read_text())
    except (OSError, ValueError):
        raise CompareError(f"{run_dir} is not a hagbench run directory (no readable {RUN_FILE})") from None
    return run, read_episodes(run_dir)


def load_side(run_dir: Path, backend: str | None) -> tuple[dict, list[dict]]:
    """A run's config and one backend's records (the only backend if there is one)."""
    run, records = load_run(run_dir)
    if backend is None:
        if len(run["backends"]) != 1:
            raise CompareError(f"{run_dir} ran {', '.join(run['backends'])}: say which with --backend-a/-b")
        backend = run["backends"][0]
    if backend not in run["backends"]:
        raise CompareError(f"{run_dir} did not run {backend}; it ran {', '.join(run['backends'])}")
    return run, [r for r in records if r["backend"] == backend]


def compare(side_a: tuple[dict, list[dict]], side_b: tuple[dict, list[dict]]) -> dict:
    """Agreement per object and overall between two sides with the same candidates."""
    (run_a, records_a), (run_b, records_b) = side_a, side_b
    if run_a["candidate_sets"] != run_b["candidate_sets"]:
        raise CompareError("the two runs did not draw the same candidates (seed, objects, count or robot differ)")
    result = {}
    for name in run_a["objects"]:
        a = [r for r in records_a if r["object"] == name]
        b = [r for r in records_b if r["object"] == name]
        result[name] = paired_agreement(a, b)
    result["overall"] = paired_agreement(pool_candidates(records_a), pool_candidates(records_b))
    return result


PROG = "python -m benchmarks.compare"


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("run_a", type=Path)
    parser.add_argument("run_b", type=Path, nargs="?", help="default: RUN_A itself (two engines in one run)")
    parser.add_argument("--backend-a", default=None)
    parser.add_argument("--backend-b", default=None)
    parser.add_argument("--json", default=None, metavar="FILE")
    args = parser.parse_intermixed_args(argv)
    try:
        side_a = load_side(args.run_a, args.backend_a)
        side_b = load_side(args.run_b or args.run_a, args.backend_b)
        result = compare(side_a, side_b)
    except KeyError as exc:
        raise CompareError(f"a run's records lack the field {exc}") from None
    print("| object | grasp agreement | kappa | push agreement | push kappa | fingers clear | finger on object |")
    print("|---|---|---|---|---|---|---|")
    for name, entry in result.items():
        grasp, push, split = entry["grasp"], entry["push"], entry["by_approach"]
        fmt = fmt_num
        print(
            f"| {name} | {fmt(grasp['agreement'])} | {fmt(grasp['kappa'])} | {fmt(push['agreement'])} | "
            f"{fmt(push['kappa'])} | {fmt(split['fingers_clear']['grasp_agreement'])} "
            f"(n={split['fingers_clear']['n']}) | {fmt(split['finger_on_object']['grasp_agreement'])} "
            f"(n={split['finger_on_object']['n']}) |"
        )
    if args.json:
        write_json(Path(args.json), result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
