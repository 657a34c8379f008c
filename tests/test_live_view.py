"""The terminal UI's live view listens where it is told: on this machine only unless --bind says otherwise.

The views are the session's own (TerminalView, and the CLI in a subprocess) with the real Rerun
servers; what they listen on is read from the operating system's sockets (psutil, which rerun-sdk
depends on), for this process and the Rerun processes it starts. Only loopback addresses are used:
127.0.0.2 stands for "another address", and nothing here listens beyond this machine.
"""

from __future__ import annotations

import argparse
import http.client
import io
import os
import socket
import stat
import subprocess
import sys
import urllib.request
from pathlib import Path

import psutil
import pytest
import rerun_cli

from backends.world.scene import make_scene
from benchmarks.human.session import build_parser, main
from benchmarks.human.views import LIVE_VIEW_BIND, TerminalView, live_backend
from grasp_net.checkpoint import CheckpointInfo, save_checkpoint
from grasp_net.model import build_grasp_net
from objects.model import load_study_object

ROOT = Path(__file__).resolve().parents[1]
OTHER_ADDRESS = "127.0.0.2"


@pytest.fixture(scope="module")
def backend():
    engine = live_backend("mujoco", make_scene("baxter", load_study_object("bottle")))
    yield engine
    engine.close()


@pytest.fixture(scope="module")
def other_address() -> str:
    """A second loopback address; skips where the loopback network is 127.0.0.1 alone."""
    with socket.socket() as probe:
        try:
            probe.bind((OTHER_ADDRESS, 0))
        except OSError:
            pytest.skip(f"cannot listen on {OTHER_ADDRESS} here")
    return OTHER_ADDRESS


def _free_ports(n: int) -> list[int]:
    probes = [socket.socket() for _ in range(n)]
    try:
        for probe in probes:
            probe.bind(("127.0.0.1", 0))
        return [probe.getsockname()[1] for probe in probes]
    finally:
        for probe in probes:
            probe.close()


def _listening(root: psutil.Process, ports: list[int]) -> dict[int, set[str]]:
    """Per port, the addresses that `root` and its child processes listen on."""
    found: dict[int, set[str]] = {port: set() for port in ports}
    for process in [root, *root.children(recursive=True)]:
        try:
            connections = process.net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        for connection in connections:
            if connection.status == psutil.CONN_LISTEN and connection.laddr.port in found:
                found[connection.laddr.port].add(connection.laddr.ip)
    return found


def _listeners(root: psutil.Process, port: int) -> list[psutil.Process]:
    """The child processes of `root` that listen on `port`."""
    found = []
    for process in root.children(recursive=True):
        try:
            if any(c.status == psutil.CONN_LISTEN and c.laddr.port == port for c in process.net_connections("inet")):
                found.append(process)
        except psutil.NoSuchProcess:
            continue
    return found


def _anyone_listening(ports: list[int]) -> bool:
    return any(c.status == psutil.CONN_LISTEN and c.laddr.port in ports for c in psutil.net_connections("inet"))


def _allowed_origin(host: str, grpc_port: int, origin: str) -> str | None:
    """The origin the gRPC server allows in its answer to a browser's CORS preflight from `origin`."""
    connection = http.client.HTTPConnection(host, grpc_port, timeout=5)
    connection.request("OPTIONS", "/", headers={"Origin": origin, "Access-Control-Request-Method": "POST"})
    reply = connection.getresponse()
    reply.read()
    connection.close()
    return reply.getheader("access-control-allow-origin")


def test_the_live_view_listens_on_this_machine_only_by_default(backend):
    web_port, grpc_port = _free_ports(2)
    said: list[str] = []
    view = TerminalView(backend, 0.0, stdin=io.StringIO(), web_port=web_port, grpc_port=grpc_port, echo=said.append)
    try:
        assert LIVE_VIEW_BIND == "127.0.0.1"
        assert _listening(psutil.Process(), [web_port, grpc_port]) == {web_port: {"127.0.0.1"},
                                                                       grpc_port: {"127.0.0.1"}}
        assert said == [f"live view: open http://localhost:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A"
                        f"{grpc_port}%2Fproxy in a browser"]
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=5) as page:
            assert page.status == 200
        # The page is opened as localhost and fetches the data from another port: Rerun allows that origin.
        assert _allowed_origin("127.0.0.1", grpc_port, f"http://localhost:{web_port}") == f"http://localhost:{web_port}"
    finally:
        view.close()
    assert not _anyone_listening([web_port, grpc_port])


