"""The small interface every physics engine implements, and the engines' settings.

A backend builds a `Scene` in its engine and then only translates: step, command joints and
fingers, push the object, save and restore, read poses and contacts, render the camera. The
grasp-and-push protocol (backends/protocol/grasp_and_push.py) is written once against this interface.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from backends.world.scene import Scene
from objects.support.errors import HagbenchError


class BackendError(HagbenchError, ValueError):
    """A backend name or engine setting that cannot be used, or a snapshot that cannot be restored."""


@dataclass(frozen=True)
class Contacts:
    """Which robot parts touch the object, and whether the object touches the table.

    Attributes:
        left_finger: A left-finger part touches the object.
        right_finger: A right-finger part touches it.
        table: The object touches the table.
        points: World positions of all the object's contacts.
        finger_normals: Unit contact normals (sign free) of the finger-object contacts.
    """

    left_finger: bool
    right_finger: bool
    table: bool
    points: tuple[tuple[float, float, float], ...] = ()
    finger_normals: tuple[tuple[float, float, float], ...] = ()


class Backend(ABC):
    """One engine holding one scene.

    Attributes:
        name: The backend's command-line name.
        timestep_s: Length of one physics step.
        settings: The engine's settings (a frozen dataclass of backends.engines.settings values).
    """

    name: str
    timestep_s: float
    settings: object

    def __init__(self, scene: Scene):
        self.scene = scene
        self.object_rest_position = np.asarray(scene.object_position, dtype=float).copy()
        self.object_rest_quaternion = np.asarray(scene.object_quaternion, dtype=float).copy()

    @abstractmethod
    def place_object(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        """Make reset() put the object at this pose (a new world state for the next episode)."""

    @abstractmethod
    def reset(self) -> None:
        """Put everything back as the scene describes it, at rest, with no force applied.

        The object goes where place_object() last put it; this holds after a blow-up too. Saved
        snapshots stay valid. The commands are left to the engine: set them (set_configuration)
        before stepping.
        """

    @abstractmethod
    def step(self, n_steps: int) -> None:
        """Advance the simulation by n_steps physics steps under the current commands."""

    @abstractmethod
    def set_configuration(self, q_arm: np.ndarray, finger_opening: float) -> None:
        """Teleport the robot to joint values (at rest) and hold them as the commands."""

    @abstractmethod
    def command_arm(self, q_arm: np.ndarray) -> None:
        """Set the arm joints' position targets."""

    @abstractmethod
    def command_fingers(self, opening: float) -> None:
        """Set the driven finger's position target (the other follows it, mirrored)."""

    def drive_arm(self, references: np.ndarray) -> None:
        """One physics step per row of `references` (steps x arm joints), each under its own row
        as the arm's targets: a joint controller's reference, interpolated at the physics rate.

        The same as command_arm(row) and step(1) for each row; an engine may do it with less
        work per step, never with another result.
        """
        for q in references:
            self.command_arm(q)
            self.step(1)

    def drive_fingers(self, references: np.ndarray) -> None:
        """One physics step per entry of `references`, each under its own finger target; the
        same as command_fingers(opening) and step(1) for each."""
        for opening in references:
            self.command_fingers(float(opening))
            self.step(1)

    @abstractmethod
    def apply_object_force(self, force_n: np.ndarray) -> None:
        """Apply a world-frame force at the object's centre of mass until changed (zero clears)."""

    @abstractmethod
    def save_state(self) -> object:
        """An opaque snapshot of the full physical state.

        It stays valid, through reset(), place_object() and other snapshots, for as long as it is
        referenced; the engine may free it once it is dropped.
        """

    @abstractmethod
    def restore_state(self, state: object) -> None:
        """Return to a snapshot; commands and forces must be set again afterwards.

        Whatever ran since it was saved (other episodes, resets), the same commands then give the
        same motion, exactly: nothing the engine caches outside its state (PyBullet's contact
        manifolds and warm starts) survives a restore, or a reset. Running on straight from the
        save, with no restore, may therefore differ from a restored run by what those caches do.

        Raises:
            BackendError: If the engine cannot restore it: PyBullet refuses another backend's
                snapshot, and one saved before a blow-up made it rebuild its world (which drops
                every saved state).
        """

    @abstractmethod
    def diverged(self) -> bool:
        """Whether the simulation has blown up (non-finite state, or the engine said so)."""

    @abstractmethod
    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position of the object's centre of mass and its quaternion (w, x, y, z)."""

    @abstractmethod
    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear and angular velocity of the object, world frame."""

    @abstractmethod
    def arm_positions(self) -> np.ndarray:
        """Current arm joint values."""

    def motion_state(self) -> np.ndarray:
        """The object's position and quaternion and the arm's joints, one vector (what the protocol
        samples after every control interval). An engine may answer with less work, never with
        other numbers."""
        position, quaternion = self.object_pose()
        return np.concatenate([position, quaternion, self.arm_positions()])

    @abstractmethod
    def finger_positions(self) -> tuple[float, float]:
        """Current (left, right) finger joint values."""

    @abstractmethod
    def contacts(self) -> Contacts:
        """Contacts between the object and the fingers and table."""

    def finger_normals(self) -> tuple[tuple[float, float, float], ...]:
        """contacts().finger_normals: what the descent asks after every physics step (does a
        finger come down on top of the object?). An engine may answer with less work, never with
        another answer."""
        return self.contacts().finger_normals

    def fingers_touching(self) -> tuple[bool, bool]:
        """(contacts().left_finger, contacts().right_finger): what the judgement asks. An engine may
        answer with less work, never with another answer."""
        contacts = self.contacts()
        return contacts.left_finger, contacts.right_finger

    @abstractmethod
    def link_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World pose (position, quaternion w x y z) of every robot link, by URDF link name."""

    @abstractmethod
    def render(self) -> np.ndarray:
        """The top-down camera image, (H, W, 3) uint8."""

    @abstractmethod
    def render_view(self, eye: np.ndarray, target: np.ndarray, width_px: int = 480, height_px: int = 360,
                    fovy_deg: float = 45.0) -> np.ndarray:
        """A picture of the whole scene for people (not the robot's camera): from `eye` towards
        `target` (world metres), z up, (height_px, width_px, 3) uint8."""

    def close(self) -> None:
        """Release the engine's resources."""
