"""Push calibration: the study's rule for its push magnitude, written as a procedure.

The study fixed each object's push "so that the adversary succeeds if the grasp is unstable and
fails otherwise". Here that rule is a measurement, per object and engine:

1. A reference set: the protocol suite's grasp candidates for the object at its study pose,
   drawn from their own seeded stream and run in order until `reference_lifts` of them have
   lifted the object (at most MAX_REFERENCE_CANDIDATES tried). Each keeps its post-lift state.
2. The sideways magnitude: every reference grasp is pushed left, outward, right and inside from
   its post-lift state; its robust fraction at a magnitude is the share of the reference grasps
   that hold against all four. A bisection between no push (every grasp holds) and MAX_FACTOR
   times the object's study magnitude finds a magnitude whose robust fraction lies within
   TARGET_TOLERANCE of TARGET_ROBUST: half of the grasps are the stable ones.
3. The vertical magnitude, on its own, the same way: one magnitude for up and down, against both.
4. If no magnitude up to the bound reaches the target (or the bisection ends without landing
   within tolerance), the object is not calibratable in that direction: the calibration says
   so, with every magnitude tried, and the object keeps its study magnitudes there.

The grip is not changed. Nothing here looks at a study condition: the reference grasps are the
protocol suite's, the same for every condition and seed. Results are cached under a hash of the
inputs and of the code that shapes an episode.

`python -m benchmarks.calibrate --backend all [--objects bottle,stick]` writes the calibration
JSON (calibration.<object>.<backend>.{sideways_n, vertical_n, robust_fraction, n_reference,
study_sideways_n, calibrated, ...}).
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from backends import BACKEND_NAMES, engine_settings, make_backend, parse_backends
from backends.planning.candidates import make_candidates
from backends.protocol.grasp_and_push import EpisodeResult, Protocol, grasp_height
from backends.protocol.pushes import SIDEWAYS, VERTICAL, PushDirection
from backends.world.robot import ROBOTS, check_robot
from backends.world.scene import make_scene
from benchmarks.plumbing.cli import (
    OneLineParser,
    check_output_file,
    executor_choice,
    non_negative_int,
    parse_object_names,
    positive_int,
    run_main,
)
from benchmarks.plumbing.presets import check_size, size_limit
from benchmarks.plumbing.tasks import run_tasks
from objects.catalog import OBJECT_NAMES, PushMagnitudes
from objects.model import load_study_object
from objects.support.digest import source_digest
from objects.support.errors import HagbenchError
from objects.support.executors import LOCAL, ExecutorChoice
from objects.support.files import cache_dir, write_json
from objects.support.seeds import derived_seed

CALIBRATION_VERSION = 2
"""Part of the cache key: bump it when the procedure changes meaning. (2: a bisection that ends
without reaching the target keeps the study magnitude.)"""

CALIBRATION_SOURCES = ("backends", "objects", "benchmarks/protocol_suite/calibrate.py")
"""The code a calibration depends on: the engines, the protocol, the objects and this procedure."""

TARGET_ROBUST = 0.5
"""The robust fraction a calibrated magnitude gives the reference grasps."""

TARGET_TOLERANCE = 0.1
"""How far from TARGET_ROBUST a calibrated magnitude's robust fraction may lie."""

MAX_FACTOR = 4.0
"""The search's bound, in units of the object's study magnitude (sideways; up for vertical)."""

MAX_BISECTIONS = 12
"""Bisection steps at most; the best magnitude tried is kept if none lands within tolerance."""

MAX_REFERENCE_CANDIDATES = 2000
"""Candidates tried at most while collecting the reference set."""

REFERENCE_LIFTS = 30
"""The reference set's size by default (the rule asks for at least 30)."""


class CalibrationError(HagbenchError, ValueError):
    """A calibration option that cannot be used."""


@dataclass(frozen=True)
class CalibrationSettings:
    """What a calibration depends on besides the engine and the object (all in the cache key).

    Attributes:
        reference_lifts: Lifted grasps in the reference set.
        seed: Seed of the reference candidates.
        robot: The robot.
    """

    reference_lifts: int = REFERENCE_LIFTS
    seed: int = 0
    robot: str = "baxter"


@dataclass(frozen=True)
class Search:
    """One direction group's bisection.

    Attributes:
        magnitude_n: The magnitude chosen (the study's if none tried reached the target).
        robust_fraction: The reference set's robust fraction at magnitude_n.
        calibrated: Whether magnitude_n's robust fraction is within tolerance of the target.
        tried: Every (magnitude, robust fraction) evaluated, in order.
        bound_n: The search's upper bound.
    """

    magnitude_n: float
    robust_fraction: float
    calibrated: bool
    tried: tuple[tuple[float, float], ...]
    bound_n: float


