"""One episode of the grasp game, written once: the world state, the robot's attempt, the
adversary's push, the target, and the test protocol built from them.

Every learning loop of the project (pretraining, Algorithm 1 in benchmarks.learning.algorithm, the keyboard
session, the multi-object experiment) and the validation and test protocols play their
episodes through these functions, so an episode means the same thing everywhere.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from adversaries.base import Adversary, PostLiftObservation
from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import EpisodeResult, Protocol, grasp_height
from backends.protocol.pushes import DIRECTION_BY_NAME, PUSH_DIRECTIONS, PushDirection
from backends.world.scene import resting_pose
from benchmarks.plumbing.outcome_store import OutcomeStore, StoredOutcome
from benchmarks.plumbing.records import EpisodeLog, EpisodeRecord, PushOutcome
from grasp_net.model import GraspNet
from grasp_net.patches import PatchSet
from grasp_net.policy import GraspChoice, GraspPolicy
from grasp_net.train import grasp_target
from objects.catalog import PushMagnitudes
from objects.support.seeds import stream

POSE_NOISE_M = 0.01
"""Half-width of the uniform noise on the object's x and y at its fixed pose (study: one pose)."""

POSE_NOISE_YAW_RAD = math.radians(10.0)
"""Half-width of the uniform noise on its yaw at the fixed pose."""

RANDOM_POSE_RANGE_M = 0.08
"""Half-width of the square of random positions (--random-pose); the camera sees about 0.147 m
either side of the table centre, so the object stays in view."""


@dataclass(frozen=True)
class WorldState:
    """Where the object rests at the start of an episode: table (x, y) in metres, yaw in radians."""

    x: float
    y: float
    yaw: float

    def to_json(self) -> dict:
        return {"x": round(self.x, 6), "y": round(self.y, 6), "yaw": round(self.yaw, 6)}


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


@dataclass(frozen=True)
class Game:
    """The engines one run plays on: one protocol per object, and the name its streams carry.

    Attributes:
        protocols: One protocol per object, by object name.
        scope: Part of every stream's name: the object's name for a one-object run,
            "multi-object" for the multi-object experiment.
        alphas: Weight of the adversary's reward per object.
        magnitudes: Push magnitudes per object; an object not named has its study magnitudes.
        outcomes: Where evaluate() keeps and looks up the outcomes of episodes pushed in every
            direction, and the training loop those of its rounds (benchmarks.plumbing.outcome_store);
            None simulates every episode.
    """

    protocols: Mapping[str, Protocol]
    scope: str
    alphas: Mapping[str, float]
    magnitudes: Mapping[str, PushMagnitudes] = field(default_factory=dict)
    outcomes: OutcomeStore | None = None

    @classmethod
    def single(cls, protocol: Protocol, alpha: float | None = None,
               magnitudes: PushMagnitudes | None = None, outcomes: OutcomeStore | None = None) -> Game:
        """A one-object game; alpha defaults to the object's study value, the push magnitudes to
        the object's study magnitudes."""
        obj = protocol.backend.scene.obj
        return cls({obj.name: protocol}, obj.name, {obj.name: obj.alpha if alpha is None else float(alpha)},
                   {} if magnitudes is None else {obj.name: magnitudes}, outcomes)

    def magnitudes_of(self, name: str) -> PushMagnitudes:
        """The push magnitudes of object `name`: the game's, else the object's study magnitudes."""
        if name in self.magnitudes:
            return self.magnitudes[name]
        obj = self.protocols[name].backend.scene.obj
        return obj.study_magnitudes

    @property
    def backend_name(self) -> str:
        """The engine every protocol of the game runs in."""
        return next(iter(self.protocols.values())).backend.name

    def pick(self, rng: np.random.Generator) -> str:
        """The object of the next episode: drawn uniformly from `rng` when there are several
        (a one-object game draws nothing)."""
        names = list(self.protocols)
        return names[0] if len(names) == 1 else names[int(rng.integers(len(names)))]

    def close(self) -> None:
        for protocol in self.protocols.values():
            protocol.backend.close()


