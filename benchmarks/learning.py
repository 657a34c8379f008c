"""The learning half of the study: pretraining, Algorithm 1 against an adversary, and the test.

One condition (engine, object, adversary, seed) runs top to bottom in `run_train_suite`:

1. Pretraining. The grasp network is trained self-supervised (target R_R, no adversary) on
   objects disjoint from the study's (grasp_net.pretrain_objects), once per engine, robot and
   PretrainSettings; the checkpoint is cached on disk under a hash of those settings and every
   condition starts from it.
2. Algorithm 1. B batches of M episodes. Each episode draws a new world state (the object's fixed
   pose plus small noise, or a random pose), takes the top-down picture with the arm parked,
   lets the policy choose a (patch, angle) epsilon-greedily, executes it, and, if the object was
   lifted, lets the adversary push once and judges held or dropped. The target is
   r = R_R - alpha * R_H (0, 1 or 1 - alpha). After each batch the network is updated on
   everything recorded so far and a checkpoint is saved.
3. Model selection (early stopping) on V validation episodes, the same for every checkpoint:
   greedy grasp, then one uniformly random push. The chosen checkpoint is the earliest of
   batches 1..B whose validation count of grasps still held after the push is the highest, ties
   broken by the count of successful grasps before the push. The pretrained start (batch 0) is
   validated too, for reference, but is not a candidate: each condition reports a model trained
   under its own adversary.
4. The test protocol (study): N test episodes with the chosen checkpoint, greedy, each followed
   by one uniformly random push; success before and after the push, with Wilson intervals.

Randomness: every stream is derived from the seed, the object's name and the stream's purpose,
so a condition repeats exactly from its seed, and conditions run with the same seed see the same
world states, the same validation episodes and the same test episodes (paired comparisons).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import fcntl
import hashlib
import json
import math
import multiprocessing
import shutil
import time
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import numpy as np
import torch

from adversaries.base import Adversary, PostLiftObservation
from adversaries.pushes import PUSH_DIRECTIONS, PushDirection
from adversaries.simple import LearnedAdversary, make_adversary
from backends import BACKEND_NAMES, Backend, BackendError, engine_settings, make_backend
from backends.planner import Grasp
from backends.robot import ROBOTS
from backends.scene import make_scene, resting_pose
from benchmarks.protocol import EpisodeResult, Protocol, grasp_height
from benchmarks.records import EpisodeLog, write_json
from benchmarks.stats import rate
from grasp_net.checkpoint import CheckpointError, CheckpointInfo, load_checkpoint, save_checkpoint
from grasp_net.model import ARCHITECTURE, GRASP_CONFIG, GraspNet, build_grasp_net
from grasp_net.patches import DILATE_PX, N_PATCHES, NET_INPUT_PX, PATCH_SIZE_PX, PatchSet
from grasp_net.policy import EpsilonSchedule, GraspChoice, GraspPolicy
from grasp_net.pretrain_objects import PretrainObjectSet, build_pretrain_objects
from grasp_net.train import LEARNING_RATE, TrainingRecord, grasp_record, grasp_target, make_optimizer, update
from objects.catalog import get_spec
from objects.decompose import cache_dir
from objects.model import ObjectModel, load_study_object

PRETRAIN_VERSION = 2
"""Part of the pretraining cache key: bump it when the pretraining procedure changes meaning.
(2: each episode draws from its own stream, so that episodes can run in parallel.)"""

EPISODE_SOURCES = ("backends", "objects", "grasp_net", "benchmarks/protocol.py", "benchmarks/learning.py")
"""The code that shapes a pretraining episode and the network; its hash is part of the cache key,
so a change to an engine, the protocol or the network retrains instead of reusing stale weights."""

POSE_NOISE_M = 0.01
"""Half-width of the uniform noise on the object's x and y at its fixed pose (study: one pose)."""

POSE_NOISE_YAW_RAD = math.radians(10.0)
"""Half-width of the uniform noise on its yaw at the fixed pose."""

RANDOM_POSE_RANGE_M = 0.08
"""Half-width of the square of random positions (--random-pose); the camera sees about 0.147 m
either side of the table centre, so the object stays in view."""

PRETRAIN_POSE_RANGE_M = 0.05
"""Half-width of the square of pretraining positions; yaw is uniform."""

FINE_TUNE_LEARNING_RATE = 1e-4
"""RMSProp step size of a session's updates, a tenth of pretraining's. With 1e-3 and 10 epochs the
first update on 9 bottle records (8 lifts) wrecked the pretrained ranking: that checkpoint lifted
0 of 20 validation bottles against 18 of 20 before (MuJoCo, seed 0); with 1e-4 and 5 epochs
every checkpoint lifted 20 of 20."""

SELECTION_CRITERION = (
    "earliest checkpoint of batches 1..B with the most validation grasps still held after one "
    "random push; ties broken by the most successful grasps before the push"
)


class TrainSuiteError(ValueError):
    """A training option that cannot be used: the message says what was wrong and what is allowed."""


