"""A person as the adversary: the keyboard adversary, its session logs, and the real MuJoCo viewer.

The session tests run the real engine. Keys come from a script (HeadlessView) or, in the viewer
test, from xdotool under an Xvfb server that the test starts itself; the window is closed by
sending it WM_DELETE_WINDOW, as a window manager's close button does.
"""

from __future__ import annotations

import ctypes
import json
import os
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import psutil
import pytest

from adversaries.human_logs.log_reader import read_human_logs
from adversaries.keyboard import KEY_DIRECTIONS, KeyboardAdversary
from adversaries.replay import ReplayAdversary
from backends.protocol.pushes import DIRECTION_BY_NAME
from benchmarks.human.logs_cli import main as human_logs_main
from benchmarks.human.session import SessionConfig, ask_questionnaire, run_session
from benchmarks.human.session_writer import (
    FIRST_SESSION_ID,
    Questionnaire,
    SessionInfo,
    SessionWriter,
    read_questionnaires,
    summarize_questionnaires,
)
from benchmarks.human.views import HeadlessView, live_backend
from grasp_net.checkpoint import CheckpointInfo, save_checkpoint
from grasp_net.model import build_grasp_net
from objects.catalog import get_spec
from objects.model import load_study_object

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def start_checkpoint(tmp_path_factory) -> Path:
    """A freshly initialised grasp network: a session needs a start, not a good one."""
    path = tmp_path_factory.mktemp("start") / "start.safetensors"
    save_checkpoint(path, build_grasp_net(0), CheckpointInfo("none", "untrained", "mujoco", 0, 0))
    return path


def _headless(view: HeadlessView):
    def opener(ui: str, backend: str, scene, speed: float):
        engine = live_backend(backend, scene)
        engine.view = view
        return engine, view
    return opener


def _config(out: Path, start: Path, **changes) -> SessionConfig:
    fields = dict(backend="mujoco", object_name="bottle", batches=2, episodes_per_batch=3, practice=1,
                  response_s=0.3, speed=0.0, out=out, pretrained=start, record=False, ask=False)
    return SessionConfig(**(fields | changes))


# -- the adversary's logic -------------------------------------------------------------------------


def test_first_direction_key_in_the_window_is_the_push():
    view = HeadlessView(script=["x7 5", "3"])
    adversary = KeyboardAdversary(view, response_s=2.0)
    assert adversary.choose(None, np.random.default_rng(0)) == DIRECTION_BY_NAME["up"]
    assert adversary.choose(None, np.random.default_rng(0)) == DIRECTION_BY_NAME["right"]
    assert adversary.waited_s < 1.0


def test_keys_before_the_window_do_not_count_and_no_key_is_no_push():
    view = HeadlessView(script=[""])
    view.keys.press("2")  # pressed while the robot was still grasping
    adversary = KeyboardAdversary(view, response_s=0.2)
    started = time.monotonic()
    assert adversary.choose(None, np.random.default_rng(0)) is None
    assert 0.2 <= time.monotonic() - started < 1.5


def test_a_closed_window_is_no_push():
    view = HeadlessView(close_after=0)
    adversary = KeyboardAdversary(view, response_s=30.0)
    started = time.monotonic()
    assert adversary.choose(None, np.random.default_rng(0)) is None
    assert time.monotonic() - started < 1.0


def test_q_ends_the_session_like_closing_the_window():
    view = HeadlessView(script=["q3"])
    adversary = KeyboardAdversary(view, response_s=30.0)
    assert adversary.choose(None, np.random.default_rng(0)) is None
    assert view.quit_requested and not view.is_open


def test_keys_are_the_logs_action_indices():
    assert {key: d.index for key, d in KEY_DIRECTIONS.items()} == {str(i): i for i in range(1, 7)}


# -- a scripted session in the real engine ------------------------------------------------------


