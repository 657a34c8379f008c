"""Self-supervised pretraining of the grasp network, cached on disk.

The grasp network is trained (target R_R, no adversary) on procedural objects disjoint from the
study's (objects.pretraining), once per engine, robot and PretrainSettings; the checkpoint
is cached under a hash of those settings and of the code that shapes an episode, and every
condition of the study starts from it.

Pretraining episodes between two updates all use the same network, and each draws its object,
pose and choices from its own stream, so they run in any order, in any process, with the same
outcome: the runner spreads them over worker processes and hands them back in episode order.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import numpy as np
import torch

from backends import engine_settings, make_backend
from backends.protocol.grasp_and_push import Protocol
from backends.world.scene import make_scene
from benchmarks.learning.episodes import WorldState, attempt_grasp
from benchmarks.plumbing.presets import PretrainSettings
from benchmarks.plumbing.records import EpisodeLog, locked
from benchmarks.plumbing.stats import rate
from benchmarks.plumbing.tasks import TaskRunner
from grasp_net.checkpoint import CheckpointError, CheckpointInfo, load_checkpoint, save_checkpoint, weights_digest
from grasp_net.model import ARCHITECTURE, GRASP_CONFIG, GraspNet, build_grasp_net
from grasp_net.numerics import numerics_record
from grasp_net.patches import DILATE_PX, N_PATCHES, NET_INPUT_PX, PATCH_SIZE_PX
from grasp_net.policy import EpsilonSchedule, GraspPolicy
from grasp_net.train import LEARNING_RATE, TrainingRecord, grasp_record, grasp_target, make_optimizer, update
from objects.model import ObjectModel
from objects.pretraining import build_pretrain_objects
from objects.support.digest import source_digest
from objects.support.executors import LOCAL, ExecutorChoice
from objects.support.files import cache_dir, write_json
from objects.support.numerics import numerics_pinned
from objects.support.seeds import derived_seed, stream

PRETRAIN_VERSION = 5
"""Part of the pretraining cache key: bump it when the pretraining procedure changes meaning.
(2: each episode draws from its own stream, so that episodes can run in parallel; 3: the code
moved out of benchmarks/learning.py, the procedure is unchanged; 4: the updates run on one
thread, so that the network no longer depends on the worker count; 5: one numerical path on every
AVX2 CPU, grasp_net.numerics, and the initial weights drawn from numpy's PCG64.)"""

EPISODE_SOURCES = (
    "backends", "objects", "grasp_net", "benchmarks/learning/episodes.py", "benchmarks/learning/pretrain.py",
)
"""The code that shapes a pretraining episode and the network; its hash is part of the cache key,
so a change to an engine, the protocol or the network retrains instead of reusing stale weights."""

PRETRAIN_POSE_RANGE_M = 0.05
"""Half-width of the square of pretraining positions; yaw is uniform."""


def pretrain_key(settings: PretrainSettings, backend: str, robot: str) -> str:
    """The cache key: a hash of the settings, the engine, the robot, the network and the code."""
    fields = {
        "version": PRETRAIN_VERSION,
        "settings": asdict(settings),
        "backend": backend,
        "robot": robot,
        "architecture": ARCHITECTURE,
        "config": GRASP_CONFIG.to_dict(),
        "learning_rate": LEARNING_RATE,
        "patches": [N_PATCHES, PATCH_SIZE_PX, NET_INPUT_PX, DILATE_PX],
        "pose_range_m": PRETRAIN_POSE_RANGE_M,
        "engine_settings": engine_settings(backend),
        "code": source_digest(EPISODE_SOURCES)[:16],
        "numerics_pinned": numerics_pinned(),
    }
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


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
    executor: ExecutorChoice = LOCAL,
) -> Pretrained:
    """The pretrained network for these settings: read from the cache, or trained and cached.

    Args:
        backend: Engine of the pretraining episodes.
        robot: Robot name.
        settings: Pretraining settings; with backend and robot they form the cache key.
        root: Cache folder; default pretrain_cache_dir().
        echo: Receives progress lines.
        workers: Processes that run the pretraining episodes; the network does not depend on it.
        executor: The local pool (default) or a dask cluster for those episodes.

    Returns:
        The checkpoint's path and its pretraining summary.
    """
    root = pretrain_cache_dir() if root is None else root
    folder = root / f"{backend}-{robot}-{pretrain_key(settings, backend, robot)}"
    weights, summary_path = folder / "model.safetensors", folder / "pretrain.json"
    with locked(root / f"{folder.name}.lock"):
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
                            workers, executor)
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
    executor: ExecutorChoice = LOCAL,
) -> dict:
    started = time.perf_counter()
    # The updates run in this process: one thread whatever the worker count, as the workers have
    # (with more threads torch sums in another order, and the network depended on --workers).
    torch.set_num_threads(1)
    built = build_pretrain_objects(settings.objects, objects_dir)
    if not built.objects:
        raise RuntimeError(f"no pretraining object could be built; rejected: {', '.join(built.rejected)}")
    model = build_grasp_net(settings.seed)
    optimizer = make_optimizer(model)
    schedule = EpsilonSchedule(settings.epsilon_start, settings.epsilon_end, max(1, settings.episodes * 3 // 4))
    records: list[TrainingRecord] = []
    curve: list[dict] = []
    lifted: list[bool] = []
    with _PretrainRunner(backend, robot, built.objects, settings, workers, executor) as runner:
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
                              seed=derived_seed(settings.seed, len(curve)), epochs=settings.epochs)
                curve.append({"episodes_seen": episodes.stop, "grasp_success": rate(lifted_since_update),
                              "train_loss": round(loss, 5), "epsilon": round(schedule.epsilon(episodes.stop - 1), 4)})
                if echo:
                    echo(f"pretrain {episodes.stop}/{settings.episodes}: "
                         f"{sum(lifted_since_update)}/{len(lifted_since_update)} lifted, loss {loss:.3f}")
        after = runner.evaluate(model)
    info = CheckpointInfo("pretrain-objects", "pretrained", backend, settings.seed, settings.episodes)
    save_checkpoint(weights, model, info)
    return {
        "weights_sha256": weights_digest(weights),
        "numerics": numerics_record(),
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


def _in_worker(init_args: tuple, run: Callable[[list[int]], list], chunk: list[int]) -> list:
    """A pretraining task on a dask worker, which runs no initializer: it builds its engines on its
    first task (and again if another pretraining's task comes)."""
    key = (init_args[0], init_args[1], tuple(obj.parts_digest() for obj in init_args[2]), init_args[3])
    if _PRETRAIN_WORKER.get("key") != key:
        _pretrain_worker_close()
        _pretrain_worker_init(*init_args)
        _PRETRAIN_WORKER["key"] = key
    return run(chunk)


class _PretrainRunner:
    """Runs pretraining episodes in this process (workers=1), over spawned worker processes, or
    on a dask cluster."""

    def __init__(self, backend: str, robot: str, objects: list[ObjectModel], settings: PretrainSettings,
                 workers: int, executor: ExecutorChoice = LOCAL) -> None:
        self.settings = settings
        self.init_args = (backend, robot, list(objects), settings.seed)
        self.dask = executor.is_dask  # dask workers run no initializer: each task sets itself up
        self.runner = TaskRunner(executor, workers, initializer=_pretrain_worker_init, initargs=self.init_args,
                                 inline=True)

    def __enter__(self) -> _PretrainRunner:
        return self

    def __exit__(self, *exc_info) -> None:
        if self.runner.inline:
            _pretrain_worker_close()
        self.runner.__exit__(*exc_info)  # closes the pool (and an embedded dask cluster)

    def _map(self, run: Callable[[list[int]], list], items: list[int]) -> list:
        """`run` over chunks of `items`, here or in the pool; the results in the items' order."""
        chunks = [items[k:k + PRETRAIN_CHUNK] for k in range(0, len(items), PRETRAIN_CHUNK)]
        parts = self.runner.run(partial(_in_worker, self.init_args, run) if self.dask else run, chunks)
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
