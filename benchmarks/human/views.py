"""What a keyboard session shows the person: the engine's window, or the terminal and a live
Rerun viewer, and the live backends that report every step to it.

MuJoCo's window is the `mujoco.viewer` passive viewer; PyBullet's GUI runs in a child process
(benchmarks.human.pybullet_window) that mirrors the session's DIRECT physics client, so closing it ends
only that child; `--ui terminal` reads keys from the terminal while a live Rerun viewer (web or
native) shows the scene, listening on this machine only unless `--bind` says otherwise. Every view
is also the session's `KeySource`.
"""

from __future__ import annotations

import ipaddress
import math
import os
import re
import select
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
from abc import abstractmethod
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TextIO

import numpy as np

from adversaries.keyboard import QUIT_KEYS, KeyEvents, KeySource
from backends import Backend, BackendError, check_backend, engine_module
from backends.world.scene import Scene
from benchmarks.human.pybullet_window import Frame, PybulletGuiWindow, View
from benchmarks.protocol_suite.recording import ARROW_M_PER_N, collision_archetypes
from benchmarks.protocol_suite.recording import ARROW_RGBA as PUSH_RGBA

UI_NAMES = ("viewer", "terminal")
RERUN_VIEWERS = ("web", "native")

LIVE_VIEW_BIND = "127.0.0.1"
"""Where the terminal UI's live view listens unless told otherwise: this machine only, so that no one
else on the network can watch a participant's session (an ssh tunnel reaches it from elsewhere)."""

WEB_PORT = 9090
"""The web viewer's HTTP port unless told otherwise (Rerun's own default)."""
GRPC_PORT = 9876
"""The port the live data is served on, or the desktop viewer listens on, unless told otherwise (Rerun's)."""

RERUN_START_S = 15.0
"""How long a Rerun process started by the session may take to listen on its port."""

FRAME_INTERVAL_S = 1.0 / 30.0
"""Shortest wall-clock interval between two redraws of the scene."""

VIEW_LOOKAT = (0.0, 0.1, 0.2)
"""Where every engine's window looks: the grasp above the table centre, from the front right."""
VIEW_DISTANCE_M = 1.0
VIEW_AZIMUTH_DEG = 150.0
VIEW_ELEVATION_DEG = -20.0


# -- what the session shows -----------------------------------------------------------------------


class SessionView(KeySource):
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
        self.closed_as = "window_closed"
        """How a session that this view ended is logged (a web participant's: "disconnected")."""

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

    def stop_keys(self) -> None:
        """Stop reading keys and give the terminal back, before the questions are asked."""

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


VIEWER_CLOSE_TIMEOUT_S = 10.0
"""How long closing the MuJoCo viewer waits for its thread to destroy the window."""


# -- MuJoCo: the passive viewer ------------------------------------------------------------------


def _mujoco_view_classes():
    import mujoco
    import mujoco.viewer

    from backends.engines.mujoco_engine import MujocoBackend, MujocoSettings

    class LiveMujocoBackend(_LiveBackend, MujocoBackend):
        """The MuJoCo backend, reporting its steps to a view."""

    class MujocoViewerView(SessionView):
        """mujoco.viewer's passive viewer on the backend's model and data, with a key callback.

        Text goes in the viewer's overlay (Handle.set_texts), the push as an arrow in user_scn.
        """

        def __init__(self, backend: MujocoBackend, speed: float) -> None:
            super().__init__(speed)
            self.backend = backend
            running = set(threading.enumerate())
            self.handle = mujoco.viewer.launch_passive(
                backend.model, backend.data, key_callback=self._on_key, show_left_ui=False, show_right_ui=False
            )
            # The viewer's own (daemon) thread, which destroys its window when it ends.
            self._viewer_threads = [t for t in threading.enumerate() if t not in running]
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
            # close() only asks the viewer to end. Its thread then destroys the window; a process
            # that exits before that has GLFW torn down under it (at exit, a segfault after
            # everything was saved: seen once under a loaded CI). So wait for it.
            self.handle.close()
            for thread in self._viewer_threads:
                thread.join(timeout=VIEWER_CLOSE_TIMEOUT_S)

    def open_mujoco(scene: Scene, speed: float) -> tuple[Backend, SessionView]:
        backend = LiveMujocoBackend(scene, MujocoSettings())
        view = MujocoViewerView(backend, speed)
        backend.view = view
        return backend, view

    return open_mujoco


# -- PyBullet: its GUI ---------------------------------------------------------------------------


