"""python -m benchmarks.web_study.load: how many participants at once one machine holds.

    python -m benchmarks.web_study.load --backend pybullet --participants 1,2,3 [--episodes 6] [--json F]

For each count N it starts the real server (`python -m benchmarks.web_study`, N slots, the study's
pace: --speed 1, a 4-second response window), and N scripted participants connect over real
WebSockets, consent, and push at once whenever a response window opens. It measures, per push, the
time from the push being sent to the first frame that shows its force (the participant sees the
push act) and to the outcome arriving (the frame whose status names it; at --speed 1 that
includes the push and the settle, simulated in real time), and the CPU the server and its session
workers used per participant-minute. The page's own figure (key press to outcome shown, in
Chromium) is taken by tests/test_web_study_browser.py.
"""

from __future__ import annotations

import asyncio
import http.cookiejar
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import psutil

from benchmarks.human.session import HELD_TEXT, SNATCHED_TEXT
from benchmarks.plumbing.cli import OneLineParser, UsageError, check_output_file, run_main
from objects.support.files import write_json

PROG = "python -m benchmarks.web_study.load"
OUTCOMES = (SNATCHED_TEXT, HELD_TEXT)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _join(base: str) -> str:
    """A new participant's cookie header."""
    jar = http.cookiejar.CookieJar()
    opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(jar))
    request = urllib.request.Request(f"{base}/join", data=b"{}", method="POST",
                                     headers={"Origin": base, "Content-Type": "application/json"})
    opener.open(request, timeout=10).read()
    return "; ".join(f"{c.name}={c.value}" for c in jar)


async def _participant(base: str, cookie: str, latencies: list[float], reactions: list[float]) -> dict:
    import websockets

    async with websockets.connect(base.replace("http", "ws") + "/ws", origin=base,
                                  additional_headers={"Cookie": cookie}, max_size=2 ** 22) as socket_:
        pushed_at = None
        reacted = True
        last = ""
        async for text in socket_:
            message = json.loads(text)
            kind = message["type"]
            if kind == "hello":
                await socket_.send(json.dumps({"type": "consent", "version": message["consent"]["version"],
                                               "agree": True}))
            elif kind == "window" and message["open"]:
                pushed_at, reacted = time.perf_counter(), False
                await socket_.send(json.dumps({"type": "push", "direction": 2}))
            elif kind == "frame":
                if not reacted and pushed_at is not None and any(message["force"]):
                    reactions.append(time.perf_counter() - pushed_at)
                    reacted = True
                outcome = next((o for o in OUTCOMES if o in message["status"]), None)
                if outcome and pushed_at is not None and message["status"] != last:
                    latencies.append(time.perf_counter() - pushed_at)
                    pushed_at = None
                last = message["status"]
            elif kind == "questions":
                await socket_.send(json.dumps({"type": "answers", "robot_learned": 4, "performance_improved": 4,
                                               "comment": ""}))
            elif kind == "done":
                return message


def _cpu_s(process: psutil.Process) -> float:
    """CPU seconds of the server and every process under it: those alive now, and those their
    parents have waited for (the workers' fork server waits for the workers)."""
    total = 0.0
    for each in [process, *process.children(recursive=True)]:
        try:
            times = each.cpu_times()
            total += times.user + times.system + times.children_user + times.children_system
        except psutil.Error:
            continue
    return total


def measure(backend: str, participants: int, episodes: int, preset: str, object_name: str = "stick") -> dict:
    """One count of participants: the server started, every participant's session played, the server stopped."""
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory() as out:
        command = ["--backend", backend, "--object", object_name, "--out", out, "--port", str(port),
                   "--slots", str(participants), "--joins-per-address", str(participants), "--batches", "1",
                   "--episodes-per-batch", str(episodes), "--practice", "0", "--response-s", "4", "--speed", "1",
                   "--preset", preset, "--no-rrd"]
        server = subprocess.Popen(
            [sys.executable, "-m", "benchmarks.web_study", *command],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env={**os.environ})
        try:
            while not (server.stdout.readline() or "").startswith("researcher:"):
                if server.poll() is not None:
                    raise UsageError(f"the server did not start (exit code {server.returncode})")
            watched = psutil.Process(server.pid)
            cpu_before = _cpu_s(watched)
            latencies: list[float] = []
            reactions: list[float] = []
            cookies = [_join(base) for _ in range(participants)]
            started = time.perf_counter()

            async def play_all() -> list[dict]:
                return await asyncio.gather(*(_participant(base, c, latencies, reactions) for c in cookies))

            done = asyncio.run(play_all())
            wall = time.perf_counter() - started
            cpu = _cpu_s(watched) - cpu_before
        finally:
            server.send_signal(signal.SIGINT)
            server.wait(timeout=60)
    ms = sorted(1000 * x for x in latencies)
    seen_ms = sorted(1000 * x for x in reactions)
    return {"participants": participants, "episodes_each": episodes, "wall_s": round(wall, 1),
            "pushes": len(ms), "latency_ms": {"median": round(statistics.median(ms), 1) if ms else None,
                                              "max": round(ms[-1], 1) if ms else None,
                                              "all": [round(x, 1) for x in ms]},
            "push_seen_ms": {"median": round(statistics.median(seen_ms), 1) if seen_ms else None,
                             "max": round(seen_ms[-1], 1) if seen_ms else None},
            "cpu_s_per_participant_minute": round(cpu / participants / (wall / 60), 1),
            "sessions_complete": sum(d.get("summary") is not None and d["summary"]["episodes"] == episodes
                                     for d in done)}


def _main(argv: list[str] | None) -> None:
    parser = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--backend", default="pybullet", help="the engine (default pybullet)")
    parser.add_argument("--participants", default="1,2,3", help="counts of participants at once (default 1,2,3)")
    parser.add_argument("--episodes", type=int, default=6, help="episodes per session (default 6)")
    parser.add_argument("--object", default="stick", dest="object_name",
                        help="the object (default stick, which the smoke pretraining lifts often)")
    parser.add_argument("--preset", default="smoke", help="pretraining preset of the robot (default smoke)")
    parser.add_argument("--json", type=Path, default=None, help="where to write the figures")
    args = parser.parse_args(argv)
    try:
        counts = [int(x) for x in args.participants.split(",")]
    except ValueError:
        raise UsageError(f"--participants takes counts such as 1,2,3, got {args.participants!r}") from None
    if not all(1 <= n <= 64 for n in counts) or not 1 <= args.episodes <= 100:
        raise UsageError("--participants between 1 and 64 each, --episodes between 1 and 100")
    if args.json is not None:
        check_output_file(args.json)
    figures = []
    for count in counts:
        figure = measure(args.backend, count, args.episodes, args.preset, args.object_name)
        figures.append(figure)
        print(f"{count} at once: push to its first frame median {figure['push_seen_ms']['median']} ms, max "
              f"{figure['push_seen_ms']['max']} ms; push to outcome median {figure['latency_ms']['median']} ms, max "
              f"{figure['latency_ms']['max']} ms over {figure['pushes']} pushes; "
              f"{figure['cpu_s_per_participant_minute']} CPU-s per participant-minute; "
              f"{figure['sessions_complete']}/{count} sessions complete", flush=True)
    if args.json is not None:
        write_json(args.json, {"backend": args.backend, "cores": os.cpu_count(), "figures": figures})


def main(argv: list[str] | None = None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())

