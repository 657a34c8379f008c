"""The multi-object experiment: one network trained on all five objects at random poses.

Each episode draws one of the five study objects (uniformly) at a random position and yaw
(benchmarks.learning.episodes.draw_world_state with random_pose). One engine instance per object is
built once and the episode picks its object's; each condition trains the shared pretrained
network for the preset's episodes against its adversary, updating every `multi_update_every`
episodes on everything recorded so far, then the final network is tested on the same test
episodes for every condition: greedy grasp, one uniformly random push, success before and after.
There is no early stopping here (the study reports the model after its 200 episodes).

Conditions: self-trained, the learned adversary (one network over all objects), the random
adversary, the human model (each push drawn from the pooled participants' choices on the object
of that episode), and "User k" for k = 1..5: on each object, the k-th public session of that
object replayed (its person's j-th push at the robot's j-th lift of that object). Every condition
sees the same object and pose sequence (paired). Conditions run in parallel over --workers
processes, each with its own engines; each finished condition is saved at once (resumable).
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
import time
from pathlib import Path

import torch
from tqdm import tqdm

from adversaries.base import Adversary
from adversaries.factory import make_adversary
from adversaries.human_logs.log_reader import read_human_logs, resolve_logs_dir
from adversaries.replay import HumanModelAdversary, ReplayAdversary
from backends import make_backend
from backends.protocol.grasp_and_push import Protocol, grasp_height
from backends.world.scene import make_scene
from benchmarks.learning.algorithm import Algorithm1, Batch, LoopHooks, Streams
from benchmarks.learning.episodes import Game, Round, evaluate
from benchmarks.learning.pretrain import ensure_pretrained
from benchmarks.plumbing.cli import long_run_warning
from benchmarks.plumbing.presets import train_settings
from benchmarks.plumbing.records import EpisodeLog
from benchmarks.plumbing.shipping import Shipped, pack, unpack
from benchmarks.plumbing.stats import rate
from benchmarks.plumbing.tasks import Call, TaskRunner, run_call
from benchmarks.study.figures import figure_multi_object
from benchmarks.study.options import check_study_options
from benchmarks.study.runner import USERS, StudyRequest, object_sessions
from benchmarks.study.statistics import analyse_counts
from grasp_net.checkpoint import CheckpointInfo, load_checkpoint, save_checkpoint
from grasp_net.model import GRASP_CONFIG
from grasp_net.train import make_optimizer
from objects.catalog import OBJECT_NAMES
from objects.model import load_study_object
from objects.support.executors import worker_name
from objects.support.files import write_atomic, write_json
from objects.support.seeds import derived_seed

MULTI_CONDITIONS: tuple[str, ...] = ("self-trained", "learned", "random", "human-model") + tuple(
    f"user-{k}" for k in range(1, USERS + 1))
"""The rows of the multi-object table."""

PLAIN_ADVERSARIES = {"self-trained": "none", "learned": "learned", "random": "random"}
"""The conditions whose adversary does not depend on the episode's object, by make_adversary name."""

MULTI_FIGURE = "multi_object.png"
"""The experiment's figure, beside results.md."""

UPDATE_EPOCHS = 5
"""Passes over all records at each update (as a study session's batch update)."""


class _PerObject(Adversary):
    """One adversary per object, picked by the lifted object's name.

    Each object's adversary sees its own lift count: a replayed person pushes at the robot's j-th
    lift of their object, whatever happened on the other objects in between.
    """

    def __init__(self, name: str, by_object: dict[str, Adversary]) -> None:
        self.name = name
        self.by_object = by_object
        self.lifts = dict.fromkeys(by_object, 0)

    def choose(self, observation, rng):
        current = observation.object_name
        observation = dataclasses.replace(observation, lift_index=self.lifts[current])
        self.lifts[current] += 1
        return self.by_object[current].choose(observation, rng)


def _adversary(condition: str, camera, z_m: float, seed: int, human_logs: Path | None) -> Adversary:
    if condition in PLAIN_ADVERSARIES:
        return make_adversary(PLAIN_ADVERSARIES[condition], camera, z_m, seed)
    logs = read_human_logs(resolve_logs_dir(None if human_logs is None else str(human_logs)))
    if condition == "human-model":
        return _PerObject(condition, {name: HumanModelAdversary(logs.sessions, name) for name in OBJECT_NAMES})
    user = int(condition.split("-")[1])
    sessions = object_sessions(human_logs)
    return _PerObject(condition, {name: ReplayAdversary(logs.sessions, sessions[name][user - 1])
                                  for name in OBJECT_NAMES})