@dataclass(frozen=True)
class PretrainSettings:
    """Self-supervised pretraining; every field is part of the cache key.

    Attributes:
        objects: How many boxes, cylinders and random meshes, and their seed.
        episodes: Pretraining episodes (each on one object drawn at random, at a random pose).
        episodes_per_update: Episodes between network updates.
        epochs: Passes over all records so far at each update.
        epsilon_start: Exploration at the first episode (1: uniform over patches and angles).
        epsilon_end: Exploration from three quarters of the episodes on.
        evaluation_episodes: Greedy episodes on the pretraining objects, run with the initial and
            with the pretrained network, to report what pretraining did.
        seed: Seed of the episodes, the network's initialisation and its training.
    """

    objects: PretrainObjectSet
    episodes: int
    episodes_per_update: int
    epochs: int
    epsilon_start: float = 1.0
    epsilon_end: float = 0.1
    evaluation_episodes: int = 24
    seed: int = 0

    def key(self, backend: str, robot: str) -> str:
        """The cache key: a hash of these settings, the engine, the robot and the network."""
        fields = {
            "version": PRETRAIN_VERSION,
            "settings": asdict(self),
            "backend": backend,
            "robot": robot,
            "architecture": ARCHITECTURE,
            "config": GRASP_CONFIG.to_dict(),
            "learning_rate": LEARNING_RATE,
            "patches": [N_PATCHES, PATCH_SIZE_PX, NET_INPUT_PX, DILATE_PX],
            "pose_range_m": PRETRAIN_POSE_RANGE_M,
            "engine_settings": engine_settings(backend),
            "code": source_digest(),
        }
        return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


