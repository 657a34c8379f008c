"""A person as the adversary: the robot runs Algorithm 1 live and the person pushes with the keyboard.

    python -m adversaries.human --backend {mujoco,pybullet} --object O [--ui {viewer,terminal}]
        [--batches 5 --episodes-per-batch 9] [--practice 10] [--out DIR]

The engine's own window shows the scene (MuJoCo: the `mujoco.viewer` passive viewer; PyBullet: its
GUI), or, with `--ui terminal`, keys are read from the terminal while a live Rerun viewer shows it.
After each successful lift the person has `--response-s` seconds to press 1..6, the logs' action
indices (1 left, 2 outward, 3 right, 4 inside, 5 up, 6 down); no key means no push. The first
`--practice` attempts (study: 10) let the person try the keys; the robot does not learn from them.
Each session is written by adversaries.session_log in the public logs' format under `--out`, with
a JSON sidecar and a Rerun recording; closing the window (or pressing q) ends the session with
all finished episodes saved. At the end the study's two agreement items and an open comment are
asked in the terminal.

PyBullet's window runs in a child process (adversaries.pybullet_gui) that mirrors the session's
DIRECT physics client: closing it (the window manager then kills its X connection, and Xlib ends
that process) ends the session as q does, and the questions are still asked.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import math
import os
import queue
import select
import sys
import threading
import time
import urllib.parse
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np
import torch

from adversaries.base import Adversary, PostLiftObservation
from adversaries.pushes import PUSH_DIRECTIONS, PushDirection
from adversaries.pybullet_gui import Frame, PybulletGuiWindow, View
from adversaries.session_log import (
    AGREEMENT_SCALE,
    QUESTION_ITEMS,
    Questionnaire,
    SessionInfo,
    SessionLogError,
    SessionWriter,
)
from backends import BACKEND_NAMES, Backend, BackendError
from backends.planner import Grasp, GraspPlan
from backends.robot import RobotModel
from backends.scene import Scene, make_scene
from benchmarks.cli import OneLineParser, UsageError
from benchmarks.learning import (
    Attempt,
    TrainSettings,
    TrainSuiteError,
    attempt_grasp,
    draw_world_state,
    ensure_pretrained,
    post_lift_observation,
    push_lifted,
    resolve_settings,
    stream,
)
from benchmarks.protocol import EpisodeResult, Protocol
from benchmarks.recording import ARROW_M_PER_N, Recorder
from benchmarks.recording import ARROW_RGBA as PUSH_RGBA
from benchmarks.stats import rate
from benchmarks.suite import TaskOutput
from grasp_net.checkpoint import CheckpointError, CheckpointInfo, load_checkpoint, save_checkpoint
from grasp_net.model import GRASP_CONFIG, GraspNet
from grasp_net.patches import N_PATCHES
from grasp_net.policy import EpsilonSchedule, GraspPolicy
from grasp_net.train import grasp_record, grasp_target, make_optimizer, update
from objects.catalog import STUDY_OBJECTS, get_spec
from objects.errors import ObjectError
from objects.model import load_study_object

PROG = "python -m adversaries.human"
UI_NAMES = ("viewer", "terminal")
RERUN_VIEWERS = ("web", "native")

KEY_DIRECTIONS: dict[str, PushDirection] = {str(d.index): d for d in PUSH_DIRECTIONS}
"""The keys: the digit of each direction's index in the study's logs."""

KEY_HELP = "  ".join(f"[{key}] {d.name}" for key, d in KEY_DIRECTIONS.items()) + "   [q] quit"

QUIT_KEYS = ("q", "Q")
"""Ends the session as closing the window does (GLFW reports letters in upper case)."""

FRAME_INTERVAL_S = 1.0 / 30.0
"""Shortest wall-clock interval between two redraws of the scene."""

VIEW_LOOKAT = (0.0, 0.1, 0.2)
"""Where both engines' windows look: the grasp above the table centre, from the front right."""
VIEW_DISTANCE_M = 1.0
VIEW_AZIMUTH_DEG = 150.0
VIEW_ELEVATION_DEG = -20.0


# -- keys -------------------------------------------------------------------------------------


