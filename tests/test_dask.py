"""The protocol suite on dask.distributed: an embedded LocalCluster, and a real cluster of separate
processes on loopback (a scheduler and two workers), with a worker killed and the scheduler lost."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

from backends import BACKEND_NAMES
from benchmarks.plumbing.records import read_episodes
from benchmarks.protocol_suite.suite import ObjectSource, Task, build_candidates, execute, portable
from objects.support.executors import PROBE_TIMEOUT_S, ExecutorChoice
from tests.conftest import REPO_ROOT, run_cli, run_here

OBJECTS = ("stick", "bottle")
CANDIDATES = 2
"""Per object in the sweeps on a cluster: 12 episodes, the least that a kill can interrupt mid-run."""
NOT_OUTCOMES = ("wall_s", "worker")


def _tasks(candidates: int, objects: tuple[str, ...] = OBJECTS) -> list[Task]:
    tasks = []
    for name in objects:
        source = portable(ObjectSource(name))
        for candidate in build_candidates(source, "baxter", candidates, 0):
            tasks += [Task(backend, "baxter", source, candidate) for backend in BACKEND_NAMES]
    return tasks


def _outcomes(records: list[dict]) -> dict[tuple, dict]:
    return {(r["backend"], r["object"], r["candidate"]): {k: v for k, v in r.items() if k not in NOT_OUTCOMES}
            for r in records}


def test_an_embedded_local_cluster_gives_the_local_pools_outcomes(tmp_path):
    tasks = _tasks(2, ("stick",))
    for name in ("local", "dask"):
        (tmp_path / name).mkdir()
    execute(tasks, tmp_path / "local", 2)
    execute(tasks, tmp_path / "dask", 2, executor=ExecutorChoice("dask"))
    local, dask = read_episodes(tmp_path / "local"), read_episodes(tmp_path / "dask")
    assert len(dask) == len(tasks) == len(_outcomes(dask))
    assert _outcomes(dask) == _outcomes(local)
    assert {r["worker"].split("@")[0] for r in dask} <= {"0", "1"}, "LocalCluster names its workers 0 and 1"


def test_a_task_that_fails_every_time_is_recorded_with_its_reason(tmp_path):
    """A worker that rebuilds another object than the driver's refuses the task (checked by hash);
    the task is retried a bounded number of times, then recorded as failed; the run goes on."""
    good = _tasks(1)[:2]
    tampered = [replace(t, source=replace(t.source, parts_sha256="0" * 64)) for t in _tasks(1)[2:4]]
    progress = execute(good + tampered, tmp_path, 2, executor=ExecutorChoice("dask"))
    assert progress.done == 4
    records = {(r["backend"], r["object"]): r for r in read_episodes(tmp_path)}
    for task in tampered:
        record = records[(task.backend, task.source.name)]
        assert record["reason"] == "task_failed"
        assert "collision parts differ from the driver's" in record["error"]
    for task in good:
        assert records[(task.backend, task.source.name)]["reason"] != "task_failed"


class Cluster:
    """A dask scheduler and workers, each its own process, on 127.0.0.1."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(REPO_ROOT)}
        scheduler_file = folder / "scheduler.json"
        self.scheduler = self._start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                     "--scheduler-file", str(scheduler_file))
        deadline = time.monotonic() + 60
        while not scheduler_file.exists():
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.2)
        self.address = json.loads(scheduler_file.read_text())["address"]
        self.workers = {name: self._start("worker", self.address, "--name", name, "--nthreads", "1",
                                          "--no-nanny", "--no-dashboard", "--host", "127.0.0.1")
                        for name in ("w1", "w2")}
        self._wait_for_workers(2)

    def _start(self, kind: str, *args: str) -> subprocess.Popen:
        log = open(self.folder / f"{kind}-{len(list(self.folder.glob('*.log')))}.log", "w")  # noqa: SIM115
        return subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_" + kind, *args], env=self.env,
                                stdout=log, stderr=subprocess.STDOUT, cwd=self.folder)

    def _wait_for_workers(self, count: int) -> None:
        from distributed import Client

        with Client(self.address, timeout=30) as client:
            client.wait_for_workers(count, timeout=90)

    def close(self) -> None:
        for process in (*self.workers.values(), self.scheduler):
            if process.poll() is None:
                process.kill()
            process.wait(timeout=30)


@pytest.fixture
def cluster(tmp_path):
    running = Cluster(tmp_path)
    yield running
    running.close()


