"""python -m benchmarks.perf: how fast each engine runs the protocol, side by side, in one run.

For each engine and robot it times episodes (a grasp plus six pushes) on grasps planned
beforehand, counts physics steps, and steps the same model the same number of steps in a tight
loop (MuJoCo's mj_step with nstep, PyBullet's stepSimulation) from the post-lift state. The
ratio of the two is the protocol's overhead over raw stepping; as the engine's cost per step
depends on the state (contacts), it also reports the protocol's wall time over the time spent
inside the engine's stepping during those same episodes, which isolates the protocol's own
work (control updates, contact queries, state save and restore). It also times the camera render,
the grasp planner (a plan computed, and one its cache serves), the outcome store serving a stored
episode, one grasp-network decision, and the speedup of the suite from 1 to --workers processes.
Each engine's `episode_ms` says where an episode's time goes: stepping, the protocol, the motion
diagnostics (computed when a record reads them, after the protocol's clock has stopped; a training
episode never does), planning and rendering.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from backends import BACKEND_NAMES, make_backend, parse_backends
from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import Protocol, grasp_height
from backends.protocol.pushes import PUSH_DIRECTIONS
from backends.world.robot import ROBOT_NAMES
from backends.world.scene import make_scene
from benchmarks.plumbing.cli import OneLineParser, UsageError, positive_int, run_main
from benchmarks.plumbing.outcome_store import OutcomeStore, StoredOutcome
from benchmarks.protocol_suite.suite import ObjectSource, Task, build_candidates, episode_diagnostics, prepare, run_task
from objects.model import load_study_object
from objects.support.files import write_json
from objects.support.processes import worker_pool

PERF_OBJECT = "stick"


def _grasps(robot_name: str, count: int) -> list[Grasp]:
    """Grasps across the stick's middle: they lift it, so every episode runs its six pushes."""
    z = grasp_height(make_scene(robot_name, load_study_object(PERF_OBJECT)).robot)
    xs = np.linspace(-0.03, 0.03, count)
    return [Grasp(float(x), 0.0, math.pi / 2 + 0.05 * (i % 3 - 1), z) for i, x in enumerate(xs)]


class _StepClock:
    """Adds up the wall time spent inside the backend's stepping (step, drive_arm, drive_fingers)
    until stop(): the engine's share. A drive loop's own work (setting a target per step) counts
    as the engine's: it is the least any protocol must do."""

    METHODS = ("step", "drive_arm", "drive_fingers")

    def __init__(self, backend) -> None:
        self.backend, self.seconds, self._depth = backend, 0.0, 0
        for name in self.METHODS:
            setattr(backend, name, self._timed(getattr(backend, name)))

    def _timed(self, method):
        def timed(*args) -> None:
            # A drive loop may step through step(): only the outermost call is timed.
            self._depth += 1
            tick = time.perf_counter()
            try:
                method(*args)
            finally:
                self._depth -= 1
            if self._depth == 0:
                self.seconds += time.perf_counter() - tick

        return timed

    def stop(self) -> float:
        for name in self.METHODS:
            delattr(self.backend, name)  # back to the class's methods
        return self.seconds


