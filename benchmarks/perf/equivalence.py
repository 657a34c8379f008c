"""python -m benchmarks.perf.equivalence: the speed-ups give the protocol's outcomes unchanged.

Every episode runs twice on its own engine instance: once as the protocol ran before the speed-ups
(the reference: every grasp planned afresh, the arm's and the fingers' references commanded and
stepped one physics step at a time through the backend interface, every settle and wait run its
full time), and once as it runs now (plans kept, the engine's own drive loop, settles that end
at rest). Compared:

- the grasp: its outcome and reason always; and, where the fast protocol ran it to the end, its
  steps, diagnostics and the lifted object's position, bit for bit. A grasp decided early (a
  finger landed: the wait after it is skipped; the object left behind at rest below the lift
  threshold: the rest of the lift and the hold are skipped) has fewer steps, and its diagnostics
  are measured over a shorter time: they are counted, and so are the grasps whose first crossing
  of a motion threshold (what the mechanisms read) moved, not required;
- each push's outcome (held, reason): a settle that ends at rest may change only what comes
  after the decision, so the push's diagnostics may differ; they are counted, not required.

tests/test_equivalence.py keeps a fixed sample of these comparisons in CI.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MethodType

from backends import BACKEND_NAMES, make_backend, parse_backends
from backends.base import Backend
from backends.protocol.grasp_and_push import EpisodeResult, Protocol
from backends.protocol.pushes import PUSH_DIRECTIONS
from backends.world.robot import ROBOT_NAMES
from backends.world.scene import make_scene
from benchmarks.plumbing.cli import OneLineParser, UsageError, positive_int, run_main
from benchmarks.protocol_suite.suite import ObjectSource, build_candidates
from objects.catalog import OBJECT_NAMES
from objects.support.files import write_json


def reference_protocol(backend: Backend) -> Protocol:
    """The protocol on `backend` as it ran before the speed-ups (the backend is changed: give it its own)."""
    backend.drive_arm = MethodType(Backend.drive_arm, backend)
    backend.drive_fingers = MethodType(Backend.drive_fingers, backend)
    return Protocol(backend, settle_until_rest=False)


@dataclass
class Tally:
    """Counts of one comparison."""

    grasps: int = 0
    grasp_differences: int = 0
    grasps_shortened: int = 0
    grasp_diagnostics_differences: int = 0
    grasp_motion_differences: int = 0
    pushes: int = 0
    push_differences: int = 0
    push_diagnostics_differences: int = 0
    reference_steps: int = 0
    fast_steps: int = 0
    differences: list[str] = field(default_factory=list)

    def add(self, other: Tally) -> None:
        for count in fields(self):
            setattr(self, count.name, getattr(self, count.name) + getattr(other, count.name))

    def to_json(self) -> dict:
        return {**{k: v for k, v in self.__dict__.items() if k != "differences"}, "differences": self.differences}


DECIDED_EARLY = ("finger_landed", "not_lifted")
"""The grasp outcomes the fast protocol may reach in fewer steps."""


def _grasp_view(result: EpisodeResult) -> tuple:
    diagnostics = None if result.diagnostics is None else json.dumps(result.diagnostics.to_json(), sort_keys=True)
    lifted = None if result.lifted_position is None else result.lifted_position.tobytes()
    return (result.success, result.reason, result.sim_steps, diagnostics, lifted)


def _first_crossings(result: EpisodeResult) -> dict | None:
    return None if result.diagnostics is None else result.diagnostics.first_exceeded_s


def compare_object(backend_name: str, robot: str, object_name: str, candidates: int, seed: int = 0) -> Tally:
    """Run `candidates` drawn candidates of one object through the reference and the fast protocol."""
    source = ObjectSource(object_name)
    obj = source.load()
    reference = reference_protocol(make_backend(backend_name, make_scene(robot, obj)))
    fast = Protocol(make_backend(backend_name, make_scene(robot, obj)))
    tally = Tally()
    try:
        for candidate in build_candidates(source, robot, candidates, seed):
            label = f"{backend_name}/{robot}/{object_name}/{candidate.index}"
            grasp = candidate.grasp
            old = reference.grasp(grasp, plan=reference.planner.plan_afresh(grasp))
            new = fast.grasp(grasp)
            tally.grasps += 1
            shortened = old.reason in DECIDED_EARLY and new.sim_steps < old.sim_steps
            if (old.success, old.reason) != (new.success, new.reason) or (
                    not shortened and _grasp_view(old) != _grasp_view(new)):
                tally.grasp_differences += 1
                tally.differences.append(f"{label}: grasp {old.success}/{old.reason} -> {new.success}/{new.reason}"
                                         f" ({old.sim_steps} -> {new.sim_steps} steps)")
            elif shortened:
                tally.grasps_shortened += 1
                tally.grasp_diagnostics_differences += old.diagnostics != new.diagnostics
                tally.grasp_motion_differences += _first_crossings(old) != _first_crossings(new)
            if old.success and new.success:
                for direction in PUSH_DIRECTIONS:
                    before, after = reference.push(old, direction), fast.push(new, direction)
                    tally.pushes += 1
                    if (before.held, before.reason) != (after.held, after.reason):
                        tally.push_differences += 1
                        tally.differences.append(f"{label}: push {direction.name} {before.held}/{before.reason} "
                                                 f"-> {after.held}/{after.reason}")
                    if before.diagnostics != after.diagnostics:
                        tally.push_diagnostics_differences += 1
            tally.reference_steps += old.sim_steps
            tally.fast_steps += new.sim_steps
    finally:
        reference.backend.close()
        fast.backend.close()
    return tally


PROG = "python -m benchmarks.perf.equivalence"


def add_sample_arguments(parser, candidates: int, seed: int) -> None:
    """--backend, --candidates and --seed: the fixed sample (every object, both robots, drawn
    candidates) that a check of the speed-ups runs."""
    parser.add_argument("--backend", default="all", help=f"{', '.join(BACKEND_NAMES)} or all (default all)")
    parser.add_argument("--candidates", type=positive_int, default=candidates,
                        help=f"drawn candidates per engine, robot and object (default {candidates})")
    parser.add_argument("--seed", type=int, default=seed, help=f"the candidates' seed (default {seed})")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake, 1 for a difference)."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    add_sample_arguments(parser, candidates=50, seed=0)
    parser.add_argument("--out", required=True, metavar="FILE",
                        help="a JSON file: one entry per engine, robot and object, rewritten (atomically) as each ends")
    args = parser.parse_args(argv)
    backends = parse_backends(args.backend)
    out = Path(args.out)
    if not out.parent.is_dir():
        raise UsageError(f"the folder of --out {out} does not exist")
    totals = {name: Tally() for name in backends}
    rows: list[dict] = []
    for backend_name in backends:
        for robot in ROBOT_NAMES:
            for object_name in OBJECT_NAMES:
                started = time.perf_counter()
                tally = compare_object(backend_name, robot, object_name, args.candidates, args.seed)
                totals[backend_name].add(tally)
                rows.append({"backend": backend_name, "robot": robot, "object": object_name,
                                   "candidates": args.candidates, "seed": args.seed,
                             "wall_s": round(time.perf_counter() - started, 1), **tally.to_json()})
                write_json(out, rows)
                print(f"{backend_name}/{robot}/{object_name}: {tally.grasps} grasps "
                      f"({tally.grasp_differences} differ), {tally.pushes} pushes ({tally.push_differences} differ), "
                      f"steps {tally.fast_steps}/{tally.reference_steps}", file=sys.stderr)
    for name, tally in totals.items():
        print(f"{name}: {tally.grasps} grasps, {tally.grasp_differences} differ; {tally.pushes} pushes, "
              f"{tally.push_differences} differ ({tally.push_diagnostics_differences} push diagnostics differ); "
              f"steps {tally.fast_steps} of the reference's {tally.reference_steps} "
              f"({1 - tally.fast_steps / max(1, tally.reference_steps):.1%} fewer)")
    return 0 if all(t.grasp_differences == 0 and t.push_differences == 0 for t in totals.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
