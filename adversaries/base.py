"""The adversary interface: look at the scene after a successful lift, pick a push, learn."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from torch import nn

from backends.protocol.pushes import PushDirection


@dataclass(frozen=True)
class PostLiftObservation:
    """What an adversary sees once the robot has lifted the object.

    Attributes:
        image: Top-down RGB image taken before the grasp, (H, W, 3) uint8.
        object_position: World position of the object's centre of mass after the lift, metres.
        object_quaternion: Its orientation as (w, x, y, z).
        grasp_xy: Table (x, y) of the executed grasp, metres.
        grasp_theta: Angle of the executed grasp's closing axis, radians in [0, pi).
        lift_index: How many successful lifts came before this one in the session (0-based).
        object_name: The object that was lifted (sessions over several objects pick by it).
    """

    image: np.ndarray
    object_position: np.ndarray
    object_quaternion: np.ndarray
    grasp_xy: tuple[float, float]
    grasp_theta: float
    lift_index: int
    object_name: str = ""


class Adversary(ABC):
    """Picks one of the six pushes (or none) after each successful lift, and may learn."""

    name: str

    @abstractmethod
    def choose(self, observation: PostLiftObservation, rng: np.random.Generator) -> PushDirection | None:
        """Return the push to apply, or None for no push."""

    def learn(self, observation: PostLiftObservation, push: PushDirection | None, dropped: bool) -> None:
        """Record the outcome of a push; adversaries that do not learn ignore it."""
        del observation, push, dropped

    def diagnostics(self, observation: PostLiftObservation) -> dict:
        """JSON-ready estimates to log beside the episode, computed before `choose` (default none).

        It must not draw randomness or change the adversary: an episode's outcome is the same
        whether or not it is logged.
        """
        del observation
        return {}

    def network(self) -> nn.Module | None:
        """The adversary's network, to be checkpointed beside the grasp network's, or None."""
        return None