@dataclass
class Attempt:
    """One executed grasp: what the policy saw and chose, and what the engine did with it."""

    world: WorldState
    image: np.ndarray
    candidates: PatchSet
    choice: GraspChoice
    result: EpisodeResult
    error: str = ""
    lifted_quaternion: np.ndarray | None = None
    """The object's orientation right after a lift (its position is result.lifted_position)."""

    @property
    def lifted(self) -> bool:
        return self.result.success

    def record(self) -> dict:
        choice = self.choice
        outcome = EpisodeRecord({"x": round(choice.x, 6), "y": round(choice.y, 6), "theta": round(choice.theta, 6)},
                                choice.angle_bin, self.lifted, self.result.reason, error=self.error)
        return {
            "world": self.world.to_json(),
            "patch": choice.patch_index,
            "explored": choice.explored,
            "predicted": round(float(choice.scores[choice.patch_index, choice.angle_bin]), 5),
            **outcome.to_json(),
        }


def attempt_grasp(
    protocol: Protocol,
    policy: GraspPolicy,
    world: WorldState,
    rng: np.random.Generator,
    training: bool,
    episode: int = 0,
    trace: bool = False,
) -> Attempt:
    """Place the object, take the picture with the arm parked, choose a grasp, and execute it.

    An engine failure during the grasp is an outcome (a failed, sim_unstable grasp), as in the
    protocol suite, not a crash of the run.

    Args:
        protocol: The engine's protocol.
        policy: Chooses the grasp from the picture.
        world: Where the object rests.
        rng: The policy's randomness (candidate patches, exploration).
        training: Explore epsilon-greedily (else greedy).
        episode: The episode's index, for the exploration schedule.
        trace: Keep the grasp's frames (result.trace) for a recording.
    """
    return execute(protocol, choose_grasp(protocol, policy, world, rng, training, episode), trace)


@dataclass
class View:
    """What the robot sees before it chooses: where the object rests, the picture, the candidates."""

    world: WorldState
    position: np.ndarray
    quaternion: np.ndarray
    image: np.ndarray
    candidates: PatchSet
    grasp_z: float


def look(protocol: Protocol, policy: GraspPolicy, world: WorldState, rng: np.random.Generator) -> View:
    """Place the object, take the picture with the arm parked, and sample the candidate patches."""
    backend = protocol.backend
    scene = backend.scene
    position, quaternion = resting_pose(scene.obj, (world.x, world.y), world.yaw)
    backend.place_object(position, quaternion)
    image = protocol.take_picture()
    return View(world, np.asarray(position, dtype=float), np.asarray(quaternion, dtype=float), image,
                policy.candidates(image, rng), grasp_height(scene.robot))


@dataclass
class ChosenGrasp:
    """The first half of an attempt: what the robot saw, and the grasp it chose."""

    view: View
    choice: GraspChoice

    @property
    def grasp(self) -> Grasp:
        return Grasp(self.choice.x, self.choice.y, self.choice.theta, self.view.grasp_z)

    def attempt(self, result: EpisodeResult, error: str = "", lifted_quaternion: np.ndarray | None = None) -> Attempt:
        return Attempt(self.view.world, self.view.image, self.view.candidates, self.choice, result, error,
                       lifted_quaternion)

    def stored_attempt(self, stored: StoredOutcome) -> Attempt:
        """The attempt as the store kept it (stored.serves_grasp): its outcome and lift pose."""
        result = EpisodeResult(self.grasp, stored.lifted, stored.reason)
        if stored.lifted_pose is None:
            return self.attempt(result, stored.error)
        position, quaternion = (np.array(part, dtype=float) for part in stored.lifted_pose)
        result.lifted_position = position
        return self.attempt(result, stored.error, quaternion)


def choose_grasp(protocol: Protocol, policy: GraspPolicy, world: WorldState, rng: np.random.Generator,
                 training: bool, episode: int = 0) -> ChosenGrasp:
    """Look (place the object, take the picture, sample the candidates) and let the policy choose
    (attempt_grasp's arguments); nothing is executed yet."""
    view = look(protocol, policy, world, rng)
    return ChosenGrasp(view, policy.decide(view.candidates, rng, training=training, episode=episode,
                                           z_m=view.grasp_z))


def execute(protocol: Protocol, chosen: ChosenGrasp, trace: bool = False) -> Attempt:
    """Execute a chosen grasp (an engine failure is a failed, sim_unstable grasp)."""
    try:
        result = protocol.grasp(chosen.grasp, trace=trace)
        error = ""
    except Exception as exc:  # noqa: BLE001 - an engine failure is an outcome, not a crash
        result, error = EpisodeResult(chosen.grasp, False, "sim_unstable"), f"{type(exc).__name__}: {exc}"
    quaternion = np.array(protocol.backend.object_pose()[1], dtype=float) if result.success else None
    return chosen.attempt(result, error, quaternion)