def source_digest() -> str:
    """SHA-256 (first 16 hex digits) of the source files named by EPISODE_SOURCES."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for entry in EPISODE_SOURCES:
        path = root / entry
        for source in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            digest.update(str(source.relative_to(root)).encode())
            digest.update(source.read_bytes())
    return digest.hexdigest()[:16]


@dataclass(frozen=True)
class TrainSettings:
    """The size of one condition's run.

    Attributes:
        batches: B, batches of Algorithm 1 (study: 5).
        episodes_per_batch: M, episodes per batch (study: 9).
        validation_episodes: Validation episodes per checkpoint, for early stopping.
        test_episodes: Test episodes of the chosen checkpoint (study: 50).
        update_epochs: Passes over all records so far at each batch's update.
        learning_rate: RMSProp step size of the session's updates.
        pretrain: The pretraining every condition starts from.
    """

    batches: int
    episodes_per_batch: int
    validation_episodes: int
    test_episodes: int
    update_epochs: int
    learning_rate: float
    pretrain: PretrainSettings


PRESETS: dict[str, TrainSettings] = {
    # Tiny: a check that everything runs, well under a minute per engine; what the tests use.
    "smoke": TrainSettings(2, 3, 2, 4, 3, FINE_TUNE_LEARNING_RATE,
                           PretrainSettings(PretrainObjectSet(1, 1, 1), 12, 6, 2, evaluation_episodes=3)),
    # The study's session (B = 5, M = 9, 50 test episodes) from a moderate pretraining.
    "standard": TrainSettings(5, 9, 20, 50, 5, FINE_TUNE_LEARNING_RATE,
                              PretrainSettings(PretrainObjectSet(4, 4, 4), 600, 50, 5)),
    # The study's session with a larger pretraining and validation set.
    "paper": TrainSettings(5, 9, 50, 50, 5, FINE_TUNE_LEARNING_RATE,
                           PretrainSettings(PretrainObjectSet(8, 8, 8), 2000, 100, 5, evaluation_episodes=72)),
}


@dataclass(frozen=True)
class WorldState:
    """Where the object rests at the start of an episode: table (x, y) in metres, yaw in radians."""

    x: float
    y: float
    yaw: float

    def to_json(self) -> dict:
        return {"x": round(self.x, 6), "y": round(self.y, 6), "yaw": round(self.yaw, 6)}


def _tag(name: str) -> int:
    return zlib.crc32(name.encode())


def stream(seed: int, *purpose: str | int) -> np.random.Generator:
    """An independent generator for one purpose of one run, e.g. stream(0, "bottle", "train-world")."""
    words = [seed] + [part if isinstance(part, int) else _tag(part) for part in purpose]
    return np.random.default_rng(words)


def draw_world_state(rng: np.random.Generator, random_pose: bool) -> WorldState:
    """The object's pose for the next episode.

    Args:
        rng: Source of randomness.
        random_pose: False: the fixed pose (table centre, yaw 0) plus uniform noise of
            +-POSE_NOISE_M and +-POSE_NOISE_YAW_RAD; True: anywhere in the +-RANDOM_POSE_RANGE_M
            square, any yaw.
    """
    if random_pose:
        x, y = rng.uniform(-RANDOM_POSE_RANGE_M, RANDOM_POSE_RANGE_M, 2)
        return WorldState(float(x), float(y), float(rng.uniform(0.0, 2.0 * math.pi)))
    x, y = rng.uniform(-POSE_NOISE_M, POSE_NOISE_M, 2)
    return WorldState(float(x), float(y), float(rng.uniform(-POSE_NOISE_YAW_RAD, POSE_NOISE_YAW_RAD)))


# -- one episode ----------------------------------------------------------------------------


@dataclass
class Attempt:
    """One executed grasp: what the policy saw and chose, and what the engine did with it."""

    world: WorldState
    image: np.ndarray
    candidates: PatchSet
    choice: GraspChoice
    result: EpisodeResult
    error: str = ""

    @property
    def lifted(self) -> bool:
        return self.result.success

    def record(self) -> dict:
        choice = self.choice
        record = {
            "world": self.world.to_json(),
            "grasp": {"x": round(choice.x, 6), "y": round(choice.y, 6), "theta": round(choice.theta, 6)},
            "patch": choice.patch_index,
            "angle_bin": choice.angle_bin,
            "explored": choice.explored,
            "predicted": round(float(choice.scores[choice.patch_index, choice.angle_bin]), 5),
            "lifted": self.lifted,
            "reason": self.result.reason,
        }
        if self.error:
            record["error"] = self.error
        return record


def attempt_grasp(
    protocol: Protocol,
    policy: GraspPolicy,
    world: WorldState,
    rng: np.random.Generator,
    training: bool,
    episode: int = 0,
) -> Attempt:
    """Place the object, take the picture with the arm parked, choose a grasp, and execute it.

    An engine failure during the grasp is an outcome (a failed, sim_unstable grasp), as in the
    protocol suite, not a crash of the run.
    """
    backend = protocol.backend
    scene = backend.scene
    position, quaternion = resting_pose(scene.obj, (world.x, world.y), world.yaw)
    backend.place_object(position, quaternion)
    backend.set_configuration(scene.park_q, scene.robot.finger_open)
    image = backend.render()
    z = grasp_height(scene.robot)
    candidates = policy.candidates(image, rng)
    choice = policy.decide(candidates, rng, training=training, episode=episode, z_m=z)
    grasp = Grasp(choice.x, choice.y, choice.theta, z)
    try:
        result = protocol.grasp(grasp)
        error = ""
    except Exception as exc:  # noqa: BLE001 - an engine failure is an outcome, not a crash
        result, error = EpisodeResult(grasp, False, "sim_unstable"), f"{type(exc).__name__}: {exc}"
    return Attempt(world, image, candidates, choice, result, error)


def push_lifted(protocol: Protocol, attempt: Attempt, direction: PushDirection) -> tuple[bool, str]:
    """Push a lifted object once; returns (held, reason). An engine failure counts as a drop."""
    try:
        outcome = protocol.push(attempt.result, direction)
    except Exception as exc:  # noqa: BLE001 - an engine failure is an outcome, not a crash
        return False, f"sim_unstable ({type(exc).__name__}: {exc})"
    return outcome.held, outcome.reason


def post_lift_observation(protocol: Protocol, attempt: Attempt, lift_index: int) -> PostLiftObservation:
    """What the adversary sees after a successful lift."""
    _, quaternion = protocol.backend.object_pose()
    return PostLiftObservation(
        image=attempt.image,
        object_position=np.asarray(attempt.result.lifted_position, dtype=float),
        object_quaternion=np.asarray(quaternion, dtype=float),
        grasp_xy=(attempt.choice.x, attempt.choice.y),
        grasp_theta=attempt.choice.theta,
        lift_index=lift_index,
    )


def evaluate(
    protocol: Protocol,
    model: GraspNet,
    seed: int,
    purpose: str,
    episodes: int,
    random_pose: bool,
    log: EpisodeLog | None = None,
    extra: dict | None = None,
) -> tuple[list[bool], list[bool]]:
    """Greedy episodes, each followed by one uniform random push: the validation and test protocol.

    Episode i draws its world state, candidate patches and push from stream(seed, object,
    purpose, i), so every model evaluated with the same seed and purpose faces the same episodes.

    Returns:
        (success before the push, success after it) per episode; a failed grasp fails both.
    """
    policy = GraspPolicy(model, protocol.backend.scene.camera)
    object_name = protocol.backend.scene.obj.name
    before, after = [], []
    for index in range(episodes):
        started = time.perf_counter()
        rng = stream(seed, object_name, purpose, index)
        world = draw_world_state(rng, random_pose)
        attempt = attempt_grasp(protocol, policy, world, rng, training=False)
        direction = PUSH_DIRECTIONS[int(rng.integers(len(PUSH_DIRECTIONS)))]
        held, reason = push_lifted(protocol, attempt, direction) if attempt.lifted else (False, "")
        before.append(attempt.lifted)
        after.append(attempt.lifted and held)
        if log is not None:
            record = {"phase": purpose, "episode": index, **(extra or {}), **attempt.record()}
            record.update(push=direction.name if attempt.lifted else None, held=held if attempt.lifted else None,
                          push_reason=reason, wall_s=round(time.perf_counter() - started, 4))
            log.append(record)
    return before, after


# -- pretraining ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Pretrained:
    """A pretrained network on disk and what its pretraining did.

    Attributes:
        path: Its weights file (sidecar beside it).
        summary: JSON-ready account of the pretraining (objects, episodes, success before and
            after, curve, time).
        from_cache: True if it was read from the cache rather than trained now.
    """

    path: Path
    summary: dict
    from_cache: bool


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on `path` (created if missing): one writer at a time."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def pretrain_cache_dir() -> Path:
    """Default home of pretrained networks: `pretrained/` in the project cache ($HAGBENCH_CACHE)."""
    return cache_dir() / "pretrained"


def ensure_pretrained(
    backend: str,
    robot: str,
    settings: PretrainSettings,
    root: Path | None = None,
    echo: Callable[[str], None] | None = None,
    workers: int = 1,
) -> Pretrained:
    """The pretrained network for these settings: read from the cache, or trained and cached.

    Args:
        backend: Engine of the pretraining episodes.
        robot: Robot name.
        settings: Pretraining settings; with backend and robot they form the cache key.
        root: Cache folder; default pretrain_cache_dir().
        echo: Receives progress lines.
        workers: Processes that run the pretraining episodes; the network does not depend on it.

    Returns:
        The checkpoint's path and its pretraining summary.
    """
    root = pretrain_cache_dir() if root is None else root
    folder = root / f"{backend}-{robot}-{settings.key(backend, robot)}"
    weights, summary_path = folder / "model.safetensors", folder / "pretrain.json"
    with _locked(root / f"{folder.name}.lock"):
        if summary_path.exists():
            try:
                load_checkpoint(weights, GRASP_CONFIG)
                return Pretrained(weights, json.loads(summary_path.read_text()), from_cache=True)
            except (CheckpointError, ValueError) as exc:
                if echo:
                    echo(f"pretrained cache {folder} unusable ({exc}); pretraining again")
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        summary = _pretrain(backend, robot, settings, folder, weights, cache_dir() / "pretrain-objects", echo,
                            workers)
        write_json(summary_path, summary)
    return Pretrained(weights, summary, from_cache=False)


def _pretrain(
    backend: str,
    robot: str,
    settings: PretrainSettings,
    folder: Path,
    weights: Path,
    objects_dir: Path,
    echo: Callable[[str], None] | None,
    workers: int = 1,
) -> dict:
    started = time.perf_counter()
    built = build_pretrain_objects(settings.objects, objects_dir)
    if not built.objects:
        raise RuntimeError(f"no pretraining object could be built; rejected: {', '.join(built.rejected)}")
    model = build_grasp_net(settings.seed)
    optimizer = make_optimizer(model)
    schedule = EpsilonSchedule(settings.epsilon_start, settings.epsilon_end, max(1, settings.episodes * 3 // 4))
    records: list[TrainingRecord] = []
    curve: list[dict] = []
    lifted: list[bool] = []
    with _PretrainRunner(backend, robot, built.objects, settings, workers) as runner:
        before = runner.evaluate(model)
        with EpisodeLog(folder) as log:
            for first in range(0, settings.episodes, settings.episodes_per_update):
                episodes = range(first, min(first + settings.episodes_per_update, settings.episodes))
                lifted_since_update = []
                for record, training_record in runner.episodes(model, schedule, episodes):
                    records.append(training_record)
                    lifted_since_update.append(record["lifted"])
                    log.append(record)
                lifted.extend(lifted_since_update)
                loss = update(model, optimizer, records, GRASP_CONFIG.n_outputs,
                              seed=settings.seed * 1_000_003 + len(curve), epochs=settings.epochs)
                curve.append({"episodes_seen": episodes.stop, "grasp_success": rate(lifted_since_update),
                              "train_loss": round(loss, 5), "epsilon": round(schedule.epsilon(episodes.stop - 1), 4)})
                if echo:
                    echo(f"pretrain {episodes.stop}/{settings.episodes}: "
                         f"{sum(lifted_since_update)}/{len(lifted_since_update)} lifted, loss {loss:.3f}")
        after = runner.evaluate(model)
    info = CheckpointInfo("pretrain-objects", "pretrained", backend, settings.seed, settings.episodes)
    save_checkpoint(weights, model, info)
    return {
        "backend": backend,
        "robot": robot,
        "settings": asdict(settings),
        "objects": built.describe(),
        "rejected_meshes": list(built.rejected),
        "episodes": settings.episodes,
        "training_grasp_success": rate(lifted),
        "greedy_success_before": rate(before),
        "greedy_success_after": rate(after),
        "curve": curve,
        "workers": workers,
        "wall_s": round(time.perf_counter() - started, 2),
    }


def _pretrain_world(rng: np.random.Generator) -> WorldState:
    x, y = rng.uniform(-PRETRAIN_POSE_RANGE_M, PRETRAIN_POSE_RANGE_M, 2)
    return WorldState(float(x), float(y), float(rng.uniform(0.0, 2.0 * math.pi)))


# Pretraining episodes between two updates all use the same network, and each draws its object,
# pose and choices from its own stream, so they run in any order, in any process, with the same
# outcome: the runner spreads them over worker processes and hands them back in episode order.
# Each worker builds every pretraining object's engine once.

_PRETRAIN_WORKER: dict = {}
"""A pretraining worker's engines (one protocol per object) and its copy of the network."""