class KeyEvents:
    """Characters pressed in a window or terminal, handed from the UI's thread to the session's.

    A UI calls `press` from its key callback; the session takes them with `get`. Keys pressed
    before a response window opens are dropped when it opens (`drain`), so a stray key pressed
    while the robot was still grasping does not count as a push.
    """

    def __init__(self) -> None:
        self._queue: queue.Queue[str] = queue.Queue()

    def press(self, char: str) -> None:
        self._queue.put(char)

    def drain(self) -> None:
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                return

    def get(self, timeout_s: float) -> str | None:
        """The next pressed character, or None if none came within timeout_s."""
        try:
            return self._queue.get(timeout=max(0.0, timeout_s))
        except queue.Empty:
            return None


# -- what the session shows -----------------------------------------------------------------------


class SessionView(ABC):
    """Shows the scene and the session's text to the person, and collects their keys.

    The live backends call `after_step` after every physics step batch, with the push force acting
    then; a view redraws at most every FRAME_INTERVAL_S and, with `speed` > 0, waits so that
    simulated time runs no faster than `speed` times the wall clock.
    """

    def __init__(self, speed: float = 1.0) -> None:
        self.keys = KeyEvents()
        self.speed = speed
        self.status = ""
        self._sim_s = 0.0
        self._wall_start = time.monotonic()
        self._last_draw = -math.inf
        self._force_n = np.zeros(3)
        self.quit_requested = False

    def press(self, char: str) -> None:
        """A key from the UI: q ends the session, anything else goes to the adversary."""
        if char in QUIT_KEYS:
            self.quit_requested = True
        else:
            self.keys.press(char)

    @property
    def is_open(self) -> bool:
        """False once the person closed the window or pressed q."""
        return not self.quit_requested and self.window_open()

    @abstractmethod
    def window_open(self) -> bool:
        """Whether the window (or terminal view) is still there."""

    @abstractmethod
    def draw(self, force_n: np.ndarray, object_position: np.ndarray) -> None:
        """Present the engine's current state, the status text, and the push force if non-zero."""

    def poll(self) -> None:
        """Handle the UI's pending events (keys, window); views that get callbacks need nothing."""

    def close(self) -> None:
        """Close the window and release what the view holds."""

    def window_opened(self) -> None:
        """A response window has just opened (and earlier keys were dropped)."""

    def set_status(self, text: str, object_position: np.ndarray | None = None) -> None:
        """Replace the on-screen text and redraw at once."""
        self.status = text
        if object_position is not None and self.is_open:
            self.draw(self._force_n, object_position)
            self._last_draw = time.monotonic()

    def restart_clock(self) -> None:
        """Start pacing afresh (after a pause such as a response window)."""
        self._sim_s, self._wall_start = 0.0, time.monotonic()

    def after_step(self, duration_s: float, force_n: np.ndarray, object_position: np.ndarray) -> None:
        if not self.is_open:
            return
        self._force_n = force_n
        self._sim_s += duration_s
        now = time.monotonic()
        if self.speed > 0:
            ahead = self._sim_s / self.speed - (now - self._wall_start)
            if ahead > 0:
                time.sleep(ahead)
                now = time.monotonic()
        if now - self._last_draw >= FRAME_INTERVAL_S:
            self.poll()
            self.draw(force_n, object_position)
            self._last_draw = now


class HeadlessView(SessionView):
    """No window at all: a script of key events, one per response window (tests, scripted sessions).

    Args:
        script: For the 1st, 2nd, ... response window, the characters pressed in it, in order
            ("" presses nothing); once the script runs out nothing is pressed.
        close_after: Close the "window" once this many response windows have opened, as a
            person closing it would (None: never).
    """

    def __init__(self, script: Sequence[str] = (), close_after: int | None = None) -> None:
        super().__init__(speed=0.0)
        self.script = list(script)
        self.close_after = close_after
        self.windows = 0
        self.open = True

    def window_open(self) -> bool:
        return self.open

    def draw(self, force_n: np.ndarray, object_position: np.ndarray) -> None:
        del force_n, object_position

    def window_opened(self) -> None:
        if self.close_after is not None and self.windows >= self.close_after:
            self.open = False
            return
        for char in self.script[self.windows] if self.windows < len(self.script) else "":
            self.press(char)
        self.windows += 1


class _LiveBackend:
    """Mixin for an engine backend: reports every step batch and the push force to a view."""

    view: SessionView | None = None
    _shown_force = np.zeros(3)

    def apply_object_force(self, force_n: np.ndarray) -> None:
        self._shown_force = np.asarray(force_n, dtype=float).copy()
        super().apply_object_force(force_n)  # type: ignore[misc]

    def restore_state(self, state: object) -> None:
        self._shown_force = np.zeros(3)
        super().restore_state(state)  # type: ignore[misc]

    def step(self, n_steps: int) -> None:
        super().step(n_steps)  # type: ignore[misc]
        if self.view is not None:
            position, _ = self.object_pose()  # type: ignore[attr-defined]
            self.view.after_step(n_steps * self.timestep_s, self._shown_force, position)  # type: ignore[attr-defined]