def reference_set(protocol: Protocol, lifts: int, seed: int) -> tuple[list[EpisodeResult], int]:
    """The first `lifts` candidates that lift the object, with their post-lift states.

    Returns:
        The lifted results and how many candidates were tried.

    Raises:
        CalibrationError: If fewer than `lifts` of MAX_REFERENCE_CANDIDATES candidates lift it.
    """
    scene = protocol.backend.scene
    stream_seed = derived_seed(seed, f"calibration-{scene.obj.name}")
    candidates = make_candidates(scene, MAX_REFERENCE_CANDIDATES, stream_seed, grasp_height(scene.robot))
    lifted = []
    for tried, candidate in enumerate(candidates, start=1):
        result = protocol.grasp(candidate.grasp)
        if result.success:
            lifted.append(result)
            if len(lifted) == lifts:
                return lifted, tried
    raise CalibrationError(f"only {len(lifted)} of {len(candidates)} candidates lift {scene.obj.name!r} in "
                           f"{protocol.backend.name}; the calibration needs {lifts}")


def robust_fraction(protocol: Protocol, lifted: list[EpisodeResult], directions: tuple[PushDirection, ...],
                    magnitude_n: float) -> float:
    """The share of the lifted grasps that hold against every push in `directions` at magnitude_n,
    each push from the grasp's saved post-lift state (so their order does not matter)."""
    held = sum(all(protocol.push(result, d, magnitude_n).held for d in directions) for result in lifted)
    return held / len(lifted)


def bisect(fraction: Callable[[float], float], study_n: float) -> Search:
    """A magnitude in [0, MAX_FACTOR * study_n] whose robust fraction lies within tolerance of the target.

    The robust fraction is 1 at no push and falls as the magnitude grows; the search starts at the
    study magnitude, brackets the target with 0 or the bound, and halves the bracket.
    """
    bound = MAX_FACTOR * study_n
    tried: list[tuple[float, float]] = []

    def at(magnitude: float) -> float:
        value = fraction(magnitude)
        tried.append((round(magnitude, 6), value))
        return value

    def within(value: float) -> bool:
        return abs(value - TARGET_ROBUST) <= TARGET_TOLERANCE + 1e-12

    value = at(study_n)
    if within(value):
        return Search(study_n, value, True, tuple(tried), bound)
    if value > TARGET_ROBUST:
        low, high = study_n, bound
        top = at(bound)
        if within(top):
            return Search(bound, top, True, tuple(tried), bound)
        if top > TARGET_ROBUST:  # not even the bound makes half of the grasps let go
            return Search(study_n, value, False, tuple(tried), bound)
    else:
        low, high = 0.0, study_n
    for _ in range(MAX_BISECTIONS):
        middle = (low + high) / 2.0
        value = at(middle)
        if within(value):
            return Search(middle, value, True, tuple(tried), bound)
        low, high = (middle, high) if value > TARGET_ROBUST else (low, middle)
    # No magnitude tried lies within tolerance (the fraction jumps across the band, or the
    # reference set is too small to land in it): not calibrated, and the study magnitude is kept.
    return Search(study_n, tried[0][1], False, tuple(tried), bound)


def calibrate_object(backend: str, object_name: str, settings: CalibrationSettings) -> dict:
    """Calibrate one object's pushes in one engine (uncached); the calibration JSON's entry."""
    started = time.perf_counter()
    obj = load_study_object(object_name)
    protocol = Protocol(make_backend(backend, make_scene(settings.robot, obj)))
    try:
        lifted, tried = reference_set(protocol, settings.reference_lifts, settings.seed)
        sideways = bisect(lambda m: robust_fraction(protocol, lifted, SIDEWAYS, m), obj.push_force_n)
        vertical = bisect(lambda m: robust_fraction(protocol, lifted, VERTICAL, m), obj.push_force_n)
        study = obj.study_magnitudes
        down_only = robust_fraction(protocol, lifted, VERTICAL[1:], obj.push_down_force_n)
    finally:
        protocol.backend.close()
    magnitudes = PushMagnitudes(
        sideways.magnitude_n,
        vertical.magnitude_n if vertical.calibrated else study.up_n,
        vertical.magnitude_n if vertical.calibrated else study.down_n,
    )
    return {
        "sideways_n": round(sideways.magnitude_n, 6),
        "vertical_n": round(vertical.magnitude_n, 6) if vertical.calibrated else None,
        "robust_fraction": sideways.robust_fraction,
        "n_reference": len(lifted),
        "study_sideways_n": obj.push_force_n,
        "calibrated": sideways.calibrated,
        "vertical_calibrated": vertical.calibrated,
        "vertical_robust_fraction": vertical.robust_fraction,
        "study_up_n": obj.push_force_n,
        "study_down_n": obj.push_down_force_n,
        "study_vertical_robust_fraction": vertical.tried[0][1],  # bisect starts at the study magnitude
        "study_down_robust_fraction": down_only,
        "bound_n": {"sideways": sideways.bound_n, "vertical": vertical.bound_n},
        "magnitudes": magnitudes.to_json(),
        "candidates_tried": tried,
        "searches": {"sideways": [list(t) for t in sideways.tried], "vertical": [list(t) for t in vertical.tried]},
        "wall_s": round(time.perf_counter() - started, 2),
    }


