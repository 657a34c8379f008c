"""python -m benchmarks.perf.episode_digest: every episode of a fixed sample, digested bit for bit.

For a speed-up that must not change a trajectory (a cache, a cheaper query, a lazier
computation): run this at the commit before and at the commit after, then compare the two files.
Each episode (a drawn candidate of every object, both robots, each engine asked for) is reduced
to one sha256 of everything it produced: the outcome and reason, the physics steps, every field
of the grasp's and each push's motion diagnostics unrounded, the object's pose and the arm's
joints at the end, and, for each object and robot's first candidate, the whole trace (every
frame's link poses, object pose, force and contact points) and its camera picture.

    python -m benchmarks.perf.episode_digest --backend all --candidates 10 --out after.json
    python -m benchmarks.perf.episode_digest --compare before.json after.json

--compare exits 1 if any episode differs. To digest an older commit, run this file from a
checkout that has it, with PYTHONPATH naming the older checkout: it uses only the protocol's
public calls, which older commits share.
"""

from __future__ import annotations

# First, before numpy loads: the project's numeric pins (objects/__init__.py), which `python -m`
# applies through the package anyway but a run of this file under another checkout's PYTHONPATH
# would otherwise miss (numpy then picks its own per-CPU loops, and other bits come out).
import objects  # noqa: F401

# isort: split
import dataclasses
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from backends import parse_backends
from backends.world.robot import ROBOT_NAMES
from benchmarks.perf.equivalence import add_sample_arguments
from benchmarks.plumbing.cli import OneLineParser, UsageError, run_main
from benchmarks.protocol_suite.suite import ObjectSource, Task, build_candidates, prepare
from objects.catalog import OBJECT_NAMES
from objects.support.files import write_json

PROG = "python -m benchmarks.perf.episode_digest"


def _exact(value):
    """JSON-ready, every float as its exact bits (a float's repr round-trips; an array's bytes)."""
    if isinstance(value, np.ndarray):
        return {"dtype": str(value.dtype), "shape": list(value.shape), "bytes": value.tobytes().hex()}
    if isinstance(value, dict):
        return {str(k): _exact(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_exact(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value).hex()
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    return value


def episode_digest(task: Task) -> str:
    """The sha256 of everything `task`'s episode produced."""
    protocol = prepare(task)
    result = protocol.episode(task.candidate.grasp, with_image=task.trace, trace=task.trace)
    backend = protocol.backend
    position, quaternion = backend.object_pose()
    facts = {
        "success": result.success, "reason": result.reason, "sim_steps": result.sim_steps,
        "diagnostics": None if result.diagnostics is None else dataclasses.asdict(result.diagnostics),
        "pushes": [{"direction": p.direction, "force_n": p.force_n, "held": p.held, "reason": p.reason,
                    "diagnostics": None if p.diagnostics is None else dataclasses.asdict(p.diagnostics)}
                   for p in result.pushes],
        "end": [position, quaternion, backend.arm_positions()],
        "trace": None if result.trace is None else [dataclasses.asdict(frame) for frame in result.trace],
        "image": result.image,
    }
    return hashlib.sha256(json.dumps(_exact(facts), sort_keys=True).encode()).hexdigest()


def digest_sample(backends: tuple[str, ...], candidates: int, seed: int, out: Path) -> dict:
    """Every episode's digest, keyed backend/robot/object/candidate; written after each object."""
    digests: dict[str, str] = {}
    for backend in backends:
        for robot in ROBOT_NAMES:
            for name in OBJECT_NAMES:
                source = ObjectSource(name)
                for candidate in build_candidates(source, robot, candidates, seed):
                    task = Task(backend, robot, source, candidate, trace=candidate.index == 0)
                    digests[f"{backend}/{robot}/{name}/{candidate.index}"] = episode_digest(task)
                write_json(out, {"candidates": candidates, "seed": seed, "episodes": digests})
                print(f"{backend}/{robot}/{name}: {candidates} episodes digested", file=sys.stderr)
    return digests


def _load(path: Path) -> dict[str, str]:
    try:
        return dict(json.loads(path.read_text())["episodes"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UsageError(f"{path} is not an episode digest file ({type(exc).__name__}: {exc})") from None


def compare(before: Path, after: Path) -> int:
    """Print what differs between two digest files; 0 if every episode of both is the same, else 1."""
    a, b = _load(before), _load(after)
    if a.keys() != b.keys():
        raise UsageError(f"{before} and {after} digest other episodes (other engines, candidates or seed)")
    differ = sorted(key for key in a if a[key] != b[key])
    for key in differ:
        print(f"differs: {key}")
    print(f"{len(a)} episodes, {len(differ)} differ")
    return 1 if differ else 0


def _main(argv: list[str] | None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    add_sample_arguments(parser, candidates=10, seed=11)
    parser.add_argument("--out", metavar="FILE", help="the digests, as JSON (rewritten atomically after each object)")
    parser.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"), type=Path,
                        help="compare two digest files instead of running anything")
    args = parser.parse_args(argv)
    if args.compare:
        return compare(*args.compare)
    if args.out is None:
        raise UsageError("give --out FILE (or --compare BEFORE AFTER)")
    out = Path(args.out)
    if not out.parent.is_dir():
        raise UsageError(f"the folder of --out {out} does not exist")
    digests = digest_sample(parse_backends(args.backend), args.candidates, args.seed, out)
    print(f"{len(digests)} episodes digested; wrote {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake, 1 for a difference)."""
    return run_main(PROG, _main, argv)


if __name__ == "__main__":
    sys.exit(main())
