"""The protocol suite: the same seeded grasp candidates, in every engine, through the protocol.

Work is one episode per task (an engine, an object, a candidate), spread over worker
processes. Each finished episode is appended to episodes.jsonl at once; a resumed run skips
what is there; a worker that dies has its episodes run again; Ctrl-C leaves a resumable log.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from backends import make_backend
from backends.planning.candidates import Candidate, make_candidates
from backends.protocol.diagnostics import diagnose_pushes
from backends.protocol.grasp_and_push import EpisodeResult, Protocol, Timing, grasp_height
from backends.world.scene import Workspace, make_scene
from benchmarks.plumbing.records import (
    EPISODES_FILE,
    EpisodeLog,
    EpisodeRecord,
    PushOutcome,
    read_episodes,
    rewrite_episodes,
)
from benchmarks.plumbing.shipping import Shipped
from benchmarks.plumbing.tasks import TaskRunner, WorkerDied
from benchmarks.plumbing.trace import Track, pack
from objects.model import ObjectModel, load_mesh_object, load_study_object
from objects.support.errors import ObjectError
from objects.support.executors import (
    LOCAL,
    ExecutorChoice,
    worker_killed,
    worker_name,
)
from objects.support.seeds import derived_seed


@dataclass(frozen=True)
class ObjectSource:
    """Where an object comes from: a study object's name, or a user's mesh file.

    A task carries its source to a worker that may run on another machine (benchmarks.run
    --executor dask), so a portable source (`portable`) also carries the mesh file itself and
    the collision parts' digest: the worker rebuilds the object from them (CoACD, cached there)
    and refuses to run if its parts differ from the driver's.

    Attributes:
        name: The object's name.
        mesh_path: The user's mesh file, as the driver sees it; None for a study object.
        scale: Scale applied to the mesh.
        mass_kg: The mesh's mass; None takes the default.
        mesh: The mesh file, shipped: a worker loads its landed copy rather than mesh_path.
        parts_sha256: ObjectModel.parts_digest() of the driver's object.
    """

    name: str
    mesh_path: str | None = None
    scale: float = 1.0
    mass_kg: float | None = None
    mesh: Shipped | None = None
    parts_sha256: str | None = None

    def load(self) -> ObjectModel:
        """The object; with parts_sha256, checked against the driver's.

        Raises:
            ObjectError: If the object cannot be built, or its parts differ from the driver's.
        """
        obj = self._build()
        if self.parts_sha256 is not None and obj.parts_digest() != self.parts_sha256:
            raise ObjectError(f"object {self.name!r}: this worker's collision parts differ from the driver's "
                              f"(digest {obj.parts_digest()[:12]}, expected {self.parts_sha256[:12]}): "
                              "another version of hagbench, coacd or the mesh")
        return obj

    def _build(self) -> ObjectModel:
        if self.mesh_path is None:
            return load_study_object(self.name)
        path = self.mesh_path if self.mesh is None else str(self.mesh.land() / Path(self.mesh_path).name)
        mass = {} if self.mass_kg is None else {"mass_kg": self.mass_kg}
        # The workspace's size check, before the decomposition (make_scene checks the built object again).
        return load_mesh_object(path, self.scale, fit_problem=Workspace().fit_problem, **mass)


def portable(source: ObjectSource) -> ObjectSource:
    """The source with what a worker on another machine needs: the mesh's bytes and the parts' digest."""
    mesh = None if source.mesh_path is None else Shipped.file(Path(source.mesh_path))
    plain = replace(source, mesh=mesh, parts_sha256=None)
    return replace(plain, parts_sha256=plain.load().parts_digest())


@dataclass(frozen=True)
class Task:
    """One episode to run: which engine, robot, object and candidate, and whether to trace it."""

    backend: str
    robot: str
    source: ObjectSource
    candidate: Candidate
    trace: bool = False
    overrides: tuple[tuple[str, float | int | str], ...] = ()
    timing: Timing = Timing()

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.backend, self.source.name, self.candidate.index)


@dataclass
class Progress:
    """Counts for the progress bar and the summary line."""

    done: int = 0
    retried: int = 0
    failed_workers: int = 0
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)


def build_candidates(source: ObjectSource, robot: str, count: int, seed: int) -> list[Candidate]:
    """The run's candidates for one object (engine-neutral; the same for every backend)."""
    obj = source.load()
    scene = make_scene(robot, obj)
    z = grasp_height(scene.robot)
    # One stream per object, derived from the run's seed and the object's name.
    return make_candidates(scene, count, derived_seed(seed, source.name), z)