def calibration_key(backend: str, object_name: str, settings: CalibrationSettings) -> str:
    """The cache key: a hash of the inputs, the rule's constants, the engine's settings and the code."""
    fields = {
        "version": CALIBRATION_VERSION,
        "backend": backend,
        "object": object_name,
        "settings": asdict(settings),
        "rule": calibration_rule(),
        "engine_settings": engine_settings(backend),
        "code": source_digest(CALIBRATION_SOURCES)[:16],
    }
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


def calibration_rule() -> dict:
    """The rule's constants, as results files record them."""
    return {"target_robust_fraction": TARGET_ROBUST, "tolerance": TARGET_TOLERANCE, "max_factor": MAX_FACTOR,
            "max_bisections": MAX_BISECTIONS, "max_reference_candidates": MAX_REFERENCE_CANDIDATES,
            "sideways": [d.name for d in SIDEWAYS], "vertical": [d.name for d in VERTICAL]}


def _cache_path(backend: str, object_name: str, settings: CalibrationSettings, root: Path | None) -> Path:
    return (root or cache_dir() / "calibration") / f"{calibration_key(backend, object_name, settings)}.json"


def _read_cached(path: Path) -> dict | None:
    """A cached calibration entry, or None (absent or unreadable: it is computed again)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _compute(task: tuple[str, str, CalibrationSettings]) -> tuple[str, str, dict]:
    """One (backend, object) calibration, computed (in a worker, which writes nothing)."""
    backend, object_name, settings = task
    return backend, object_name, calibrate_object(backend, object_name, settings)


def calibrate(
    backends: tuple[str, ...],
    objects: tuple[str, ...],
    settings: CalibrationSettings = CalibrationSettings(),
    workers: int = 1,
    cache: Path | None = None,
    echo: Callable[[str], None] | None = None,
    executor: ExecutorChoice = LOCAL,
) -> dict:
    """Calibrate every (object, engine), from the cache where it has them; the others on
    `workers` processes (or the dask cluster of `executor`), cached here as they come back.

    Returns:
        {"calibration": {object: {backend: entry}}, "rule": ..., "settings": ...}.

    Raises:
        CalibrationError: For bad settings, or an object too rarely lifted to calibrate.
        UnknownRobotError: For an unknown robot.
    """
    check_size("--reference-lifts", settings.reference_lifts, REFERENCE_LIFTS)
    check_robot(settings.robot)
    if workers < 1:
        raise CalibrationError(f"--workers must be at least 1, got {workers}")
    say = echo or (lambda line: None)
    outputs, missing = [], []
    for o in objects:
        for b in backends:
            entry = _read_cached(_cache_path(b, o, settings, cache))
            if entry is None:
                missing.append((b, o, settings))
            else:
                outputs.append((b, o, entry, True))
    computed = run_tasks(_compute, missing, executor=executor, workers=max(1, min(workers, len(missing))), inline=True)
    for backend, object_name, entry in computed:  # the cache is this machine's, written here only
        write_json(_cache_path(backend, object_name, settings, cache), entry)
        outputs.append((backend, object_name, entry, False))
    done = {}
    for backend, object_name, entry, from_cache in outputs:
        done[(object_name, backend)] = entry
        sideways = "calibrated" if entry["calibrated"] else "not calibratable"
        vertical = f"{entry['vertical_n']:.3g} N" if entry["vertical_calibrated"] else "not calibratable"
        say(f"{object_name} in {backend}: sideways {entry['sideways_n']:.3g} N (robust "
            f"{entry['robust_fraction']:.2f}, {sideways}), vertical {vertical}{' (cached)' if from_cache else ''}")
    return {"calibration": {o: {b: done[(o, b)] for b in backends} for o in objects},
            "rule": calibration_rule(), "settings": asdict(settings)}


def magnitudes_of(calibration: dict, object_name: str, backend: str) -> PushMagnitudes:
    """The push magnitudes a calibration gives one object in one engine."""
    return PushMagnitudes(**calibration["calibration"][object_name][backend]["magnitudes"])


PUSH_MAGNITUDE_CHOICES: tuple[str, ...] = ("calibrated", "study")
"""How a run chooses its push magnitudes: the calibration's, or the study's logged ones."""


def resolve_push_magnitudes(choice: str, obj, backend: str, calibration: dict | None = None,
                            settings: CalibrationSettings | None = None,
                            echo: Callable[[str], None] | None = None) -> PushMagnitudes:
    """The push magnitudes a run uses for one object in one engine: the one place that chooses them.

    Args:
        choice: "study" (the object's own, `study_magnitudes`) or "calibrated".
        obj: The object (an ObjectSpec or an ObjectModel: its name and study magnitudes).
        backend: The engine.
        calibration: A calibration that covers the object and engine; None calibrates (cached).
        settings: The calibration's settings when one has to be made.
        echo: Receives the calibration's progress lines, when one has to be made.

    Raises:
        CalibrationError: An unknown choice.
    """
    if choice == "study":
        return obj.study_magnitudes
    if choice != "calibrated":
        raise CalibrationError(f"push magnitudes must be one of {', '.join(PUSH_MAGNITUDE_CHOICES)}, got {choice!r}")
    if calibration is None:
        calibration = calibrate((backend,), (obj.name,), settings or CalibrationSettings(), echo=echo)
    return magnitudes_of(calibration, obj.name, backend)


def calibration_markdown(calibration: dict) -> list[str]:
    """The calibration as a results.md table."""
    lines = ["| object | backend | study sideways N | sideways N | robust fraction | calibrated | vertical N | "
             "vertical robust fraction | reference grasps (candidates tried) |", "|" + "---|" * 9]
    for name, per_backend in calibration["calibration"].items():
        for backend, e in per_backend.items():
            vertical = f"{e['vertical_n']:.3g}" if e["vertical_calibrated"] else "not calibratable"
            calibrated = "yes" if e["calibrated"] else "no (keeps the study magnitude)"
            lines.append(f"| {name} | {backend} | {e['study_sideways_n']:.3g} | {e['sideways_n']:.3g} | "
                         f"{e['robust_fraction']:.2f} | {calibrated} | {vertical} | "
                         f"{e['vertical_robust_fraction']:.2f} | {e['n_reference']} ({e['candidates_tried']}) |")
    rule = calibration["rule"]
    target, tolerance = rule["target_robust_fraction"], rule["tolerance"]
    lines += ["", f"Rule: the magnitude at which {target:.0%} ± {tolerance:.0%} of the reference grasps "
              "hold against every sideways push (and, on its own, against up and down), searched "
              f"up to {rule['max_factor']:g} times the study magnitude; the grip is unchanged "
              "(`benchmarks/protocol_suite/calibrate.py`)."]
    return lines


PROG = "python -m benchmarks.calibrate"


def _main(argv) -> None:
    parser = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--backend", default="all", help=f"{', '.join(BACKEND_NAMES)} or all (default all)")
    parser.add_argument("--objects", default=None,
                        help=f"comma-separated study objects (default all: {','.join(OBJECT_NAMES)})")
    parser.add_argument("--robot", default="baxter", help=f"{', '.join(ROBOTS)} (default baxter)")
    parser.add_argument("--reference-lifts", type=int, default=REFERENCE_LIFTS,
                        help=f"lifted grasps in each reference set, 1 to {size_limit(REFERENCE_LIFTS)} "
                             f"(default {REFERENCE_LIFTS})")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the reference candidates (default 0)")
    parser.add_argument("--workers", type=positive_int, default=1, help="processes over (object, engine) (default 1)")
    parser.add_argument("--executor", default="local", help="local (default) or dask (docs/distributed.md)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="with --executor dask: the cluster's scheduler; without it an embedded LocalCluster")
    parser.add_argument("--out", type=Path, default=Path("calibration.json"),
                        help="where to write the calibration (default calibration.json)")
    args = parser.parse_args(argv)
    backends = parse_backends(args.backend)
    objects = parse_object_names(args.objects)
    check_output_file(args.out)  # before the calibration, not after it
    result = calibrate(backends, objects, CalibrationSettings(args.reference_lifts, args.seed, args.robot),
                       args.workers, echo=lambda line: print(line, file=sys.stderr),
                       executor=executor_choice(args))
    write_json(args.out, result)
    print(f"wrote {args.out}")


def main(argv: list[str] | None = None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