def condition_label(condition: str, human_logs: Path | None) -> str:
    """The row's name in the report: "User k (sessions a, b, ...)" for the replays."""
    if not condition.startswith("user-"):
        return condition
    user = int(condition.split("-")[1])
    ids = ", ".join(str(ids[user - 1]) for ids in object_sessions(human_logs).values())
    return f"User {user} (sessions {ids})"


def _run_job(backend: str, condition: str, pretrained: Path, train_episodes: int, test_episodes: int,
             update_every: int, seed: int, human_logs: Path | None, run_dir: Path, learning_rate: float) -> dict:
    """One condition in one engine, in this process (or a worker): builds the engines, runs, closes."""
    torch.set_num_threads(1)
    protocols = {name: Protocol(make_backend(backend, make_scene("baxter", load_study_object(name))))
                 for name in OBJECT_NAMES}
    game = Game(protocols, "multi-object", {name: p.backend.scene.obj.alpha for name, p in protocols.items()})
    try:
        return _run_condition(game, condition, pretrained, train_episodes, test_episodes, update_every, seed,
                              human_logs, run_dir, learning_rate)
    finally:
        game.close()


def _run_job_shipped(backend: str, condition: str, start: Shipped, start_file: str, train_episodes: int,
                     test_episodes: int, update_every: int, seed: int, logs: Shipped, run_name: str,
                     learning_rate: float) -> tuple[dict, dict[str, bytes]]:
    """_run_job on a worker that may be on another machine: from the shipped pretrained network and
    logs, in a temporary folder; returns the entry and the run's files for the driver to write."""
    with tempfile.TemporaryDirectory(prefix="hagbench-multi-") as folder:
        run_dir = Path(folder) / run_name
        entry = _run_job(backend, condition, start.land() / start_file, train_episodes, test_episodes, update_every,
                         seed, logs.land(), run_dir, learning_rate)
        return entry, pack(run_dir)


class _MultiHooks(LoopHooks):
    """The experiment's side of Algorithm 1: the episode log and the training curve."""

    def __init__(self, log: EpisodeLog) -> None:
        self.log = log
        self.curve: list[dict] = []

    def episode_finished(self, batch: int, played: Round) -> None:
        self.log.append({"phase": "train", "episode": played.episode, "object": played.object_name,
                         **played.record()})

    def batch_finished(self, batch: Batch) -> None:
        self.curve.append({"episodes_seen": batch.episodes_seen, "mean_target": batch.mean_target,
                           "train_loss": round(batch.loss, 5)})