# -- the worker side ------------------------------------------------------------------------

_WORKER_CACHE: dict[tuple, Protocol] = {}


def prepare(task: Task) -> Protocol:
    """The worker's protocol for `task`'s engine, robot and object, built on first use."""
    key = (task.backend, task.robot, task.source, task.overrides, task.timing)
    if key not in _WORKER_CACHE:
        scene = make_scene(task.robot, task.source.load())
        _WORKER_CACHE[key] = Protocol(make_backend(task.backend, scene, dict(task.overrides)), task.timing)
    return _WORKER_CACHE[key]


@dataclass(frozen=True)
class TaskOutput:
    """A finished episode: its record for episodes.jsonl, and, when traced, what recordings need.

    Attributes:
        record: The JSON-ready episode record.
        frames: The episode's frames, thinned and packed (benchmarks.plumbing.trace), when traced.
        image: The pre-grasp camera image, when the task asked for a trace.
    """

    record: dict
    frames: Track | None = None
    image: np.ndarray | None = None


def _worker_init() -> None:
    # Ctrl-C reaches the whole process group; only the parent handles it, by stopping the pool
    # and letting running episodes finish, so workers ignore it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_task(task: Task) -> TaskOutput:
    """Run one episode and return its record (an engine error is a sim_unstable episode)."""
    started = time.perf_counter()
    protocol = prepare(task)
    record = _record_header(task)
    result = None
    try:
        result = protocol.episode(task.candidate.grasp, with_image=task.trace, trace=task.trace)
        record.update(
            _outcome(task, result.success, result.reason,
                     {p.direction: PushOutcome(p.held, p.reason, p.force_n) for p in result.pushes}),
            sim_steps=result.sim_steps,
            diagnostics=episode_diagnostics(result),
        )
    except Exception as exc:  # noqa: BLE001 - an engine failure is an outcome, not a crash
        record.update(_outcome(task, False, "sim_unstable", {}, error=f"{type(exc).__name__}: {exc}"),
                      sim_steps=protocol.sim_steps, diagnostics=None)
    record["wall_s"] = time.perf_counter() - started
    record["worker"] = worker_name()
    if result is None or result.trace is None:
        return TaskOutput(record, image=None if result is None else result.image)
    links = [link.name for link in protocol.backend.scene.robot.links]
    return TaskOutput(record, pack(result.trace, links, protocol.timing), result.image)


def episode_diagnostics(result: EpisodeResult) -> dict:
    """The record's "diagnostics": how the object moved in the hand (backends.protocol.diagnostics).

    Returns:
        grasp: the grasp's diagnostics (None if it never closed); pushes: each push's, by direction.
    """
    diagnose_pushes([p.motion for p in result.pushes if p.motion is not None])  # the six in one batch
    return {"grasp": None if result.diagnostics is None else result.diagnostics.to_json(),
            "pushes": {p.direction: p.diagnostics.to_json() for p in result.pushes if p.diagnostics is not None}}


# -- the parent side ------------------------------------------------------------------------


def _episode_key(record: dict) -> tuple | None:
    """The episode a record is of, (backend, object, candidate); None for a record without one."""
    try:
        key = (record["backend"], record["object"], record["candidate"])
        hash(key)
    except (KeyError, TypeError):
        return None
    return key


def finished_episodes(run_dir: Path) -> list[dict]:
    """The run's episodes, one record each: the first good record of an episode in its log.

    A repeated line (two writers, or a copy) and a line that is not a record (corrupt, or torn by a
    kill) never change a count: they are left out here, and `repair_episodes` removes them."""
    unique: dict[tuple, dict] = {}
    for record in read_episodes(run_dir):
        key = _episode_key(record)
        if key is not None:
            unique.setdefault(key, record)
    return list(unique.values())


