"""PyBullet's GUI window for a keyboard session, kept in a child process of its own.

PyBullet's X11 window does not take the window manager's close request (it sets no
WM_DELETE_WINDOW), so closing it makes the window manager kill its X connection, and Xlib then
ends the whole process on the spot. The session therefore never opens the GUI itself: its physics
runs in a DIRECT client, as in every benchmark, and this module's child process shows a mirror of
it. The child builds the same scene in a GUI client, sets the robot's joints and the object's pose
from each frame it is sent, draws the status text and the push, and sends back the keys pressed
in its window. When the window is closed only the child dies; the session sees the window gone
and ends cleanly.

    window = PybulletGuiWindow(scene)        # starts the child, returns once its window is up
    window.show(frame)                       # False once the window has gone
    window.keys()                            # characters pressed since the last call
    window.close()
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection

import numpy as np

from backends.base import BackendError
from backends.engines.pybullet_engine import PybulletBackend, PybulletSettings, pybullet  # imported without its banner
from backends.world.scene import Scene
from backends.world.transforms import wxyz_to_xyzw

START_TIMEOUT_S = 120.0
"""How long the child may take to open its window and build the scene."""

POLL_INTERVAL_S = 0.02
"""How often the child reads its window's keys while no frame comes."""

WINDOW_OPTIONS = "--width=1024 --height=768"


@dataclass(frozen=True)
class View:
    """Where the window's camera looks (PyBullet's yaw convention)."""

    distance_m: float
    yaw_deg: float
    pitch_deg: float
    target: tuple[float, float, float]


@dataclass(frozen=True)
class Frame:
    """What the window shows at one moment: the physics client's state and the session's text.

    Attributes:
        q_arm: Arm joint values, in the robot's arm-joint order.
        finger_opening: The left finger joint's value (the right one mirrors it).
        object_position: Object position, world frame.
        object_quaternion: Object orientation (w, x, y, z).
        arrow: (tail, tip) of the push arrow, or None while no push acts.
        arrow_rgb: The arrow's colour.
        status: The on-screen text, one line per row.
    """

    q_arm: tuple[float, ...]
    finger_opening: float
    object_position: tuple[float, float, float]
    object_quaternion: tuple[float, float, float, float]
    arrow: tuple[tuple[float, float, float], tuple[float, float, float]] | None
    arrow_rgb: tuple[float, float, float]
    status: str


class GuiPybulletBackend(PybulletBackend):
    """The scene in a PyBullet GUI client; the child only poses it, it never steps."""

    def _connect(self) -> int:
        client = pybullet.connect(pybullet.GUI, options=WINDOW_OPTIONS)
        if client < 0:
            raise BackendError("PyBullet cannot open its GUI here (no display?); try --ui terminal")
        # Nothing is drawn while the scene is built: it is much faster.
        pybullet.configureDebugVisualizer(pybullet.COV_ENABLE_RENDERING, 0, physicsClientId=client)
        return client

    def __init__(self, scene: Scene, view: View, settings: PybulletSettings = PybulletSettings()):
        super().__init__(scene, settings)
        for option in (pybullet.COV_ENABLE_GUI, pybullet.COV_ENABLE_SHADOWS,
                       pybullet.COV_ENABLE_KEYBOARD_SHORTCUTS):
            pybullet.configureDebugVisualizer(option, 0, physicsClientId=self.client)
        pybullet.configureDebugVisualizer(pybullet.COV_ENABLE_RENDERING, 1, physicsClientId=self.client)
        pybullet.resetDebugVisualizerCamera(view.distance_m, view.yaw_deg, view.pitch_deg, list(view.target),
                                            physicsClientId=self.client)


class PybulletGuiWindow:
    """The parent's handle on the child process that shows PyBullet's GUI.

    Args:
        scene: The session's scene (sent to the child, which builds it again in its GUI client).
        view: Where the camera looks.

    Raises:
        BackendError: If the window cannot open (no display, no GL) or the child fails to start.
    """

    def __init__(self, scene: Scene, view: View) -> None:
        ours, theirs = socket.socketpair()
        # The child's stdout is PyBullet's start-up chatter (argv, GL vendor, threads): not for the person.
        self._process = subprocess.Popen(
            [sys.executable, "-m", "benchmarks.human.pybullet_window", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),),
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        theirs.close()
        self._connection = Connection(ours.detach())
        self._pending: list[str] = []
        self.open = True
        try:
            self._connection.send((scene, view))
            deadline = time.monotonic() + START_TIMEOUT_S
            while not self._connection.poll(0.1):
                if self._process.poll() is not None or time.monotonic() > deadline:
                    raise BackendError("PyBullet's GUI did not start (no display?); try --ui terminal")
            reply = self._connection.recv()
        except (EOFError, OSError):
            self.close()
            raise BackendError("PyBullet's GUI did not start (no display?); try --ui terminal") from None
        except BackendError:
            self.close()
            raise
        if reply != "ready":
            self.close()
            raise BackendError(str(reply))

    def show(self, frame: Frame) -> bool:
        """Send a frame to the window; False (and the window counts as closed) once it has gone."""
        if not self.open:
            return False
        try:
            self._connection.send(frame)
        except OSError:
            self.open = False
        return self.open

    def keys(self) -> list[str]:
        """The characters pressed in the window since the last call."""
        try:
            while self.open and self._connection.poll():
                self._pending.extend(self._connection.recv())
        except (EOFError, OSError):
            self.open = False
        keys, self._pending = self._pending, []
        return keys

    def is_open(self) -> bool:
        """Whether the window is still there (the child has not ended)."""
        if self.open and self._process.poll() is not None:
            self.open = False
        return self.open

    def close(self) -> None:
        """Close the window: the child ends when its connection does."""
        self.open = False
        self._connection.close()
        try:
            self._process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()