def push_lifted(protocol: Protocol, attempt: Attempt, direction: PushDirection,
                magnitudes: PushMagnitudes | None = None) -> tuple[bool, str]:
    """Push a lifted object once, from its saved post-lift state; returns (held, reason). An
    engine failure counts as a drop. magnitudes: None pushes with the object's study magnitude."""
    try:
        outcome = protocol.push(attempt.result, direction, None if magnitudes is None else magnitudes.of(direction))
    except Exception as exc:  # noqa: BLE001 - an engine failure is an outcome, not a crash
        return False, f"sim_unstable ({type(exc).__name__}: {exc})"
    return outcome.held, outcome.reason


def post_lift_observation(protocol: Protocol, attempt: Attempt, lift_index: int) -> PostLiftObservation:
    """What the adversary sees after a successful lift."""
    return PostLiftObservation(
        image=attempt.image,
        object_position=np.asarray(attempt.result.lifted_position, dtype=float),
        object_quaternion=np.asarray(attempt.lifted_quaternion, dtype=float),
        grasp_xy=(attempt.choice.x, attempt.choice.y),
        grasp_theta=attempt.choice.theta,
        lift_index=lift_index,
        object_name=protocol.backend.scene.obj.name,
    )


# -- a round against an adversary ---------------------------------------------------------------


class RoundHooks:
    """What a live round shows, and whether it should stop; every method is a no-op by default.

    The keyboard session overrides these to draw its status text and to stop when the person
    closes the window; the batch runs use the defaults.
    """

    def stopped(self) -> bool:
        """True once the round (and the session) should end; checked after each phase."""
        return False

    def grasping(self) -> None:
        """The robot is about to grasp."""

    def lifted(self) -> None:
        """The object is up; the adversary is about to choose."""

    def pushing(self, direction: PushDirection) -> None:
        """The adversary's push is about to act."""

    def played(self, played: Round) -> None:
        """The round is over (its target computed)."""


NO_HOOKS = RoundHooks()


@dataclass
class Round:
    """One episode of the game: the robot's attempt, the adversary's push and the robot's target.

    Attributes:
        episode: The episode's index in its loop.
        object_name: The object grasped.
        attempt: The grasp.
        push: The adversary's push, or None (no lift, or no push).
        held: Whether the robot held on against the push (None without a push).
        push_reason: Why the pushed object was judged dropped ("" if held).
        target: The network's target r = R_R - alpha * R_H (0, 1 or 1 - alpha).
        diagnostics: What the adversary estimated before choosing (Adversary.diagnostics).
        wall_s: Wall-clock seconds the round took.
        stored: The grasp and the push came from the outcome store; nothing was simulated.
    """

    episode: int
    object_name: str
    attempt: Attempt
    push: PushDirection | None = None
    held: bool | None = None
    push_reason: str = ""
    target: float = 0.0
    diagnostics: dict = field(default_factory=dict)
    wall_s: float = 0.0
    stored: bool = False

    @property
    def snatched(self) -> bool:
        return self.attempt.lifted and self.held is False

    def record(self) -> dict:
        """The round as an episodes.jsonl record (the caller adds phase, batch and the like)."""
        return {**self.attempt.record(), "push": None if self.push is None else self.push.name,
                "held": self.held, "push_reason": self.push_reason, "target": self.target,
                **self.diagnostics, **({"stored": True} if self.stored else {}), "wall_s": round(self.wall_s, 4)}


def play_round(
    protocol: Protocol,
    policy: GraspPolicy,
    opponent: Adversary,
    world: WorldState,
    policy_rng: np.random.Generator,
    adversary_rng: np.random.Generator,
    alpha: float,
    training: bool,
    episode: int,
    lift_index: int,
    hooks: RoundHooks = NO_HOOKS,
    trace: bool = False,
    magnitudes: PushMagnitudes | None = None,
    store: OutcomeStore | None = None,
) -> Round | None:
    """The robot grasps; if it lifted the object, the adversary may push once and learns from it.

    Args:
        protocol: The engine's protocol for the episode's object.
        policy: The robot.
        opponent: The adversary.
        world: Where the object rests.
        policy_rng: The robot's randomness.
        adversary_rng: The adversary's randomness.
        alpha: Weight of the adversary's reward in the target.
        training: Explore (training) or act greedily.
        episode: Index for the exploration schedule.
        lift_index: Successful lifts before this one (what the adversary's observation says).
        hooks: What a live round shows; `hooks.stopped()` ends it early.
        trace: Keep the grasp's and push's frames for a recording.
        magnitudes: The push magnitudes; None takes the object's study magnitudes.
        store: Where the round's grasp and push outcomes are looked up and kept
            (benchmarks.plumbing.outcome_store); None (and any traced round) simulates them.

    Returns:
        The round, or None if the hooks stopped it before it finished.
    """
    started = time.perf_counter()
    hooks.grasping()
    chosen = choose_grasp(protocol, policy, world, policy_rng, training=training, episode=episode)
    return play_chosen(protocol, chosen, opponent, adversary_rng, alpha, episode, lift_index, hooks, trace,
                       magnitudes, started, store)


