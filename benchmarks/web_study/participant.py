"""One participant's session, in a process of its own: the keyboard session's code, with the
browser as its window.

The server (benchmarks.web_study.server) starts `run_participant` in a process of its own for each
participant it admits (forked from a fork server that has imported this module), with two
queues: `inbox` carries the participant's pushes, answers and a disconnect to the session;
`outbox` carries what the page shows (the scene once, then frames, the status text, the response
window's opening and closing, the questions, the end). The session itself is
benchmarks.human.session.run_session, unchanged: the same Algorithm 1, practice, logs in the
public format, sidecar and Rerun recording as at the keyboard.
"""

from __future__ import annotations

import multiprocessing
import queue
import time

import numpy as np

from adversaries.keyboard import KEY_DIRECTIONS
from backends import Backend
from backends.world.scene import Scene
from benchmarks.human.session import SessionConfig, run_session
from benchmarks.human.session_writer import AGREEMENT_SCALE, QUESTION_ITEMS, Questionnaire
from benchmarks.human.views import SessionView, live_backend

QUESTION_TIMEOUT_S = 600.0
"""How long the questions wait for the participant's answers before the session is saved without them."""

COMMENT_CHARS = 1000
"""The longest comment kept."""


def _pose(position: np.ndarray, quaternion_wxyz: np.ndarray) -> list[float]:
    """x y z and the quaternion x y z w (three.js's order), rounded to what a screen shows."""
    w, x, y, z = (float(v) for v in quaternion_wxyz)
    return [round(float(v), 5) for v in (*position, x, y, z, w)]


def scene_message(scene: Scene) -> dict:
    """What the page draws once: the table, each robot link's collision primitives in its frame
    (the shapes every engine simulates), the object's convex parts, and the six push directions."""
    links = []
    for link in scene.robot.links:
        shapes = [{"kind": c.kind, "size": [float(v) for v in c.size],
                   "matrix": [round(float(v), 6) for v in np.asarray(c.transform).T.ravel()]}  # column-major
                  for c in link.collisions]
        links.append({"name": link.name, "finger": link.name in scene.robot.finger_links, "shapes": shapes})
    parts = [{"vertices": np.round(np.asarray(part.vertices, dtype=float), 5).ravel().tolist(),
              "faces": np.asarray(part.faces, dtype=int).ravel().tolist()} for part in scene.obj.parts]
    return {"type": "scene", "table": {"half_extents": [float(v) for v in scene.table.half_extents],
                                       "rgba": [float(v) for v in scene.table.rgba]},
            "links": links, "object": {"name": scene.obj.name, "parts": parts,
                                       "rgba": [float(v) for v in scene.obj.rgba]},
            "directions": [{"key": int(key), "name": d.name, "unit": list(d.unit)}
                           for key, d in KEY_DIRECTIONS.items()]}


class WebView(SessionView):
    """The participant's browser as the session's window.

    Frames go out at the keyboard views' rate (views.FRAME_INTERVAL_S); pushes come in as keys
    "1".."6" (the page sends the direction's index 0..5, the server checks it); a disconnect closes
    the window, and the session is saved as "disconnected".
    """

    def __init__(self, backend: Backend, speed: float, inbox: multiprocessing.Queue,
                 outbox: multiprocessing.Queue, response_s: float) -> None:
        super().__init__(speed)
        self.backend, self.inbox, self.outbox, self.response_s = backend, inbox, outbox, response_s
        self.connected = True
        self.closed_as = "disconnected"
        self.answers: dict | None = None
        self._window_open = False
        outbox.put(scene_message(backend.scene))

    def window_open(self) -> bool:
        return self.connected

    def poll(self) -> None:
        while True:
            try:
                message = self.inbox.get_nowait()
            except queue.Empty:
                return
            self._take(message)

    def _take(self, message: dict) -> None:
        if message.get("type") == "disconnect":
            self.connected = False
        elif message.get("type") == "push":
            self.press(str(message["direction"] + 1))
        elif message.get("type") == "answers":
            self.answers = message

    def draw(self, force_n: np.ndarray, object_position: np.ndarray) -> None:
        del object_position
        backend = self.backend
        self.outbox.put({"type": "frame", "links": {name: _pose(p, q) for name, (p, q) in backend.link_poses().items()},
                         "object": _pose(*backend.object_pose()),
                         "force": [round(float(v), 3) for v in force_n], "status": self.status})

    def window_opened(self) -> None:
        self._window_open = True
        self.outbox.put({"type": "window", "open": True, "seconds": self.response_s})

    def restart_clock(self) -> None:
        super().restart_clock()
        if self._window_open:
            self._window_open = False
            self.outbox.put({"type": "window", "open": False})

    def ask_questions(self) -> Questionnaire:
        """The study's two items and a comment, answered in the page; none if it does not answer."""
        low, high = AGREEMENT_SCALE
        self.outbox.put({"type": "questions", "scale": [low, high],
                         "items": [{"key": key, "text": text} for key, text in QUESTION_ITEMS]})
        deadline = time.monotonic() + QUESTION_TIMEOUT_S
        while self.answers is None and self.connected and time.monotonic() < deadline:
            try:
                self._take(self.inbox.get(timeout=0.2))
            except queue.Empty:
                continue
        answers = self.answers or {}
        values = {key: answers.get(key) if isinstance(answers.get(key), int) and low <= answers.get(key) <= high
                  else None for key, _ in QUESTION_ITEMS}
        comment = answers.get("comment") if isinstance(answers.get("comment"), str) else ""
        return Questionnaire(**values, comment=comment[:COMMENT_CHARS])


def episodes_summary(episodes: list[dict]) -> dict:
    """A session's episodes (its writer's, or its sidecar's) in the figures the participant and the
    researcher's page are shown: episodes, lifts, pushes, snatches, and the robot's lifts in its
    first and last batch (lifted, of how many)."""
    pushed = [e for e in episodes if e["push"] is not None]
    batches = sorted({e.get("batch", 0) for e in episodes})

    def lifted(batch: int) -> list[int]:
        chosen = [e["lifted"] for e in episodes if e.get("batch", 0) == batch]
        return [sum(chosen), len(chosen)]

    return {"episodes": len(episodes), "lifts": sum(e["lifted"] for e in episodes), "pushes": len(pushed),
            "snatched": sum(e["held"] is False for e in pushed),
            "first_batch_lifted": lifted(batches[0]) if batches else None,
            "last_batch_lifted": lifted(batches[-1]) if batches else None}


def run_participant(config: SessionConfig, inbox: multiprocessing.Queue, outbox: multiprocessing.Queue) -> None:
    """The participant's whole session; the last message is "ended" (or "failed", with one line)."""
    views: list[WebView] = []

    def opener(ui: str, backend_name: str, scene: Scene, speed: float) -> tuple[Backend, SessionView]:
        del ui
        backend = live_backend(backend_name, scene)
        view = WebView(backend, speed, inbox, outbox, config.response_s)
        backend.view = view
        views.append(view)
        return backend, view

    def ask() -> Questionnaire:
        return views[0].ask_questions() if views and views[0].connected else Questionnaire(None, None, "")

    try:
        writer = run_session(config, opener, ask, echo=lambda line: None)
    except Exception as error:  # noqa: BLE001 - reported to the server in one line; the session's files stay
        first = str(error).splitlines()[0] if str(error) else ""
        outbox.put({"type": "failed", "error": f"{type(error).__name__}: {first}"})
        return
    outbox.put({"type": "ended", "summary": {"session_id": writer.session_id, "ended_by": writer.ended_by,
                                             **episodes_summary(writer.episodes)}})