def test_session_logs_read_back_identically(tmp_path, start_checkpoint):
    view = HeadlessView(script=["4", "x2", "", "6", "1", "3", "5"])
    writer = run_session(_config(tmp_path, start_checkpoint), view_opener=_headless(view), echo=lambda line: None)
    assert writer.session_id == FIRST_SESSION_ID
    assert writer.ended_by == "finished"
    logs = read_human_logs(tmp_path)
    assert logs.issues == ()
    (session,) = logs.sessions
    obj = load_study_object("bottle")
    assert (session.session_id, session.object_name, session.model_file, session.is_pilot) == (
        FIRST_SESSION_ID, "bottle", get_spec("bottle").study_model_file, False)
    assert (session.alpha, session.force_n, session.down_force_n) == (obj.alpha, obj.push_force_n,
                                                                       obj.push_down_force_n)
    # The reward log: every learning episode, none of the practice.
    assert [(r.episode, r.grasp_success, r.reward) for r in session.episodes] == [
        (e["episode"], e["lifted"], e["reward"]) for e in writer.episodes]
    assert len(session.episodes) == 6 and len(writer.practice) == 1
    # The error log: one line per push, as the person chose it.
    pushed = [e for e in writer.episodes if e["push"] is not None]
    assert [(p.episode, p.robot_kept, p.direction.name) for p in session.pushes] == [
        (e["episode"], e["held"], e["push"]) for e in pushed]
    assert pushed, "the scripted session should have pushed at least once"
    # The script's keys, in window order (practice first, "" = no push), gave exactly these pushes.
    chosen = [KEY_DIRECTIONS[c].name for keys in view.script[: view.windows]
              for c in [next((k for k in keys if k in KEY_DIRECTIONS), None)] if c]
    practice_pushes = [p["push"] for p in writer.practice if p["push"]]
    assert practice_pushes + [e["push"] for e in pushed] == chosen
    # replay: accepts the session and plays the same pushes.
    replay = ReplayAdversary(logs.sessions, FIRST_SESSION_ID)
    assert [d.name for d in replay.pushes] == [e["push"] for e in pushed]
    sidecar = json.loads(writer.sidecar_path.read_text())
    assert sidecar["ended_by"] == "finished" and sidecar["backend"] == "mujoco"
    assert len(sidecar["episodes"]) == 6 and len(sidecar["practice"]) == 1
    assert (tmp_path / "sessions" / f"session_{FIRST_SESSION_ID}-checkpoints" / "batch-2.safetensors").exists()


def test_closing_the_window_keeps_what_was_done(tmp_path, start_checkpoint):
    view = HeadlessView(script=["1"], close_after=1)
    said: list[str] = []
    writer = run_session(_config(tmp_path, start_checkpoint, practice=0, batches=5, episodes_per_batch=9, record=True),
                         view_opener=_headless(view), echo=said.append)
    assert not [line for line in said if line.startswith("recording stopped")]
    assert writer.ended_by == "window_closed"
    (session,) = read_human_logs(tmp_path).sessions
    assert 1 <= len(session.episodes) < 45
    assert [(r.episode, r.grasp_success) for r in session.episodes] == [
        (e["episode"], e["lifted"]) for e in writer.episodes]
    assert json.loads(writer.sidecar_path.read_text())["ended_by"] == "window_closed"
    assert writer.recording_path.stat().st_size > 0


# -- the questions ----------------------------------------------------------------------------------


def test_questionnaire_reprompts_and_skips():
    replies = iter(["9", "six", "6", "", "it pushed back"])
    said = []
    answers = ask_questionnaire(read=lambda prompt: next(replies), write=said.append)
    assert answers == Questionnaire(robot_learned=6, performance_improved=None, comment="it pushed back")
    assert sum("please answer a whole number 1..7" in line for line in said) == 2


def test_questionnaire_summary_and_cronbach_alpha(tmp_path, capsys):
    answers = [(6, 5, "it learned"), (3, 4, ""), (7, 7, "much better"), (2, 1, "")]
    info = SessionInfo("bottle", "bottle.xml", "mujoco", 0.2, 3.5, 1.0, 128, 9)
    for learned, improved, comment in answers:
        writer = SessionWriter(tmp_path, info)
        writer.add_episode(0, True, DIRECTION_BY_NAME["left"], True)
        writer.finish("finished", Questionnaire(learned, improved, comment))
    read = read_questionnaires(tmp_path)
    assert sorted(read) == [FIRST_SESSION_ID + i for i in range(4)]
    summary = summarize_questionnaires(read)
    items = np.array([[a, b] for a, b, _ in answers], dtype=float)
    k = items.shape[1]
    by_hand = k / (k - 1) * (1 - items.var(axis=0, ddof=1).sum() / items.sum(axis=1).var(ddof=1))
    assert summary["cronbach_alpha"]["value"] == pytest.approx(by_hand, abs=1e-4)
    assert summary["cronbach_alpha"]["n_sessions"] == 4
    assert summary["items"]["robot_learned"]["mean"] == pytest.approx(4.5)
    assert summary["comments"] == {str(FIRST_SESSION_ID): "it learned", str(FIRST_SESSION_ID + 2): "much better"}
    # benchmarks.human.logs_cli summarises the folder's sessions and their answers.
    out = tmp_path / "summary.json"
    assert human_logs_main([str(tmp_path), "--json", str(out)]) == 0
    written = json.loads(out.read_text())
    assert written["questionnaires"]["cronbach_alpha"]["value"] == pytest.approx(by_hand, abs=1e-4)
    assert written["total"]["sessions"] == 4
    assert "Cronbach's alpha" in capsys.readouterr().out


# -- the real MuJoCo viewer under Xvfb, driven by xdotool ------------------------------------------


