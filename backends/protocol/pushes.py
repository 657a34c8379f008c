"""The adversary's action space: the six pushes of the study, named and numbered as in its logs.

This module is the one source of truth for push directions; the protocol, the log reader and
every adversary import it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PushDirection:
    """One perturbation direction.

    Attributes:
        index: The action index used in the study's logs (1..6; 0 is "nothing").
        name: The logs' name for it.
        unit: Unit vector in the world frame of the scene.
    """

    index: int
    name: str
    unit: tuple[float, float, float]

    @property
    def vector(self) -> np.ndarray:
        return np.asarray(self.unit, dtype=float)


NOTHING_INDEX = 0
NOTHING_NAME = "nothing"

PUSH_DIRECTIONS: tuple[PushDirection, ...] = (
    PushDirection(1, "left", (-1.0, 0.0, 0.0)),
    PushDirection(2, "outward", (0.0, -1.0, 0.0)),
    PushDirection(3, "right", (1.0, 0.0, 0.0)),
    PushDirection(4, "inside", (0.0, 1.0, 0.0)),
    PushDirection(5, "up", (0.0, 0.0, 1.0)),
    PushDirection(6, "down", (0.0, 0.0, -1.0)),
)

DIRECTION_NAMES: tuple[str, ...] = tuple(d.name for d in PUSH_DIRECTIONS)
DIRECTION_BY_NAME: dict[str, PushDirection] = {d.name: d for d in PUSH_DIRECTIONS}
DIRECTION_BY_INDEX: dict[int, PushDirection] = {d.index: d for d in PUSH_DIRECTIONS}
SIDEWAYS: tuple[PushDirection, ...] = PUSH_DIRECTIONS[:4]
"""The four pushes in the table's plane."""
VERTICAL: tuple[PushDirection, ...] = PUSH_DIRECTIONS[4:]
"""Up and down."""
