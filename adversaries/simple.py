"""The two adversaries that need no model: none (the self-trained condition) and random."""

from __future__ import annotations

import numpy as np

from adversaries.base import Adversary, PostLiftObservation
from backends.protocol.pushes import PUSH_DIRECTIONS, PushDirection


class NoAdversary(Adversary):
    """The self-trained condition: nobody pushes, so the robot's target is R_R alone."""

    name = "none"

    def choose(self, observation: PostLiftObservation, rng: np.random.Generator) -> None:
        del observation, rng
        return None


class RandomAdversary(Adversary):
    """Pushes in one of the six directions, uniformly at random, after every lift."""

    name = "random"

    def choose(self, observation: PostLiftObservation, rng: np.random.Generator) -> PushDirection:
        del observation
        return PUSH_DIRECTIONS[int(rng.integers(len(PUSH_DIRECTIONS)))]
