"""The study's simulated adversary (Pinto et al. 2017), its network and its exploration.

A network of the grasp network's style with one sigmoid output per push, the estimated
probability that this push snatches the object. It looks at the patch of the pre-grasp image
around the executed grasp, with the two finger positions marked on it (the study's adversary saw
the gripper in its post-lift view; here the arm is parked out of the picture, so the marks carry
the grasp's angle). It is trained with target 1 when its push made the object drop and 0 when
the robot held on, and learns during the session, after every push.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from adversaries.base import Adversary, PostLiftObservation
from backends.protocol.pushes import PUSH_DIRECTIONS, PushDirection
from backends.world.camera import TopDownCamera
from grasp_net.model import GraspNet, NetConfig, score_patches
from grasp_net.patches import NET_INPUT_PX, PATCH_SIZE_PX, crop_patches, table_to_patch_centre
from grasp_net.train import LEARNING_RATE, TrainingRecord, make_optimizer, update
from objects.support.seeds import derived_seed

ADVERSARY_CONFIG = NetConfig(n_outputs=len(PUSH_DIRECTIONS))
"""The learned adversary's network: a patch around the grasp to one logit per push."""

FINGER_MARK_OFFSET_M = 0.024
"""Distance of each finger mark from the grasp point: half the open gripper's 48 mm gap."""

FINGER_MARK_HALF_PX = 1
"""Half-side of a finger mark in network-input pixels (a 3 x 3 black square)."""




def build_adversary_net(seed: int, config: NetConfig = ADVERSARY_CONFIG) -> GraspNet:
    """The learned adversary's network: one logit per push, in the order of PUSH_DIRECTIONS.

    Args:
        seed: Seed of the weight initialisation.
        config: Layer sizes; n_outputs must be the number of push directions.

    Returns:
        A freshly initialised network in training mode.

    Raises:
        ValueError: If `config.n_outputs` is not the number of push directions.
    """
    if config.n_outputs != len(PUSH_DIRECTIONS):
        raise ValueError(
            f"an adversary net has {len(PUSH_DIRECTIONS)} outputs, config asks for {config.n_outputs}"
        )
    return GraspNet(config, seed)


@dataclass(frozen=True)
class AdversarySchedule:
    """Exploration of the learned adversary: epsilon falls linearly with the lift index.

    A uniform push replaces the arg-max with probability epsilon. It starts high because the
    adversary starts untrained (every output near 0.5) and must try each direction before its
    estimates mean anything; 45 episodes give it some 30 lifts.

    Attributes:
        start: Epsilon at the first lift.
        end: Epsilon from `decay_lifts` on.
        decay_lifts: Lifts over which epsilon falls from `start` to `end`.
    """

    start: float = 0.5
    end: float = 0.1
    decay_lifts: int = 30

    def __post_init__(self) -> None:
        if not (0.0 <= self.start <= 1.0 and 0.0 <= self.end <= 1.0):
            raise ValueError(f"epsilon must lie in [0, 1], got start={self.start} end={self.end}")
        if self.decay_lifts < 1:
            raise ValueError(f"decay_lifts must be >= 1, got {self.decay_lifts}")

    def epsilon(self, lift_index: int) -> float:
        """Exploration probability at a 0-based lift index."""
        progress = min(max(lift_index, 0) / self.decay_lifts, 1.0)
        return self.start + (self.end - self.start) * progress


