"""python -m benchmarks.web_study: serve the human study to participants' browsers.

    python -m benchmarks.web_study --backend pybullet --object bottle --out DIR [--bind 127.0.0.1]
        [--port 8000] [--slots N] [--batches 5 --episodes-per-batch 9 --practice 10 --response-s 4]

Each participant who opens the page plays the keyboard session's game against a robot of their
own (Algorithm 1, in a worker process), and their session is saved under DIR in the public logs'
format, as `python -m benchmarks.human` saves it. The researcher's page, behind the token printed
at start, lists the sessions. Needs the `web` extra and the page's 3D library (README: install).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import secrets
import sys
from collections.abc import Sequence
from pathlib import Path

from backends import BACKEND_NAMES
from benchmarks.human.session import add_session_options, session_config
from benchmarks.human.views import bind_address
from benchmarks.learning.pretrain import ensure_pretrained
from benchmarks.plumbing.cli import OneLineParser, UsageError, positive_int, run_main
from benchmarks.plumbing.presets import train_settings
from benchmarks.web_study.limits import Limits
from objects.catalog import STUDY_OBJECTS

PROG = "python -m benchmarks.web_study"
WEB_MODULES = ("starlette", "uvicorn", "websockets")
DEFAULT_PORT = 8000
DEFAULT_OUT = Path("runs/web-study")


def default_slots() -> int:
    """Sessions at once: a core each, one left for the server (at least one)."""
    return max(1, (os.cpu_count() or 1) - 1)


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--backend", required=True, choices=BACKEND_NAMES, help="the engine (required)")
    parser.add_argument("--object", required=True, dest="object_name", metavar="O",
                        help=f"study object: {', '.join(STUDY_OBJECTS)} (required)")
    parser.add_argument("--bind", default="127.0.0.1", metavar="ADDRESS",
                        help="IP address to listen on: 127.0.0.1 this machine only (put a TLS proxy in front for "
                             "participants elsewhere, docs/web-study.md), 0.0.0.0 every interface (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help=f"port, 0 for any free one (default {DEFAULT_PORT})")
    parser.add_argument("--slots", type=positive_int, default=default_slots(),
                        help=f"sessions at once; later participants wait in a lobby (default: cores - 1, here "
                             f"{default_slots()})")
    parser.add_argument("--origin", default=None, metavar="URL",
                        help="the page's public origin behind a proxy, e.g. https://study.example.org (default: "
                             "the Host header's, over http)")
    parser.add_argument("--secure-cookie", action="store_true",
                        help="mark the participant's cookie Secure (behind TLS) (default: not)")
    parser.add_argument("--joins-per-address", type=positive_int, default=Limits().join_burst, metavar="N",
                        help="new sessions one address may start at once, then one a minute (default "
                             f"{Limits().join_burst}; behind a proxy, uvicorn reads the client's address from its "
                             "X-Forwarded-For)")
    add_session_options(parser, out=DEFAULT_OUT)
    return parser


def _check_installed() -> None:
    from benchmarks.web_study.page_files import missing_page_files

    missing = [name for name in WEB_MODULES if importlib.util.find_spec(name) is None]
    if missing:
        raise UsageError(f"the web study needs the web extra ({', '.join(missing)} not installed): "
                         "pip install -c constraints.txt -e '.[web]'")
    if missing_page_files():
        raise UsageError("the page's 3D library is not installed: npm ci --prefix benchmarks/web_study/page")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: Sequence[str] | None) -> None:
    args = build_parser().parse_args(argv)
    _check_installed()
    if not 0 <= args.port < 65536:
        raise UsageError(f"--port must be between 0 (any free port) and 65535, got {args.port}")
    bind = bind_address(args.bind)
    session = session_config(args, ui="web", ask=True)
    settings = train_settings(session.preset, session.batches, session.episodes_per_batch)  # checked before serving
    if session.pretrained is None:
        # Once, here: every participant's worker then starts from the same network without pretraining.
        print(f"pretraining (or reading the cached network) for {session.backend}", file=sys.stderr)
        pretrained = ensure_pretrained(session.backend, "baxter", settings.pretrain,
                                       session.pretrain_cache, lambda line: print(line, file=sys.stderr)).path
        session = dataclasses.replace(session, pretrained=pretrained)
    import uvicorn

    from benchmarks.web_study.server import MAX_MESSAGE_BYTES, StudyServer, StudyServerConfig

    token = secrets.token_urlsafe(24)
    server = StudyServer(StudyServerConfig(session=session, slots=args.slots, researcher_token=token,
                                           origin=args.origin, secure_cookie=args.secure_cookie,
                                           limits=Limits(join_burst=args.joins_per_address)))
    host = "localhost" if bind == "127.0.0.1" else bind

    class Listening(uvicorn.Server):
        """Says where to go once the socket listens (on the port it got, for --port 0), not before."""

        async def startup(self, sockets=None) -> None:
            await super().startup(sockets)
            if self.started:
                port = self.servers[0].sockets[0].getsockname()[1] if self.servers else args.port
                print(f"participants: http://{host}:{port}/\n"
                      f"researcher:   http://{host}:{port}/researcher?token={token}\n"
                      f"sessions are saved under {session.out}; Ctrl-C stops the server (sessions under way are "
                      "saved as disconnected)", flush=True)

    try:
        Listening(uvicorn.Config(server.app, host=bind, port=args.port, ws_max_size=MAX_MESSAGE_BYTES,
                                 log_level="warning", lifespan="on")).run()
    except KeyboardInterrupt:
        pass  # uvicorn has shut down (every session saved) and passes Ctrl-C on: stopping is this command's end