# -- the child ------------------------------------------------------------------------------------


class _Mirror:
    """The child's side: the scene in the GUI, posed from frames, with text, arrow and keys."""

    def __init__(self, backend: GuiPybulletBackend) -> None:
        self.backend = backend
        self.client = backend.client
        self._text_ids: list[int] = []
        self._arrow_id = -1
        self._status: str | None = None
        self._down: set[int] = set()

    def show(self, frame: Frame) -> None:
        backend, client = self.backend, self.client
        backend.set_configuration(np.asarray(frame.q_arm), frame.finger_opening)
        pybullet.resetBasePositionAndOrientation(backend.object, list(frame.object_position),
                                                 wxyz_to_xyzw(np.asarray(frame.object_quaternion)),
                                                 physicsClientId=client)
        if frame.status != self._status:
            self._draw_text(frame.status)
            self._status = frame.status
        if frame.arrow is not None:
            tail, tip = frame.arrow
            self._arrow_id = pybullet.addUserDebugLine(list(tail), list(tip), list(frame.arrow_rgb), lineWidth=6.0,
                                                       replaceItemUniqueId=self._arrow_id, physicsClientId=client)
        elif self._arrow_id >= 0:
            pybullet.removeUserDebugItem(self._arrow_id, physicsClientId=client)
            self._arrow_id = -1

    def _draw_text(self, status: str) -> None:
        client = self.client
        lines = status.splitlines()
        while len(self._text_ids) > len(lines):
            pybullet.removeUserDebugItem(self._text_ids.pop(), physicsClientId=client)
        # Debug text lives in the scene: put it in the plane through the camera's target, right
        # of the arm (which stands left of the target in this view), one line under the other.
        camera = pybullet.getDebugVisualizerCamera(physicsClientId=client)
        right, up, target = (np.asarray(camera[i], dtype=float) for i in (6, 7, 11))
        right, up = right / np.linalg.norm(right), up / np.linalg.norm(up)
        for row, line in enumerate(lines):
            position = (target + 0.02 * right + (0.42 - 0.05 * row) * up).tolist()
            size = 1.6 if row == 0 else 1.2
            kwargs = {"replaceItemUniqueId": self._text_ids[row]} if row < len(self._text_ids) else {}
            item = pybullet.addUserDebugText(line or " ", position, [0.05, 0.05, 0.1], textSize=size,
                                             physicsClientId=client, **kwargs)
            if row >= len(self._text_ids):
                self._text_ids.append(item)

    def keys(self) -> list[str]:
        pressed = []
        for keycode, state in pybullet.getKeyboardEvents(physicsClientId=self.client).items():
            if not 0 <= keycode < 0x110000:
                continue
            # A quick tap can come as a release alone, its press unseen between two polls.
            if state & pybullet.KEY_WAS_TRIGGERED:
                pressed.append(chr(keycode))
                self._down.add(keycode)
            if state & pybullet.KEY_WAS_RELEASED:
                if keycode not in self._down:
                    pressed.append(chr(keycode))
                self._down.discard(keycode)
        return pressed


def serve(connection: Connection) -> None:
    """The child's loop: build the scene, then pose it from frames and send keys back until EOF."""
    scene, view = connection.recv()
    try:
        backend = GuiPybulletBackend(scene, view)
    except BackendError as error:
        connection.send(str(error))
        return
    mirror = _Mirror(backend)
    connection.send("ready")
    try:
        while True:
            frame = None
            while connection.poll(0 if frame is not None else POLL_INTERVAL_S):
                frame = connection.recv()  # only the newest frame is worth drawing
            if frame is not None:
                mirror.show(frame)
            keys = mirror.keys()
            if keys:
                connection.send(keys)
    except (EOFError, OSError):
        return  # the session closed the window, or ended
    finally:
        backend.close()


if __name__ == "__main__":
    serve(Connection(int(sys.argv[1])))