def repair_episodes(run_dir: Path) -> int:
    """Rewrite the run's episodes.jsonl, atomically, as its finished episodes (one good line each, in
    the log's order) if it holds any other line; returns how many lines were dropped (0: untouched)."""
    path = run_dir / EPISODES_FILE
    if not path.exists():
        return 0
    lines = [line for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    kept = finished_episodes(run_dir)
    if len(kept) == len(lines):
        return 0
    rewrite_episodes(run_dir, kept)
    return len(lines) - len(kept)


def pending_tasks(tasks: list[Task], run_dir: Path) -> list[Task]:
    """The tasks whose episodes are not yet in the run's log."""
    done = {_episode_key(r) for r in finished_episodes(run_dir)}
    return [t for t in tasks if t.key not in done]


def execute(
    tasks: list[Task],
    run_dir: Path,
    workers: int,
    progress_bar=None,
    on_output: Callable[[TaskOutput], None] | None = None,
    executor: ExecutorChoice = LOCAL,
) -> Progress:
    """Run `tasks` on `workers` processes (one: in this process; or a dask cluster), appending each
    record as it arrives.

    Only this process writes episodes.jsonl. `on_output`, if given, also receives every finished
    episode (with its trace, for tasks that asked for one), here, after its record is in the log.

    The fault policy is every suite's (benchmarks.plumbing.tasks): a local pool whose worker dies
    is rebuilt and its unfinished tasks are submitted again, up to MAX_TASK_ATTEMPTS times each;
    after that the episode is recorded with reason worker_died. On dask the scheduler runs a dead
    worker's tasks again elsewhere (and gives up, KilledWorker, after its own bound: recorded as
    worker_died). A task that raises is recorded as failed
    (reason task_failed, with its error) once its retries are spent.

    Raises:
        SchedulerLost: If the dask scheduler goes away; every finished episode is in the log.
    """
    progress = Progress()
    started = time.perf_counter()
    with EpisodeLog(run_dir) as log:
        def finish(task: Task, output: TaskOutput) -> None:
            log.append(output.record)
            if on_output is not None:
                on_output(output)
            progress.done += 1
            if progress_bar is not None:
                progress_bar.update(1)

        def failed(task: Task, exc: BaseException) -> None:
            finish(task, TaskOutput(_failed_record(task, exc)))

        def kept() -> str:
            unfinished = len(tasks) - progress.done
            return f"{unfinished} episodes unfinished, the {progress.done} finished ones are in {log.path}"

        # One worker runs the episodes here, in this process, where Ctrl-C stops the run at once
        # (the episode under way is not recorded, and a resume runs it); a pool's workers ignore
        # Ctrl-C, and the parent stops the pool.
        inline = workers == 1 and not executor.is_dask
        runner = TaskRunner(executor, workers, initializer=None if inline else _worker_init, inline=inline,
                            resume_folder=run_dir, kept=kept)
        with runner:
            runner.run(run_task, tasks, on_result=finish, on_failure=failed)
    progress.failed_workers, progress.retried = runner.broken_pools, runner.resubmitted
    progress.wall_s = time.perf_counter() - started
    return progress


def _record_header(task: Task) -> dict:
    """What the suite records beside an episode's EpisodeRecord: which engine, object and candidate."""
    return {
        "backend": task.backend,
        "robot": task.robot,
        "object": task.source.name,
        "candidate": task.candidate.index,
        "finger_on_object": task.candidate.finger_on_object,
    }


def _outcome(task: Task, lifted: bool, reason: str, pushes: dict[str, PushOutcome], error: str = "") -> dict:
    candidate = task.candidate
    return EpisodeRecord(asdict(candidate.grasp), candidate.angle_bin, lifted, reason, pushes, error).to_json()


def _worker_died_record(task: Task) -> dict:
    return {**_record_header(task), **_outcome(task, False, "worker_died", {}), "sim_steps": 0, "diagnostics": None,
            "wall_s": 0.0}


def _failed_record(task: Task, exc: BaseException) -> dict:
    """The record of a task that could not run: its workers kept dying, or it raised every time."""
    if worker_killed(exc) or isinstance(exc, WorkerDied):
        return _worker_died_record(task)
    return {**_record_header(task), **_outcome(task, False, "task_failed", {}, error=f"{type(exc).__name__}: {exc}"),
            "sim_steps": 0, "diagnostics": None, "wall_s": 0.0}