PRETRAIN_CHUNK = 5
"""Episodes per task sent to a pretraining worker: small enough to balance the workers."""


def _pretrain_worker_init(backend: str, robot: str, objects: list[ObjectModel], seed: int) -> None:
    torch.set_num_threads(1)
    _PRETRAIN_WORKER["protocols"] = [Protocol(make_backend(backend, make_scene(robot, obj))) for obj in objects]
    _PRETRAIN_WORKER["model"] = build_grasp_net(seed)


def _pretrain_worker_close() -> None:
    for protocol in _PRETRAIN_WORKER.pop("protocols", []):
        protocol.backend.close()
    _PRETRAIN_WORKER.clear()


def _worker_model(state: dict[str, np.ndarray]) -> GraspNet:
    model = _PRETRAIN_WORKER["model"]
    model.load_state_dict({name: torch.from_numpy(value) for name, value in state.items()})
    return model


def _pretrain_episodes(state: dict[str, np.ndarray], schedule: EpsilonSchedule, seed: int,
                       episodes: list[int]) -> list[tuple[dict, TrainingRecord]]:
    """Run pretraining episodes with the given weights: (log record, training record) each."""
    protocols = _PRETRAIN_WORKER["protocols"]
    model = _worker_model(state)
    out = []
    for episode in episodes:
        tick = time.perf_counter()
        rng = stream(seed, "pretrain-episode", episode)
        protocol = protocols[int(rng.integers(len(protocols)))]
        policy = GraspPolicy(model, protocol.backend.scene.camera, schedule)
        attempt = attempt_grasp(protocol, policy, _pretrain_world(rng), rng, training=True, episode=episode)
        target = grasp_target(attempt.lifted, False, 0.0)
        record = {"phase": "pretrain", "episode": episode, "object": protocol.backend.scene.obj.name,
                  **attempt.record(), "target": target, "epsilon": round(schedule.epsilon(episode), 4),
                  "wall_s": round(time.perf_counter() - tick, 4)}
        out.append((record, grasp_record(attempt.candidates, attempt.choice, target)))
    return out