def _close_window(display: str, window: int) -> None:
    """Ask a window to close with WM_DELETE_WINDOW, as a window manager's close button does."""
    xlib = ctypes.cdll.LoadLibrary("libX11.so.6")
    xlib.XOpenDisplay.restype = ctypes.c_void_p
    xlib.XOpenDisplay.argtypes = [ctypes.c_char_p]
    xlib.XInternAtom.restype = ctypes.c_ulong
    xlib.XInternAtom.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int]
    xlib.XSendEvent.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_int, ctypes.c_long, ctypes.c_void_p]
    xlib.XFlush.argtypes = xlib.XCloseDisplay.argtypes = [ctypes.c_void_p]

    class ClientMessage(ctypes.Structure):
        _fields_ = [("type", ctypes.c_int), ("serial", ctypes.c_ulong), ("send_event", ctypes.c_int),
                    ("display", ctypes.c_void_p), ("window", ctypes.c_ulong), ("message_type", ctypes.c_ulong),
                    ("format", ctypes.c_int), ("data", ctypes.c_long * 5), ("pad", ctypes.c_long * 12)]

    connection = xlib.XOpenDisplay(display.encode())
    assert connection, f"cannot open X display {display}"
    event = ClientMessage(type=33, window=window, format=32)  # 33: ClientMessage
    event.message_type = xlib.XInternAtom(connection, b"WM_PROTOCOLS", 0)
    event.data[0] = xlib.XInternAtom(connection, b"WM_DELETE_WINDOW", 0)
    xlib.XSendEvent(connection, window, 0, 0, ctypes.byref(event))
    xlib.XFlush(connection)
    xlib.XCloseDisplay(connection)


