"""The web study's server in this process (Starlette's test client), with real sessions on a real
engine: who may connect, what is served, what a push must be, the lobby, a lost connection, the
rate limits and the shutdown. The browser itself: tests/test_web_study_browser.py."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import stat
import time
from pathlib import Path

import pytest

pytest.importorskip("starlette", reason="the web extra is not installed (pip install -e '.[web]')")

from starlette.testclient import TestClient  # noqa: E402
from starlette.websockets import WebSocketDisconnect  # noqa: E402

from adversaries.factory import make_adversary  # noqa: E402
from adversaries.human_logs.log_reader import read_human_logs  # noqa: E402
from backends.world.scene import make_scene  # noqa: E402
from benchmarks.human.session import SessionConfig  # noqa: E402
from benchmarks.human.session_writer import claim_session_id  # noqa: E402
from benchmarks.learning.pretrain import ensure_pretrained  # noqa: E402
from benchmarks.plumbing.presets import train_settings  # noqa: E402
from benchmarks.study.runner import object_sessions  # noqa: E402
from benchmarks.web_study.limits import Limits  # noqa: E402
from benchmarks.web_study.page_files import missing_page_files  # noqa: E402
from benchmarks.web_study.server import CONSENT_VERSION, StudyServer, StudyServerConfig  # noqa: E402
from grasp_net.checkpoint import CheckpointInfo, save_checkpoint  # noqa: E402
from grasp_net.model import build_grasp_net  # noqa: E402
from objects.model import load_study_object  # noqa: E402
from tests.conftest import run_here  # noqa: E402

ORIGIN = {"origin": "http://testserver"}
TOKEN = "researcher-token"


@pytest.fixture(scope="module")
def start() -> Path:
    """The smoke pretraining in PyBullet (the project cache's, shared with the other tests)."""
    return ensure_pretrained("pybullet", "baxter", train_settings("smoke").pretrain).path


def _server(out: Path, start: Path | None = None, slots: int = 1, **limits) -> StudyServer:
    # The stick, from the smoke pretraining: episodes 3 and 4 of seed 0 lift it in PyBullet.
    session = SessionConfig(backend="pybullet", object_name="stick", batches=1, episodes_per_batch=4, practice=0,
                            response_s=1.5, speed=0.0, out=out, pretrained=start, record=True)
    return StudyServer(StudyServerConfig(session=session, slots=slots, researcher_token=TOKEN,
                                         limits=dataclasses.replace(Limits(), **limits)))


def _joined(client: TestClient, pid: str | None = None) -> dict:
    """A new participant: the headers of their socket (the page's origin and their cookie). The
    client's cookie jar is emptied, so that one client (one event loop, as the real server has)
    can hold several participants."""
    client.cookies.clear()
    reply = client.post("/join", headers=ORIGIN, json={"pid": pid} if pid else {})
    assert reply.status_code == 200, reply.text
    token = reply.cookies["hagbench_participant"]
    client.cookies.clear()
    return ORIGIN | {"cookie": f"hagbench_participant={token}"}


def _until(socket, kind: str, limit_s: float = 90.0, seen: list | None = None) -> dict:
    """The next message of `kind` (the others go to `seen`); the server sends frames while a session plays."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        message = socket.receive_json()
        if message["type"] == kind:
            return message
        if seen is not None:
            seen.append(message)
        assert message["type"] != "done", message
    raise AssertionError(f"no {kind!r} message within {limit_s} s")


def test_the_page_and_its_files_are_there():
    assert missing_page_files() == [], "run: npm ci --prefix benchmarks/web_study/page"


def test_only_the_page_its_files_and_the_researchers_page_are_served(tmp_path):
    with TestClient(_server(tmp_path / "out")) as client:
        assert client.get("/").status_code == 200
        assert "importmap" in client.get("/").text
        for name in ("app.js", "style.css", "three.module.js", "three.core.js", "OrbitControls.js"):
            assert client.get(f"/static/{name}").status_code == 200, name
        page = client.get("/")
        assert "frame-ancestors 'none'" in page.headers["content-security-policy"]
        # Path traversal in every form, the project's own files and the sessions' files: 404.
        for path in ("/static/../server.py", "/static/..%2fserver.py", "/static/%2e%2e%2fserver.py",
                     "/static/%2e%2e/%2e%2e/pyproject.toml", "/static/page_files.py", "/static/", "/static",
                     "/static/app.js/../../cli.py", "/%2e%2e/%2e%2e/etc/passwd", "/..%2f..%2fetc%2fpasswd",
                     "/static/node_modules/three/package.json", "/static/%00app.js", "/sessions/session_201.json",
                     "/logs/config/config_log201.txt", "/participants/participants.jsonl", "/researcher",
                     "/researcher?token=wrong", "/index.html", "/page/app.js"):
            assert client.get(path).status_code == 404, path
        assert client.get(f"/researcher?token={TOKEN}").status_code == 200


def test_a_socket_needs_a_participants_token_and_the_pages_origin(tmp_path):
    with TestClient(_server(tmp_path / "out")) as client:
        # No token yet, then a made-up one: refused before the socket opens.
        with pytest.raises(WebSocketDisconnect) as refused, client.websocket_connect("/ws", headers=ORIGIN):
            pass
        assert refused.value.code == 1008
        client.cookies.set("hagbench_participant", "made-up")
        with pytest.raises(WebSocketDisconnect), client.websocket_connect("/ws", headers=ORIGIN):
            pass
        client.cookies.clear()
        # Another site's page cannot join or connect for a participant.
        assert client.post("/join", headers={"origin": "http://evil.example"}, json={}).status_code == 403
        headers = _joined(client)
        for origin in ("http://evil.example", None):
            wrong = {"cookie": headers["cookie"]} | ({"origin": origin} if origin else {})
            with pytest.raises(WebSocketDisconnect), client.websocket_connect("/ws", headers=wrong):
                pass
        # The right token and origin: the page's first message; a second socket with the token is refused.
        with client.websocket_connect("/ws", headers=headers) as socket:
            hello = socket.receive_json()
            assert hello["type"] == "hello" and hello["consent"]["version"] == CONSENT_VERSION
            with pytest.raises(WebSocketDisconnect), client.websocket_connect("/ws", headers=headers):
                pass


def test_new_sessions_per_address_and_messages_are_rate_limited(tmp_path):
    with TestClient(_server(tmp_path / "out", join_burst=3)) as client:
        for _ in range(3):
            _joined(client)
        assert client.post("/join", headers=ORIGIN, json={}).status_code == 429
    server = _server(tmp_path / "out2", close_after_ignored=50)
    with TestClient(server) as client:
        headers = _joined(client)
        with client.websocket_connect("/ws", headers=headers) as socket:
            socket.receive_json()
            # A flood of messages (each would be ignored anyway): past the bucket, the socket is closed.
            with pytest.raises(WebSocketDisconnect) as closed:
                for _ in range(500):
                    socket.send_text(json.dumps({"type": "push", "direction": 1}))
                socket.receive_json()
            assert closed.value.code == 1008
        # A binary message is ignored; a message over the size limit closes the socket.
        with client.websocket_connect("/ws", headers=_joined(client)) as socket:
            socket.receive_json()
            socket.send_bytes(b"\x00" * 10)
            socket.send_text("x" * 5000)
            with pytest.raises(WebSocketDisconnect) as closed:
                socket.receive_json()
            assert closed.value.code == 1009
        assert {p.state for p in server.participants.values()} == {"ended"}
        assert list(server.participants.values())[-1].ignored == 1
        # A join's body over the limit is refused.
        client.cookies.clear()
        assert client.post("/join", headers=ORIGIN, content=b"x" * 5000).status_code == 413


def test_two_participants_a_lobby_checked_pushes_and_a_lost_connection(tmp_path, start):
    out = tmp_path / "out"
    server = _server(out, start, slots=1)
    with TestClient(server) as client:
        headers_a, headers_b = _joined(client, pid="crowd-worker-1234"), _joined(client)
        a, b = server.participants.values()
        with client.websocket_connect("/ws", headers=headers_a) as socket_a, \
                client.websocket_connect("/ws", headers=headers_b) as socket_b:
            socket_a.receive_json(), socket_b.receive_json()
            # A push before consent, and consent of another version: ignored.
            socket_a.send_json({"type": "push", "direction": 2})
            socket_a.send_json({"type": "consent", "version": "0", "agree": True})
            socket_a.send_json({"type": "consent", "version": CONSENT_VERSION, "agree": True})
            playing = _until(socket_a, "playing")
            socket_b.send_json({"type": "consent", "version": CONSENT_VERSION, "agree": True})
            # One slot: B waits in the lobby, first in the queue; its pushes reach nothing.
            assert _until(socket_b, "lobby")["position"] == 1
            socket_b.send_json({"type": "push", "direction": 0})
            assert _until(socket_a, "scene")["object"]["name"] == "stick"
            # Early pushes (before the window), out of range or of the wrong type: ignored.
            ignored = a.ignored
            for direction in (2, 6, -1, "3", 2.0, True, None):
                socket_a.send_json({"type": "push", "direction": direction})
            window = _until(socket_a, "window")
            assert window["open"] and window["seconds"] == 1.5
            socket_a.send_json({"type": "push", "direction": 2})  # right: the push
            socket_a.send_json({"type": "push", "direction": 4})  # a second one in the same window: ignored
            questions = _until(socket_a, "questions")
            assert [item["key"] for item in questions["items"]] == ["robot_learned", "performance_improved"]
            assert a.ignored - ignored == 8
            socket_a.send_json({"type": "answers", "robot_learned": 6, "performance_improved": 9, "comment": "ok"})
            done = _until(socket_a, "done")
            assert done["code"] and done["summary"]["session_id"] == playing["session"]
            # A's session over, B gets the slot and its own session; then B's connection drops mid-session.
            b_playing = _until(socket_b, "playing")
            assert b_playing["session"] != playing["session"]
            _until(socket_b, "scene")
            _until(socket_b, "frame")
        # Both sockets closed: B's session ends, saved as disconnected; the slot is free again.
        deadline = time.monotonic() + 60
        while server.playing and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not server.playing and b.state == "ended"
    sidecars = {json.loads(p.read_text())["session_id"]: json.loads(p.read_text())
                for p in (out / "sessions").glob("session_*.json")}
    first_id, second_id = playing["session"], b_playing["session"]
    assert sidecars[first_id]["ended_by"] == "finished"
    assert sidecars[first_id]["questionnaire"] == {"robot_learned": 6, "performance_improved": None, "comment": "ok"}
    assert sidecars[second_id]["ended_by"] == "disconnected"
    # The first valid push in the window, and only it, is in A's log: right; B pushed nothing.
    logs = {s.session_id: s for s in read_human_logs(out).sessions}
    assert [p.direction.name for p in logs[first_id].pushes] == ["right"]
    assert list(logs[second_id].pushes) == []
    assert (out / "sessions" / f"session_{first_id}.rrd").is_file()
    # The external id only as a salted hash, in an owner-only file; never in a session's files.
    participants = out / "participants" / "participants.jsonl"
    assert stat.S_IMODE(os.stat(participants).st_mode) == 0o600
    lines = [json.loads(line) for line in participants.read_text().splitlines()]
    assert {line["session_id"] for line in lines} == {first_id, second_id}
    assert {line["consent_version"] for line in lines} == {CONSENT_VERSION}
    assert "crowd-worker-1234" not in participants.read_text()
    assert all("crowd-worker-1234" not in p.read_text(errors="ignore") for p in out.rglob("*") if p.is_file())
    # The researcher's page lists both.
    with TestClient(_server(out)) as client:
        page = client.get(f"/researcher?token={TOKEN}").text
        assert f"<td>{first_id}</td>" in page and f"<td>{second_id}</td>" in page and "disconnected" in page


def test_the_server_stops_with_no_worker_left_behind(tmp_path, start):
    server = _server(tmp_path / "out", start, slots=2)
    with TestClient(server) as client:
        with client.websocket_connect("/ws", headers=_joined(client)) as socket:
            socket.receive_json()
            socket.send_json({"type": "consent", "version": CONSENT_VERSION, "agree": True})
            _until(socket, "scene")
            (participant,) = server.participants.values()
            process = participant.process
            assert process.is_alive()
    # The client closed, the server shut down: the session's process is gone, its session saved.
    assert not process.is_alive()
    (sidecar,) = (tmp_path / "out" / "sessions").glob("session_*.json")
    assert json.loads(sidecar.read_text())["ended_by"] == "disconnected"


def test_the_study_takes_a_folder_of_online_sessions_as_its_human_rows(tmp_path, start):
    # Five one-episode sessions on the bottle, played through the server, all at once.
    out = tmp_path / "out"
    server = _server(out, start, slots=5)
    server.config = dataclasses.replace(server.config, session=dataclasses.replace(
        server.config.session, object_name="bottle", episodes_per_batch=1, record=False))
    with TestClient(server) as client:
        sockets = [client.websocket_connect("/ws", headers=_joined(client)) for _ in range(5)]
        for socket in sockets:
            socket.__enter__().receive_json()
            socket.send_json({"type": "consent", "version": CONSENT_VERSION, "agree": True})
        for socket in sockets:
            _until(socket, "questions")
            socket.send_json({"type": "answers", "robot_learned": None, "performance_improved": None, "comment": ""})
            _until(socket, "done")
            socket.__exit__(None, None, None)
    sessions = object_sessions(out, ("bottle",))
    assert len(sessions["bottle"]) == 5 == len(set(sessions["bottle"]))
    scene = make_scene("baxter", load_study_object("bottle"))
    replay = make_adversary(f"replay:{sessions['bottle'][0]}", scene.camera, 0.1, 0, logs_dir=out)
    assert replay.name.startswith("replay")


def _claim_many(root: str, count: int) -> list[int]:
    return [claim_session_id(Path(root)) for _ in range(count)]


def test_two_processes_claiming_session_numbers_at_once_never_get_the_same_one(tmp_path):
    with multiprocessing.get_context("fork").Pool(2) as pool:  # fork: no engine here, and no import to wait for
        first, second = pool.starmap(_claim_many, [(str(tmp_path), 40), (str(tmp_path), 40)])
    assert len(set(first) | set(second)) == 80


def test_without_the_web_extra_the_command_says_how_to_install_it_in_one_line(capsys, monkeypatch):
    from benchmarks.web_study import cli

    monkeypatch.setattr(cli, "WEB_MODULES", (*cli.WEB_MODULES, "hagbench_no_such_module"))
    code, stderr = run_here(capsys, "benchmarks.web_study.cli", "--backend", "pybullet", "--object", "bottle")
    assert code == 2
    assert stderr.strip().splitlines() == [
        "python -m benchmarks.web_study: error: the web study needs the web extra (hagbench_no_such_module not "
        "installed): pip install -c constraints.txt -e '.[web]'"]


@pytest.mark.parametrize("backend", ["mujoco", "physx"])
def test_a_session_plays_in_the_other_engines_too(tmp_path, backend):
    # One episode from an untrained start: the scene, frames, the questions and the end, in each engine.
    out = tmp_path / "out"
    server = _server(out)
    server.config = dataclasses.replace(server.config, session=dataclasses.replace(
        server.config.session, backend=backend, episodes_per_batch=1, record=False,
        pretrained=_untrained(tmp_path / "start.safetensors", backend)))
    with TestClient(server) as client:
        with client.websocket_connect("/ws", headers=_joined(client)) as socket:
            socket.receive_json()
            socket.send_json({"type": "consent", "version": CONSENT_VERSION, "agree": True})
            assert _until(socket, "scene")["links"]
            frame = _until(socket, "frame")
            assert len(frame["object"]) == 7 and frame["links"]
            _until(socket, "questions")
            socket.send_json({"type": "answers", "robot_learned": 2, "performance_improved": 2, "comment": ""})
            assert _until(socket, "done")["summary"]["episodes"] == 1
    (session,) = read_human_logs(out).sessions
    assert json.loads(next((out / "sessions").glob("session_*.json")).read_text())["backend"] == backend


def _untrained(path: Path, backend: str) -> Path:
    save_checkpoint(path, build_grasp_net(0), CheckpointInfo("none", "untrained", backend, 0, 0))
    return path
