"""Algorithm 1 of the study, written once: B batches of M episodes against an adversary.

Each episode draws a world state (and, in a game of several objects, the object), lets the
policy choose a grasp epsilon-greedily, executes it, lets the adversary push once if the object
was lifted, and records the target r = R_R - alpha * R_H. After each batch the network is
updated on everything recorded so far. What differs between the train suite, the keyboard
session and the multi-object experiment (the live view, the episode log, checkpoints, the
stopping of a closed window) goes through `LoopHooks`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from adversaries.base import Adversary
from benchmarks.learning.episodes import Game, Round, RoundHooks, draw_world_state, play_round
from grasp_net.model import GRASP_CONFIG, GraspNet
from grasp_net.policy import SESSION_TOP_K, EpsilonSchedule, GraspPolicy
from grasp_net.train import RMSProp, TrainingRecord, grasp_record, update
from objects.support.seeds import derived_seed, stream


@dataclass(frozen=True)
class Streams:
    """The loop's three random streams: world states (and objects), the policy, the adversary."""

    world: np.random.Generator
    policy: np.random.Generator
    adversary: np.random.Generator

    @classmethod
    def named(cls, seed: int, scope: str, prefix: str) -> Streams:
        """stream(seed, scope, "<prefix>-world"), "-policy" and "-adversary"."""
        return cls(*(stream(seed, scope, f"{prefix}-{part}") for part in ("world", "policy", "adversary")))


@dataclass(frozen=True)
class Batch:
    """One finished batch: its rounds and the update that followed it.

    Attributes:
        number: 1-based batch number.
        rounds: The batch's episodes.
        episodes_seen: Episodes played so far, this batch's included.
        loss: Training loss of the update after the batch.
    """

    number: int
    rounds: list[Round]
    episodes_seen: int
    loss: float

    @property
    def lifted(self) -> list[bool]:
        return [r.attempt.lifted for r in self.rounds]

    @property
    def pushes(self) -> int:
        return sum(r.push is not None for r in self.rounds)

    @property
    def snatches(self) -> int:
        return sum(r.snatched for r in self.rounds)

    @property
    def mean_target(self) -> float:
        return round(sum(r.target for r in self.rounds) / len(self.rounds), 4)


class LoopHooks(RoundHooks):
    """RoundHooks plus what a loop does around its episodes and batches (no-ops by default)."""

    def episode_started(self, batch: int, in_batch: int, episode: int) -> None:
        """Episode `episode` (0-based overall; `in_batch` within batch `batch`) is about to start."""

    def episode_finished(self, batch: int, played: Round) -> None:
        """An episode of batch `batch` is over and recorded for the update."""

    def updating(self, batch: int) -> None:
        """The network is about to be updated after batch `batch`."""

    def batch_finished(self, batch: Batch) -> None:
        """Batch `batch.number` is over and the network updated (save a checkpoint here)."""


def batch_update_seed(seed: int) -> Callable[[int, int], int]:
    """The update after batch k draws from derived_seed(seed, k) (the study's batches)."""
    return lambda batch, episodes_seen: derived_seed(seed, batch)


@dataclass
class Algorithm1:
    """The loop's inputs.

    Attributes:
        game: The engines and objects it plays on.
        model: The grasp network being trained (updated in place).
        optimizer: Its optimizer.
        opponent: The adversary.
        streams: Its random streams.
        batch_sizes: M of each batch, in order (the study: B batches of M).
        update_epochs: Passes over all records so far at each update.
        update_seed: The seed of the update after a batch, from (batch number, episodes seen).
        random_pose: Draw random poses instead of the fixed pose plus noise.
        trace: Keep each round's frames, for a recording.
        exploration_top_k: An exploratory draw picks among this many best-scored alternatives to
            the arg-max (grasp_net.policy); None: uniformly from the whole matrix.
        records: The training records so far (the loop appends to it).
    """

    game: Game
    model: GraspNet
    optimizer: RMSProp
    opponent: Adversary
    streams: Streams
    batch_sizes: Sequence[int]
    update_epochs: int
    update_seed: Callable[[int, int], int]
    random_pose: bool = False
    trace: bool = False
    exploration_top_k: int | None = SESSION_TOP_K
    records: list[TrainingRecord] = field(default_factory=list)

    @property
    def schedule(self) -> EpsilonSchedule:
        """Exploration over the loop's episodes, shared by every object's policy."""
        return EpsilonSchedule(decay_episodes=sum(self.batch_sizes), top_k=self.exploration_top_k)

    def policies(self) -> dict[str, GraspPolicy]:
        """One policy per object, sharing the network and the exploration schedule."""
        return {name: GraspPolicy(self.model, p.backend.scene.camera, self.schedule)
                for name, p in self.game.protocols.items()}

    def run(self, hooks: LoopHooks | None = None) -> list[Batch] | None:
        """Play every batch and update after each.

        Returns:
            The batches, or None if `hooks.stopped()` ended the loop (the unfinished episode is
            dropped; what the hooks saved before it stays).
        """
        hooks = hooks or LoopHooks()
        game, streams = self.game, self.streams
        policies = self.policies()
        batches: list[Batch] = []
        episode = lifts = 0
        for number, size in enumerate(self.batch_sizes, start=1):
            rounds = []
            for in_batch in range(size):
                hooks.episode_started(number, in_batch, episode)
                name = game.pick(streams.world)
                world = draw_world_state(streams.world, self.random_pose)
                played = play_round(game.protocols[name], policies[name], self.opponent, world, streams.policy,
                                    streams.adversary, game.alphas[name], training=True, episode=episode,
                                    lift_index=lifts, hooks=hooks, trace=self.trace,
                                    magnitudes=game.magnitudes_of(name), store=game.outcomes)
                if played is None:
                    return None
                self.records.append(grasp_record(played.attempt.candidates, played.attempt.choice, played.target))
                lifts += played.attempt.lifted
                rounds.append(played)
                hooks.episode_finished(number, played)
                episode += 1
            hooks.updating(number)
            loss = update(self.model, self.optimizer, self.records, GRASP_CONFIG.n_outputs,
                          seed=self.update_seed(number, episode), epochs=self.update_epochs)
            batches.append(Batch(number, rounds, episode, loss))
            hooks.batch_finished(batches[-1])
        return batches