def _start_session(command: list[str], cwd: Path, env: dict) -> tuple[subprocess.Popen, list[str], threading.Event]:
    """Start a session CLI; its stdout lines are collected, and the event is set at the first lift."""
    session = subprocess.Popen(command, cwd=cwd, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    lifted = threading.Event()

    def read_stdout() -> None:
        try:
            for line in session.stdout:
                lines.append(line)
                if line.startswith("lifted:"):
                    lifted.set()
        except ValueError:
            pass  # the test's communicate() took the pipe over and closed it: the session has ended

    threading.Thread(target=read_stdout, daemon=True).start()
    return session, lines, lifted


def _wait_for_logged_push(out: Path) -> None:
    """The push is logged as its episode ends: wait (up to a minute) for the error log to have it."""
    error_log = out / "logs" / "human" / f"human_error_log{FIRST_SESSION_ID}.txt"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not error_log.read_text().strip():
        time.sleep(0.1)


DRIVEN_EPISODES = 30
"""The episodes of a session the GUI tests drive: it is ended at the first lift."""


def _drive_session(tmp_path: Path, start: Path, display: str, backend: str, window_name: str,
                   end_with: str) -> tuple[subprocess.Popen, str]:
    """Run the CLI in the engine's window; push right at the first lift, then end the session.

    end_with: "close" sends the window WM_DELETE_WINDOW, "kill" kills its X connection (what a window
    manager's close button does to a window that does not take WM_DELETE_WINDOW, as PyBullet's),
    "q" presses q.
    """
    # The session runs in tmp_path: MuJoCo writes MUJOCO_LOG.TXT into the working folder on a warning.
    env = os.environ | {"DISPLAY": display, "PYTHONPATH": str(ROOT)}
    # The stick: an untrained network's grasps lift it now and then in either engine (in a batch of
    # 30, MuJoCo's 11th since its landings are read after every physics step, PyBullet's 5th);
    # on the bottle they can miss for 30 episodes. The session ends at the first lift.
    command = [sys.executable, "-m", "benchmarks.human", "--backend", backend, "--object", "stick",
               "--batches", "1", "--episodes-per-batch", str(DRIVEN_EPISODES), "--practice", "0", "--response-s", "20",
               "--speed", "0", "--out", str(tmp_path), "--pretrained", str(start), "--no-rrd"]
    session, lines, lifted = _start_session(command, tmp_path, env)
    try:
        assert lifted.wait(90), f"no lift announced; stdout: {''.join(lines)}"
        found = subprocess.run(["xdotool", "search", "--sync", "--name", window_name], env=env, capture_output=True,
                               text=True, timeout=20)
        window = int(found.stdout.split()[0])
        subprocess.run(["xdotool", "windowfocus", "--sync", str(window), "key", "3"], env=env, check=True,
                       timeout=20)
        # The push is logged as its episode ends; then the session is ended from the window.
        _wait_for_logged_push(tmp_path)
        if end_with == "close":
            _close_window(display, window)
        elif end_with == "kill":
            subprocess.run(["xdotool", "windowkill", str(window)], env=env, check=True, timeout=20)
        else:
            subprocess.run(["xdotool", "windowfocus", "--sync", str(window), "key", "q"], env=env, check=True,
                           timeout=20)
        _, stderr = session.communicate("5\n6\nthe robot held on\n", timeout=60)
    finally:
        if session.poll() is None:
            session.kill()
    return session, stderr


def _check_driven_session(tmp_path: Path, ended_by: str) -> None:
    (session,) = read_human_logs(tmp_path).sessions
    (pushed,) = session.pushes
    assert pushed.direction.name == "right"
    sidecar = json.loads((tmp_path / "sessions" / f"session_{FIRST_SESSION_ID}.json").read_text())
    assert sidecar["ended_by"] == ended_by
    # Every episode finished before the end is in both the reward log and the sidecar; the end came
    # before the batch's last episode.
    assert 1 <= len(sidecar["episodes"]) < DRIVEN_EPISODES
    assert [(r.episode, r.grasp_success) for r in session.episodes] == [
        (e["episode"], e["lifted"]) for e in sidecar["episodes"]]
    assert sidecar["questionnaire"] == {"robot_learned": 5, "performance_improved": 6, "comment": "the robot held on"}


def test_real_mujoco_viewer_driven_by_xdotool(tmp_path, start_checkpoint, xvfb):
    session, stderr = _drive_session(tmp_path, start_checkpoint, xvfb, "mujoco", "^MuJoCo", end_with="close")
    assert session.returncode == 0, stderr
    _check_driven_session(tmp_path, "window_closed")


def test_real_pybullet_gui_q_ends_the_session(tmp_path, start_checkpoint, xvfb):
    session, stderr = _drive_session(tmp_path, start_checkpoint, xvfb, "pybullet", "^Bullet Physics", end_with="q")
    assert session.returncode == 0, stderr
    _check_driven_session(tmp_path, "quit_key")


def test_real_pybullet_gui_closed_by_the_window_manager(tmp_path, start_checkpoint, xvfb):
    # PyBullet's window sets no WM_DELETE_WINDOW, so a window manager's close button kills its X
    # connection (XKillClient, as xdotool windowkill does) and Xlib ends the process that holds it.
    session, stderr = _drive_session(tmp_path, start_checkpoint, xvfb, "pybullet", "^Bullet Physics",
                                     end_with="kill")
    assert session.returncode == 0, stderr
    _check_driven_session(tmp_path, "window_closed")
    env = os.environ | {"DISPLAY": xvfb}
    left = subprocess.run(["xdotool", "search", "--name", "^Bullet Physics"], env=env, capture_output=True, text=True)
    assert left.stdout.split() == [], "the window's process should be gone"


# -- the terminal UI and its live web viewer --------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _http_status(url: str) -> int | None:
    try:
        with urllib.request.urlopen(url, timeout=5) as reply:
            return reply.status
    except OSError:
        return None


def test_terminal_ui_serves_the_live_view_and_stops_with_the_session(tmp_path, start_checkpoint):
    web_port, grpc_port = _free_port(), _free_port()
    command = [sys.executable, "-m", "benchmarks.human", "--backend", "mujoco", "--object", "bottle", "--ui",
               "terminal", "--web-port", str(web_port), "--grpc-port", str(grpc_port), "--batches", "1",
               "--episodes-per-batch", "9", "--practice", "0", "--response-s", "20", "--speed", "0", "--out",
               str(tmp_path), "--pretrained", str(start_checkpoint), "--no-rrd"]
    session, lines, lifted = _start_session(command, tmp_path, os.environ | {"PYTHONPATH": str(ROOT)})
    try:
        assert lifted.wait(90), f"no lift announced; stdout: {''.join(lines)}"
        (address,) = [line.split()[3] for line in lines if line.startswith("live view: open http://")]
        assert address.startswith(f"http://localhost:{web_port}/?url=")
        assert _http_status(address) == 200
        # By default the session and the web viewer it starts listen on this machine only.
        listening = {(c.laddr.ip, c.laddr.port) for process in [psutil.Process(session.pid),
                                                                 *psutil.Process(session.pid).children(recursive=True)]
                     for c in process.net_connections("inet") if c.status == psutil.CONN_LISTEN}
        assert listening >= {("127.0.0.1", web_port), ("127.0.0.1", grpc_port)}
        assert {ip for ip, _ in listening} == {"127.0.0.1"}, listening
        session.stdin.write("3")
        session.stdin.flush()
        _wait_for_logged_push(tmp_path)
        _, stderr = session.communicate("q5\n6\nthe robot held on\n", timeout=60)
    finally:
        if session.poll() is None:
            session.kill()
    assert session.returncode == 0, stderr
    _check_driven_session(tmp_path, "quit_key")
    # The viewer was served by the session's own process: nothing is left listening.
    assert _http_status(f"http://localhost:{web_port}/") is None