def test_bind_moves_both_listeners_and_lets_the_page_fetch_from_there(backend, other_address):
    web_port, grpc_port = _free_ports(2)
    said: list[str] = []
    view = TerminalView(backend, 0.0, stdin=io.StringIO(), web_port=web_port, grpc_port=grpc_port,
                        bind=other_address, echo=said.append)
    try:
        assert _listening(psutil.Process(), [web_port, grpc_port]) == {web_port: {other_address},
                                                                       grpc_port: {other_address}}
        assert said == [f"live view: open http://{other_address}:{web_port}/?url=rerun%2Bhttp%3A%2F%2F"
                        f"{other_address}%3A{grpc_port}%2Fproxy in a browser"]
        page_origin = f"http://{other_address}:{web_port}"
        assert _allowed_origin(other_address, grpc_port, page_origin) == page_origin
        assert _allowed_origin(other_address, grpc_port, f"http://elsewhere.example:{web_port}") is None
    finally:
        view.close()
    assert not _anyone_listening([web_port, grpc_port])


def test_the_desktop_viewer_is_started_on_the_bind_address(backend, other_address, tmp_path, monkeypatch):
    # No GPU here for the desktop viewer's window: the real Rerun CLI stands in for it with the same
    # arguments and its server alone (--serve-grpc), which is what listens.
    stand_in = tmp_path / "rerun"
    stand_in.write_text(f'#!/bin/sh\nexec "{Path(rerun_cli.__file__).with_name("rerun")}" --serve-grpc "$@"\n')
    stand_in.chmod(stand_in.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("RERUN_CLI_PATH", str(stand_in))
    (grpc_port,) = _free_ports(1)
    view = TerminalView(backend, 0.0, stdin=io.StringIO(), viewer="native", grpc_port=grpc_port, bind=other_address,
                        echo=lambda line: None)
    try:
        assert _listening(psutil.Process(), [grpc_port]) == {grpc_port: {other_address}}
    finally:
        view.close()
        # The desktop viewer stays open after the session, as it should; this test closes its stand-in.
        for process in _listeners(psutil.Process(), grpc_port):
            process.terminate()
            process.wait(10)
    assert not _anyone_listening([grpc_port])


def test_the_session_cli_passes_bind_through(tmp_path, other_address):
    start = tmp_path / "start.safetensors"
    save_checkpoint(start, build_grasp_net(0), CheckpointInfo("none", "untrained", "mujoco", 0, 0))
    web_port, grpc_port = _free_ports(2)
    command = [sys.executable, "-m", "benchmarks.human", "--backend", "mujoco", "--object", "bottle", "--ui",
               "terminal", "--web-port", str(web_port), "--grpc-port", str(grpc_port), "--bind", other_address,
               "--practice", "0", "--response-s", "20", "--speed", "0", "--out", str(tmp_path / "out"),
               "--pretrained", str(start), "--no-rrd", "--no-questions"]
    session = subprocess.Popen(command, cwd=tmp_path, env=os.environ | {"PYTHONPATH": str(ROOT),
                                                                        "PYTHONUNBUFFERED": "1"},
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        for line in session.stdout:
            lines.append(line)
            if line.startswith("live view:"):
                break
        assert lines and lines[-1].startswith(f"live view: open http://{other_address}:{web_port}/"), "".join(lines)
        # Both listen before the address is printed.
        assert _listening(psutil.Process(session.pid), [web_port, grpc_port]) == {web_port: {other_address},
                                                                                   grpc_port: {other_address}}
        _, stderr = session.communicate("q", timeout=60)
    finally:
        if session.poll() is None:
            session.kill()
    assert session.returncode == 0, stderr
    assert not _anyone_listening([web_port, grpc_port])


def test_a_bind_that_is_no_ip_address_is_one_line_and_exit_2(capsys):
    assert main(["--backend", "mujoco", "--object", "bottle", "--ui", "terminal", "--bind", "lab-pc"]) == 2
    err = capsys.readouterr().err
    assert err == ("python -m benchmarks.human: error: --bind takes an IP address to listen on (127.0.0.1: this "
                   "machine only, 0.0.0.0: every interface), got 'lab-pc'\n")


# -- the command line's help ---------------------------------------------------------------------------


def test_every_option_says_its_default_or_that_it_is_required():
    parser = build_parser()
    options = [a for a in parser._actions if a.help != argparse.SUPPRESS and a.dest != "help"]
    assert "--bind" in {s for a in options for s in a.option_strings}
    for action in options:
        said = "(required)" if action.required else "(default"
        assert action.help and said in action.help, f"{action.option_strings[0]}: {action.help!r}"
    shown = " ".join(parser.format_help().split())
    assert "--bind ADDRESS IP address the terminal UI's live view listens on" in shown
    assert f"(default {LIVE_VIEW_BIND})" in shown and "--seed SEED seed of the world states" in shown


def test_no_rrd_is_the_switch_and_no_recording_a_hidden_alias():
    parser = build_parser()
    required = ["--backend", "mujoco", "--object", "bottle"]
    assert parser.parse_args(required + ["--no-rrd"]).no_rrd is True
    assert parser.parse_args(required + ["--no-recording"]).no_rrd is True
    assert parser.parse_args(required).no_rrd is False
    assert "--no-rrd" in parser.format_help() and "--no-recording" not in parser.format_help()