def _pretrain_evaluation(state: dict[str, np.ndarray], seed: int, indices: list[int]) -> list[bool]:
    """Greedy grasp success on the pretraining objects, on the same episodes for every model."""
    protocols = _PRETRAIN_WORKER["protocols"]
    model = _worker_model(state)
    lifted = []
    for index in indices:
        rng = stream(seed, "pretrain-evaluation", index)
        protocol = protocols[index % len(protocols)]
        policy = GraspPolicy(model, protocol.backend.scene.camera)
        lifted.append(attempt_grasp(protocol, policy, _pretrain_world(rng), rng, training=False).lifted)
    return lifted


class _PretrainRunner:
    """Runs pretraining episodes in this process (workers=1) or over spawned worker processes."""

    def __init__(self, backend: str, robot: str, objects: list[ObjectModel], settings: PretrainSettings,
                 workers: int) -> None:
        self.settings = settings
        self.workers = workers
        self.pool: concurrent.futures.ProcessPoolExecutor | None = None
        init_args = (backend, robot, list(objects), settings.seed)
        if workers == 1:
            _pretrain_worker_init(*init_args)
        else:
            self.pool = concurrent.futures.ProcessPoolExecutor(
                workers, mp_context=multiprocessing.get_context("spawn"), initializer=_pretrain_worker_init,
                initargs=init_args)

    def __enter__(self) -> _PretrainRunner:
        return self

    def __exit__(self, *exc_info) -> None:
        if self.pool is None:
            _pretrain_worker_close()
        else:
            self.pool.shutdown(wait=True, cancel_futures=True)

    def _map(self, run: Callable[[list[int]], list], items: list[int]) -> list:
        """`run` over chunks of `items`, here or in the pool; the results in the items' order."""
        chunks = [items[k:k + PRETRAIN_CHUNK] for k in range(0, len(items), PRETRAIN_CHUNK)]
        parts = map(run, chunks) if self.pool is None else self.pool.map(run, chunks)
        return [item for part in parts for item in part]

    def episodes(self, model: GraspNet, schedule: EpsilonSchedule,
                 episodes: range) -> list[tuple[dict, TrainingRecord]]:
        return self._map(partial(_pretrain_episodes, _weights(model), schedule, self.settings.seed), list(episodes))

    def evaluate(self, model: GraspNet) -> list[bool]:
        return self._map(partial(_pretrain_evaluation, _weights(model), self.settings.seed),
                         list(range(self.settings.evaluation_episodes)))


def _weights(model: GraspNet) -> dict[str, np.ndarray]:
    """The network's parameters and buffers as plain arrays (cheap to send to a worker)."""
    return {name: value.detach().cpu().numpy().copy() for name, value in model.state_dict().items()}


# -- one condition --------------------------------------------------------------------------