# -- MuJoCo: the passive viewer ------------------------------------------------------------------


def _mujoco_view_classes():
    import mujoco
    import mujoco.viewer

    from backends.mujoco_engine import MujocoBackend, MujocoSettings

    class LiveMujocoBackend(_LiveBackend, MujocoBackend):
        """The MuJoCo backend, reporting its steps to a view."""

    class MujocoViewerView(SessionView):
        """mujoco.viewer's passive viewer on the backend's model and data, with a key callback.

        Text goes in the viewer's overlay (Handle.set_texts), the push as an arrow in user_scn.
        """

        def __init__(self, backend: MujocoBackend, speed: float) -> None:
            super().__init__(speed)
            self.backend = backend
            self.handle = mujoco.viewer.launch_passive(
                backend.model, backend.data, key_callback=self._on_key, show_left_ui=False, show_right_ui=False
            )
            with self.handle.lock():
                self.handle.cam.lookat[:] = VIEW_LOOKAT
                self.handle.cam.distance = VIEW_DISTANCE_M
                self.handle.cam.azimuth = VIEW_AZIMUTH_DEG
                self.handle.cam.elevation = VIEW_ELEVATION_DEG

        def _on_key(self, keycode: int) -> None:
            if 0 <= keycode < 0x110000:
                self.press(chr(keycode))

        def window_open(self) -> bool:
            return self.handle.is_running()

        def draw(self, force_n: np.ndarray, object_position: np.ndarray) -> None:
            handle = self.handle
            with handle.lock():
                scene = handle.user_scn
                scene.ngeom = 0
                if np.any(force_n):
                    geom = scene.geoms[0]
                    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3),
                                        np.eye(3).ravel(), np.asarray(PUSH_RGBA, dtype=np.float32))
                    tip = np.asarray(object_position, dtype=float)
                    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.006,
                                         tip - np.asarray(force_n) * ARROW_M_PER_N, tip)
                    scene.ngeom = 1
            # set_texts takes the viewer's lock itself: called under it, it deadlocks.
            head, _, rest = self.status.partition("\n")
            handle.set_texts([(mujoco.mjtFontScale.mjFONTSCALE_150, mujoco.mjtGridPos.mjGRID_TOPLEFT, head, ""),
                              (None, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, rest, "")])
            handle.sync()

        def close(self) -> None:
            self.handle.close()

    def open_mujoco(scene: Scene, speed: float) -> tuple[Backend, SessionView]:
        backend = LiveMujocoBackend(scene, MujocoSettings())
        view = MujocoViewerView(backend, speed)
        backend.view = view
        return backend, view

    return open_mujoco


# -- PyBullet: its GUI ---------------------------------------------------------------------------


class PybulletGuiView(SessionView):
    """PyBullet's GUI, shown by a child process (adversaries.pybullet_gui) that mirrors the backend.

    The backend is the ordinary DIRECT one; each redraw sends the window its joints, the object's
    pose, the text and the push arrow, and each poll takes the keys pressed in the window. Closing
    the window ends only the child, so the session goes on to save and ask its questions.
    """

    def __init__(self, backend: Backend, speed: float) -> None:
        super().__init__(speed)
        self.backend = backend
        # PyBullet counts its camera yaw 90 degrees away from MuJoCo's azimuth; the views are alike,
        # not identical (the GUI's field of view differs).
        self.window = PybulletGuiWindow(backend.scene, View(VIEW_DISTANCE_M, VIEW_AZIMUTH_DEG - 90.0,
                                                            VIEW_ELEVATION_DEG, VIEW_LOOKAT))

    def window_open(self) -> bool:
        return self.window.is_open()

    def poll(self) -> None:
        for char in self.window.keys():
            self.press(char)

    def draw(self, force_n: np.ndarray, object_position: np.ndarray) -> None:
        position, quaternion = self.backend.object_pose()
        arrow = None
        if np.any(force_n):
            tip = np.asarray(object_position, dtype=float)
            arrow = (tuple((tip - np.asarray(force_n) * ARROW_M_PER_N).tolist()), tuple(tip.tolist()))
        self.window.show(Frame(q_arm=tuple(self.backend.arm_positions().tolist()),
                               finger_opening=self.backend.finger_positions()[0],
                               object_position=tuple(position.tolist()), object_quaternion=tuple(quaternion.tolist()),
                               arrow=arrow, arrow_rgb=tuple(PUSH_RGBA[:3]), status=self.status))

    def close(self) -> None:
        self.window.close()