def play_chosen(
    protocol: Protocol,
    chosen: ChosenGrasp,
    opponent: Adversary,
    adversary_rng: np.random.Generator,
    alpha: float,
    episode: int,
    lift_index: int,
    hooks: RoundHooks = NO_HOOKS,
    trace: bool = False,
    magnitudes: PushMagnitudes | None = None,
    started: float | None = None,
    store: OutcomeStore | None = None,
) -> Round | None:
    """The rest of play_round once the grasp is chosen (by a policy, or by an agent of its own):
    execute it; if it lifted the object, the adversary may push once and learns from it.

    With a store, a grasp already there is not executed and a push already there is not
    simulated; a push that is not there yet is, from the grasp executed again (the engines are
    deterministic: it lifts as the stored one did), and is added.

    Args:
        chosen: The grasp and what the robot saw (choose_grasp, or look plus a choice).
        started: When the round began (perf_counter), for its wall_s; None: now.
        The others: as play_round's.
    """
    started = time.perf_counter() if started is None else started
    key = entry = None
    if store is not None and not trace:
        key = store.key(protocol, chosen.view.position, chosen.view.quaternion, chosen.grasp,
                        protocol.backend.scene.obj.study_magnitudes if magnitudes is None else magnitudes)
        entry = store.get(key)
    simulated = entry is None or not entry.serves_grasp
    if simulated:
        attempt = execute(protocol, chosen, trace)
        # An entry from before the lift pose was kept still holds good pushes: keep them.
        entry = _entry(attempt, {} if entry is None else dict(entry.pushes))
    else:
        attempt = chosen.stored_attempt(entry)
    if hooks.stopped():
        return None
    played = Round(episode, protocol.backend.scene.obj.name, attempt)
    if attempt.lifted:
        observation = post_lift_observation(protocol, attempt, lift_index)
        played.diagnostics = opponent.diagnostics(observation)
        hooks.lifted()
        played.push = opponent.choose(observation, adversary_rng)
        if hooks.stopped():
            return None
        if played.push is not None:
            hooks.pushing(played.push)
            if played.push.name in entry.pushes:
                played.held, played.push_reason = entry.pushes[played.push.name]
            else:
                pushed_from = attempt if simulated else _executed_again(protocol, chosen)
                played.held, played.push_reason = push_lifted(protocol, pushed_from, played.push, magnitudes)
                entry = entry.with_pushes({played.push.name: (played.held, played.push_reason)})
                simulated = True
            opponent.learn(observation, played.push, not played.held)
            if hooks.stopped():
                return None
    if key is not None and simulated:
        store.put(key, entry)
    played.stored = not simulated
    played.target = grasp_target(attempt.lifted, played.snatched, alpha)
    played.wall_s = time.perf_counter() - started
    hooks.played(played)
    return played


def _executed_again(protocol: Protocol, chosen: ChosenGrasp) -> Attempt:
    """A stored lifted grasp executed again, to push it in a direction the store does not hold."""
    attempt = execute(protocol, chosen)
    if not attempt.lifted:
        raise RuntimeError(f"a grasp the outcome store holds as lifted did not lift again ({attempt.result.reason} "
                           f"{attempt.error}): the engine gave another outcome for the same inputs")
    return attempt


def _entry(attempt: Attempt, pushes: dict[str, tuple[bool, str]]) -> StoredOutcome:
    """What the outcome store keeps of an executed attempt and its pushes so far."""
    pose = None
    if attempt.lifted:
        pose = (tuple(float(v) for v in attempt.result.lifted_position),
                tuple(float(v) for v in attempt.lifted_quaternion))
    return StoredOutcome(attempt.lifted, attempt.result.reason, attempt.error, pushes, pose)


# -- the test protocol ------------------------------------------------------------------------------