def resolve_settings(
    preset: str,
    batches: int | None = None,
    episodes_per_batch: int | None = None,
    validation_episodes: int | None = None,
    test_episodes: int | None = None,
    pretrain_episodes: int | None = None,
) -> TrainSettings:
    """The preset's settings, with each size given here overriding the preset's.

    Raises:
        TrainSuiteError: If the preset is unknown or a size is below 1.
    """
    if preset not in PRESETS:
        raise TrainSuiteError(f"unknown preset {preset!r}; choose from {', '.join(PRESETS)}")
    settings = PRESETS[preset]
    sizes = {
        "--batches": ("batches", batches),
        "--episodes-per-batch": ("episodes_per_batch", episodes_per_batch),
        "--validation-episodes": ("validation_episodes", validation_episodes),
        "--test-episodes": ("test_episodes", test_episodes),
    }
    for option, (field, value) in sizes.items():
        if value is not None:
            settings = dataclasses.replace(settings, **{field: value})
        if getattr(settings, field) < 1:
            raise TrainSuiteError(f"{option} must be at least 1, got {getattr(settings, field)}")
    if pretrain_episodes is not None:
        if pretrain_episodes < 1:
            raise TrainSuiteError(f"--pretrain-episodes must be at least 1, got {pretrain_episodes}")
        settings = dataclasses.replace(settings, pretrain=dataclasses.replace(settings.pretrain,
                                                                              episodes=pretrain_episodes))
    return settings


def condition_key(backend: str, object_name: str, adversary: str, seed: int, random_pose: bool) -> str:
    """The condition's name in results.json, e.g. "mujoco/bottle/learned/seed0"."""
    return f"{backend}/{object_name}/{adversary}/seed{seed}" + ("/random-pose" if random_pose else "")


def _check_inputs(backend: str, object_name: str, robot: str, alpha: float | None, seed: int) -> None:
    if backend not in BACKEND_NAMES:
        raise BackendError(f"unknown backend {backend!r}; choose from {', '.join(BACKEND_NAMES)}")
    get_spec(object_name)
    if robot not in ROBOTS:
        raise TrainSuiteError(f"unknown robot {robot!r}; choose from {', '.join(ROBOTS)}")
    if alpha is not None and not (math.isfinite(alpha) and 0.0 <= alpha <= 1.0):
        raise TrainSuiteError(f"--alpha must lie in [0, 1], got {alpha}")
    if seed < 0:
        raise TrainSuiteError(f"--seed must be a whole number >= 0, got {seed}")


