"""The web study's server: a page, a WebSocket per participant, a lobby, a worker per session.

Routes (nothing else is served; every other path is a 404):

- `GET /`: the page (page/index.html).
- `GET /static/<name>`: one of the page's own files, by a fixed table of names (STATIC); no part
  of a URL ever becomes a file path.
- `POST /join`: a new participant. The server makes a random token and sets it in an HttpOnly,
  SameSite=Strict cookie. An external id (a crowd platform's, `?pid=` in the page's URL) is kept
  only as a salted hash, in an owner-only file under `<out>/participants/`.
- `WS /ws`: the participant's session. The token (cookie) and the Origin are checked before the
  socket is accepted; one socket per participant. Messages are size- and rate-limited; a push is
  taken only as an integer 0..5, once, while the response window is open.
- `GET /researcher?token=T`: the sessions, their snatch rates and the robot's lift rate in the
  first and last batch; T is printed when the server starts. Without it: 404.

A participant who has consented waits in the lobby until one of `slots` workers is free (the
page says where they stand), then plays in a process of their own (participant.run_participant).
A closed socket ends that participant's session, saved as "disconnected"; no one else's.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import dataclasses
import hashlib
import json
import multiprocessing
import os
import queue
import secrets
import threading
import time
from collections import deque
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from html import escape
from pathlib import Path
from urllib.parse import urlsplit

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect, WebSocketState

from benchmarks.human.session import SessionConfig
from benchmarks.human.session_writer import SIDECAR_DIR, claim_session_id
from benchmarks.web_study.limits import MAX_MESSAGE_BYTES, PID_CHARS, Limits
from benchmarks.web_study.page_files import PAGE_DIR, STATIC
from benchmarks.web_study.participant import COMMENT_CHARS, episodes_summary, run_participant

COOKIE = "hagbench_participant"
CONSENT_VERSION = "1"
CONSENT_TEXT = (
    "This is a research study of how people push objects out of a robot's grasp. You will play a game in "
    "your browser: a simulated robot arm grasps an object, and you choose a push that tries to knock it out "
    "of the hand. The robot learns from your pushes. The study records your pushes, their outcomes, the "
    "time you took, and your answers to two questions and a comment at the end. It records no name, no "
    "address and nothing about your computer; an id you arrived with is stored only in a one-way, salted "
    "form. Taking part is voluntary: you may stop at any time by closing the page, and what you did so far is "
    "kept unless you ask the researcher to delete it (quote your completion code). The session takes about "
    "15 minutes.")
"""The information and consent text, versioned by CONSENT_VERSION: a change of text is a new version."""

@dataclass(frozen=True)
class StudyServerConfig:
    """A web study.

    Attributes:
        session: The template of every participant's session (engine, object, sizes, out folder);
            each gets its own session id.
        slots: Sessions that run at once; later arrivals wait in the lobby.
        researcher_token: The researcher's page's token.
        origin: The page's public origin (e.g. https://study.example.org behind TLS); None: the
            Host header's, over http.
        secure_cookie: Mark the cookie Secure (behind TLS).
        limits: The rate limits.
    """

    session: SessionConfig
    slots: int
    researcher_token: str
    origin: str | None = None
    secure_cookie: bool = False
    limits: Limits = Limits()


class Bucket:
    """A token bucket: `take()` is True while the rate holds."""

    def __init__(self, per_s: float, burst: int) -> None:
        self.per_s, self.burst = per_s, burst
        self.tokens, self.stamp = float(burst), time.monotonic()

    def take(self) -> bool:
        now = time.monotonic()
        self.tokens = min(self.burst, self.tokens + (now - self.stamp) * self.per_s)
        self.stamp = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


@dataclass(eq=False)
class Participant:
    """One participant: their token, where they are (consent, lobby, playing, questions, done,
    ended) and, while they play, their worker and its queues."""

    token: str
    state: str = "consent"
    socket: WebSocket | None = None
    process: multiprocessing.Process | None = None
    inbox: multiprocessing.Queue | None = None
    session_id: int | None = None
    window_open: bool = False
    pushed: bool = False
    code: str | None = None
    external_hash: str | None = None
    summary: dict | None = None
    ignored: int = 0
    bucket: Bucket | None = None
    outgoing: asyncio.Queue = field(default_factory=asyncio.Queue)


class StudyServer:
    """The server's state and its Starlette application (`app`); the server is itself an ASGI application."""

    def __init__(self, config: StudyServerConfig) -> None:
        self.config = config
        self.out = Path(config.session.out)
        self.participants: dict[str, Participant] = {}
        self.lobby: deque[Participant] = deque()
        self.playing: set[Participant] = set()
        self.join_buckets: dict[str, Bucket] = {}
        # Workers fork from a server process that has imported the session's code (torch, the
        # learner) once: a participant's robot starts in a fraction of a second, not after an
        # interpreter's start and those imports (about 3 CPU-seconds each). That process has run
        # nothing but imports, so every worker starts from the same state.
        self.context = multiprocessing.get_context("forkserver")
        self.context.set_forkserver_preload(["benchmarks.web_study.participant"])
        self.loop: asyncio.AbstractEventLoop | None = None
        self.app = Starlette(routes=[
            Route("/", self.page),
            Route("/static/{name}", self.static),
            Route("/join", self.join, methods=["POST"]),
            WebSocketRoute("/ws", self.socket),
            Route("/researcher", self.researcher),
        ], lifespan=self.lifespan)

    async def __call__(self, scope, receive, send) -> None:
        """The server is an ASGI application: its Starlette app's."""
        await self.app(scope, receive, send)

    # -- life ---------------------------------------------------------------------------------------

    @contextlib.asynccontextmanager
    async def lifespan(self, app: Starlette) -> AsyncIterator[None]:
        del app
        self.loop = asyncio.get_running_loop()
        (self.out / "participants").mkdir(parents=True, exist_ok=True)
        try:
            yield
        finally:
            await self.shutdown()

    async def shutdown(self) -> None:
        """End every session (saved as disconnected) and leave no worker behind."""
        for participant in list(self.playing):
            self._tell(participant, {"type": "disconnect"})
        deadline = time.monotonic() + 15.0
        for participant in list(self.playing):
            process = participant.process
            while process is not None and process.is_alive() and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
        for participant in list(self.participants.values()):
            process = participant.process
            if process is not None and process.is_alive():
                process.terminate()
                process.join(5)
                if process.is_alive():
                    process.kill()
                    process.join(5)

    # -- plain routes ---------------------------------------------------------------------------------

    async def page(self, request: Request) -> Response:
        del request
        return FileResponse(PAGE_DIR / "index.html", media_type="text/html", headers=_SECURITY_HEADERS)

    async def static(self, request: Request) -> Response:
        entry = STATIC.get(request.path_params["name"])
        if entry is None or not entry[0].is_file():
            return Response("not found", status_code=404)
        return FileResponse(entry[0], media_type=entry[1], headers=_SECURITY_HEADERS)

    def _origin_ok(self, origin: str | None, host: str | None) -> bool:
        if origin is None:
            return False
        if self.config.origin is not None:
            return origin == self.config.origin
        return host is not None and urlsplit(origin).netloc == host and urlsplit(origin).scheme in ("http", "https")

    async def join(self, request: Request) -> Response:
        if not self._origin_ok(request.headers.get("origin"), request.headers.get("host")):
            return JSONResponse({"error": "wrong origin"}, status_code=403)
        known = self.participants.get(request.cookies.get(COOKIE, ""))
        if known is not None:
            return JSONResponse({"state": known.state})
        address = request.client.host if request.client else "?"
        limits = self.config.limits
        bucket = self.join_buckets.setdefault(address, Bucket(limits.joins_per_s, limits.join_burst))
        if not bucket.take():
            return JSONResponse({"error": "too many new sessions from this address; try again later"},
                                status_code=429)
        raw = b""
        async for chunk in request.stream():  # read no more than a message's limit
            raw += chunk
            if len(raw) > MAX_MESSAGE_BYTES:
                return JSONResponse({"error": "too large"}, status_code=413)
        try:
            body = json.loads(raw or b"{}")
        except ValueError:
            body = {}
        participant = Participant(secrets.token_urlsafe(32), bucket=Bucket(limits.messages_per_s,
                                                                           limits.message_burst))
        pid = body.get("pid") if isinstance(body, dict) else None
        if isinstance(pid, str) and pid.strip():
            participant.external_hash = self._hash(pid.strip()[:PID_CHARS])
        self.participants[participant.token] = participant
        response = JSONResponse({"state": participant.state})
        response.set_cookie(COOKIE, participant.token, httponly=True, samesite="strict",
                            secure=self.config.secure_cookie, path="/")
        return response

    async def researcher(self, request: Request) -> Response:
        given = request.query_params.get("token", "")
        if not secrets.compare_digest(given.encode(), self.config.researcher_token.encode()):
            return Response("not found", status_code=404)
        return HTMLResponse(self._researcher_page(), headers=_SECURITY_HEADERS)

    # -- the participant's socket -------------------------------------------------------------------

    async def socket(self, websocket: WebSocket) -> None:
        participant = self.participants.get(websocket.cookies.get(COOKIE, ""))
        if not self._origin_ok(websocket.headers.get("origin"), websocket.headers.get("host")) \
                or participant is None or participant.socket is not None:
            await websocket.close(code=1008)
            return
        await websocket.accept()
        participant.socket = websocket
        sender = asyncio.create_task(self._send_loop(participant, websocket))
        try:
            await self._send(participant, self._hello(participant))
            if participant.state in ("done", "ended"):
                await self._send(participant, self._final(participant))
                return
            while True:
                received = await websocket.receive()
                if received["type"] == "websocket.disconnect":
                    return
                text = received.get("text")
                if text is None:  # a binary message: the page sends none
                    participant.ignored += 1
                    continue
                if len(text.encode()) > MAX_MESSAGE_BYTES:
                    await websocket.close(code=1009)
                    return
                if not participant.bucket.take():
                    participant.ignored += 1
                    if participant.ignored > self.config.limits.close_after_ignored:
                        await websocket.close(code=1008)
                        return
                    continue
                try:
                    message = json.loads(text)
                except ValueError:
                    participant.ignored += 1
                    continue
                if isinstance(message, dict):
                    self._handle(participant, message)
        except WebSocketDisconnect:
            pass
        finally:
            sender.cancel()
            participant.socket = None
            self._lost(participant)

    def _handle(self, participant: Participant, message: dict) -> None:
        kind = message.get("type")
        if kind == "consent" and participant.state == "consent":
            if message.get("version") == CONSENT_VERSION and message.get("agree") is True:
                participant.state = "lobby"
                self.lobby.append(participant)
                self._admit()
                return
        elif kind == "push" and participant.state == "playing":
            direction = message.get("direction")
            if type(direction) is int and 0 <= direction <= 5 and participant.window_open and not participant.pushed:
                participant.pushed = True
                self._tell(participant, {"type": "push", "direction": direction})
                return
        elif kind == "answers" and participant.state == "questions":
            answers = {key: value if type(value := message.get(key)) is int else None
                       for key in ("robot_learned", "performance_improved")}
            comment = message.get("comment")
            self._tell(participant, {"type": "answers", **answers,
                                     "comment": comment[:COMMENT_CHARS] if isinstance(comment, str) else ""})
            participant.state = "finishing"
            return
        participant.ignored += 1

    def _lost(self, participant: Participant) -> None:
        """The socket closed: a session under way ends (saved as disconnected), a place in the lobby is given up."""
        if participant.state in ("done", "ended"):
            return
        if participant in self.lobby:
            self.lobby.remove(participant)
            self._positions()
        if participant.process is not None:
            self._tell(participant, {"type": "disconnect"})
        participant.state = "ended"

    # -- the lobby and the workers --------------------------------------------------------------------

    def _admit(self) -> None:
        while self.lobby and len(self.playing) < self.config.slots:
            participant = self.lobby.popleft()
            self._start(participant)
        self._positions()

    def _positions(self) -> None:
        for place, participant in enumerate(self.lobby, 1):
            self._queue_out(participant, {"type": "lobby", "position": place, "playing": len(self.playing),
                                          "slots": self.config.slots})

    def _start(self, participant: Participant) -> None:
        participant.session_id = claim_session_id(self.out)
        session = dataclasses.replace(self.config.session, session_id=participant.session_id, ask=True)
        inbox, outbox = self.context.Queue(), self.context.Queue()
        process = self.context.Process(target=run_participant, args=(session, inbox, outbox), daemon=True,
                                       name=f"hagbench-web-session-{participant.session_id}")
        process.start()
        participant.process, participant.inbox, participant.state = process, inbox, "playing"
        self.playing.add(participant)
        self._queue_out(participant, {"type": "playing", "session": participant.session_id})
        threading.Thread(target=self._pump, args=(participant, process, outbox), daemon=True).start()

    def _pump(self, participant: Participant, process: multiprocessing.Process, outbox: multiprocessing.Queue) -> None:
        """A thread per worker: its messages, handed to the event loop in order."""
        while True:
            try:
                message = outbox.get(timeout=0.5)
            except queue.Empty:
                if process.is_alive():
                    continue
                message = {"type": "failed", "error": f"the session's process ended (exit code {process.exitcode})"}
            except (EOFError, OSError):
                message = {"type": "failed", "error": "the session's process ended"}
            self.loop.call_soon_threadsafe(self._from_worker, participant, message)
            if message["type"] in ("ended", "failed"):
                return

    def _from_worker(self, participant: Participant, message: dict) -> None:
        kind = message["type"]
        if kind == "window":
            participant.window_open = message["open"]
            if message["open"]:
                participant.pushed = False
        elif kind == "questions" and participant.state == "playing":
            participant.state = "questions"
        elif kind in ("ended", "failed"):
            participant.summary = message.get("summary")
            participant.code = secrets.token_hex(4).upper()
            self._record(participant, message)
            if participant.state != "ended":  # ended: the participant left; their session is saved all the same
                participant.state = "done"
            participant.window_open = False
            self.playing.discard(participant)
            self._queue_out(participant, self._final(participant) | ({"error": message["error"]}
                                                                      if kind == "failed" else {}))
            self._admit()
            return
        self._queue_out(participant, message)

    def _tell(self, participant: Participant, message: dict) -> None:
        if participant.inbox is not None:
            participant.inbox.put(message)

    # -- sending ------------------------------------------------------------------------------------------

    def _queue_out(self, participant: Participant, message: dict) -> None:
        if participant.socket is not None:
            participant.outgoing.put_nowait(message)

    async def _send_loop(self, participant: Participant, websocket: WebSocket) -> None:
        """Sends a participant's messages in order; of frames waiting one after another only the last."""
        while True:
            message = await participant.outgoing.get()
            while message["type"] == "frame" and not participant.outgoing.empty():
                following = participant.outgoing.get_nowait()
                if following["type"] != "frame":
                    await self._send(participant, message, websocket)
                message = following
            await self._send(participant, message, websocket)

    async def _send(self, participant: Participant, message: dict, websocket: WebSocket | None = None) -> None:
        websocket = websocket or participant.socket
        if websocket is None or websocket.application_state != WebSocketState.CONNECTED:
            return
        with contextlib.suppress(RuntimeError, WebSocketDisconnect, OSError):
            await websocket.send_text(json.dumps(message, separators=(",", ":")))

    def _hello(self, participant: Participant) -> dict:
        session = self.config.session
        return {"type": "hello", "state": participant.state, "consent": {"version": CONSENT_VERSION,
                                                                         "text": CONSENT_TEXT},
                "settings": {"practice": session.practice, "batches": session.batches,
                             "episodes_per_batch": session.episodes_per_batch, "response_s": session.response_s,
                             "object": session.object_name, "backend": session.backend}}

    def _final(self, participant: Participant) -> dict:
        return {"type": "done", "code": participant.code, "summary": participant.summary,
                "state": participant.state}

    # -- the researcher's side ----------------------------------------------------------------------------

    def _hash(self, external_id: str) -> str:
        salt_path = self.out / "participants" / "salt"
        if not salt_path.exists():
            salt_path.parent.mkdir(parents=True, exist_ok=True)
            with contextlib.suppress(FileExistsError):
                descriptor = os.open(salt_path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
                with os.fdopen(descriptor, "w") as handle:
                    handle.write(secrets.token_hex(16))
        return hashlib.sha256((salt_path.read_text().strip() + ":" + external_id).encode()).hexdigest()

    def _record(self, participant: Participant, message: dict) -> None:
        """A line per finished session in the owner-only participants file: the external id's hash,
        the session, its completion code, the consent text's version and how it ended."""
        path = self.out / "participants" / "participants.jsonl"
        descriptor = os.open(path, os.O_CREAT | os.O_APPEND | os.O_WRONLY, 0o600)
        line = {"session_id": participant.session_id, "external_id_sha256": participant.external_hash,
                "completion_code": participant.code, "consent_version": CONSENT_VERSION, "ended": message["type"],
                "ended_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        with os.fdopen(descriptor, "a") as handle:
            handle.write(json.dumps(line) + "\n")

    def _researcher_page(self) -> str:
        rows = []
        folder = self.out / SIDECAR_DIR
        for path in sorted(folder.glob("session_*.json")) if folder.is_dir() else []:
            try:
                sidecar = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
            summary = episodes_summary(sidecar.get("episodes", []))
            first, last = summary["first_batch_lifted"], summary["last_batch_lifted"]
            rows.append("<tr>" + "".join(f"<td>{escape(str(v))}</td>" for v in (
                sidecar.get("session_id"), sidecar.get("backend"), sidecar.get("object"), sidecar.get("ended_by"),
                summary["episodes"], summary["pushes"],
                f"{summary['snatched']}/{summary['pushes']}" if summary["pushes"] else "-",
                "-" if first is None else f"{first[0]}/{first[1]}", "-" if last is None else f"{last[0]}/{last[1]}"))
                + "</tr>")
        head = "".join(f"<th>{h}</th>" for h in ("session", "engine", "object", "ended", "episodes", "pushes",
                                                  "snatched", "lifted, first batch", "lifted, last batch"))
        return (f"<!doctype html><meta charset=utf-8><title>hagbench web study: sessions</title>"
                f"<link rel=stylesheet href=/static/style.css><main class=researcher><h1>Sessions</h1>"
                f"<p>{len(self.playing)} playing, {len(self.lobby)} waiting, {self.config.slots} slots.</p>"
                f"<table><tr>{head}</tr>{''.join(rows)}</table></main>")


def _import_map_hash() -> str:
    """The CSP hash of the page's one inline script, its import map (which maps "three" to the
    served file): the page runs no other inline script."""
    text = (PAGE_DIR / "index.html").read_text(encoding="utf-8")
    start = text.index('<script type="importmap">') + len('<script type="importmap">')
    body = text[start:text.index("</script>", start)]
    return "'sha256-" + base64.b64encode(hashlib.sha256(body.encode()).digest()).decode() + "'"


_SECURITY_HEADERS = {
    "Content-Security-Policy": f"default-src 'self'; script-src 'self' {_import_map_hash()}; connect-src 'self'; "
                               "style-src 'self'; img-src 'self' data:; frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}
"""Every page and file: its own origin only, no framing, no sniffing, nothing cached."""