@dataclass(frozen=True)
class TestOutcome:
    """Per test episode: the object, success before the push and after it.

    Attributes:
        objects: The episode's object.
        before: The grasp lifted the object.
        after: It was still held after the episode's one uniformly random push (the study's
            measure); a failed grasp fails both.
        after_expected: With every_direction, the share of the six pushes it held, each from the
            saved post-lift state: the exact expectation of `after` over the random direction
            (0 for a failed grasp); else None.
        held_by_direction: With every_direction, each direction's outcome for a lifted grasp
            (None for a failed one).
    """

    objects: list[str]
    before: list[bool]
    after: list[bool]
    after_expected: list[float] | None = None
    held_by_direction: list[dict[str, bool] | None] | None = None


def _pushed(protocol: Protocol, chosen: ChosenGrasp, directions: tuple[PushDirection, ...], magnitudes: PushMagnitudes,
            store: OutcomeStore | None) -> tuple[Attempt, dict[str, tuple[bool, str]], bool]:
    """Execute a chosen grasp and, if it lifted, push it in each of `directions` from its saved
    post-lift state: (attempt, (held, reason) by direction, whether it came from the store).
    With a store (only for all six directions), an episode already there is not simulated."""
    key = None if store is None else store.key(protocol, chosen.view.position, chosen.view.quaternion,
                                               chosen.grasp, magnitudes)
    stored = None if key is None else store.get(key)
    if stored is not None and stored.complete:
        return chosen.stored_attempt(stored), dict(stored.pushes), True
    attempt = execute(protocol, chosen)
    outcomes = {d.name: push_lifted(protocol, attempt, d, magnitudes) for d in directions} if attempt.lifted else {}
    if key is not None:
        store.put(key, _entry(attempt, outcomes))
    return attempt, outcomes, False


def evaluate(
    game: Game,
    model: GraspNet,
    seed: int,
    purpose: str,
    episodes: int,
    random_pose: bool,
    log: EpisodeLog | None = None,
    extra: dict | None = None,
    every_direction: bool = False,
) -> TestOutcome:
    """Greedy episodes, each followed by one uniform random push: the validation and test protocol.

    Episode i draws its object (in a game of several), its world state, its candidate patches
    and its push from stream(seed, game.scope, purpose, i), so every model evaluated with the
    same seed and purpose faces the same episodes. A failed grasp fails both counts. With
    every_direction, each lifted grasp is pushed in all six directions from its saved post-lift
    state (a push's outcome does not depend on what ran before it), and the random push's
    outcome is the one of its direction among them; such an episode already in game.outcomes is
    not simulated again (its record says "stored": true).
    """
    policies = {name: GraspPolicy(model, p.backend.scene.camera) for name, p in game.protocols.items()}
    several = len(game.protocols) > 1
    objects, before, after, expected, by_direction = [], [], [], [], []
    for index in range(episodes):
        started = time.perf_counter()
        rng = stream(seed, game.scope, purpose, index)
        name = game.pick(rng)
        protocol = game.protocols[name]
        magnitudes = game.magnitudes_of(name)
        chosen = choose_grasp(protocol, policies[name], draw_world_state(rng, random_pose), rng, training=False)
        direction = PUSH_DIRECTIONS[int(rng.integers(len(PUSH_DIRECTIONS)))]
        attempt, outcomes, stored = _pushed(protocol, chosen, PUSH_DIRECTIONS if every_direction else (direction,),
                                            magnitudes, game.outcomes if every_direction else None)
        held, reason = outcomes.get(direction.name, (False, ""))
        objects.append(name)
        before.append(attempt.lifted)
        after.append(attempt.lifted and held)
        if every_direction:
            six = {d: kept for d, (kept, _) in outcomes.items()} if attempt.lifted else None
            by_direction.append(six)
            expected.append(sum(six.values()) / len(six) if six else 0.0)
        if log is not None:
            record = {"phase": purpose, "episode": index, **({"object": name} if several else {}),
                      **(extra or {}), **attempt.record()}
            record.update(push=direction.name if attempt.lifted else None, held=held if attempt.lifted else None,
                          push_reason=reason, force_n=magnitudes.of(direction) if attempt.lifted else None)
            if every_direction:
                record["pushes"] = None if not attempt.lifted else {
                    d: PushOutcome(kept, why, magnitudes.of(DIRECTION_BY_NAME[d])).to_json()
                    for d, (kept, why) in outcomes.items()}
                record["held_expected"] = round(expected[-1], 6)
            if stored:
                record["stored"] = True
            record["wall_s"] = round(time.perf_counter() - started, 4)
            log.append(record)
    if not every_direction:
        return TestOutcome(objects, before, after)
    return TestOutcome(objects, before, after, expected, by_direction)