# -- the terminal and a live Rerun viewer ----------------------------------------------------------


class TerminalView(SessionView):
    """Keys from the terminal (no Enter needed when it is a terminal), the scene in a live Rerun viewer.

    The view is fed link and object poses, the push arrow and the status text as the engine steps.
    `q` quits the session, as closing a window does.

    Args:
        backend: The live backend whose state is shown.
        speed: Simulated seconds per wall-clock second.
        stdin: Where the keys come from.
        viewer: "web": this process serves Rerun's web viewer on `web_port` (and the data over
            gRPC on `grpc_port`) and prints its address; open it in a browser. It renders with
            software WebGL too (Chromium: --enable-unsafe-swiftshader), and stops with the session.
            "native": spawns Rerun's desktop viewer (or streams to one already listening on
            `grpc_port`); it needs a GPU driver that wgpu can draw with (Mesa's llvmpipe cannot:
            it exits, or shows black), and it stays open after the session.
        web_port: The web viewer's HTTP port.
        grpc_port: The port the data is served on (web) or the desktop viewer listens on (native).
        echo: Receives the line that says where the viewer is.
    """

    def __init__(self, backend: Backend, speed: float, stdin: TextIO = sys.stdin, viewer: str = "web",
                 web_port: int = 9090, grpc_port: int = 9876, echo: Callable[[str], None] = print) -> None:
        import rerun as rr

        from benchmarks.recording import _collision_archetypes

        if viewer not in RERUN_VIEWERS:
            raise BackendError(f"unknown Rerun viewer {viewer!r}; choose from {', '.join(RERUN_VIEWERS)}")
        super().__init__(speed)
        self.backend = backend
        self._rr = rr
        self._stdin = stdin
        self._stop = threading.Event()
        self._saved_tty = None
        self.stream = rr.RecordingStream("hagbench-human")
        try:
            if viewer == "web":
                server = rr.serve_grpc(grpc_port=grpc_port, recording=self.stream)
                rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=server)
                echo(f"live view: open http://localhost:{web_port}/?url={urllib.parse.quote(server, safe='')} "
                     "in a browser")
            elif viewer == "native":
                # The viewer installed beside this Python, found without an activated environment.
                installed = Path(sys.executable).with_name("rerun")
                rr.spawn(port=grpc_port, recording=self.stream,
                         executable_path=str(installed) if installed.exists() else None)
                echo("live view: Rerun's desktop viewer (it stays open after the session; close it when done)")
        except (RuntimeError, OSError) as error:
            raise BackendError(f"cannot start Rerun's {viewer} viewer: {str(error).splitlines()[0]}") from None
        scene = backend.scene
        log = self.stream.log
        log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        half = scene.table.half_extents
        log("/world/table", rr.Boxes3D(half_sizes=[half], centers=[(0.0, 0.0, -half[2])],
                                       colors=[scene.table.rgba], fill_mode="solid"), static=True)
        for link in scene.robot.links:
            for archetype in _collision_archetypes(link.collisions, (0.7, 0.7, 0.75, 1.0)):
                log(f"/world/robot/{link.name}", archetype, static=True)
        for i, part in enumerate(scene.obj.parts):
            log(f"/world/object/part{i}", rr.Mesh3D(vertex_positions=np.asarray(part.vertices),
                                                    triangle_indices=np.asarray(part.faces),
                                                    albedo_factor=scene.obj.rgba), static=True)
        self._frame = 0
        self._reader = threading.Thread(target=self._read_keys, daemon=True)
        self._reader.start()

    def _read_keys(self) -> None:
        stdin = self._stdin
        try:
            if stdin.isatty():
                import termios
                import tty

                self._saved_tty = termios.tcgetattr(stdin.fileno())
                tty.setcbreak(stdin.fileno())
            while not self._stop.is_set():
                ready, _, _ = select.select([stdin], [], [], 0.1)
                if not ready:
                    continue
                char = stdin.read(1)
                if char == "":
                    return  # end of input: the person can no longer press anything
                self.press(char)
                if self.quit_requested:
                    return
        except (OSError, ValueError):
            return

    def window_open(self) -> bool:
        return True

    def draw(self, force_n: np.ndarray, object_position: np.ndarray) -> None:
        rr, log = self._rr, self.stream.log
        self._frame += 1
        self.stream.set_time("frame", sequence=self._frame)
        for name, (position, quaternion) in self.backend.link_poses().items():
            log(f"/world/robot/{name}", rr.Transform3D(translation=position, quaternion=np.roll(quaternion, -1)))
        position, quaternion = self.backend.object_pose()
        log("/world/object", rr.Transform3D(translation=position, quaternion=np.roll(quaternion, -1)))
        if np.any(force_n):
            vector = np.asarray(force_n) * ARROW_M_PER_N
            log("/world/push", rr.Arrows3D(vectors=[vector], origins=[np.asarray(object_position) - vector],
                                           colors=[PUSH_RGBA], radii=0.004))
        else:
            log("/world/push", rr.Clear(recursive=False))
        log("/status", rr.TextDocument(self.status))

    def set_status(self, text: str, object_position: np.ndarray | None = None) -> None:
        if text != self.status:
            print(text.replace("\n", " | "), flush=True)
        super().set_status(text, object_position)

    def stop_keys(self) -> None:
        """Stop reading keys and give the terminal back (before the questions are asked)."""
        self._stop.set()
        self._reader.join(timeout=1.0)
        if self._saved_tty is not None:
            import termios

            termios.tcsetattr(self._stdin.fileno(), termios.TCSADRAIN, self._saved_tty)
            self._saved_tty = None

    def close(self) -> None:
        self.stop_keys()
        self.stream.flush()


