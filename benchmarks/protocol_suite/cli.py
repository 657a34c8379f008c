"""The protocol suite's command line (`python -m benchmarks.run`, the default --suite): the
grasp-and-push benchmark in every chosen engine.

For each object, a seeded set of grasp candidates goes through the protocol in every chosen
engine; each grasp that lifts the object is pushed in all six directions from its saved
post-lift state. Writes episodes.jsonl (as episodes finish), results.json, results.md and,
unless --no-rrd, recording.rrd (benchmarks.protocol_suite.recording) under --out, and prints the tables.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import sys
import uuid
from collections import Counter
from dataclasses import asdict
from datetime import datetime, timezone
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING

from backends import ENGINE_PACKAGES, engine_settings, parse_backends, parse_setting
from backends.planning.candidates import Candidate, candidates_from_grasps
from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import Timing, grasp_height, steps_per_control
from backends.world.robot import check_robot
from backends.world.scene import make_scene
from benchmarks.plumbing.cli import (
    SUITE_NAMES,
    OneLineParser,
    UsageError,
    add_run_options,
    capped_workers,
    engine_overrides,
    executor_choice,
    given_options,
    long_run_warning,
    parse_object_names,
    run_main,
)
from benchmarks.plumbing.presets import PROTOCOL_PRESETS, check_size, protocol_preset, size_limit
from benchmarks.plumbing.records import EPISODES_FILE, RECORDING_FILE, RUN_FILE
from benchmarks.plumbing.run_folder import Differences, read_run_options, refuse_a_started_run, run_folder_lock
from benchmarks.protocol_suite.grasps_file import GraspsFileError, read_grasps
from benchmarks.protocol_suite.suite import (
    ObjectSource,
    Task,
    build_candidates,
    execute,
    finished_episodes,
    pending_tasks,
    portable,
    repair_episodes,
)
from objects.catalog import OBJECT_NAMES
from objects.support.files import write_atomic, write_json

if TYPE_CHECKING:
    from benchmarks.protocol_suite.recording import Recorder

PROG = "python -m benchmarks.run"


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog=PROG,
        description="Run the grasp-and-push benchmark in MuJoCo, PyBullet and PhysX, and compare the engines.",
    )
    parser.add_argument("--suite", default="protocol", help=f"what to run: {', '.join(SUITE_NAMES)} (default protocol)")
    add_run_options(parser, out_default="runs/<UTC time>-<backend>/",
                    preset_help="; ".join(f"{k}: {v.purpose}" for k, v in PROTOCOL_PRESETS.items()),
                    recording=f"{RECORDING_FILE} (the Rerun recording of every episode)",
                    workers_help="worker processes over the episodes")
    parser.add_argument("--objects", default=None,
                        help=f"comma-separated study objects (default all five: {','.join(OBJECT_NAMES)})")
    parser.add_argument("--object-mesh", default=None, metavar="PATH",
                        help="your own OBJ, STL or PLY mesh instead of the study objects")
    parser.add_argument("--object-scale", type=float, default=None,
                        help="scale applied to --object-mesh (default 1)")
    parser.add_argument("--object-mass", type=float, default=None, help="mass of --object-mesh in kg (default 0.1)")
    parser.add_argument("--robot", default="baxter", help="baxter (the arm, default) or gripper (floating gripper)")
    parser.add_argument("--candidates", type=int, default=None,
                        help="grasp candidates per object, 1 to "
                             f"{size_limit(PROTOCOL_PRESETS['paper'].candidates)} (default: the preset's)")
    parser.add_argument("--grasps", default=None, metavar="FILE",
                        help="your own grasps (CSV or JSON Lines: object, x, y, theta[, z]; docs/your-grasps.md) "
                             "in place of the seeded candidates; the run's objects are the ones the file names")
    parser.add_argument("--set", action="append", default=[], metavar="ENGINE.KEY=VALUE",
                        help="override an engine setting, e.g. --set mujoco.timestep_s=0.001 (repeatable; "
                             "each value is checked for type and range)")
    parser.epilog = (
        "The other suites have options of their own: python -m benchmarks.run --suite train --help "
        "(Algorithm 1 against one adversary, then the test protocol), --suite study --help and "
        "--suite multi-object --help (the study's conditions)."
    )
    return parser


def _versions(backends: tuple[str, ...]) -> dict:
    versions = {}
    for name in ("hagbench", *(ENGINE_PACKAGES[b] for b in backends)):
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            versions[name] = "unknown"
    return versions


def _new_run(args: argparse.Namespace) -> tuple[dict, Path]:
    """Validate the options and return the new run (its run.json, not yet written) and its folder,
    made and found writable."""
    backends = parse_backends(args.backend)
    if args.suite not in SUITE_NAMES:
        raise UsageError(f"unknown suite {args.suite!r}; choose from {', '.join(SUITE_NAMES)}")
    check_robot(args.robot)
    if args.grasps is not None and args.candidates is not None:
        raise UsageError("give either --grasps or --candidates: the file's rows are the candidates")
    candidates = protocol_preset(args.preset).candidates if args.candidates is None else args.candidates
    check_size("--candidates", candidates, PROTOCOL_PRESETS["paper"].candidates)
    executor_choice(args)
    sources = _object_sources(args)
    overrides = engine_overrides(args.set, backends)
    settings = {b: engine_settings(b, overrides[b]) for b in backends}  # validates the overrides
    # Drawn before anything is written: this builds each object's scene, which refuses an object
    # that does not fit the workspace.
    if args.grasps is None:
        candidate_sets = {
            s.name: [_candidate_json(c) for c in build_candidates(s, args.robot, candidates, args.seed)]
            for s in sources
        }
    else:
        candidate_sets = _grasp_candidates(Path(args.grasps), sources, args.robot)
        sources = [s for s in sources if s.name in candidate_sets]
        candidates = max(len(c) for c in candidate_sets.values())
    out = Path(args.out) if args.out else Path("runs") / (
        datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ") + f"-{args.backend}"
    )
    refuse_a_started_run(out, (out / RUN_FILE).exists())
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(out / ".write-test", "")
        (out / ".write-test").unlink()
    except OSError as exc:
        raise UsageError(f"cannot write to --out {out}: {exc.strerror or exc}") from None
    run = {
        "suite": args.suite,
        "backends": list(backends),
        "robot": args.robot,
        "seed": args.seed,
        "preset": args.preset,
        "candidates": candidates,
        "objects": [s.name for s in sources],
        "object_sources": [asdict(s) for s in sources],
        "settings": settings,
        "overrides": overrides,
        # The protocol's phase durations: the recording places its frames by them.
        "timing": Timing().to_json(),
        # Each engine's real control interval: a whole number of its steps, which is
        # timing.control_dt_s only where the step divides it (PyBullet's 1/240 s gives 20.8 ms).
        "control_interval_s": {b: steps_per_control(Timing().control_dt_s, settings[b]["timestep_s"])
                               * settings[b]["timestep_s"] for b in backends},
        "versions": _versions(backends),
        # Names the run's Rerun recording, so that a resumed session adds to the same one.
        "recording_id": str(uuid.uuid4()),
    }
    if args.grasps is not None:
        run["grasps_file"] = {"path": args.grasps, "sha256": hashlib.sha256(Path(args.grasps).read_bytes()).hexdigest()}
    run["candidate_sets"] = candidate_sets
    return run, out


def _object_sources(args: argparse.Namespace) -> list[ObjectSource]:
    if args.object_mesh is None:
        for flag, value in (("--object-scale", args.object_scale), ("--object-mass", args.object_mass)):
            if value is not None:
                raise UsageError(f"{flag} applies to --object-mesh only; the study objects have their own "
                                 "size and mass")
    if args.object_scale is not None and not (math.isfinite(args.object_scale) and args.object_scale > 0):
        raise UsageError(f"--object-scale must be a positive number, got {args.object_scale}")
    if args.object_mass is not None and not (math.isfinite(args.object_mass) and args.object_mass > 0):
        raise UsageError(f"--object-mass must be a positive number of kg, got {args.object_mass}")
    if args.object_mesh is not None:
        if args.objects is not None:
            raise UsageError("give either --objects or --object-mesh, not both")
        source = ObjectSource(Path(args.object_mesh).stem, str(Path(args.object_mesh).resolve()),
                              1.0 if args.object_scale is None else args.object_scale, args.object_mass)
        source.load()  # validates the file and fills the decomposition cache before any worker starts
        return [source]
    return [ObjectSource(name) for name in parse_object_names(args.objects)]


def _grasp_candidates(path: Path, sources: list[ObjectSource], robot: str) -> dict[str, list[dict]]:
    """The candidate sets of a --grasps file: its rows, by object, checked before anything runs."""
    scenes = {s.name: make_scene(robot, s.load()) for s in sources}
    try:
        grasps = read_grasps(path, tuple(scenes), {name: grasp_height(scene.robot) for name, scene in scenes.items()})
    except GraspsFileError as exc:
        raise UsageError(str(exc)) from None
    return {name: [_candidate_json(c) for c in candidates_from_grasps(scenes[name], grasps[name])]
            for name in scenes if name in grasps}


def _candidate_json(candidate: Candidate) -> dict:
    return {"index": candidate.index, "grasp": asdict(candidate.grasp), "angle_bin": candidate.angle_bin,
            "finger_on_object": candidate.finger_on_object}


def _load_run(directory: str) -> tuple[dict, Path]:
    out = Path(directory)
    run = read_run_options(out / RUN_FILE, ("candidate_sets", "object_sources", "backends"),
                           f"--resume {out} is not a hagbench run directory (no readable {RUN_FILE})")
    return run, out


def _refuse_conflicts(directory: str, given: dict, run: dict) -> None:
    """Refuse options that differ from the run being resumed (equal ones are fine)."""
    sources = run["object_sources"]
    mesh = sources[0] if len(sources) == 1 and sources[0].get("mesh_path") else None
    differences = Differences()
    compare = differences.compare
    for flag, key, theirs in (("--suite", "suite", run.get("suite", "protocol")), ("--robot", "robot", run["robot"]),
                              ("--seed", "seed", run["seed"]), ("--preset", "preset", run["preset"]),
                              ("--candidates", "candidates", run["candidates"]),
                              ("--grasps", "grasps", run.get("grasps_file", {}).get("path"))):
        if key in given:
            compare(flag, given[key], theirs)
    if "backend" in given:
        compare("--backend", ",".join(parse_backends(given["backend"])), ",".join(run["backends"]), given["backend"])
    if "objects" in given:
        names = sorted(dict.fromkeys(n.strip() for n in given["objects"].split(",") if n.strip()))
        theirs = f"the mesh {mesh['mesh_path']}" if mesh else ",".join(sorted(run["objects"]))
        compare("--objects", ",".join(names), theirs, given["objects"])
    if "object_mesh" in given:
        compare("--object-mesh", str(Path(given["object_mesh"]).resolve()),
                mesh["mesh_path"] if mesh else "the objects " + ",".join(run["objects"]), given["object_mesh"])
    for flag, key, field in (("--object-scale", "object_scale", "scale"), ("--object-mass", "object_mass", "mass_kg")):
        if key in given:
            compare(flag, given[key], mesh[field] if mesh else "no --object-mesh")
    if "out" in given and Path(given["out"]).resolve() != Path(directory).resolve():
        differences.add(f"--out {given['out']} (the run is in {directory})")
    for text in given.get("set", []):
        engine, key, value = parse_setting(text)
        if engine not in run["backends"]:
            differences.add(f"--set {text} (the run has no {engine})")
            continue
        checked = engine_settings(engine, {key: value})[key]
        compare("--set", checked, run["settings"][engine].get(key), f"{engine}.{key}={checked}")
    differences.refuse(directory)


def _tasks(run: dict, trace: bool) -> list[Task]:
    # Portable: each task carries its mesh's bytes and parts digest, for a worker on another machine.
    sources = {s["name"]: portable(ObjectSource(**s)) for s in run["object_sources"]}
    timing = Timing.from_json(run.get("timing"))
    tasks = []
    for backend in run["backends"]:
        for name, candidates in run["candidate_sets"].items():
            for c in candidates:
                candidate = Candidate(c["index"], Grasp(**c["grasp"]), c["angle_bin"], c["finger_on_object"])
                overrides = tuple(sorted(run.get("overrides", {}).get(backend, {}).items()))
                tasks.append(Task(backend, run["robot"], sources[name], candidate, trace=trace, overrides=overrides,
                                  timing=timing))
    return tasks


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


def _main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    recording = not args.no_rrd
    if args.resume:
        run, out = _load_run(args.resume)
        given = given_options(build_parser, argv)
        _refuse_conflicts(args.resume, given, run)
        # A resume records only if its run did (one from before run.json kept "recording" did);
        # --no-rrd leaves the resumed episodes out of a recording run's recording.
        recording = recording and run.get("recording", True)
    else:
        run, out = _new_run(args)
        run["recording"] = recording
    # One writer at a time: a second run or resume of this folder stops here, in one line.
    with run_folder_lock(out):
        if args.resume:
            dropped = repair_episodes(out)
            if dropped:
                print(f"hagbench: {out / EPISODES_FILE}: dropped {dropped} damaged or repeated lines, kept every "
                      "episode's first good record", file=sys.stderr)
        else:
            # Checked again under the lock: another run may have started in the folder meanwhile.
            refuse_a_started_run(out, (out / RUN_FILE).exists())
            write_json(out / RUN_FILE, run)
        # Opened before any episode runs, so that an unwritable recording fails here, in one line.
        # Rerun is imported only for a run that records: a bad option is refused without it.
        recorder = None
        if recording:
            from benchmarks.protocol_suite.recording import Recorder

            recorder = Recorder(out / RECORDING_FILE, run, finished=finished_episodes(out))
        try:
            return _execute(args, run, out, recorder)
        finally:
            if recorder is not None:
                recorder.close()


EPISODE_SECONDS = {"mujoco": 0.15, "pybullet": 0.37, "physx": 0.9}
"""One core's seconds per protocol episode (Baxter, a grasp that lifts and its six pushes), from
benchmarks.perf on the project's 2-core VM (docs/results/2026-12-21-engine-speed.md: 6.8, 2.7 and
1.1 episodes/s): an upper estimate, as a grasp that fails is not pushed."""

def long_run_line(episodes: dict[str, int], workers: int) -> str | None:
    """The line that opens a run estimated at more than an hour (plumbing.cli.long_run_warning);
    None for a shorter one. `episodes`: the episodes to run, by engine."""
    work_s = sum(EPISODE_SECONDS.get(engine, max(EPISODE_SECONDS.values())) * count
                 for engine, count in episodes.items())
    return long_run_warning(work_s, workers, f"{sum(episodes.values())} episodes", "episode")


def _execute(args: argparse.Namespace, run: dict, out: Path, recorder: Recorder | None) -> int:
    tasks = pending_tasks(_tasks(run, trace=recorder is not None), out)
    workers = max(1, min(capped_workers(args), len(tasks))) if tasks else 1
    long_run = long_run_line(dict(Counter(task.backend for task in tasks)), workers)
    if long_run is not None:
        print(long_run, file=sys.stderr)
    print(f"hagbench: {len(tasks)} episodes to run in {out} ({', '.join(run['backends'])}, robot {run['robot']})",
          file=sys.stderr)
    from tqdm import tqdm

    try:
        with tqdm(total=len(tasks), unit="ep", desc="episodes", file=sys.stderr) as bar:
            execute(tasks, out, workers, bar, on_output=recorder.add if recorder is not None else None,
                    executor=executor_choice(args))
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished episodes are in {out / 'episodes.jsonl'}; "
              f"continue with --resume {out}", file=sys.stderr)
        _write_results(run, out)
        return 130
    print(_write_results(run, out))
    written = [out / "results.json", out / "results.md", *([out / RECORDING_FILE] if recorder is not None else [])]
    print(f"wrote {', '.join(map(str, written[:-1]))} and {written[-1]}", file=sys.stderr)
    if recorder is not None:
        print(f"open the recording with: rerun {out / RECORDING_FILE}", file=sys.stderr)
    return 0


def _write_results(run: dict, out: Path) -> str:
    """Write results.json and results.md from the run's episodes; returns the markdown."""
    from benchmarks.protocol_suite.report import build_results, results_markdown  # the statistics: after the run

    results = build_results(run, finished_episodes(out))
    markdown = results_markdown(results)
    write_json(out / "results.json", results)
    write_atomic(out / "results.md", markdown)
    return markdown


if __name__ == "__main__":
    sys.exit(main())