def run_train_suite(
    backend: str,
    object_name: str,
    adversary: str,
    batches: int | None = None,
    episodes_per_batch: int | None = None,
    alpha: float | None = None,
    seed: int = 0,
    preset: str = "standard",
    out: Path = Path("runs/train"),
    random_pose: bool = False,
    robot: str = "baxter",
    validation_episodes: int | None = None,
    test_episodes: int | None = None,
    pretrain_episodes: int | None = None,
    logs_dir: str | Path | None = None,
    pretrain_dir: Path | None = None,
    echo: Callable[[str], None] | None = None,
    pretrained: Pretrained | None = None,
    pretrain_workers: int = 1,
) -> dict:
    """Run one condition: pretraining (cached), Algorithm 1, early stopping, and the test protocol.

    Writes under `out/<backend>-<object>-<adversary>-seed<seed>[-random-pose]/`: episodes.jsonl
    (train, validation and test episodes, appended as they finish) and checkpoints/batch-<k>
    .safetensors with sidecars (k = 0 is the pretrained start); the learned adversary's network
    goes to checkpoints/adversary-batch-<k>. A rerun of the same condition replaces that folder.
    The condition's entry is merged into out/results.json.

    Args:
        backend: "mujoco" or "pybullet".
        object_name: A study object.
        adversary: "none", "random", "learned", "replay:<session>" or "human-model:<object>".
        batches: B; None takes the preset's.
        episodes_per_batch: M; None takes the preset's.
        alpha: Weight of the adversary's reward; None takes the object's study value.
        seed: Seed of the condition.
        preset: "smoke", "standard" or "paper".
        out: Output folder.
        random_pose: Draw a random pose each episode instead of the fixed pose plus noise.
        robot: "baxter" or "gripper".
        validation_episodes: Validation episodes per checkpoint; None takes the preset's.
        test_episodes: Test episodes; None takes the preset's (study: 50).
        pretrain_episodes: Pretraining episodes; None takes the preset's. Another number is
            another pretraining (and cache entry).
        logs_dir: Folder holding the study's logs/, for replay and human-model adversaries.
        pretrain_dir: Cache folder of pretrained networks; default pretrain_cache_dir().
        echo: Receives progress lines.
        pretrained: Start from this network instead of the cache's for these settings (a study
            pins one start for all its runs, even if the code, and so the cache key, changes
            while it runs).
        pretrain_workers: Processes for the pretraining, if it has to run.

    Returns:
        The condition's results entry (as written to results.json).

    Raises:
        TrainSuiteError, BackendError, ObjectError, AdversaryError, HumanLogsError: For bad input,
            before any episode runs.
    """
    started = time.perf_counter()
    # One thread: the run shares the machine's cores with the engine, and results do not depend
    # on the core count.
    torch.set_num_threads(1)
    settings = resolve_settings(preset, batches, episodes_per_batch, validation_episodes, test_episodes,
                                pretrain_episodes)
    _check_inputs(backend, object_name, robot, alpha, seed)
    obj = load_study_object(object_name)
    alpha = obj.alpha if alpha is None else float(alpha)
    scene = make_scene(robot, obj)
    z = grasp_height(scene.robot)
    opponent = make_adversary(adversary, scene.camera, z, seed, logs_dir)
    key = condition_key(backend, object_name, adversary, seed, random_pose)
    run_dir = Path(out) / key.replace("/", "-").replace(":", "-")
    say = echo or (lambda line: None)
    try:
        Path(out).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TrainSuiteError(f"cannot create the output folder {out}: {exc.strerror or exc}") from None

    if pretrained is None:
        pretrained = ensure_pretrained(backend, robot, settings.pretrain, pretrain_dir, echo, pretrain_workers)
    pretrain_s = time.perf_counter() - started
    say(f"{key}: pretrained network {'from cache' if pretrained.from_cache else 'trained'} ({pretrained.path})")

    if run_dir.exists():
        shutil.rmtree(run_dir)
    (run_dir / "checkpoints").mkdir(parents=True)
    engine = make_backend(backend, scene)
    protocol = Protocol(engine)
    try:
        with EpisodeLog(run_dir) as log:
            tick = time.perf_counter()
            curve, checkpoints = _train(protocol, obj, opponent, pretrained.path, settings, alpha, seed,
                                        random_pose, run_dir, log, say)
            train_s = time.perf_counter() - tick
            tick = time.perf_counter()
            validation = _validate(protocol, checkpoints, settings, seed, random_pose, log, say)
            validation_s = time.perf_counter() - tick
            chosen = validation["chosen_batch"]
            for row, entry in zip(curve, validation["per_checkpoint"][1:], strict=True):
                row["validation"] = {"before": entry["before"], "after": entry["after"]}
            tick = time.perf_counter()
            model = load_checkpoint(checkpoints[chosen], GRASP_CONFIG).model
            before, after = evaluate(protocol, model, seed, "test", settings.test_episodes, random_pose, log,
                                     {"checkpoint": chosen})
            test_s = time.perf_counter() - tick
    finally:
        engine.close()
    entry = {
        "condition": key,
        "backend": backend,
        "object": object_name,
        "adversary": adversary,
        "seed": seed,
        "alpha": alpha,
        "robot": robot,
        "random_pose": random_pose,
        "preset": preset,
        "settings": asdict(settings),
        "pretrained": {
            "checkpoint": str(pretrained.path),
            "from_cache": pretrained.from_cache,
            "objects": [o["name"] for o in pretrained.summary["objects"]],
            "episodes": pretrained.summary["episodes"],
            "greedy_success_before": pretrained.summary["greedy_success_before"],
            "greedy_success_after": pretrained.summary["greedy_success_after"],
        },
        "training_curve": curve,
        "validation": validation,
        "chosen_batch": chosen,
        "chosen_checkpoint": str(checkpoints[chosen].relative_to(out)),
        "test": {"before": rate(before), "after": rate(after)},
        "run_dir": str(run_dir.relative_to(out)),
        "wall_s": {
            "pretrain": round(pretrain_s, 2),
            "train": round(train_s, 2),
            "validation": round(validation_s, 2),
            "test": round(test_s, 2),
            "total": round(time.perf_counter() - started, 2),
        },
    }
    _merge_results(Path(out), key, entry)
    say(f"{key}: test before {_percent(entry['test']['before'])}, after {_percent(entry['test']['after'])} "
        f"(checkpoint batch-{chosen})")
    return entry


def _percent(summary: dict) -> str:
    lo, hi = summary["ci95"]
    return f"{summary['rate']:.0%} [{lo:.0%}, {hi:.0%}] of {summary['n']}"