def _run(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "benchmarks.run", "--backend", "all", "--objects", ",".join(OBJECTS), "--preset",
         "smoke", "--candidates", str(CANDIDATES), "--out", str(out), "--no-rrd", *extra],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_episodes(out: Path, count: int, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + 300
    while len(read_episodes(out)) < count:
        assert process.poll() is None, process.communicate()[1]
        assert time.monotonic() < deadline
        time.sleep(0.1)


def test_a_cluster_of_separate_processes_runs_a_sweep_and_survives_a_killed_worker(cluster, tmp_path):
    reference = tmp_path / "reference"
    done = run_cli("benchmarks.run", "--backend", "all", "--objects", ",".join(OBJECTS), "--preset", "smoke",
                   "--candidates", str(CANDIDATES), "--out", str(reference), "--no-rrd", "--workers", "1")
    assert done.returncode == 0, done.stderr
    out = tmp_path / "on-cluster"
    run = _run(out, "--executor", "dask", "--scheduler", cluster.address)
    _wait_for_episodes(out, 2, run)
    cluster.workers["w1"].send_signal(signal.SIGKILL)  # a machine lost mid-run
    _, stderr = run.communicate(timeout=600)
    assert run.returncode == 0, stderr
    records = read_episodes(out)
    assert len(records) == len(read_episodes(reference)) == len(_outcomes(records)), "nothing lost or counted twice"
    assert _outcomes(records) == _outcomes(read_episodes(reference))
    assert not any(r["reason"] in ("worker_died", "task_failed") for r in records)
    assert {r["worker"].split("@")[0] for r in records} <= {"w1", "w2"} and any(
        r["worker"].startswith("w2@") for r in records)


def test_a_lost_scheduler_stops_the_run_in_one_line_and_resume_finishes_it(cluster, tmp_path):
    out = tmp_path / "lost"
    run = _run(out, "--executor", "dask", "--scheduler", cluster.address)
    _wait_for_episodes(out, 2, run)
    cluster.scheduler.send_signal(signal.SIGKILL)
    _, stderr = run.communicate(timeout=300)
    assert run.returncode == 2, stderr
    lines = [line for line in stderr.strip().splitlines() if "error:" in line]
    assert len(lines) == 1 and "lost the dask scheduler" in lines[0] and "--resume" in lines[0], stderr
    # dask's own log lines (its tracebacks, once its client gives up reconnecting) go to the run
    # folder's dask.log, which the line names, not to the terminal.
    assert "Traceback" not in stderr and "distributed." not in stderr, stderr
    assert f"(dask's own log: {out / 'dask.log'})" in lines[0]
    kept = read_episodes(out)
    assert kept, "the finished episodes are kept"
    done = run_cli("benchmarks.run", "--resume", str(out), "--no-rrd", "--executor", "local", "--workers", "1")
    assert done.returncode == 0, done.stderr
    records = read_episodes(out)
    assert len(records) == len(_outcomes(records)) == len(BACKEND_NAMES) * len(OBJECTS) * CANDIDATES
    assert all(r in records for r in kept), "a resumed run keeps what it had"


def test_a_smoke_study_runs_on_the_cluster_and_only_the_driver_writes(cluster, tmp_path, human_logs_dir):
    out = tmp_path / "study"
    # One object's rows (every condition): the whole table is test_study.py's.
    done = run_cli("benchmarks.run", "--suite", "study", "--backend", "mujoco", "--preset", "smoke", "--out", str(out),
                   "--objects", "stick", "--executor", "dask", "--scheduler", cluster.address,
                   "--human-logs", str(human_logs_dir), "--no-rrd")
    assert done.returncode == 0, done.stderr
    results = json.loads((out / "results.json").read_text())
    assert results["complete"] and results["failed_runs"] == {} and results["objects"] == ["stick"]
    assert set(results["conditions"]["learned"]) == {"stick"}
    entries = json.loads((out / "conditions" / "results.json").read_text())["conditions"]
    assert len(entries) == 10 and all(entry["object"] == "stick" for entry in entries.values())
    for entry in entries.values():
        run_dir = out / "conditions" / entry["run_dir"]
        assert (run_dir / "episodes.jsonl").stat().st_size > 0
        assert entry["worker"].split("@")[0] in ("w1", "w2")
        assert {r["worker"] for r in read_episodes(run_dir)} == {entry["worker"]}, "each episode names its worker"
        assert entry["pretrained"]["checkpoint"] == results["pretrained"]["mujoco"][str(entry["seed"])]["checkpoint"]
    assert not list(tmp_path.glob("**/hagbench-run-*")), "the workers' folders stay theirs"


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def silent_server():
    """A TCP server on loopback that accepts connections and says nothing, as an HTTP server does
    until it is sent a request."""
    server = socket.create_server(("127.0.0.1", 0))
    accepted = []
    stop = threading.Event()

    def serve() -> None:
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except TimeoutError:
                continue

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join(timeout=5)
    for connection in accepted:
        connection.close()
    server.close()


@pytest.mark.parametrize("address", ["garbage", "http://127.0.0.1:8786", "tcp://127.0.0.1:notaport", "tcp://:8786"])
def test_a_scheduler_address_that_is_not_one_is_refused_in_one_line(tmp_path, capsys, address):
    out = tmp_path / "out"
    code, stderr = run_here(capsys, "benchmarks.run", "--backend", "mujoco", "--executor", "dask",
                            "--scheduler", address, "--out", str(out))
    assert code == 2 and len(stderr.strip().splitlines()) == 1, stderr
    assert f"--scheduler {address!r} is not a dask scheduler's address; give tcp://HOST:PORT" in stderr
    assert not out.exists()


def test_a_scheduler_that_cannot_be_reached_or_is_not_dask_is_refused_at_once(tmp_path, capsys, silent_server):
    for address, said in ((f"tcp://127.0.0.1:{_free_port()}", "cannot reach the dask scheduler at"),
                          (silent_server, "is not a dask scheduler: it accepted the connection but said nothing")):
        out = tmp_path / "out"
        started = time.monotonic()
        code, stderr = run_here(capsys, "benchmarks.run", "--backend", "mujoco", "--executor", "dask",
                                "--scheduler", address, "--out", str(out))
        assert code == 2 and len(stderr.strip().splitlines()) == 1 and said in stderr, stderr
        assert time.monotonic() - started < PROBE_TIMEOUT_S + 5, "refused within the probe's few seconds"
        assert not out.exists(), "no run folder is made before the scheduler is checked"
