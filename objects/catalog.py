"""The five study objects and their physical and study parameters, in one table.

Push magnitudes (sideways and up, and the gentler down push) and alphas are the study's (its
public logs' force tables, docs/protocol.md);
masses and friction are this project's choices for a light plastic or wooden part.

`study_model_file` is the one table from the logs' model files to these objects. bottle,
half-nut and round-nut name themselves. docs/protocol.md reads cube.xml as most likely the T-shape
and new_cube.xml as the stick, and the logs agree: cube.xml sessions use alpha 0.25, the
study's value for the T-shape only, and new_cube.xml sessions the stick's 3.0 N push.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import trimesh

from objects.meshes import shapes
from objects.support.errors import ObjectError


@dataclass(frozen=True)
class PushMagnitudes:
    """The force of each push for one object, newtons: the four sideways pushes share one, up and
    down have their own (the study's own tables: down gentler, up as sideways; a calibration,
    benchmarks.protocol_suite.calibrate: one vertical magnitude for both). It is owned by the
    object: `ObjectSpec.study_magnitudes` and `ObjectModel.study_magnitudes` give the study's."""

    sideways_n: float
    up_n: float
    down_n: float

    @classmethod
    def study(cls, magnitude_n: float, down_n: float) -> PushMagnitudes:
        """The study's magnitudes for an object: `magnitude_n` sideways and up, `down_n` down."""
        return cls(float(magnitude_n), float(magnitude_n), float(down_n))

    def of(self, direction) -> float:
        """The magnitude of the push in `direction` (a push direction, backends.protocol.pushes)."""
        if direction.name == "up":
            return self.up_n
        if direction.name == "down":
            return self.down_n
        return self.sideways_n

    def to_json(self) -> dict[str, float]:
        return {"sideways_n": self.sideways_n, "up_n": self.up_n, "down_n": self.down_n}


@dataclass(frozen=True)
class ObjectSpec:
    """Everything that defines one object, apart from its collision parts.

    Attributes:
        name: The name used on the command line and in results.
        build_mesh: Returns the watertight mesh in its authored frame (resting on z = 0).
        mass_kg: Mass.
        friction: Sliding friction coefficient of every contact the object makes.
        push_force_n: The study's fixed push magnitude for this object, except down.
        push_down_force_n: The study's magnitude of the down push.
        alpha: The study's weight of the adversary's reward.
        study_model_file: The object's model file name in the study's logs, if any.
        rgba: Display colour, the same in every engine.
    """

    name: str
    build_mesh: Callable[[], trimesh.Trimesh]
    mass_kg: float
    friction: float
    push_force_n: float
    push_down_force_n: float
    alpha: float
    study_model_file: str | None = None
    rgba: tuple[float, float, float, float] = (0.85, 0.35, 0.15, 1.0)

    @property
    def study_magnitudes(self) -> PushMagnitudes:
        """The study's push magnitudes for this object: push_force_n sideways and up, the down push's own."""
        return PushMagnitudes.study(self.push_force_n, self.push_down_force_n)


STUDY_OBJECTS: dict[str, ObjectSpec] = {
    spec.name: spec
    for spec in (
        ObjectSpec("bottle", shapes.bottle, 0.15, 0.8, 3.5, 1.0, 0.20, "bottle.xml", (0.20, 0.45, 0.85, 1.0)),
        ObjectSpec("t-shape", shapes.t_shape, 0.15, 0.8, 3.0, 0.3, 0.25, "cube.xml", (0.85, 0.35, 0.15, 1.0)),
        ObjectSpec("half-nut", shapes.half_nut, 0.12, 0.8, 5.5, 0.3, 0.50, "half-nut.xml", (0.80, 0.70, 0.15, 1.0)),
        ObjectSpec("round-nut", shapes.round_nut, 0.15, 0.8, 6.0, 1.0, 0.20, "round-nut.xml", (0.55, 0.25, 0.70, 1.0)),
        ObjectSpec("stick", shapes.stick, 0.10, 0.8, 3.0, 0.5, 0.20, "new_cube.xml", (0.20, 0.65, 0.30, 1.0)),
    )
}

OBJECT_NAMES: tuple[str, ...] = tuple(STUDY_OBJECTS)

# A user's own mesh gets these study-like parameters unless told otherwise.
DEFAULT_USER_MASS_KG = 0.10
DEFAULT_USER_FRICTION = 0.8
DEFAULT_USER_PUSH_N = 3.0
DEFAULT_USER_DOWN_PUSH_N = 0.5
DEFAULT_USER_ALPHA = 0.2


def get_spec(name: str) -> ObjectSpec:
    """Look up a study object by name.

    Raises:
        ObjectError: If the name is not one of the five study objects.
    """
    try:
        return STUDY_OBJECTS[name]
    except KeyError:
        raise ObjectError(f"unknown object {name!r}; choose from {', '.join(OBJECT_NAMES)}") from None
