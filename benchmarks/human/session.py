"""A person as the adversary: the robot runs Algorithm 1 live and the person pushes with the keyboard.

    python -m benchmarks.human --backend {mujoco,pybullet} --object O [--ui {viewer,terminal}]
        [--batches 5 --episodes-per-batch 9] [--practice 10] [--out DIR]

The engine's own window shows the scene (MuJoCo: the `mujoco.viewer` passive viewer; PyBullet: its
GUI), or, with `--ui terminal`, keys are read from the terminal while a live Rerun viewer shows it
(benchmarks.human.views). After each successful lift the person has `--response-s` seconds to
press 1..6, the logs' action indices (1 left, 2 outward, 3 right, 4 inside, 5 up, 6 down); no key
means no push (adversaries.keyboard). The first `--practice` attempts (study: 10) let the person
try the keys; the robot does not learn from them. Each session is written by
benchmarks.human.session_writer in the public logs' format under `--out`, with a JSON sidecar and a Rerun
recording; closing the window (or pressing q) ends the session with all finished episodes saved.
At the end the study's two agreement items and an open comment are asked in the terminal.
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from adversaries.keyboard import KEY_DIRECTIONS, KEY_HELP, KeyboardAdversary
from backends import BACKEND_NAMES, Backend
from backends.protocol.grasp_and_push import Protocol, Timing
from backends.protocol.pushes import PushDirection
from backends.world.robot import RobotModel
from backends.world.scene import Scene, make_scene
from benchmarks.human.session_writer import AGREEMENT_SCALE, QUESTION_ITEMS, Questionnaire, SessionInfo, SessionWriter
from benchmarks.human.views import (
    GRPC_PORT,
    LIVE_VIEW_BIND,
    RERUN_VIEWERS,
    UI_NAMES,
    WEB_PORT,
    SessionView,
    bind_address,
    open_view,
)
from benchmarks.learning.algorithm import Algorithm1, Batch, LoopHooks, Streams, batch_update_seed
from benchmarks.learning.episodes import Attempt, Game, Round, draw_world_state, play_round
from benchmarks.learning.pretrain import ensure_pretrained
from benchmarks.plumbing.cli import OneLineParser, UsageError, non_negative_int, run_main
from benchmarks.plumbing.presets import PRESET_NAMES, TrainSettings, train_settings
from benchmarks.plumbing.records import EpisodeRecord, PushOutcome
from benchmarks.plumbing.stats import rate
from benchmarks.plumbing.trace import pack
from benchmarks.protocol_suite.recording import Recorder
from benchmarks.protocol_suite.suite import TaskOutput
from grasp_net.checkpoint import CheckpointInfo, load_checkpoint, save_checkpoint
from grasp_net.model import GRASP_CONFIG, GraspNet
from grasp_net.patches import N_PATCHES
from grasp_net.policy import GraspPolicy
from grasp_net.train import make_optimizer
from objects.catalog import STUDY_OBJECTS, get_spec
from objects.model import load_study_object
from objects.support.errors import HagbenchError
from objects.support.seeds import stream

PROG = "python -m benchmarks.human"


HELD_TEXT = "robot held on"
SNATCHED_TEXT = "you snatched it!"
"""The status lines of a push's two outcomes (the web study's page and load test read them)."""


class SessionError(HagbenchError, ValueError):
    """A session option that cannot be used: what was wrong and what is allowed."""

# -- the session ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class SessionConfig:
    """One keyboard session.

    Attributes:
        backend: The engine, one of backends.BACKEND_NAMES.
        object_name: The study object the robot learns to grasp.
        ui: "viewer" (the engine's window) or "terminal" (keys in the terminal, Rerun shows the scene).
        batches: B of Algorithm 1 (study: 5).
        episodes_per_batch: M of Algorithm 1 (study: 9).
        practice: Practice attempts first, from which the robot does not learn (study: 10).
        response_s: Seconds the person has after each lift to press a key.
        speed: Simulated seconds per wall-clock second (0: as fast as the machine goes).
        out: Folder of the sessions' logs (shared by sessions; each gets its own id).
        seed: Seed of the world states, the robot's exploration and its updates.
        preset: training preset (benchmarks.plumbing.presets) whose pretraining the robot starts from.
        pretrained: A grasp-network checkpoint to start from instead of that pretraining.
        pretrain_cache: Cache folder of pretrained networks (default: the project cache).
        record: Write a Rerun recording of the session beside its sidecar.
        ask: Ask the questions at the end (in the terminal).
        timing: The protocol's phase durations; the recording places its frames by them.
        session_id: The session's number, claimed beforehand (session_writer.claim_session_id) by a
            server that runs many; None claims the next free one.
    """

    backend: str
    object_name: str
    ui: str = "viewer"
    batches: int = 5
    episodes_per_batch: int = 9
    practice: int = 10
    response_s: float = 4.0
    speed: float = 1.0
    out: Path = Path("runs/human")
    seed: int = 0
    preset: str = "standard"
    pretrained: Path | None = None
    pretrain_cache: Path | None = None
    record: bool = True
    ask: bool = True
    timing: Timing = Timing()
    session_id: int | None = None


@dataclass
class Score:
    """The running score the screen shows."""

    attempts: int = 0
    lifts: int = 0
    pushes: int = 0
    snatched: int = 0

    def text(self) -> str:
        held = self.pushes - self.snatched
        return (f"robot lifted {self.lifts}/{self.attempts}   you pushed {self.pushes}, "
                f"snatched {self.snatched}, robot held {held}")


def ask_questionnaire(read: Callable[[str], str] = input, write: Callable[[str], None] = print) -> Questionnaire:
    """The study's two agreement items (1..7) and an open comment; an empty answer or EOF skips."""
    low, high = AGREEMENT_SCALE
    write(f"\nTwo statements about the session: answer {low} (strongly disagree) to {high} (strongly agree); "
          "Enter skips.")
    answers: dict[str, int | None] = {}
    for key, text in QUESTION_ITEMS:
        answers[key] = None
        while True:
            try:
                reply = read(f"{text} [{low}-{high}] ").strip()
            except EOFError:
                return Questionnaire(**answers)
            if not reply:
                break
            if reply.isdigit() and low <= int(reply) <= high:
                answers[key] = int(reply)
                break
            write(f"  please answer a whole number {low}..{high}, or press Enter to skip")
    try:
        comment = read("Any comment on the session? ").strip()
    except EOFError:
        comment = ""
    return Questionnaire(**answers, comment=comment)


def run_session(
    config: SessionConfig,
    view_opener: Callable[[str, str, Scene, float], tuple[Backend, SessionView]] = open_view,
    ask: Callable[[], Questionnaire] = ask_questionnaire,
    echo: Callable[[str], None] = print,
) -> SessionWriter:
    """Practice, then Algorithm 1 with the person as the adversary, then the questions.

    Args:
        config: The session.
        view_opener: Builds the live backend and its view (open_view; tests pass a headless one).
        ask: Asks the end-of-session questions.
        echo: Receives progress lines (the terminal).

    Returns:
        The session's writer (its paths, episodes and answers).

    Raises:
        TrainSuiteError, ObjectError, BackendError, CheckpointError, SessionLogError: For bad input
            or an unusable output folder, before the first episode.
    """
    torch.set_num_threads(1)
    for option, value, minimum in (("--batches", config.batches, 1), ("--episodes-per-batch",
                                   config.episodes_per_batch, 1), ("--practice", config.practice, 0)):
        if value < minimum:
            raise SessionError(f"{option} must be at least {minimum}, got {value}")
    if not (math.isfinite(config.speed) and config.speed >= 0):
        raise SessionError(f"--speed must be a number >= 0, got {config.speed}")
    settings = train_settings(config.preset, config.batches, config.episodes_per_batch)
    spec = get_spec(config.object_name)
    obj = load_study_object(config.object_name)
    scene = make_scene("baxter", obj)
    if config.pretrained is not None:
        start = config.pretrained
        load_checkpoint(start, GRASP_CONFIG)
    else:
        start = ensure_pretrained(config.backend, "baxter", settings.pretrain, config.pretrain_cache, echo).path
    model = load_checkpoint(start, GRASP_CONFIG).model
    info = SessionInfo(
        object_name=obj.name, model_file=spec.study_model_file or f"{obj.name}.xml", backend=config.backend,
        alpha=obj.alpha, force_n=obj.push_force_n, down_force_n=obj.push_down_force_n, patches=N_PATCHES,
        episodes_per_batch=settings.episodes_per_batch,
        extra={"batches": settings.batches, "practice": config.practice, "response_s": config.response_s,
               "seed": config.seed, "ui": config.ui, "speed": config.speed, "pretrained": str(start),
               "update_epochs": settings.update_epochs, "learning_rate": settings.learning_rate,
               "keys": {key: d.name for key, d in KEY_DIRECTIONS.items()}},
    )
    backend, view = view_opener(config.ui, config.backend, scene, config.speed)
    writer = None
    recorder = None
    ended_by = "interrupted"
    try:
        writer = SessionWriter(config.out, info, config.session_id)
        echo(f"session {writer.session_id}: logs under {config.out}, sidecar {writer.sidecar_path}")
        if config.record:
            recorder = _open_recorder(writer, config.backend, obj.name, config.practice + settings.batches
                                      * settings.episodes_per_batch, config.timing)
        ended_by = _play(config, settings, backend, view, model, writer, recorder, echo)
    except KeyboardInterrupt:
        ended_by = "interrupted"
    finally:
        if recorder is not None:
            recorder.close()
        view.stop_keys()
        if ended_by == "window_closed":
            ended_by = "quit_key" if view.quit_requested else view.closed_as
        view.close()
        backend.close()
    questionnaire = None
    if config.ask and writer is not None and writer.episodes:
        echo(f"session {writer.session_id} ended ({ended_by.replace('_', ' ')}): {len(writer.episodes)} episodes")
        try:
            questionnaire = ask()
        except KeyboardInterrupt:
            questionnaire = None
    if writer is not None:
        writer.finish(ended_by, questionnaire)
        echo(f"saved {writer.config_path.parent.parent} (session {writer.session_id}) and {writer.sidecar_path}")
    return writer


def _open_recorder(writer: SessionWriter, backend: str, object_name: str, episodes: int, timing: Timing) -> Recorder:
    run = {"backends": [backend], "robot": "baxter", "timing": timing.to_json(),
           "candidate_sets": {object_name: [{"index": i} for i in range(episodes)]},
           "object_sources": [{"name": object_name}]}
    return Recorder(writer.recording_path, run)


class _SessionHooks(LoopHooks):
    """The keyboard session's side of a round and of Algorithm 1: the status text, the recording,
    the logs in the public format, the score, and stopping when the window closes."""

    def __init__(self, config: SessionConfig, backend: Backend, view: SessionView, writer: SessionWriter,
                 recorder: Recorder | None, echo: Callable[[str], None], batches: int, per_batch: int,
                 save: Callable[[int, int], None]) -> None:
        self.config, self.backend, self.view, self.writer, self.save = config, backend, view, writer, save
        self.recorder, self.echo = recorder, echo
        self.batches, self.per_batch = batches, per_batch
        self.score = Score()
        self.heading = ""
        self.recorded = 0
        self.adversary = KeyboardAdversary(
            view, config.response_s, prompt=lambda left: self.show(f"PUSH NOW: {math.ceil(left)} s left "
                                                                   "(no key = no push)"))

    def show(self, extra: str = "") -> None:
        lines = [self.heading, f"keys: {KEY_HELP}", self.score.text()]
        if extra:
            lines.append(extra)
        self.view.set_status("\n".join(lines), self.backend.object_pose()[0])

    # -- a round ----------------------------------------------------------------------------------

    def stopped(self) -> bool:
        return not self.view.is_open

    def grasping(self) -> None:
        self.adversary.waited_s = 0.0
        self.show("robot is grasping...")

    def lifted(self) -> None:
        self.echo(f"lifted: press {'/'.join(KEY_DIRECTIONS)} within {self.config.response_s:g} s")

    def pushing(self, direction: PushDirection) -> None:
        self.show(f"pushing {direction.name}...")

    def played(self, played: Round) -> None:
        if not played.attempt.lifted:
            self.show(f"grasp failed ({played.attempt.result.reason})")
        elif played.push is None:
            self.show("no push")
        else:
            self.show(HELD_TEXT if played.held else SNATCHED_TEXT)
        if self.recorder is not None:
            output = _task_output(self.backend.name, self.backend.scene.robot, played, self.recorded,
                                  self.config.timing)
            try:
                self.recorder.add(output)
            except Exception as exc:  # noqa: BLE001 - the recording is a by-product; the person's session goes on
                self.echo(f"recording stopped ({type(exc).__name__}: {exc}); the logs are unaffected")
                self.recorder = None
            self.recorded += 1

    def record_of(self, played: Round) -> dict:
        return {**played.attempt.record(), "push_reason": played.push_reason,
                "response_wait_s": round(self.adversary.waited_s, 3)}

    # -- Algorithm 1 --------------------------------------------------------------------------------

    def episode_started(self, batch: int, in_batch: int, episode: int) -> None:
        self.heading = (f"batch {batch}/{self.batches}, episode {in_batch + 1}/{self.per_batch} "
                        f"(episode {episode + 1} of {self.batches * self.per_batch})")

    def episode_finished(self, batch: int, played: Round) -> None:
        lifted = played.attempt.lifted
        self.writer.add_episode(played.episode, lifted, played.push, played.held,
                                {"batch": batch, **self.record_of(played)})
        self.score.attempts += 1
        self.score.lifts += lifted
        self.score.pushes += played.push is not None
        self.score.snatched += played.snatched

    def updating(self, batch: int) -> None:
        self.show("the robot is learning from this batch...")

    def batch_finished(self, batch: Batch) -> None:
        self.save(batch.number, batch.episodes_seen)
        if self.recorder is not None:
            self.recorder.log_batch(batch.number, batch.loss, rate(batch.lifted)["rate"])
        self.echo(f"batch {batch.number}/{self.batches}: {sum(batch.lifted)}/{len(batch.lifted)} lifted, "
                  f"loss {batch.loss:.3f}")


def _play(config: SessionConfig, settings: TrainSettings, backend: Backend, view: SessionView, model: GraspNet,
          writer: SessionWriter, recorder: Recorder | None, echo: Callable[[str], None]) -> str:
    """Practice and the batches; returns how the session ended ("finished" or "window_closed")."""
    protocol = Protocol(backend, config.timing)
    game = Game.single(protocol, writer.info.alpha)
    obj_name = backend.scene.obj.name
    checkpoints = writer.root / "sessions" / f"session_{writer.session_id}-checkpoints"

    def save(batch: int, episodes_seen: int) -> None:
        save_checkpoint(checkpoints / f"batch-{batch}.safetensors", model,
                        CheckpointInfo(obj_name, "human", backend.name, config.seed, episodes_seen))

    hooks = _SessionHooks(config, backend, view, writer, recorder, echo, settings.batches,
                          settings.episodes_per_batch, save)
    practice_rng = stream(config.seed, obj_name, "human-practice")
    greedy = GraspPolicy(model, backend.scene.camera)
    for index in range(config.practice):
        hooks.heading = f"PRACTICE {index + 1}/{config.practice} (the robot does not learn)"
        world = draw_world_state(practice_rng, False)
        played = play_round(protocol, greedy, hooks.adversary, world, practice_rng, practice_rng, writer.info.alpha,
                            training=False, episode=0, lift_index=index, hooks=hooks, trace=True)
        if played is None:
            return "window_closed"
        writer.add_practice({"attempt": index, "lifted": played.attempt.lifted,
                             "push": None if played.push is None else played.push.name, "held": played.held,
                             **hooks.record_of(played)})

    save(0, 0)
    loop = Algorithm1(game, model, make_optimizer(model, settings.learning_rate), hooks.adversary,
                      Streams.named(config.seed, obj_name, "human"),
                      (settings.episodes_per_batch,) * settings.batches, settings.update_epochs,
                      batch_update_seed(config.seed), trace=True,
                      # A person may start from any network, an untrained one too, whose best
                      # scores are no better than the rest: the keyboard session explores uniformly.
                      exploration_top_k=None)
    if loop.run(hooks) is None:
        return "window_closed"
    hooks.heading = "session over: answer the questions in the terminal"
    hooks.show()
    return "finished"


def _task_output(backend: str, robot: RobotModel, played: Round, index: int, timing: Timing) -> TaskOutput:
    """A round as the recorder takes a protocol suite's episode: its record, frames and image."""
    attempt, push = played.attempt, played.push
    choice = attempt.choice
    outcome = EpisodeRecord(
        {"x": choice.x, "y": choice.y, "theta": choice.theta, "z": attempt.result.grasp.z}, choice.angle_bin,
        attempt.lifted, attempt.result.reason,
        {} if push is None else {push.name: PushOutcome(bool(played.held), played.push_reason,
                                                        _force_of(push, attempt))})
    record = {"backend": backend, "object": played.object_name, "candidate": index, **outcome.to_json()}
    frames = attempt.result.trace
    track = pack(frames, [link.name for link in robot.links], timing) if frames else None
    return TaskOutput(record, track, attempt.image)


def _force_of(push: PushDirection, attempt: Attempt) -> float:
    trace = attempt.result.trace or []
    forces = [float(np.linalg.norm(f.force_n)) for f in trace if f.segment == f"push:{push.name}"]
    return max(forces, default=0.0)


# -- the command line ---------------------------------------------------------------------------


def add_session_options(parser: argparse.ArgumentParser, out: Path | None = None) -> None:
    """The options of a session's size, pace, start and output, shared by the keyboard session and
    the web study (benchmarks.web_study, whose sessions go to `out` by default); session_config reads them."""
    default = {f.name: f.default for f in fields(SessionConfig)} | ({"out": out} if out is not None else {})
    parser.add_argument("--batches", type=int, default=default["batches"],
                        help=f"B, batches of Algorithm 1 (default {default['batches']}, as in the study)")
    parser.add_argument("--episodes-per-batch", type=int, default=default["episodes_per_batch"],
                        help=f"M, episodes per batch (default {default['episodes_per_batch']}, as in the study)")
    parser.add_argument("--practice", type=int, default=default["practice"],
                        help="practice attempts first, from which the robot does not learn "
                             f"(default {default['practice']}, as in the study)")
    parser.add_argument("--response-s", type=float, default=default["response_s"],
                        help=f"seconds to press a key after a lift (default {default['response_s']:g})")
    parser.add_argument("--speed", type=float, default=default["speed"],
                        help=f"simulated seconds per second, 0: as fast as it goes (default {default['speed']:g})")
    parser.add_argument("--out", type=Path, default=default["out"],
                        help=f"folder of the session logs (default {default['out']})")
    parser.add_argument("--seed", type=non_negative_int, default=default["seed"],
                        help=f"seed of the world states, the robot's exploration and its updates "
                             f"(default {default['seed']})")
    parser.add_argument("--preset", default=default["preset"],
                        help=f"pretraining preset: {', '.join(PRESET_NAMES)} (default {default['preset']})")
    parser.add_argument("--pretrained", type=Path, metavar="FILE",
                        help="start from this grasp-network checkpoint (default: the cached pretraining of --preset)")
    parser.add_argument("--pretrain-cache", type=Path, metavar="DIR",
                        help="cache of pretrained networks (default: pretrained/ in $HAGBENCH_CACHE, else in "
                             "~/.cache/hagbench)")
    parser.add_argument("--no-rrd", action="store_true",
                        help="write no Rerun recording of the session (default: write sessions/session_N.rrd)")


def session_config(args: argparse.Namespace, **fixed) -> SessionConfig:
    """The SessionConfig of parsed options (add_session_options, with --backend and --object).

    Raises:
        UsageError: If --response-s is not a positive number.
    """
    if not (math.isfinite(args.response_s) and args.response_s > 0):
        raise UsageError(f"--response-s must be a positive number of seconds, got {args.response_s}")
    return SessionConfig(
        backend=args.backend, object_name=args.object_name, batches=args.batches,
        episodes_per_batch=args.episodes_per_batch, practice=args.practice, response_s=args.response_s,
        speed=args.speed, out=args.out, seed=args.seed, preset=args.preset, pretrained=args.pretrained,
        pretrain_cache=args.pretrain_cache, record=not args.no_rrd, **fixed)


def build_parser() -> argparse.ArgumentParser:
    """The session's options; every help text ends with the option's default (or says it is required)."""
    default = {f.name: f.default for f in fields(SessionConfig)}
    parser = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--backend", required=True, choices=BACKEND_NAMES, help="the engine (required)")
    parser.add_argument("--object", required=True, dest="object_name", metavar="O",
                        help=f"study object: {', '.join(STUDY_OBJECTS)} (required)")
    parser.add_argument("--ui", choices=UI_NAMES, default=default["ui"],
                        help="viewer: the engine's window; terminal: keys in the terminal, scene in Rerun "
                             f"(default {default['ui']})")
    parser.add_argument("--rerun-viewer", choices=RERUN_VIEWERS, default="web",
                        help="terminal UI's live view: web (served here, open it in a browser), native "
                             "(Rerun's desktop viewer; needs a GPU driver) (default web)")
    parser.add_argument("--web-port", type=int, default=WEB_PORT,
                        help=f"port of the web viewer (--rerun-viewer web) (default {WEB_PORT})")
    parser.add_argument("--grpc-port", type=int, default=GRPC_PORT,
                        help=f"port the live data is served on, or the desktop viewer listens on (default {GRPC_PORT})")
    parser.add_argument("--bind", default=LIVE_VIEW_BIND, metavar="ADDRESS",
                        help="IP address the terminal UI's live view listens on: 127.0.0.1 this machine only "
                             f"(reach it from elsewhere through ssh -L), 0.0.0.0 every interface (default "
                             f"{LIVE_VIEW_BIND})")
    add_session_options(parser)
    # The switch's name before it took benchmarks.run's: old command lines keep working.
    parser.add_argument("--no-recording", action="store_true", dest="no_rrd", help=argparse.SUPPRESS)
    parser.add_argument("--no-questions", action="store_true",
                        help="skip the end-of-session questions (default: ask them)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: Sequence[str] | None) -> None:
    args = build_parser().parse_args(argv)
    bind = bind_address(args.bind)
    config = session_config(args, ui=args.ui, ask=not args.no_questions)
    run_session(config, view_opener=functools.partial(open_view, rerun_viewer=args.rerun_viewer,
                                                      web_port=args.web_port, grpc_port=args.grpc_port, bind=bind))


if __name__ == "__main__":
    sys.exit(main())