def measure_engine(backend_name: str, robot_name: str, episodes: int) -> dict:
    """Protocol and raw stepping speed, and render time, for one engine and robot."""
    scene = make_scene(robot_name, load_study_object(PERF_OBJECT))
    backend = make_backend(backend_name, scene)
    protocol = Protocol(backend)
    plans = [(g, protocol.planner.plan(g)) for g in _grasps(robot_name, episodes)]
    protocol.episode(plans[0][0])  # warm-up
    stepping = _StepClock(backend)
    steps, lifted, results = 0, 0, []
    started = time.perf_counter()
    for grasp, plan in plans:
        result = protocol.grasp(grasp, plan=plan)
        if result.success:
            lifted += 1
            result.pushes = [protocol.push(result, direction) for direction in PUSH_DIRECTIONS]
        steps += result.sim_steps
        results.append(result)
    protocol_s = time.perf_counter() - started
    stepping_s = stepping.stop()
    # The motion diagnostics are computed when first read: a record reads them, training does not.
    started = time.perf_counter()
    for result in results:
        episode_diagnostics(result)  # what a record holds, computed as the record computes it
    diagnostics_s = time.perf_counter() - started

    # Raw stepping: the same model, the same number of steps, from a held object.
    result = protocol.grasp(*plans[0])
    if result.lift_state is not None:
        backend.restore_state(result.lift_state)
    started = time.perf_counter()
    backend.step(steps)
    raw_s = time.perf_counter() - started

    backend.set_configuration(scene.park_q, scene.robot.finger_open)
    backend.render()  # the first frame sets up the renderer
    renders = 10
    started = time.perf_counter()
    for _ in range(renders):
        backend.render()
    render_ms = (time.perf_counter() - started) / renders * 1000.0

    started = time.perf_counter()
    for grasp, _ in plans:
        protocol.planner.plan_afresh(grasp)
    planning_ms = (time.perf_counter() - started) / len(plans) * 1000.0
    started = time.perf_counter()
    for grasp, _ in plans:
        protocol.planner.plan(grasp)  # each was planned above: the planner's cache serves it
    planning_cached_ms = (time.perf_counter() - started) / len(plans) * 1000.0
    store_hit_ms = _time_store_hit(protocol, plans[0][0])
    backend.close()
    return {
        "episodes": len(plans),
        "episodes_lifted": lifted,
        "episodes_per_s": len(plans) / protocol_s,
        "steps": steps,
        "steps_per_s": steps / protocol_s,
        "raw_steps_per_s": steps / raw_s,
        "protocol_to_raw_ratio": protocol_s / raw_s,
        "protocol_to_stepping_ratio": protocol_s / stepping_s,
        "protocol_and_diagnostics_to_stepping_ratio": (protocol_s + diagnostics_s) / stepping_s,
        "render_ms": render_ms,
        "planning_ms": planning_ms,
        "planning_cached_ms": planning_cached_ms,
        "store_hit_ms": store_hit_ms,
        "stepping_us_per_step": stepping_s / steps * 1e6,
        # Where an episode's time goes, per episode: the engine stepping, the protocol's own work
        # around it, the motion diagnostics of an episode whose record is written (a protocol
        # run's; a training episode never computes them), and, for a study's episode that is not
        # served from its stores, planning and (for a decision by the grasp network) one camera picture.
        "episode_ms": {
            "stepping": stepping_s / len(plans) * 1000.0,
            "protocol": (protocol_s - stepping_s) / len(plans) * 1000.0,
            "diagnostics": diagnostics_s / len(plans) * 1000.0,
            "planning": planning_ms,
            "rendering": render_ms,
        },
    }


def _time_store_hit(protocol: Protocol, grasp: Grasp, repeats: int = 50) -> float:
    """Milliseconds for the outcome store to serve a stored episode (its key and its file)."""
    backend = protocol.backend
    magnitudes = backend.scene.obj.study_magnitudes
    with tempfile.TemporaryDirectory() as folder:
        store = OutcomeStore(Path(folder))
        key = store.key(protocol, backend.object_rest_position, backend.object_rest_quaternion, grasp, magnitudes)
        store.put(key, StoredOutcome(False, "not_lifted", "", {}))
        started = time.perf_counter()
        for _ in range(repeats):
            key = store.key(protocol, backend.object_rest_position, backend.object_rest_quaternion, grasp, magnitudes)
            assert store.get(key) is not None
        return (time.perf_counter() - started) / repeats * 1000.0


def _warm_worker(tasks: list[Task], barrier) -> int:
    """Build this worker's engines for `tasks`, then wait until every worker has done the same."""
    for task in tasks:
        prepare(task)
    barrier.wait()
    return os.getpid()


def _time_pool(tasks: list[Task], workers: int) -> dict:
    """Seconds to start `workers` processes and build their engines, and then to run `tasks`."""
    context = get_context("spawn")
    kinds = list({(t.backend, t.robot, t.source): t for t in tasks}.values())
    with context.Manager() as manager, worker_pool(workers) as pool:
        barrier = manager.Barrier(workers)
        started = time.perf_counter()
        pids = set(pool.map(_warm_worker, [kinds] * workers, [barrier] * workers))
        warmed = time.perf_counter()
        for _ in pool.map(run_task, tasks):
            pass
        finished = time.perf_counter()
    assert len(pids) == workers, "every worker must have built its engines before the clock starts"
    return {"start_s": warmed - started, "run_s": finished - warmed}


CEILING_LOOP = 12_000_000
"""Iterations of the pure-Python loop that measures what the machine's cores give (about 1 s)."""


def _busy_loop(iterations: int) -> int:
    total = 0
    for i in range(iterations):
        total += i * i % 7
    return total