class PybulletGuiView(SessionView):
    """PyBullet's GUI, shown by a child process (benchmarks.human.pybullet_window) that mirrors the backend.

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


def bind_address(text: str) -> str:
    """The IP address a live view is to listen on, as Rerun's own `--bind` takes it.

    Raises:
        BackendError: If the text is not an IP address.
    """
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise BackendError(f"--bind takes an IP address to listen on (127.0.0.1: this machine only, 0.0.0.0: "
                           f"every interface), got {text!r}") from None


def _reach_host(address: str) -> str:
    """The host, as written in a URL, at which this machine reaches a server listening on `address`."""
    ip = ipaddress.ip_address(address)
    if ip.is_unspecified:
        return "127.0.0.1"
    return f"[{ip}]" if ip.version == 6 else str(ip)


def _is_listening(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host.strip("[]"), port), timeout=0.5):
            return True
    except OSError:
        return False


def _rerun_cli() -> str:
    """The Rerun CLI binary that rerun-sdk installs, or $RERUN_CLI_PATH (rerun_cli's own override).

    The binary itself, not the `rerun` script on PATH: that script is a Python wrapper around a child
    process, and stopping the wrapper would leave the child running.
    """
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    import rerun_cli

    return str(Path(rerun_cli.__file__).with_name("rerun"))


def _start_rerun(arguments: list[str], reach: str, port: int, what: str, detach: bool) -> subprocess.Popen:
    """Start the Rerun CLI and wait until it listens on `port`.

    Raises:
        BackendError: If it exits first (with its last line of output) or does not listen in time.
    """
    output = tempfile.TemporaryFile()
    # RERUN_APP_ONLY, as rerun.spawn sets it: the process is only an app (no analytics prompt).
    process = subprocess.Popen([_rerun_cli(), *arguments], stdin=subprocess.DEVNULL, stdout=output,
                               stderr=subprocess.STDOUT, start_new_session=detach,
                               env=os.environ | {"RERUN_APP_ONLY": "true"})
    deadline = time.monotonic() + RERUN_START_S
    while not _is_listening(reach, port):
        if process.poll() is not None:
            output.seek(0)
            lines = [re.sub(r"\x1b\[[0-9;]*m", "", line).strip()
                     for line in output.read().decode(errors="replace").splitlines()]
            last = next((line for line in reversed(lines) if line), f"exit code {process.returncode}")
            raise BackendError(f"cannot start Rerun's {what}: {last}")
        if time.monotonic() > deadline:
            _terminate(process)
            raise BackendError(f"Rerun's {what} did not listen on port {port} within {RERUN_START_S:g} s")
        time.sleep(0.05)
    return process


def _terminate(process: subprocess.Popen) -> None:
    process.terminate()
    try:
        process.wait(timeout=5)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


class TerminalView(SessionView):
    """Keys from the terminal (no Enter needed when it is a terminal), the scene in a live Rerun viewer.

    The view is fed link and object poses, the push arrow and the status text as the engine steps.
    `q` quits the session, as closing a window does.

    Args:
        backend: The live backend whose state is shown.
        speed: Simulated seconds per wall-clock second.
        stdin: Where the keys come from.
        viewer: "web": this process serves the data over gRPC on `grpc_port`, a Rerun CLI child
            process serves the web viewer on `web_port`, and the view prints the viewer's address;
            open it in a browser. It renders with software WebGL too (Chromium:
            --enable-unsafe-swiftshader), and both stop when the view closes.
            "native": spawns Rerun's desktop viewer listening on `grpc_port` (or streams to one
            already listening there); it needs a GPU driver that wgpu can draw with (Mesa's llvmpipe
            cannot: it exits, or shows black), and it stays open after the session.
        web_port: The web viewer's HTTP port.
        grpc_port: The port the data is served on (web) or the desktop viewer listens on (native).
        bind: The IP address both listen on (LIVE_VIEW_BIND: this machine only; "0.0.0.0": every
            interface).
        echo: Receives the line that says where the viewer is.

    Raises:
        BackendError: If `viewer` or `bind` cannot be used, or the viewer cannot start.
    """

    def __init__(self, backend: Backend, speed: float, stdin: TextIO = sys.stdin, viewer: str = "web",
                 web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT, bind: str = LIVE_VIEW_BIND,
                 echo: Callable[[str], None] = print) -> None:
        import rerun as rr

        if viewer not in RERUN_VIEWERS:
            raise BackendError(f"unknown Rerun viewer {viewer!r}; choose from {', '.join(RERUN_VIEWERS)}")
        bind = bind_address(bind)
        super().__init__(speed)
        self.backend = backend
        self._rr = rr
        self._stdin = stdin
        self._stop = threading.Event()
        self._saved_tty = None
        self._web_viewer: subprocess.Popen | None = None
        self._desktop_viewer: subprocess.Popen | None = None
        self.stream = rr.RecordingStream("hagbench-human")
        reach = _reach_host(bind)
        grpc_url = f"rerun+http://{reach}:{grpc_port}/proxy"
        try:
            if viewer == "web":
                self._serve_web(bind, reach, web_port, grpc_port, grpc_url, echo)
            elif viewer == "native":
                if not _is_listening(reach, grpc_port):
                    # rerun.spawn takes no bind address, and its viewer listens on every interface.
                    self._desktop_viewer = _start_rerun(
                        [f"--port={grpc_port}", "--bind", bind, "--memory-limit=75%", "--expect-data-soon"],
                        reach, grpc_port, "desktop viewer", detach=True)
                self.stream.connect_grpc(grpc_url)
                echo("live view: Rerun's desktop viewer (it stays open after the session; close it when done)")
        except (RuntimeError, OSError, BackendError) as error:
            self._stop_web_viewer()
            self.stream.disconnect()
            if isinstance(error, BackendError):
                raise
            raise BackendError(f"cannot start Rerun's {viewer} viewer: {str(error).splitlines()[0]}") from None
        scene = backend.scene
        log = self.stream.log
        log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        half = scene.table.half_extents
        log("/world/table", rr.Boxes3D(half_sizes=[half], centers=[(0.0, 0.0, -half[2])],
                                       colors=[scene.table.rgba], fill_mode="solid"), static=True)
        for link in scene.robot.links:
            for archetype in collision_archetypes(link.collisions, (0.7, 0.7, 0.75, 1.0)):
                log(f"/world/robot/{link.name}", archetype, static=True)
        for i, part in enumerate(scene.obj.parts):
            log(f"/world/object/part{i}", rr.Mesh3D(vertex_positions=np.asarray(part.vertices),
                                                    triangle_indices=np.asarray(part.faces),
                                                    albedo_factor=scene.obj.rgba), static=True)
        self._frame = 0
        self._reader = threading.Thread(target=self._read_keys, daemon=True)
        self._reader.start()

    def _serve_web(self, bind: str, reach: str, web_port: int, grpc_port: int, grpc_url: str,
                   echo: Callable[[str], None]) -> None:
        """Serve the data over gRPC from this process and the web viewer from a Rerun CLI child, both on `bind`.

        rerun.serve_grpc and rerun.serve_web_viewer listen on every interface and take no address; the
        gRPC server sink takes one (bind_ip), and for the web viewer the CLI's --bind is the supported way.
        """
        rr = self._rr
        page_host = "localhost" if reach == "127.0.0.1" else reach
        everywhere = ipaddress.ip_address(bind).is_unspecified
        # The page fetches the data from another origin (port), and Rerun's server allows only
        # localhost's origins unless told more.
        if everywhere:
            origins = [f"http://*:{web_port}"]  # the page is opened by whatever name this machine has
        elif page_host == "localhost":
            origins = []
        else:
            origins = [f"http://{page_host}:{web_port}"]
        if _is_listening(reach, web_port):
            raise BackendError(f"port {web_port} is already in use; choose another --web-port")
        self.stream.set_sinks(rr.GrpcServerSink(bind_ip=bind, port=grpc_port, cors_allow_origin=origins))
        self._web_viewer = _start_rerun(["--serve-web", "--bind", bind, f"--web-viewer-port={web_port}", grpc_url],
                                        reach, web_port, "web viewer", detach=False)
        where = " (from another machine: this machine's name for localhost and 127.0.0.1)" if everywhere else ""
        echo(f"live view: open http://{page_host}:{web_port}/?url={urllib.parse.quote(grpc_url, safe='')} "
             f"in a browser{where}")

    def _stop_web_viewer(self) -> None:
        if self._web_viewer is not None:
            _terminate(self._web_viewer)
            self._web_viewer = None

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
        """Stop reading keys and flush; the web viewer and its gRPC server stop listening (a desktop
        viewer stays open)."""
        self.stop_keys()
        self.stream.flush()
        if self._web_viewer is not None:
            self._stop_web_viewer()
            self.stream.disconnect()


def live_backend(backend_name: str, scene: Scene) -> Backend:
    """The named engine's backend (DIRECT for PyBullet) reporting its steps to a view set later.

    Raises:
        BackendError: If the backend is unknown.
    """
    module = engine_module(backend_name)
    live = type(f"Live{module.ENGINE.__name__}", (_LiveBackend, module.ENGINE), {})
    return live(scene, module.SETTINGS())


def open_view(ui: str, backend_name: str, scene: Scene, speed: float, rerun_viewer: str = "web",
              web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT,
              bind: str = LIVE_VIEW_BIND) -> tuple[Backend, SessionView]:
    """Build the scene in a backend that shows itself in the chosen UI.

    rerun_viewer, web_port, grpc_port and bind choose the terminal UI's live view (see TerminalView).

    Raises:
        BackendError: If the backend or UI is unknown, or the engine's window cannot open.
    """
    check_backend(backend_name)
    if ui == "terminal":
        backend = live_backend(backend_name, scene)
        try:
            view = TerminalView(backend, speed, viewer=rerun_viewer, web_port=web_port, grpc_port=grpc_port,
                                bind=bind)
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
    if backend_name != "pybullet":
        raise BackendError(f"{backend_name} has no window of its own here (SAPIEN's viewer needs Vulkan); "
                           "try --ui terminal")
    backend = live_backend(backend_name, scene)
    try:
        view = PybulletGuiView(backend, speed)
    except BackendError:
        backend.close()
        raise
    backend.view = view
    return backend, view