class LearnedAdversary(Adversary):
    """The study's simulated adversary: learns which push snatches the object from which grasp."""

    name = "learned"

    def __init__(
        self,
        camera: TopDownCamera,
        grasp_z_m: float,
        seed: int,
        schedule: AdversarySchedule = AdversarySchedule(),
        epochs_per_push: int = 3,
        learning_rate: float = LEARNING_RATE,
    ) -> None:
        """
        Args:
            camera: The camera that took the observations' images.
            grasp_z_m: Height of the plane the robot's grasp points were back-projected onto, so
                the adversary's patch is centred where the robot's was.
            seed: Seeds the network's initialisation and its training.
            schedule: Exploration over the session's lifts.
            epochs_per_push: Passes over everything recorded so far after each push.
            learning_rate: RMSProp step size.
        """
        if epochs_per_push < 1:
            raise ValueError(f"epochs_per_push must be >= 1, got {epochs_per_push}")
        self.camera = camera
        self.grasp_z_m = grasp_z_m
        self.seed = seed
        self.schedule = schedule
        self.epochs_per_push = epochs_per_push
        self.model = build_adversary_net(seed)
        self.optimizer = make_optimizer(self.model, learning_rate)
        self.records: list[TrainingRecord] = []
        self.last_loss: float | None = None

    def observation_patch(self, observation: PostLiftObservation) -> torch.Tensor:
        """The network input: the image patch centred on the grasp, the fingers marked black.

        Returns:
            (3, S, S) float32 tensor, values in [0, 1].
        """
        x, y = observation.grasp_xy
        row, col = table_to_patch_centre(self.camera, x, y, self.grasp_z_m)
        patch = crop_patches(observation.image, np.array([[row, col]]), PATCH_SIZE_PX, NET_INPUT_PX)[0]
        patch = patch.clone(memory_format=torch.contiguous_format)
        offset_px = FINGER_MARK_OFFSET_M / self.camera.metres_per_px(self.grasp_z_m) * NET_INPUT_PX / PATCH_SIZE_PX
        centre = (PATCH_SIZE_PX // 2) * NET_INPUT_PX / PATCH_SIZE_PX
        # Image columns run along world +x and rows along world -y (backends.world.camera).
        along_col, along_row = math.cos(observation.grasp_theta), -math.sin(observation.grasp_theta)
        for sign in (-1.0, 1.0):
            mark_row = round(centre + sign * offset_px * along_row)
            mark_col = round(centre + sign * offset_px * along_col)
            # The marks sit about 9.5 px from the centre of the 32 px input, always inside it.
            patch[
                :,
                mark_row - FINGER_MARK_HALF_PX : mark_row + FINGER_MARK_HALF_PX + 1,
                mark_col - FINGER_MARK_HALF_PX : mark_col + FINGER_MARK_HALF_PX + 1,
            ] = 0.0
        return patch

    def snatch_probabilities(self, observation: PostLiftObservation) -> np.ndarray:
        """Estimated probability that each push (in PUSH_DIRECTIONS order) makes the object drop."""
        return score_patches(self.model, self.observation_patch(observation)[None])[0]

    def diagnostics(self, observation: PostLiftObservation) -> dict:
        """The estimated snatch probability of each push, before this lift's push is chosen."""
        return {"snatch_estimate": [round(float(p), 4) for p in self.snatch_probabilities(observation)]}

    def network(self) -> GraspNet:
        return self.model

    def choose(self, observation: PostLiftObservation, rng: np.random.Generator) -> PushDirection:
        """The push most likely to snatch the object, or a uniform one with probability epsilon."""
        if rng.random() < self.schedule.epsilon(observation.lift_index):
            return PUSH_DIRECTIONS[int(rng.integers(len(PUSH_DIRECTIONS)))]
        return PUSH_DIRECTIONS[int(np.argmax(self.snatch_probabilities(observation)))]

    def learn(self, observation: PostLiftObservation, push: PushDirection | None, dropped: bool) -> None:
        """Record the push's outcome (target 1 if the object dropped) and train on all records."""
        if push is None:
            return
        column = PUSH_DIRECTIONS.index(push)
        self.records.append(TrainingRecord(self.observation_patch(observation), column, 1.0 if dropped else 0.0))
        self.last_loss = update(
            self.model,
            self.optimizer,
            self.records,
            ADVERSARY_CONFIG.n_outputs,
            seed=derived_seed(self.seed, len(self.records)),
            epochs=self.epochs_per_push,
        )
