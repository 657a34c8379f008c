"""The web study in a real browser: Debian's Chromium, driven by Playwright, against the real server
(`python -m benchmarks.web_study`) on a real engine at tiny settings.

Two participants play at once, one by keys and one by buttons; a third, arriving while both slots
are taken, waits in the lobby and leaves. Both sessions must come out complete, distinct and
readable by benchmarks.human_logs. The test takes a screenshot of every screen; with
HAGBENCH_WEB_SCREENSHOTS=DIR it also keeps them there (docs/web-study.md shows them).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from adversaries.human_logs.log_reader import read_human_logs
from tests.conftest import REPO_ROOT

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (the test extra)")
if not Path(CHROMIUM).exists():
    pytest.skip("Debian's chromium is not installed (apt-get install chromium; .ci/run installs it)",
                allow_module_level=True)

pytestmark = pytest.mark.browser  # after the suite, in .ci/run's second step (pyproject.toml)

EPISODES = 4
PRACTICE = 1
RESPONSE_S = 2.0


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def server(tmp_path):
    """The real server, two slots, the stick in PyBullet from the smoke pretraining."""
    port = _free_port()
    out = tmp_path / "sessions"
    process = subprocess.Popen(
        [sys.executable, "-m", "benchmarks.web_study", "--backend", "pybullet", "--object", "stick", "--out", str(out),
         "--port", str(port), "--slots", "2", "--batches", "1", "--episodes-per-batch", str(EPISODES), "--practice",
         str(PRACTICE), "--response-s", str(RESPONSE_S), "--preset", "smoke"],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(REPO_ROOT)})
    lines = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        lines.append(line)
        if line.startswith("researcher:"):
            break
        assert process.poll() is None, process.stderr.read()
    researcher = lines[-1].split()[1].replace("localhost", "127.0.0.1")
    yield f"http://127.0.0.1:{port}", out, researcher, process
    if process.poll() is None:
        process.kill()


def _screen(page) -> str:
    return page.evaluate("window.hagbench.screen")


def _until_screen(page, name: str, limit_s: float = 60.0) -> None:
    page.wait_for_selector(f"#screen-{name}:not([hidden])", timeout=limit_s * 1000)


def test_two_participants_play_in_real_browsers(server, tmp_path):
    url, out, researcher, process = server
    shots = tmp_path / "screenshots"
    shots.mkdir()
    keep = os.environ.get("HAGBENCH_WEB_SCREENSHOTS")
    started = time.monotonic()
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, headless=True,
                                             args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
        errors: list[str] = []
        pages = []
        for _ in range(3):  # separate contexts: separate cookies, as separate people
            page = browser.new_context(viewport={"width": 1200, "height": 720}).new_page()
            page.on("pageerror", lambda error: errors.append(str(error)))
            pages.append(page)
        by_keys, by_buttons, late = pages
        by_keys.goto(f"{url}/?pid=prolific-0001")
        by_buttons.goto(url)
        for page in (by_keys, by_buttons):
            _until_screen(page, "consent")
        by_keys.screenshot(path=shots / "1-consent.png")
        for page in (by_keys, by_buttons):
            assert page.is_disabled("#consent-next")  # nothing without the checkbox
            page.check("#consent-box")
            page.click("#consent-next")
        _until_screen(by_keys, "instructions")
        by_keys.screenshot(path=shots / "2-instructions.png")
        for page in (by_keys, by_buttons):
            page.click("#start")
        # Both slots taken: the third participant waits in the lobby, then leaves.
        for page in (by_keys, by_buttons):
            _until_screen(page, "game")
        late.goto(url)
        _until_screen(late, "consent")
        late.check("#consent-box")
        late.click("#consent-next")
        late.click("#start")
        _until_screen(late, "lobby")
        assert late.text_content("#lobby-position") == "1"
        late.screenshot(path=shots / "3-lobby.png")
        late.close()

        # Play: whenever the response window opens, push, by key 3 (right) or by button 1 (left).
        pushed = {"keys": 0, "buttons": 0}
        shot_taken = {"game": False, "window": False}
        deadline = time.monotonic() + 100
        while time.monotonic() < deadline and any(_screen(p) == "game" for p in (by_keys, by_buttons)):
            if not shot_taken["game"] and by_keys.evaluate("window.hagbench.frames") > 30:
                by_keys.screenshot(path=shots / "4-grasp.png")
                shot_taken["game"] = True
            if _screen(by_keys) == "game" and by_keys.is_enabled("#push-3"):
                if not shot_taken["window"]:
                    by_keys.screenshot(path=shots / "5-push-window.png")
                    shot_taken["window"] = True
                by_keys.keyboard.press("3")
                pushed["keys"] += 1
            if _screen(by_buttons) == "game" and by_buttons.is_enabled("#push-1"):
                by_buttons.click("#push-1")
                pushed["buttons"] += 1
            time.sleep(0.05)
        by_keys.screenshot(path=shots / "6-outcome-then-questions.png")
        for page, learned in ((by_keys, "6"), (by_buttons, "3")):
            _until_screen(page, "questions")
            page.check(f"input[name=robot_learned][value='{learned}']")
            page.check("input[name=performance_improved][value='5']")
            page.fill("textarea[name=comment]", "it held on")
        by_keys.screenshot(path=shots / "7-questions.png")
        for page in (by_keys, by_buttons):
            page.click("#submit-answers")
        codes = []
        for page in (by_keys, by_buttons):
            page.wait_for_selector("#code:not(:empty)", timeout=30000)
            codes.append(page.text_content("#code"))
        by_keys.screenshot(path=shots / "8-done.png")
        latencies = by_keys.evaluate("window.hagbench.latencies") + by_buttons.evaluate("window.hagbench.latencies")
        researcher_page = by_keys.context.new_page()
        researcher_page.goto(researcher)
        researcher_page.screenshot(path=shots / "9-researcher.png")
        table = researcher_page.text_content("table")
        browser.close()
    played_s = time.monotonic() - started
    assert errors == []
    assert len(set(codes)) == 2 and all(codes)
    assert pushed["keys"] >= 1 and pushed["buttons"] >= 1

    # The two sessions: complete, distinct, in the public format, each with its own pushes.
    sessions = {s.session_id: s for s in read_human_logs(out).sessions}
    assert len(sessions) == 2
    sidecars = {json.loads(p.read_text())["session_id"]: json.loads(p.read_text())
                for p in (out / "sessions").glob("session_*.json")}
    assert {s["ended_by"] for s in sidecars.values()} == {"finished"}
    assert all(len(sidecars[i]["episodes"]) == EPISODES for i in sessions)
    directions = sorted({p.direction.name for s in sessions.values() for p in s.pushes})
    by_session = {i: {p.direction.name for p in s.pushes} for i, s in sessions.items()}
    assert sorted(by_session.values(), key=sorted) == [{"left"}, {"right"}], by_session
    assert directions == ["left", "right"]
    assert {sidecars[i]["questionnaire"]["robot_learned"] for i in sessions} == {6, 3}
    assert all(str(i) in table for i in sessions)
    assert played_s < 120, f"the browser test took {played_s:.0f} s"
    # It listened on this machine only (no --bind given).
    listening = {c.laddr.ip for c in psutil.Process(process.pid).net_connections("inet")
                 if c.status == psutil.CONN_LISTEN}
    assert listening == {"127.0.0.1"}, listening
    # Ctrl-C stops the server, with no process left behind.
    children = psutil.Process(process.pid).children(recursive=True)
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=30) == 0
    # The workers' fork server ends once the server has gone (it sees its parent's end of a pipe close).
    _, alive = psutil.wait_procs(children, timeout=10)
    assert alive == []
    report = {"latency_ms": latencies, "pushes": pushed, "wall_s": round(played_s, 1)}
    (shots / "measured.json").write_text(json.dumps(report, indent=1))
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        for shot in shots.iterdir():
            shutil.copy(shot, Path(keep) / f"web-study-{shot.name}")