def _run_condition(game: Game, condition: str, pretrained: Path, train_episodes: int, test_episodes: int,
                   update_every: int, seed: int, human_logs: Path | None, run_dir: Path,
                   learning_rate: float) -> dict:
    """Train one condition on random objects, then test it; returns its results entry.

    Training is Algorithm 1 in batches of `update_every` episodes (the last one shorter if need
    be); the update after a batch whose last episode is e draws from derived_seed(seed, e).
    """
    started = time.perf_counter()
    first = next(iter(game.protocols.values())).backend.scene
    opponent = _adversary(condition, first.camera, grasp_height(first.robot), seed, human_logs)
    model = load_checkpoint(pretrained, GRASP_CONFIG).model
    sizes = [update_every] * (train_episodes // update_every)
    if train_episodes % update_every:
        sizes.append(train_episodes % update_every)
    loop = Algorithm1(game, model, make_optimizer(model, learning_rate), opponent,
                      Streams.named(seed, game.scope, "train"), sizes, UPDATE_EPOCHS,
                      lambda batch, episodes_seen: derived_seed(seed, episodes_seen - 1), random_pose=True)
    run_dir.mkdir(parents=True, exist_ok=True)
    with EpisodeLog(run_dir, worker_name()) as log:
        hooks = _MultiHooks(log)
        loop.run(hooks)
        save_checkpoint(run_dir / "final.safetensors", model,
                        CheckpointInfo("multi-object", condition, game.backend_name, seed, train_episodes))
        test = evaluate(game, model, seed, "test", test_episodes, random_pose=True, log=log)
    per_object = {name: {"before": rate([b for b, o in zip(test.before, test.objects, strict=True) if o == name]),
                         "after": rate([a for a, o in zip(test.after, test.objects, strict=True) if o == name])}
                  for name in game.protocols}
    return {"before": rate(test.before), "after": rate(test.after), "per_object": per_object,
            "test_outcomes": {"object": test.objects, "before": test.before, "after": test.after},
            "training_curve": hooks.curve, "run_dir": run_dir.name, "wall_s": round(time.perf_counter() - started, 2)}


EPISODE_SECONDS = {"mujoco": 0.22, "pybullet": 0.45, "physx": 1.1}
"""One core's seconds per episode of the multi-object experiment (a training or test episode, its
pushes and its share of the updates), for the estimate of a long run only: MuJoCo's and PyBullet's
from their standard and paper runs on the project's 2-core VM (75 and 146 s for 720 episodes,
388 and 808 s for 3600, on two workers: docs/results/2026-12-18-multi-object.md); PhysX's, never
run here, is PyBullet's scaled by the engines' protocol speeds (benchmarks.protocol_suite.cli's
EPISODE_SECONDS, 0.9 against 0.37 s)."""


def long_run_line(backends: list[str], episodes_per_run: int, workers: int) -> str | None:
    """The line that opens an experiment estimated at more than an hour (plumbing.cli.long_run_warning),
    for one run of `episodes_per_run` episodes per entry of `backends`; None for a shorter one."""
    work_s = sum(EPISODE_SECONDS.get(b, max(EPISODE_SECONDS.values())) * episodes_per_run for b in backends)
    return long_run_warning(work_s, workers, f"{len(backends)} runs of {episodes_per_run} episodes", "episode")


def run_multi_object(request: StudyRequest, *, pretrained: dict[str, Path] | None = None) -> dict:
    """Run the multi-object experiment in each engine and write results.json and results.md.

    Args:
        request: The engines, preset (STUDY_PRESETS: multi_train_episodes, multi_test_episodes;
            paper trains and tests 200 episodes), folder, seed (of the object draws, poses, policy
            and adversaries) and how to run; resume keeps the conditions already recorded in
            out/results.json with the same preset and seed.
        pretrained: Per engine, a pretrained checkpoint to start from instead of the cache's (e.g.
            the one a study pinned in its pretrained.json, so both experiments share one start).

    Returns:
        The results written to out/results.json.
    """
    started = time.perf_counter()
    backends, preset, out, seed, human_logs = (request.backends, request.preset, Path(request.out), request.seed,
                                               request.human_logs)
    resume, progress, workers, pretrain_dir = request.resume, request.progress, request.workers, request.pretrain_dir
    echo, executor = request.echo, request.executor
    settings = check_study_options(backends, preset, workers, seed)
    say = echo or (lambda line: None)
    out.mkdir(parents=True, exist_ok=True)
    results = {"suite": "multi-object", "preset": preset, "seed": seed, "backends": list(backends),
               "settings": {"train_episodes": settings.multi_train_episodes,
                            "test_episodes": settings.multi_test_episodes,
                            "update_every": settings.multi_update_every, "update_epochs": UPDATE_EPOCHS},
               "conditions": {c: {} for c in MULTI_CONDITIONS}}
    path = out / "results.json"
    pinned = dict(pretrained or {})
    if resume and path.exists():
        previous = json.loads(path.read_text())
        if previous.get("preset") == preset and previous.get("seed") == seed:
            # A resumed run keeps its pretrained start, so every condition starts from the same one.
            for backend, start in previous.get("pretrained", {}).items():
                if backend in backends and Path(start).exists():
                    pinned.setdefault(backend, Path(start))
            for condition, by_backend in previous.get("conditions", {}).items():
                if condition in results["conditions"]:
                    results["conditions"][condition].update(
                        {b: e for b, e in by_backend.items() if b in backends and b in pinned})
    train = train_settings(settings.train_preset)
    per_episode = settings.multi_train_episodes + settings.multi_test_episodes
    pending = [(b, c) for b in backends for c in MULTI_CONDITIONS if b not in results["conditions"][c]]
    long_run = long_run_line([b for b, _ in pending], per_episode, workers)
    if long_run is not None:
        say(long_run)
    say(f"multi-object ({preset}): {len(MULTI_CONDITIONS) * len(backends)} runs, "
        f"{len(MULTI_CONDITIONS) * len(backends) - len(pending)} already recorded")
    for backend in sorted({b for b, _ in pending}):
        if backend not in pinned:
            pinned[backend] = ensure_pretrained(backend, "baxter", train.pretrain, pretrain_dir, echo, workers,
                                                executor).path
    results["pretrained"] = {b: str(start) for b, start in pinned.items()}
    jobs = {(b, c): (b, c, pinned[b], settings.multi_train_episodes, settings.multi_test_episodes,
                     settings.multi_update_every, seed, human_logs, out / f"{b}-{c}", train.learning_rate)
            for b, c in pending}
    bar = tqdm(total=len(pending) * per_episode, desc=f"multi-object {preset}", unit="episode",
               disable=not progress, dynamic_ncols=True)

    def finished(backend: str, condition: str, entry: dict) -> None:
        results["conditions"][condition][backend] = entry
        write_json(path, results)
        bar.update(per_episode)
        bar.set_postfix_str(f"{backend}/{condition}")
        say(f"{backend}/{condition}: before {entry['before']['rate']:.0%}, after {entry['after']['rate']:.0%}")

    runner = TaskRunner(executor, workers, inline=True, resume_folder=out,
                        kept=lambda: f"the finished conditions are in {path}")
    try:
        with runner:
            if executor.is_dask:
                logs = Shipped.of(resolve_logs_dir(None if human_logs is None else str(human_logs)))
                starts = {b: Shipped.of(start.parent) for b, start in pinned.items()}
                calls = [Call((b, c), _run_job_shipped, (b, c, starts[b], pinned[b].name, *job[3:7], logs, job[8].name,
                                                         job[9])) for (b, c), job in jobs.items()]

                def landed(call: Call, shipped: tuple[dict, dict[str, bytes]]) -> None:
                    entry, files = shipped
                    unpack(files, out / entry["run_dir"])
                    finished(*call.key, entry)

                runner.run(run_call, calls, on_result=landed)
            else:
                calls = [Call(key, _run_job, job) for key, job in jobs.items()]
                runner.run(run_call, calls, on_result=lambda call, entry: finished(*call.key, entry))
    finally:
        bar.close()
    results["statistics"] = {b: analyse_counts(_counts(results, b)) for b in backends}
    results["labels"] = {c: condition_label(c, human_logs) for c in MULTI_CONDITIONS}
    figure_multi_object(results, out / MULTI_FIGURE)
    results["figures"] = {"Test success per condition, before and after the push": MULTI_FIGURE}
    results["wall_s"] = round(time.perf_counter() - started, 2)
    write_json(path, results)
    write_atomic(out / "results.md", multi_object_markdown(results))
    return results


def _counts(results: dict, backend: str) -> dict[tuple[str, str], tuple[int, int]]:
    counts = {}
    for condition, by_backend in results["conditions"].items():
        outcomes = by_backend[backend]["test_outcomes"]
        for name in OBJECT_NAMES:
            after = [a for a, o in zip(outcomes["after"], outcomes["object"], strict=True) if o == name]
            if after:
                counts[(name, condition)] = (sum(after), len(after))
    return counts


def multi_object_markdown(results: dict) -> str:
    s = results["settings"]
    backends = results["backends"]
    lines = ["# Multi-object experiment", "",
             f"Each episode draws one of the five objects at a random position and yaw. Training: "
             f"{s['train_episodes']} episodes from the shared pretrained network, an update every "
             f"{s['update_every']} episodes; test: {s['test_episodes']} episodes (the same for every condition), "
             "one uniformly random push each, final network. Cells: success without the push / with it.", "",
             "| condition | " + " | ".join(backends) + " |", "| --- |" + " --- |" * len(backends)]
    for condition, by_backend in results["conditions"].items():
        cells = [f"{by_backend[b]['before']['rate']:.0%} / {by_backend[b]['after']['rate']:.0%}" for b in backends]
        lines.append(f"| {results.get('labels', {}).get(condition, condition)} | " + " | ".join(cells) + " |")
    lines += ["", "Against self-training under the same budget (held after the push; GLM adjusted for the "
              "drawn object; Holm over the comparisons):", ""]
    for backend, analysis in results.get("statistics", {}).items():
        for condition, e in analysis["overall"].items():
            odds = "" if e.get("odds_ratio") is None else f", OR {e['odds_ratio']:.2f}"
            p_holm = "n/a" if e["p_holm"] is None else f"{e['p_holm']:.3g}"
            lines.append(f"- {backend}, {condition}: {e['diff'] * 100:+.0f} points "
                         f"[{e['ci95'][0] * 100:+.0f}, {e['ci95'][1] * 100:+.0f}]{odds}, Holm p {p_holm}: "
                         f"{e['conclusion']}")
    lines += [""] + [f"![{title}]({name})" for title, name in results.get("figures", {}).items()]
    lines += ["", f"Wall clock: {results.get('wall_s', 0):.0f} s.", ""]
    return "\n".join(lines)