def live_backend(backend_name: str, scene: Scene) -> Backend:
    """The named engine's backend (DIRECT for PyBullet) reporting its steps to a view set later.

    Raises:
        BackendError: If the backend is unknown.
    """
    if backend_name not in BACKEND_NAMES:
        raise BackendError(f"unknown backend {backend_name!r}; choose from {', '.join(BACKEND_NAMES)}")
    module = importlib.import_module(f"backends.{backend_name}_engine")
    live = type(f"Live{module.ENGINE.__name__}", (_LiveBackend, module.ENGINE), {})
    return live(scene, module.SETTINGS())


def open_view(ui: str, backend_name: str, scene: Scene, speed: float, rerun_viewer: str = "web",
              web_port: int = 9090, grpc_port: int = 9876) -> tuple[Backend, SessionView]:
    """Build the scene in a backend that shows itself in the chosen UI.

    rerun_viewer, web_port and grpc_port choose the terminal UI's live view (see TerminalView).

    Raises:
        BackendError: If the backend or UI is unknown, or the engine's window cannot open.
    """
    if backend_name not in BACKEND_NAMES:
        raise BackendError(f"unknown backend {backend_name!r}; choose from {', '.join(BACKEND_NAMES)}")
    if ui == "terminal":
        backend = live_backend(backend_name, scene)
        try:
            view = TerminalView(backend, speed, viewer=rerun_viewer, web_port=web_port, grpc_port=grpc_port)
        except BackendError:
            backend.close()
            raise
        backend.view = view
        return backend, view
    if ui != "viewer":
        raise BackendError(f"unknown UI {ui!r}; choose from {', '.join(UI_NAMES)}")
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise BackendError("the engine's window needs a display (DISPLAY is not set); try --ui terminal")
    if backend_name == "mujoco":
        return _mujoco_view_classes()(scene, speed)
    backend = live_backend(backend_name, scene)
    try:
        view = PybulletGuiView(backend, speed)
    except BackendError:
        backend.close()
        raise
    backend.view = view
    return backend, view


# -- the adversary ----------------------------------------------------------------------------------


