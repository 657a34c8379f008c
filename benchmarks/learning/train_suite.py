"""One training condition (engine, object, adversary, seed), top to bottom, in named steps.

1. Resolve: the preset's sizes with the user's overrides, the object, the adversary.
2. Pretrain (benchmarks.learning.pretrain): the cached self-supervised network every condition starts from.
3. Train: Algorithm 1 (benchmarks.learning.algorithm), B batches of M episodes, a checkpoint per batch.
4. Select (early stopping) on V validation episodes, the same for every checkpoint: a greedy
   grasp, then, if it lifted the object, all six pushes, each from its saved post-lift state, so
   that each episode counts the exact expectation of one random push (the share of the six it
   held). The chosen checkpoint is the earliest of batches 1..B with the highest expected count
   of validation grasps held after a push, ties broken by the count of successful grasps. The
   pretrained start (batch 0) is not a candidate (each condition reports a model trained under
   its own adversary) and is not validated: the study's pretrained row tests it.
5. Test (benchmarks.learning.episodes.evaluate): N test episodes with the chosen checkpoint and with the
   final one, greedy, each lifted grasp pushed in all six directions from its saved post-lift
   state: success before the push, after the episode's one uniformly random push (the study's
   measure), and after_expected, the mean over the six directions, each as {rate, ci95, n}.
6. Write: the condition's entry, merged into results.json, with the training's pushes,
   snatches and the number of distinct grasps it executed.

Randomness: every stream is derived from the seed, the object's name and the stream's purpose
(objects.support.seeds), so a condition repeats exactly from its seed, and conditions run with the same
seed see the same world states, the same validation episodes and the same test episodes (paired
comparisons).
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import torch

from adversaries.base import Adversary
from adversaries.factory import make_adversary
from backends import check_backend, make_backend
from backends.protocol.grasp_and_push import Protocol, grasp_height
from backends.world.robot import check_robot
from backends.world.scene import make_scene
from benchmarks.learning.algorithm import Algorithm1, Batch, LoopHooks, Streams, batch_update_seed
from benchmarks.learning.episodes import Game, Round, TestOutcome, evaluate
from benchmarks.learning.pretrain import Pretrained, ensure_pretrained
from benchmarks.plumbing.outcome_store import OUTCOMES_FOLDER, OutcomeStore
from benchmarks.plumbing.presets import TrainSettings, train_settings
from benchmarks.plumbing.records import EpisodeLog, locked, read_episodes
from benchmarks.plumbing.stats import mean_rate, rate
from grasp_net.checkpoint import CheckpointInfo, load_checkpoint, save_checkpoint, weights_digest
from grasp_net.model import GRASP_CONFIG
from grasp_net.train import make_optimizer
from objects.catalog import PushMagnitudes, get_spec
from objects.model import load_study_object
from objects.support.errors import HagbenchError
from objects.support.executors import LOCAL, ExecutorChoice, worker_name
from objects.support.files import write_json
from objects.support.seeds import derived_seed, stream

SELECTION_CRITERION = (
    "earliest checkpoint of batches 1..B with the highest expected count of validation grasps still held "
    "after a push (each lifted grasp pushed in all six directions from its post-lift state); ties broken by "
    "the most successful grasps before the push"
)

DISTINCT_GRASP_GRID_M = 0.01
"""Two executed grasps are the same grasp when their angle bins match and their positions fall in
the same square of this side (the study's patches are about this far apart)."""


class TrainSuiteError(HagbenchError, ValueError):
    """A training option that cannot be used: the message says what was wrong and what is allowed."""


def condition_key(backend: str, object_name: str, adversary: str, seed: int, random_pose: bool,
                  replicate: int = 0) -> str:
    """The condition's name in results.json, e.g. "mujoco/bottle/learned/seed0" (with
    "/replicate-k" for an A/A replicate, TrainRequest.replicate)."""
    return (f"{backend}/{object_name}/{adversary}/seed{seed}" + ("/random-pose" if random_pose else "")
            + (f"/replicate-{replicate}" if replicate else ""))


def _check_inputs(backend: str, object_name: str, robot: str, alpha: float | None, seed: int) -> None:
    check_backend(backend)
    get_spec(object_name)
    check_robot(robot)
    if alpha is not None and not (math.isfinite(alpha) and 0.0 <= alpha <= 1.0):
        raise TrainSuiteError(f"--alpha must lie in [0, 1], got {alpha}")
    if seed < 0:
        raise TrainSuiteError(f"--seed must be a whole number >= 0, got {seed}")


@dataclass(frozen=True)
class TrainRequest:
    """One condition of the train suite: what trains, against whom, how much, and where it goes.

    Attributes:
        backend: An engine of backends.BACKEND_NAMES.
        object_name: A study object.
        adversary: "none", "random", "learned", "replay:<session>" or "human-model:<object>"
            (run_pretrained_test ignores it: its row is PRETRAINED).
        seed: Seed of the condition.
        preset: "smoke", "standard" or "paper".
        out: Output folder.
        batches: B; None takes the preset's.
        episodes_per_batch: M; None takes the preset's.
        validation_episodes: Validation episodes per checkpoint; None takes the preset's.
        test_episodes: Test episodes; None takes the preset's (study: 50).
        pretrain_episodes: Pretraining episodes; None takes the preset's. Another number is
            another pretraining (and cache entry).
        alpha: Weight of the adversary's reward; None takes the object's study value.
        random_pose: Draw a random pose each episode instead of the fixed pose plus noise.
        robot: "baxter" or "gripper".
        logs_dir: Folder holding the study's logs/, for replay and human-model adversaries.
        push_magnitudes: The pushes' forces in training, validation and test; None takes the
            object's study magnitudes.
        store_outcomes: Keep the training rounds' and the validation and test episodes' outcomes
            in out/outcomes/ (or in the folder given) and reuse those already there
            (benchmarks.plumbing.outcome_store: the results are the same); False keeps none.
        replicate: 0, the study's fine-tuning; k > 0 draws the policy's exploration and the
            updates' shuffles and dropout from streams of their own, keeping the seed's world
            states, adversary stream, pretrained start and test episodes: two networks of one
            seed that differ by chance alone (an A/A pair; benchmarks.study.pilot).
    """

    backend: str
    object_name: str
    adversary: str = "none"
    seed: int = 0
    preset: str = "standard"
    out: Path = Path("runs/train")
    batches: int | None = None
    episodes_per_batch: int | None = None
    validation_episodes: int | None = None
    test_episodes: int | None = None
    pretrain_episodes: int | None = None
    alpha: float | None = None
    random_pose: bool = False
    robot: str = "baxter"
    logs_dir: str | Path | None = None
    push_magnitudes: PushMagnitudes | None = None
    store_outcomes: bool | Path = True
    replicate: int = 0

    def settings(self) -> TrainSettings:
        """The preset's counts with this request's own in their place."""
        return train_settings(self.preset, self.batches, self.episodes_per_batch, self.validation_episodes,
                              self.test_episodes, self.pretrain_episodes)


def run_train_suite(
    request: TrainRequest,
    *,
    pretrained: Pretrained | None = None,
    pretrain_dir: Path | None = None,
    pretrain_workers: int = 1,
    pretrain_executor: ExecutorChoice = LOCAL,
    echo: Callable[[str], None] | None = None,
) -> dict:
    """Run one condition: pretraining (cached), Algorithm 1, early stopping, and the test protocol.

    Writes under `out/<backend>-<object>-<adversary>-seed<seed>[-random-pose]/`: episodes.jsonl
    (train, validation and test episodes, appended as they finish) and checkpoints/batch-<k>
    .safetensors with sidecars (k = 0 is the pretrained start); an adversary with a network
    (Adversary.network) has it saved to checkpoints/adversary-batch-<k>. A rerun of the same
    condition replaces that folder. The condition's entry is merged into out/results.json.

    Args:
        request: The condition.
        pretrained: Start from this network instead of the cache's for these settings (a study
            pins one start for all its runs, even if the code, and so the cache key, changes
            while it runs).
        pretrain_dir: Cache folder of pretrained networks; default pretrain_cache_dir().
        pretrain_workers: Processes for the pretraining, if it has to run.
        pretrain_executor: Where those processes run (the local pool or a dask cluster); the
            condition itself runs in this process.
        echo: Receives progress lines.

    Returns:
        The condition's results entry (as written to results.json).

    Raises:
        HagbenchError: For bad input (TrainSuiteError, PresetError, BackendError, ObjectError,
            UnknownRobotError, AdversaryError, HumanLogsError), before any episode runs.
    """
    backend, object_name, adversary, seed = request.backend, request.object_name, request.adversary, request.seed
    out, robot, random_pose, preset = request.out, request.robot, request.random_pose, request.preset
    started = time.perf_counter()
    # One thread: the run shares the machine's cores with the engine, and results do not depend
    # on the core count.
    torch.set_num_threads(1)
    # 1. Resolve.
    settings = request.settings()
    _check_inputs(backend, object_name, robot, request.alpha, seed)
    obj = load_study_object(object_name)
    alpha = obj.alpha if request.alpha is None else float(request.alpha)
    scene = make_scene(robot, obj)
    opponent = make_adversary(adversary, scene.camera, grasp_height(scene.robot), seed, request.logs_dir)
    key = condition_key(backend, object_name, adversary, seed, random_pose, request.replicate)
    run_dir = Path(out) / key.replace("/", "-").replace(":", "-")
    say = echo or (lambda line: None)
    try:
        Path(out).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TrainSuiteError(f"cannot create the output folder {out}: {exc.strerror or exc}") from None

    # 2. Pretrain.
    if pretrained is None:
        pretrained = ensure_pretrained(backend, robot, settings.pretrain, pretrain_dir, echo, pretrain_workers,
                                       pretrain_executor)
    pretrain_s = time.perf_counter() - started
    say(f"{key}: pretrained network {'from cache' if pretrained.from_cache else 'trained'} ({pretrained.path})")

    if run_dir.exists():
        shutil.rmtree(run_dir)
    (run_dir / "checkpoints").mkdir(parents=True)
    game = Game.single(Protocol(make_backend(backend, scene)), alpha, request.push_magnitudes,
                       _outcome_store(out, request.store_outcomes))
    wall: dict[str, float] = {"pretrain": pretrain_s}
    try:
        with EpisodeLog(run_dir, worker_name()) as log:
            tick = time.perf_counter()
            curve, checkpoints = train(game, opponent, pretrained.path, settings, seed, random_pose, run_dir, log,
                                       say, request.replicate)
            wall["train"], tick = time.perf_counter() - tick, time.perf_counter()
            validation = select(game, checkpoints, settings, seed, random_pose, log, say)
            wall["validation"], tick = time.perf_counter() - tick, time.perf_counter()
            chosen = validation["chosen_batch"]
            for row, entry in zip(curve, validation["per_checkpoint"], strict=True):
                row["validation"] = {"before": entry["before"], "after": entry["after"]}
            test = run_test(game, checkpoints[chosen], seed, settings, random_pose, log, chosen)
            final = len(checkpoints) - 1
            final_test = test if final == chosen else run_test(game, checkpoints[final], seed, settings,
                                                               random_pose, log, final)
            wall["test"] = time.perf_counter() - tick
    finally:
        game.close()
    wall["total"] = time.perf_counter() - started
    entry = {
        "condition": key,
        "worker": worker_name(),
        "backend": backend,
        "object": object_name,
        "adversary": adversary,
        "seed": seed,
        "replicate": request.replicate,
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
        "push_magnitudes": game.magnitudes_of(object_name).to_json(),
        "training_curve": curve,
        "training": training_summary(curve, run_dir),
        "validation": validation,
        "chosen_batch": chosen,
        "chosen_checkpoint": str(checkpoints[chosen].relative_to(out)),
        "test": test_summary(test),
        "final_batch": final,
        "final_test": test_summary(final_test),
        "weights_sha256": {"chosen": weights_digest(checkpoints[chosen]), "final": weights_digest(checkpoints[final])},
        "run_dir": str(run_dir.relative_to(out)),
        "wall_s": {name: round(seconds, 2) for name, seconds in wall.items()},
    }
    # 6. Write.
    merge_results(Path(out), key, entry)
    say(f"{key}: test before {_percent(entry['test']['before'])}, after {_percent(entry['test']['after'])} "
        f"(checkpoint batch-{chosen})")
    return entry


PRETRAINED = "pretrained"
"""The adversary name of a pretrained row: no training, the pretrained network tested as it is."""


def run_pretrained_test(request: TrainRequest, *, pretrained: Pretrained | None = None,
                        pretrain_dir: Path | None = None) -> dict:
    """The test protocol on the pretrained network itself, with no fine-tuning: the study's
    "pretrained" row, on the same test episodes as every condition run with this seed.

    The request's adversary, alpha, random pose and pretraining count are not used; its batches,
    episodes_per_batch and validation_episodes do not change what runs either, but are recorded
    in the entry's settings, as run_train_suite records them, so that a study recognises the run.

    Returns:
        An entry shaped like run_train_suite's (chosen batch 0, no training), merged into
        out/results.json under condition_key(backend, object_name, "pretrained", seed, False).
    """
    backend, object_name, seed, out, robot = (request.backend, request.object_name, request.seed, request.out,
                                              request.robot)
    started = time.perf_counter()
    torch.set_num_threads(1)
    settings = train_settings(request.preset, request.batches, request.episodes_per_batch,
                              request.validation_episodes, request.test_episodes)
    _check_inputs(backend, object_name, robot, None, seed)
    obj = load_study_object(object_name)
    scene = make_scene(robot, obj)
    if pretrained is None:
        pretrained = ensure_pretrained(backend, robot, settings.pretrain, pretrain_dir)
    key = condition_key(backend, object_name, PRETRAINED, seed, False)
    run_dir = Path(out) / key.replace("/", "-").replace(":", "-")
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    game = Game.single(Protocol(make_backend(backend, scene)), obj.alpha, request.push_magnitudes,
                       _outcome_store(out, request.store_outcomes))
    try:
        with EpisodeLog(run_dir, worker_name()) as log:
            test = run_test(game, pretrained.path, seed, settings, False, log, 0)
    finally:
        game.close()
    entry = {
        "condition": key, "worker": worker_name(), "backend": backend, "object": object_name,
        "adversary": PRETRAINED, "seed": seed,
        "robot": robot, "preset": request.preset, "settings": asdict(settings),
        "pretrained": {"checkpoint": str(pretrained.path), "from_cache": pretrained.from_cache},
        "push_magnitudes": game.magnitudes_of(object_name).to_json(),
        "training_curve": [], "training": {"episodes": 0, "pushes": 0, "snatches": 0, "snatch_rate": None,
                                           "distinct_grasps": 0, "explored": 0},
        "chosen_batch": 0, "final_batch": 0, "test": test_summary(test), "final_test": test_summary(test),
        "weights_sha256": {"chosen": weights_digest(pretrained.path), "final": weights_digest(pretrained.path)},
        "run_dir": str(run_dir.relative_to(out)),
        "wall_s": {"test": round(time.perf_counter() - started, 2), "total": round(time.perf_counter() - started, 2)},
    }
    merge_results(Path(out), key, entry)
    return entry


def run_test(game: Game, checkpoint: Path, seed: int, settings: TrainSettings, random_pose: bool,
             log: EpisodeLog | None, batch: int | str) -> TestOutcome:
    """5. The test protocol with one checkpoint: every lifted grasp pushed in all six directions."""
    model = load_checkpoint(checkpoint, GRASP_CONFIG).model
    return evaluate(game, model, seed, "test", settings.test_episodes, random_pose, log, {"checkpoint": batch},
                    every_direction=True)


def test_summary(test: TestOutcome) -> dict:
    """The test's before, after (one random push) and after_expected (six pushes), each {rate, ci95, n}."""
    return {"before": rate(test.before), "after": rate(test.after), "after_expected": mean_rate(test.after_expected)}


def distinct_grasps(records: list[dict]) -> int:
    """How many different grasps the records executed (DISTINCT_GRASP_GRID_M)."""
    return len({(r["angle_bin"], math.floor(r["grasp"]["x"] / DISTINCT_GRASP_GRID_M),
                 math.floor(r["grasp"]["y"] / DISTINCT_GRASP_GRID_M)) for r in records})


def training_summary(curve: list[dict], run_dir: Path) -> dict:
    """The training's pushes and snatches, and the distinct grasps it executed."""
    train = [r for r in read_episodes(run_dir) if r.get("phase") == "train"]
    pushes, snatches = sum(row["pushes"] for row in curve), sum(row["snatches"] for row in curve)
    return {"episodes": len(train), "pushes": pushes, "snatches": snatches,
            "snatch_rate": snatches / pushes if pushes else None, "distinct_grasps": distinct_grasps(train),
            "explored": sum(bool(r.get("explored")) for r in train)}


def _percent(summary: dict) -> str:
    lo, hi = summary["ci95"]
    return f"{summary['rate']:.0%} [{lo:.0%}, {hi:.0%}] of {summary['n']}"


class _TrainHooks(LoopHooks):
    """The train suite's side of Algorithm 1: the episode log, a checkpoint per batch, the curve."""

    def __init__(self, loop: Algorithm1, log: EpisodeLog, save: Callable[[int, int], Path],
                 say: Callable[[str], None], checkpoints: list[Path]) -> None:
        self.loop, self.log, self.save, self.say, self.checkpoints = loop, log, save, say, checkpoints
        self.curve: list[dict] = []

    def episode_finished(self, batch: int, played: Round) -> None:
        record = {"phase": "train", "batch": batch, "episode": played.episode, **played.record(),
                  "epsilon": round(self.loop.schedule.epsilon(played.episode), 4)}
        self.log.append(record)

    def batch_finished(self, batch: Batch) -> None:
        self.checkpoints.append(self.save(batch.number, batch.episodes_seen))
        self.curve.append({
            "batch": batch.number,
            "episodes_seen": batch.episodes_seen,
            "grasp_success": rate(batch.lifted),
            "pushes": batch.pushes,
            "snatches": batch.snatches,
            "mean_target": batch.mean_target,
            "train_loss": round(batch.loss, 5),
            "checkpoint": self.checkpoints[-1].name,
        })
        self.say(f"batch {batch.number}/{len(self.loop.batch_sizes)}: {sum(batch.lifted)}/{len(batch.lifted)} lifted, "
                 f"{batch.pushes} pushes, {batch.snatches} snatched, loss {batch.loss:.3f}")


def train(
    game: Game,
    opponent: Adversary,
    pretrained: Path,
    settings: TrainSettings,
    seed: int,
    random_pose: bool,
    run_dir: Path,
    log: EpisodeLog,
    say: Callable[[str], None],
    replicate: int = 0,
) -> tuple[list[dict], list[Path]]:
    """3. Algorithm 1 from the pretrained network; returns the per-batch curve and the checkpoints
    of batches 0..B."""
    model = load_checkpoint(pretrained, GRASP_CONFIG).model
    backend = game.backend_name
    streams = Streams.named(seed, game.scope, "train")
    update_seed = batch_update_seed(seed)
    if replicate:
        streams = replace(streams, policy=stream(seed, game.scope, "train-policy", replicate))
        update_seed = batch_update_seed(derived_seed(seed, f"replicate-{replicate}"))
    loop = Algorithm1(game, model, make_optimizer(model, settings.learning_rate), opponent, streams,
                      (settings.episodes_per_batch,) * settings.batches, settings.update_epochs, update_seed,
                      random_pose)
    folder = run_dir / "checkpoints"

    def save(batch: int, episodes_seen: int) -> Path:
        path = folder / f"batch-{batch}.safetensors"
        save_checkpoint(path, model, CheckpointInfo(game.scope, opponent.name, backend, seed, episodes_seen))
        network = opponent.network()
        if network is not None:
            save_checkpoint(folder / f"adversary-batch-{batch}.safetensors", network,
                            CheckpointInfo(game.scope, f"adversary-{opponent.name}", backend, seed, episodes_seen))
        return path

    hooks = _TrainHooks(loop, log, save, say, checkpoints=[save(0, 0)])
    loop.run(hooks)
    return hooks.curve, hooks.checkpoints


def select(
    game: Game,
    checkpoints: list[Path],
    settings: TrainSettings,
    seed: int,
    random_pose: bool,
    log: EpisodeLog,
    say: Callable[[str], None],
) -> dict:
    """4. Validate every checkpoint on the same episodes and choose one by SELECTION_CRITERION."""
    per_checkpoint = []
    for batch, path in enumerate(checkpoints[1:], start=1):  # the pretrained start is the study's pretrained row
        model = load_checkpoint(path, GRASP_CONFIG).model
        outcome = evaluate(game, model, seed, "validation", settings.validation_episodes, random_pose, log,
                           {"checkpoint": batch}, every_direction=True)
        per_checkpoint.append({"batch": batch, "before": rate(outcome.before), "after": rate(outcome.after),
                               "after_expected": mean_rate(outcome.after_expected),
                               "held_expected": round(sum(outcome.after_expected), 6), "lifted": sum(outcome.before)})
    best = max((entry["held_expected"], entry["lifted"]) for entry in per_checkpoint)
    chosen = next(entry["batch"] for entry in per_checkpoint if (entry["held_expected"], entry["lifted"]) == best)
    say("validation (expected held after a push / lifted): "
        + ", ".join(f"batch-{e['batch']} {e['held_expected']:.2f}/{e['lifted']}" for e in per_checkpoint)
        + f"; chose batch-{chosen}")
    return {"criterion": SELECTION_CRITERION, "episodes": settings.validation_episodes,
            "per_checkpoint": per_checkpoint, "chosen_batch": chosen}


def _outcome_store(out: Path, store_outcomes: bool | Path) -> OutcomeStore | None:
    if store_outcomes is False:
        return None
    return OutcomeStore(Path(out) / OUTCOMES_FOLDER if store_outcomes is True else Path(store_outcomes))


def merge_results(out: Path, key: str, entry: dict) -> None:
    """Put one condition's entry into out/results.json, keeping the other conditions there."""
    path = out / "results.json"
    with locked(out / ".results.lock"):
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