def machine_ceiling(workers: int) -> float:
    """The speedup of `workers` copies of a CPU-bound loop over one: what the cores allow.

    On a virtual machine two vCPUs seldom give 2x (shared caches, turbo limits, neighbours), so
    the episodes' speedup is best read against this figure, measured in the same run.
    """
    context = get_context("spawn")
    with context.Manager() as manager, worker_pool(workers) as pool:
        barrier = manager.Barrier(workers)
        list(pool.map(_warm_worker, [[]] * workers, [barrier] * workers))  # every process up first
        started = time.perf_counter()
        list(pool.map(_busy_loop, [CEILING_LOOP]))
        one = time.perf_counter() - started
        started = time.perf_counter()
        list(pool.map(_busy_loop, [CEILING_LOOP] * workers))
        many = time.perf_counter() - started
    return workers * one / many


def measure_scaling(backend_names: tuple[str, ...], workers: int, candidates: int, repeats: int = 3) -> dict:
    """Wall time of the same suite episodes on 1 and on `workers` processes, `repeats` times.

    `backend_names` gives the order of the episodes: pass the slowest engine first.

    The speedup is that of running episodes: each pool first starts its processes and builds
    their engines (timed apart, as `start_seconds`), so it measures what a long run gets. The
    slower engine's episodes go first (by the order given), so no worker is left alone with a long tail. The 1- and
    the n-process runs alternate, so a change in the machine's load falls on both; the figure is
    the median over the repeats. Each repeat also measures `machine_ceiling`, the speedup a
    pure CPU-bound loop gets at that moment.
    """
    source = ObjectSource(PERF_OBJECT)
    drawn = build_candidates(source, "baxter", candidates, 7)
    tasks = [Task(b, "baxter", source, c) for b in backend_names for c in drawn]
    counts = sorted({1, workers})
    runs, ceilings = [], []
    for _ in range(repeats):
        runs.append({n: _time_pool(tasks, n) for n in counts})
        ceilings.append(machine_ceiling(workers))
    speedups = [r[1]["run_s"] / r[workers]["run_s"] for r in runs]
    with_start = [(r[1]["start_s"] + r[1]["run_s"]) / (r[workers]["start_s"] + r[workers]["run_s"]) for r in runs]
    return {
        "workers": workers,
        "episodes": len(tasks),
        "repeats": repeats,
        "seconds": {str(n): [r[n]["run_s"] for r in runs] for n in counts},
        "start_seconds": {str(n): [r[n]["start_s"] for r in runs] for n in counts},
        "speedups": speedups,
        "speedup": float(np.median(speedups)),
        "speedup_with_start": float(np.median(with_start)),
        "machine_ceiling": float(np.median(ceilings)),
        "machine_ceilings": ceilings,
    }


PROG = "python -m benchmarks.perf"


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="all", help=f"{', '.join(BACKEND_NAMES)} or all (default all)")
    parser.add_argument("--json", required=True, metavar="FILE", help="where to write the figures")
    parser.add_argument("--episodes", type=positive_int, default=12,
                        help="timed episodes per engine and robot (default 12)")
    parser.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1,
                        help="processes for the scaling test")
    parser.add_argument("--scaling-candidates", type=positive_int, default=16,
                        help="candidates per engine in the scaling test (default 16)")
    parser.add_argument("--scaling-repeats", type=positive_int, default=3,
                        help="times the scaling test runs; it reports the median (default 3)")
    args = parser.parse_args(argv)
    backends = parse_backends(args.backend)
    out = Path(args.json)
    if not out.parent.exists():
        raise UsageError(f"the folder of --json {out} does not exist")
    figures: dict = {}
    for backend in backends:
        for robot in ROBOT_NAMES:
            print(f"timing {backend} / {robot} ...", file=sys.stderr)
            figures.setdefault(backend, {})[robot] = measure_engine(backend, robot, args.episodes)
    print("timing scaling ...", file=sys.stderr)
    slowest_first = tuple(sorted(backends, key=lambda b: figures[b]["baxter"]["episodes_per_s"]))
    figures["scaling"] = measure_scaling(slowest_first, args.workers, args.scaling_candidates, args.scaling_repeats)
    from grasp_net.model import time_decision

    figures["grasp_net"] = {"decision_ms_one_thread": time_decision(n_patches=128, threads=1)}
    write_json(out, figures)
    print(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