class KeyboardAdversary(Adversary):
    """The person: after a lift, the first direction key pressed within `response_s` is the push.

    Keys other than 1..6 are ignored; a key pressed before the window opened does not count; no
    key within the time, or the window closing, means no push.
    """

    name = "human"

    def __init__(self, view: SessionView, response_s: float, prompt: Callable[[float], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """
        Args:
            view: Where the keys come from.
            response_s: Seconds the person has to choose.
            prompt: Called with the seconds left while waiting (to show a countdown).
            clock: Monotonic seconds; replaceable in tests.
        """
        if not (math.isfinite(response_s) and response_s > 0):
            raise ValueError(f"response time must be a positive number of seconds, got {response_s!r}")
        self.view = view
        self.response_s = response_s
        self.prompt = prompt
        self.clock = clock
        self.waited_s = 0.0

    def choose(self, observation: PostLiftObservation, rng: np.random.Generator) -> PushDirection | None:
        del observation, rng  # the person decides
        view = self.view
        view.poll()
        view.keys.drain()
        view.window_opened()
        start = self.clock()
        deadline = start + self.response_s
        shown = None
        try:
            while view.is_open:
                left = deadline - self.clock()
                if left <= 0:
                    return None
                if self.prompt is not None and math.ceil(left) != shown:
                    shown = math.ceil(left)
                    self.prompt(left)
                view.poll()
                key = view.keys.get(min(0.05, left))
                if key is not None and key in KEY_DIRECTIONS:
                    return KEY_DIRECTIONS[key]
            return None
        finally:
            self.waited_s = self.clock() - start
            view.restart_clock()


# -- the session ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class SessionConfig:
    """One keyboard session.

    Attributes:
        backend: The engine, "mujoco" or "pybullet".
        object_name: The study object the robot learns to grasp.
        ui: "viewer" (the engine's window) or "terminal" (keys in the terminal, Rerun shows the scene).
        batches: B of Algorithm 1 (study: 5).
        episodes_per_batch: M of Algorithm 1 (study: 9).
        practice: Practice attempts first, from which the robot does not learn (study: 10).
        response_s: Seconds the person has after each lift to press a key.
        speed: Simulated seconds per wall-clock second (0: as fast as the machine goes).
        out: Folder of the sessions' logs (shared by sessions; each gets its own id).
        seed: Seed of the world states, the robot's exploration and its updates.
        preset: benchmarks.learning preset whose pretraining the robot starts from.
        pretrained: A grasp-network checkpoint to start from instead of that pretraining.
        pretrain_cache: Cache folder of pretrained networks (default: the project cache).
        record: Write a Rerun recording of the session beside its sidecar.
        ask: Ask the questions at the end (in the terminal).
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


@dataclass
class Score:
    """The running score the screen shows."""

    attempts: int = 0
    lifts: int = 0
    pushes: int = 0
    snatched: int = 0
    lifted_by_batch: list[int] = field(default_factory=list)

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


class _TracingProtocol(Protocol):
    """The protocol with every grasp traced, so the session's recording gets its frames."""

    def grasp(self, grasp: Grasp, plan: GraspPlan | None = None, with_image: bool = False,
              trace: bool = False) -> EpisodeResult:
        del trace
        return super().grasp(grasp, plan, with_image=with_image, trace=True)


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
            raise TrainSuiteError(f"{option} must be at least {minimum}, got {value}")
    if not (math.isfinite(config.speed) and config.speed >= 0):
        raise TrainSuiteError(f"--speed must be a number >= 0, got {config.speed}")
    settings = resolve_settings(config.preset, config.batches, config.episodes_per_batch)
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
        writer = SessionWriter(config.out, info)
        echo(f"session {writer.session_id}: logs under {config.out}, sidecar {writer.sidecar_path}")
        if config.record:
            recorder = _open_recorder(writer, config.backend, obj.name, config.practice + settings.batches
                                      * settings.episodes_per_batch)
        ended_by = _play(config, settings, backend, view, model, writer, recorder, echo)
    except KeyboardInterrupt:
        ended_by = "interrupted"
    finally:
        if recorder is not None:
            recorder.close()
        if isinstance(view, TerminalView):
            view.stop_keys()
        if ended_by == "window_closed" and view.quit_requested:
            ended_by = "quit_key"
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


def _open_recorder(writer: SessionWriter, backend: str, object_name: str, episodes: int) -> Recorder:
    run = {"backends": [backend], "robot": "baxter",
           "candidate_sets": {object_name: [{"index": i} for i in range(episodes)]},
           "object_sources": [{"name": object_name}]}
    return Recorder(writer.recording_path, run)


def _play(config: SessionConfig, settings: TrainSettings, backend: Backend, view: SessionView, model: GraspNet,
          writer: SessionWriter, recorder: Recorder | None, echo: Callable[[str], None]) -> str:
    """Practice and the batches; returns how the session ended ("finished" or "window_closed")."""
    protocol = _TracingProtocol(backend)
    obj_name = backend.scene.obj.name
    total = settings.batches * settings.episodes_per_batch
    optimizer = make_optimizer(model, settings.learning_rate)
    policy = GraspPolicy(model, backend.scene.camera, EpsilonSchedule(decay_episodes=total))
    world_rng = stream(config.seed, obj_name, "human-world")
    policy_rng = stream(config.seed, obj_name, "human-policy")
    practice_rng = stream(config.seed, obj_name, "human-practice")
    score = Score()
    heading = {"text": ""}

    def show(extra: str = "") -> None:
        lines = [heading["text"], f"keys: {KEY_HELP}", score.text()]
        if extra:
            lines.append(extra)
        view.set_status("\n".join(lines), backend.object_pose()[0])

    adversary = KeyboardAdversary(view, config.response_s,
                                  prompt=lambda left: show(f"PUSH NOW: {math.ceil(left)} s left (no key = no push)"))
    checkpoints = writer.root / "sessions" / f"session_{writer.session_id}-checkpoints"
    records = []
    recorded = 0
    recording = {"recorder": recorder}

    def one_attempt(world, rng, training: bool, episode: int, lift_index: int):
        nonlocal recorded
        show("robot is grasping...")
        attempt = attempt_grasp(protocol, policy, world, rng, training=training, episode=episode)
        if not view.is_open:
            return None
        push, held, push_reason = None, None, ""
        if attempt.lifted:
            observation = post_lift_observation(protocol, attempt, lift_index)
            echo(f"lifted: press {'/'.join(KEY_DIRECTIONS)} within {config.response_s:g} s")
            push = adversary.choose(observation, rng)
            if not view.is_open:
                return None
            if push is not None:
                show(f"pushing {push.name}...")
                held, push_reason = push_lifted(protocol, attempt, push)
                if not view.is_open:
                    return None
                show("robot held on" if held else "you snatched it!")
            else:
                show("no push")
        else:
            show(f"grasp failed ({attempt.result.reason})")
        if recording["recorder"] is not None:
            output = _task_output(backend.name, backend.scene.robot, obj_name, recorded, attempt, push, held,
                                  push_reason)
            try:
                recording["recorder"].add(output)
            except Exception as exc:  # noqa: BLE001 - the recording is a by-product; the person's session goes on
                echo(f"recording stopped ({type(exc).__name__}: {exc}); the logs are unaffected")
                recording["recorder"] = None
            recorded += 1
        return attempt, push, held, push_reason

    def record_of(attempt, push, held, push_reason, waited: float) -> dict:
        return {**attempt.record(), "push_reason": push_reason, "response_wait_s": round(waited, 3)}

    for index in range(config.practice):
        heading["text"] = f"PRACTICE {index + 1}/{config.practice} (the robot does not learn)"
        world = draw_world_state(practice_rng, False)
        adversary.waited_s = 0.0
        done = one_attempt(world, practice_rng, False, 0, index)
        if done is None:
            return "window_closed"
        attempt, push, held, reason = done
        writer.add_practice({"attempt": index, "lifted": attempt.lifted, "push": None if push is None else push.name,
                             "held": held, **record_of(attempt, push, held, reason, adversary.waited_s)})

    save_checkpoint(checkpoints / "batch-0.safetensors", model,
                    CheckpointInfo(obj_name, "human", backend.name, config.seed, 0))
    episode = lifts = 0
    for batch in range(1, settings.batches + 1):
        lifted_in_batch = []
        for in_batch in range(settings.episodes_per_batch):
            heading["text"] = (f"batch {batch}/{settings.batches}, episode {in_batch + 1}/"
                               f"{settings.episodes_per_batch} (episode {episode + 1} of {total})")
            world = draw_world_state(world_rng, False)
            adversary.waited_s = 0.0
            done = one_attempt(world, policy_rng, True, episode, lifts)
            if done is None:
                return "window_closed"
            attempt, push, held, reason = done
            snatched = attempt.lifted and held is False
            records.append(grasp_record(attempt.candidates, attempt.choice, grasp_target(attempt.lifted, snatched,
                                                                                       writer.info.alpha)))
            writer.add_episode(episode, attempt.lifted, push, held,
                               {"batch": batch, **record_of(attempt, push, held, reason, adversary.waited_s)})
            score.attempts += 1
            score.lifts += attempt.lifted
            score.pushes += push is not None
            score.snatched += snatched
            lifts += attempt.lifted
            lifted_in_batch.append(attempt.lifted)
            episode += 1
        show("the robot is learning from this batch...")
        loss = update(model, optimizer, records, GRASP_CONFIG.n_outputs, seed=config.seed * 1_000_003 + batch,
                      epochs=settings.update_epochs)
        save_checkpoint(checkpoints / f"batch-{batch}.safetensors", model,
                        CheckpointInfo(obj_name, "human", backend.name, config.seed, episode))
        score.lifted_by_batch.append(sum(lifted_in_batch))
        if recording["recorder"] is not None:
            recording["recorder"].log_batch(batch, loss, rate(lifted_in_batch)["rate"])
        echo(f"batch {batch}/{settings.batches}: {sum(lifted_in_batch)}/{len(lifted_in_batch)} lifted, "
             f"loss {loss:.3f}")
    heading["text"] = "session over: answer the questions in the terminal"
    show()
    return "finished"


def _task_output(backend: str, robot: RobotModel, object_name: str, index: int, attempt: Attempt,
                 push: PushDirection | None, held: bool | None, reason: str) -> TaskOutput:
    from benchmarks.trace import pack

    choice = attempt.choice
    record = {"backend": backend, "object": object_name, "candidate": index,
              "grasp": {"x": choice.x, "y": choice.y, "theta": choice.theta, "z": attempt.result.grasp.z},
              "angle_bin": choice.angle_bin, "grasp_success": attempt.lifted, "reason": attempt.result.reason,
              "pushes": {} if push is None else {push.name: {"held": bool(held), "reason": reason,
                                                             "force_n": _force_of(push, attempt)}}}
    frames = attempt.result.trace
    return TaskOutput(record, pack(frames, [link.name for link in robot.links]) if frames else None, attempt.image)


def _force_of(push: PushDirection, attempt: Attempt) -> float:
    trace = attempt.result.trace or []
    forces = [float(np.linalg.norm(f.force_n)) for f in trace if f.segment == f"push:{push.name}"]
    return max(forces, default=0.0)


# -- the command line ---------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--backend", required=True, choices=BACKEND_NAMES, help="the engine")
    parser.add_argument("--object", required=True, dest="object_name", metavar="O",
                        help=f"study object: {', '.join(STUDY_OBJECTS)}")
    parser.add_argument("--ui", choices=UI_NAMES, default="viewer",
                        help="viewer: the engine's window; terminal: keys in the terminal, scene in Rerun")
    parser.add_argument("--rerun-viewer", choices=RERUN_VIEWERS, default="web",
                        help="terminal UI's live view: web (served here, open it in a browser), native "
                             "(Rerun's desktop viewer; needs a GPU driver)")
    parser.add_argument("--web-port", type=int, default=9090, help="port of the web viewer (--rerun-viewer web)")
    parser.add_argument("--grpc-port", type=int, default=9876, help="port the live data is served on")
    parser.add_argument("--batches", type=int, default=5, help="B (study: 5)")
    parser.add_argument("--episodes-per-batch", type=int, default=9, help="M (study: 9)")
    parser.add_argument("--practice", type=int, default=10, help="practice attempts first (study: 10)")
    parser.add_argument("--response-s", type=float, default=4.0, help="seconds to press a key after a lift")
    parser.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second (0: flat out)")
    parser.add_argument("--out", type=Path, default=Path("runs/human"), help="folder of the session logs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--preset", default="standard", help="pretraining preset (benchmarks.learning)")
    parser.add_argument("--pretrained", type=Path, metavar="FILE", help="start from this grasp-network checkpoint")
    parser.add_argument("--pretrain-cache", type=Path, metavar="DIR", help="cache of pretrained networks")
    parser.add_argument("--no-recording", action="store_true", help="write no Rerun recording")
    parser.add_argument("--no-questions", action="store_true", help="skip the end-of-session questions")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    try:
        args = build_parser().parse_args(argv)
        if not (math.isfinite(args.response_s) and args.response_s > 0):
            raise UsageError(f"--response-s must be a positive number of seconds, got {args.response_s}")
        config = SessionConfig(
            backend=args.backend, object_name=args.object_name, ui=args.ui, batches=args.batches,
            episodes_per_batch=args.episodes_per_batch, practice=args.practice, response_s=args.response_s,
            speed=args.speed, out=args.out, seed=args.seed, preset=args.preset, pretrained=args.pretrained,
            pretrain_cache=args.pretrain_cache, record=not args.no_recording, ask=not args.no_questions,
        )
        run_session(config, view_opener=functools.partial(open_view, rerun_viewer=args.rerun_viewer,
                                                          web_port=args.web_port, grpc_port=args.grpc_port))
    except (UsageError, TrainSuiteError, ObjectError, BackendError, CheckpointError, SessionLogError) as error:
        print(f"{PROG}: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