def _train(
    protocol: Protocol,
    obj: ObjectModel,
    opponent: Adversary,
    pretrained: Path,
    settings: TrainSettings,
    alpha: float,
    seed: int,
    random_pose: bool,
    run_dir: Path,
    log: EpisodeLog,
    say: Callable[[str], None],
) -> tuple[list[dict], list[Path]]:
    """Algorithm 1; returns the per-batch curve and the checkpoints of batches 0..B."""
    backend: Backend = protocol.backend
    model = load_checkpoint(pretrained, GRASP_CONFIG).model
    optimizer = make_optimizer(model, settings.learning_rate)
    total = settings.batches * settings.episodes_per_batch
    policy = GraspPolicy(model, backend.scene.camera, EpsilonSchedule(decay_episodes=total))
    world_rng = stream(seed, obj.name, "train-world")
    policy_rng = stream(seed, obj.name, "train-policy")
    adversary_rng = stream(seed, obj.name, "train-adversary")
    condition = opponent.name

    def save(batch: int, episodes_seen: int) -> Path:
        path = run_dir / "checkpoints" / f"batch-{batch}.safetensors"
        save_checkpoint(path, model, CheckpointInfo(obj.name, condition, backend.name, seed, episodes_seen))
        if isinstance(opponent, LearnedAdversary):
            save_checkpoint(run_dir / "checkpoints" / f"adversary-batch-{batch}.safetensors", opponent.model,
                            CheckpointInfo(obj.name, f"adversary-{condition}", backend.name, seed, episodes_seen))
        return path

    checkpoints = [save(0, 0)]
    records: list[TrainingRecord] = []
    curve: list[dict] = []
    lifts = 0
    episode = 0
    for batch in range(1, settings.batches + 1):
        lifted, pushes, snatches, targets = [], 0, 0, []
        for _ in range(settings.episodes_per_batch):
            tick = time.perf_counter()
            world = draw_world_state(world_rng, random_pose)
            attempt = attempt_grasp(protocol, policy, world, policy_rng, training=True, episode=episode)
            push, held, push_reason, snatch_estimate = None, None, "", None
            if attempt.lifted:
                observation = post_lift_observation(protocol, attempt, lifts)
                if isinstance(opponent, LearnedAdversary):
                    snatch_estimate = opponent.snatch_probabilities(observation)
                push = opponent.choose(observation, adversary_rng)
                if push is not None:
                    held, push_reason = push_lifted(protocol, attempt, push)
                    opponent.learn(observation, push, not held)
                    pushes += 1
                    snatches += not held
                lifts += 1
            snatched = attempt.lifted and held is False
            target = grasp_target(attempt.lifted, snatched, alpha)
            records.append(grasp_record(attempt.candidates, attempt.choice, target))
            lifted.append(attempt.lifted)
            targets.append(target)
            record = {"phase": "train", "batch": batch, "episode": episode, **attempt.record(),
                      "push": None if push is None else push.name, "held": held, "push_reason": push_reason,
                      "target": target, "epsilon": round(policy.schedule.epsilon(episode), 4)}
            if snatch_estimate is not None:
                record["snatch_estimate"] = [round(float(p), 4) for p in snatch_estimate]
            record["wall_s"] = round(time.perf_counter() - tick, 4)
            log.append(record)
            episode += 1
        loss = update(model, optimizer, records, GRASP_CONFIG.n_outputs, seed=seed * 1_000_003 + batch,
                      epochs=settings.update_epochs)
        checkpoints.append(save(batch, episode))
        curve.append({
            "batch": batch,
            "episodes_seen": episode,
            "grasp_success": rate(lifted),
            "pushes": pushes,
            "snatches": snatches,
            "mean_target": round(float(np.mean(targets)), 4),
            "train_loss": round(loss, 5),
            "checkpoint": checkpoints[-1].name,
        })
        say(f"batch {batch}/{settings.batches}: {sum(lifted)}/{len(lifted)} lifted, {pushes} pushes, "
            f"{snatches} snatched, loss {loss:.3f}")
    return curve, checkpoints


def _validate(
    protocol: Protocol,
    checkpoints: list[Path],
    settings: TrainSettings,
    seed: int,
    random_pose: bool,
    log: EpisodeLog,
    say: Callable[[str], None],
) -> dict:
    """Validate every checkpoint on the same episodes and choose one by SELECTION_CRITERION."""
    per_checkpoint = []
    for batch, path in enumerate(checkpoints):
        model = load_checkpoint(path, GRASP_CONFIG).model
        before, after = evaluate(protocol, model, seed, "validation", settings.validation_episodes, random_pose,
                                 log, {"checkpoint": batch})
        per_checkpoint.append({"batch": batch, "before": rate(before), "after": rate(after),
                               "held_after": sum(after), "lifted": sum(before)})
    candidates = per_checkpoint[1:]
    best = max((entry["held_after"], entry["lifted"]) for entry in candidates)
    chosen = next(entry["batch"] for entry in candidates if (entry["held_after"], entry["lifted"]) == best)
    say("validation (held after push / lifted): "
        + ", ".join(f"batch-{e['batch']} {e['held_after']}/{e['lifted']}" for e in per_checkpoint)
        + f"; chose batch-{chosen}")
    return {"criterion": SELECTION_CRITERION, "episodes": settings.validation_episodes,
            "per_checkpoint": per_checkpoint, "chosen_batch": chosen}


def _merge_results(out: Path, key: str, entry: dict) -> None:
    """Put one condition's entry into out/results.json, keeping the other conditions there."""
    path = out / "results.json"
    with _locked(out / ".results.lock"):
        results = {"suite": "train", "conditions": {}}
        if path.exists():
            try:
                existing = json.loads(path.read_text())
                if isinstance(existing, dict) and isinstance(existing.get("conditions"), dict):
                    results = existing
            except ValueError:
                pass  # an unreadable results.json is replaced; every condition's episodes stay on disk
        results["conditions"][key] = entry
        write_json(path, results)
