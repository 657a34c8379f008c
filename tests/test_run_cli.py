"""python -m benchmarks.run as a user runs it: outputs, resuming, and bad input."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
import trimesh

from backends import BACKEND_NAMES, ENGINE_PACKAGES
from backends.protocol.pushes import DIRECTION_NAMES
from benchmarks.plumbing.cli import SUITE_NAMES
from benchmarks.plumbing.run_folder import LOCK_FILE
from benchmarks.protocol_suite.cli import long_run_line
from benchmarks.run import SUITE_MODULES
from objects.catalog import OBJECT_NAMES
from tests.conftest import REPO_ROOT, run_cli, run_here, run_inline

RATE_KEYS = {"rate", "ci95", "n"}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "smoke"
    done = run_inline("benchmarks.run", "--backend", "all", "--preset", "smoke", "--out", str(out), "--workers", "2")
    assert done.returncode == 0, done.stderr
    return out, done


def test_a_smoke_run_writes_the_results_shape(smoke_run):
    out, done = smoke_run
    results = json.loads((out / "results.json").read_text())
    assert results["suite"] == "protocol" and results["backends"] == list(BACKEND_NAMES)
    assert results["robot"] == "baxter" and results["preset"] == "smoke" and results["complete"]
    assert set(results["settings"]) == set(BACKEND_NAMES)
    assert {"hagbench", *(ENGINE_PACKAGES[b] for b in BACKEND_NAMES)} <= set(results["versions"])
    for name in OBJECT_NAMES:
        for backend in BACKEND_NAMES:
            summary = results["objects"][name][backend]
            assert summary["candidates"] == 4
            assert set(summary["grasp_success"]) == RATE_KEYS
            assert set(summary["held_after_push"]) == set(DIRECTION_NAMES)
            assert set(summary["robust"]) == RATE_KEYS and summary["episode_seconds"] > 0
        for part in ("grasp", "push"):
            assert {"agreement", "kappa", "mcnemar_p", "rate_delta"} <= set(results["agreement"][name][part])
    assert results["agreement"]["overall"]["grasp"]["n"] == 4 * len(OBJECT_NAMES)
    lines = (out / "episodes.jsonl").read_text().splitlines()
    # Push agreement is over the candidates that lifted in both engines.
    records = [json.loads(line) for line in lines]
    lifted = [{(r["object"], r["candidate"]) for r in records if r["backend"] == b and r["lifted"]}
              for b in BACKEND_NAMES[:2]]
    assert results["agreement"]["overall"]["push"]["n"] == len(lifted[0] & lifted[1]) * len(DIRECTION_NAMES)
    assert len(lines) == len(BACKEND_NAMES) * 4 * len(OBJECT_NAMES)
    record = json.loads(lines[0])
    assert {"backend", "object", "candidate", "grasp", "lifted", "reason", "pushes", "sim_steps",
            "wall_s"} <= set(record)
    markdown = (out / "results.md").read_text()
    assert "Do the engines agree?" in markdown
    assert all(f"**{name}**: the engines" in markdown for name in OBJECT_NAMES)
    assert "| bottle | mujoco |" in done.stdout


def test_a_study_resume_of_a_protocol_run_is_refused_and_writes_nothing(smoke_run, human_logs_dir):
    out, _ = smoke_run
    before = {path: path.stat().st_mtime_ns for path in out.rglob("*")}
    done = run_inline("benchmarks.run", "--suite", "study", "--resume", str(out), "--human-logs", str(human_logs_dir))
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "holds a protocol run (run.json), not a study run" in done.stderr
    assert {path: path.stat().st_mtime_ns for path in out.rglob("*")} == before


@pytest.mark.parametrize("suite", ["protocol", "study"])
def test_a_new_run_among_a_users_files_is_refused_and_writes_nothing(tmp_path, suite, human_logs_dir):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("my own file\n")
    logs = ("--human-logs", str(human_logs_dir)) if suite == "study" else ()
    done = run_inline("benchmarks.run", "--suite", suite, "--backend", "mujoco", "--preset", "smoke", "--out",
                      str(folder), *logs, "--no-rrd")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "holds files that are not a run's (notes.txt)" in done.stderr
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]


def test_the_same_candidates_go_to_every_engine(smoke_run):
    out, _ = smoke_run
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    by_engine = {}
    for r in records:
        by_engine.setdefault(r["backend"], {})[(r["object"], r["candidate"])] = r["grasp"]
    assert sorted(by_engine) == sorted(BACKEND_NAMES)
    assert all(grasps == by_engine["mujoco"] for grasps in by_engine.values())


def test_without_sapien_physx_is_refused_in_one_line_and_all_means_the_other_two(tmp_path):
    """Where SAPIEN is not installed (no wheel for the platform), naming physx says how to install
    it; "all" runs the engines there are."""
    hide = ("import sys; sys.modules['sapien'] = None; import runpy; "
            "runpy.run_module('benchmarks.run', run_name='__main__')")
    refused = subprocess.run([sys.executable, "-c", hide, "--backend", "physx", "--out", str(tmp_path / "p")],
                             cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1
    assert "physx needs SAPIEN 3, which is not installed: pip install -e '.[physx]'" in refused.stderr
    assert not (tmp_path / "p").exists()
    out = tmp_path / "all"
    done = subprocess.run([sys.executable, "-c", hide, "--backend", "all", "--objects", "stick", "--candidates", "1",
                           "--workers", "1", "--no-rrd", "--out", str(out)],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads((out / "results.json").read_text())["backends"] == ["mujoco", "pybullet"]


def test_resume_runs_only_what_is_missing(tmp_path):
    out = tmp_path / "run"
    # No recording: how a resumed run's recording merges is test_recording.py's.
    args = ("benchmarks.run", "--backend", "mujoco", "--objects", "stick", "--candidates", "3", "--workers", "1",
            "--no-rrd")
    assert run_inline(*args, "--out", str(out)).returncode == 0
    log = out / "episodes.jsonl"
    lines = log.read_text().splitlines()
    assert len(lines) == 3
    # A run killed mid-write: one episode lost, half a line left behind.
    log.write_text("\n".join(lines[:2]) + "\n" + lines[2][:25])
    resumed = run_inline("benchmarks.run", "--resume", str(out), "--workers", "1", "--no-rrd")
    assert resumed.returncode == 0, resumed.stderr
    assert "1 episodes to run" in resumed.stderr
    after = [json.loads(line) for line in log.read_text().splitlines()]
    assert sorted(r["candidate"] for r in after) == [0, 1, 2]
    assert after[2] == json.loads(lines[2]) | {"wall_s": after[2]["wall_s"], "worker": after[2]["worker"]}
    again = run_inline("benchmarks.run", "--resume", str(out), "--workers", "1", "--no-rrd")
    assert "0 episodes to run" in again.stderr and len(log.read_text().splitlines()) == 3


def test_one_process_writes_a_run_folder_and_a_killed_holders_lock_is_taken_over(smoke_run, tmp_path):
    """Two real processes on one folder: the second writer stops at once, in one line that names
    the first, and touches nothing; once the first is killed (-9), the next resume takes the lock."""
    out = tmp_path / "run"
    shutil.copytree(smoke_run[0], out)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from pathlib import Path; "
         "from benchmarks.plumbing.run_folder import run_folder_lock\n"
         "with run_folder_lock(Path(sys.argv[1])):\n    print('held', flush=True); time.sleep(600)", str(out)],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        before = {path: path.stat().st_mtime_ns for path in out.rglob("*")}
        second = run_cli("benchmarks.run", "--resume", str(out), "--workers", "1", "--no-rrd", timeout=120)
        assert second.returncode == 2 and len(second.stderr.strip().splitlines()) == 1, second.stderr
        assert f"is in use by process {holder.pid} on " in second.stderr
        assert {path: path.stat().st_mtime_ns for path in out.rglob("*")} == before
    finally:
        holder.kill()
        holder.wait()
    assert f"process {holder.pid} " in (out / LOCK_FILE).read_text(), "a killed holder's name stays in the file"
    resumed = run_cli("benchmarks.run", "--resume", str(out), "--workers", "1", "--no-rrd")
    assert resumed.returncode == 0, resumed.stderr
    assert "0 episodes to run" in resumed.stderr
    assert (out / LOCK_FILE).read_text() == "", "the lock is given back at the end"


def test_a_repeated_or_damaged_line_never_changes_a_count_and_resume_rewrites_the_log(smoke_run, tmp_path, capsys):
    out = tmp_path / "run"
    shutil.copytree(smoke_run[0], out)
    log = out / "episodes.jsonl"
    lines = log.read_text().splitlines()
    damaged = lines[5]
    # Another writer's copy of an episode, a corrupt line in the middle, a line that is no record.
    log.write_text("\n".join([*lines[:5], damaged[:40] + "#garbage", *lines[6:], lines[0], '{"note": 1}']) + "\n")
    code, stderr = run_here(capsys, "benchmarks.run", "--resume", str(out), "--workers", "1", "--no-rrd")
    assert code == 0, stderr
    assert "dropped 3 damaged or repeated lines" in stderr and "1 episodes to run" in stderr
    records = [json.loads(line) for line in log.read_text().splitlines()]
    keys = [(r["backend"], r["object"], r["candidate"]) for r in records]
    assert len(keys) == len(set(keys)) == len(lines)
    assert records[:5] == [json.loads(line) for line in lines[:5]], "every good record kept, in its order"
    results = json.loads((out / "results.json").read_text())
    assert results["complete"]
    assert all(summary["candidates"] == 4 for by_backend in results["objects"].values()
               for summary in by_backend.values())


def test_a_file_the_run_cannot_write_is_one_line_and_the_run_stays_resumable(smoke_run, tmp_path, capsys):
    out = tmp_path / "run"
    shutil.copytree(smoke_run[0], out)
    episodes = (out / "episodes.jsonl").read_text()
    (out / "results.md").unlink()
    (out / "results.md").mkdir()  # in the way of the report, as a permission or a full disk would be
    code, stderr = run_here(capsys, "benchmarks.run", "--resume", str(out), "--workers", "1", "--no-rrd")
    assert code == 1
    error = [line for line in stderr.splitlines() if "error:" in line]
    assert len(error) == 1 and "Traceback" not in stderr, stderr
    assert f"cannot write or read {out / 'results.md'}: Is a directory. What finished is kept" in error[0]
    assert "Traceback" in (out / "hagbench-error.log").read_text()
    assert (out / "episodes.jsonl").read_text() == episodes
    (out / "results.md").rmdir()
    code, stderr = run_here(capsys, "benchmarks.run", "--resume", str(out), "--workers", "1", "--no-rrd")
    assert code == 0 and (out / "results.md").is_file(), stderr


def _box(path) -> str:
    """A 4 cm cube as an STL file."""
    trimesh.creation.box((0.04, 0.04, 0.04)).export(path)
    return str(path)


def test_resume_refuses_options_that_differ_from_the_run(tmp_path):
    out = tmp_path / "run"
    args = ("--backend", "pybullet", "--objects", "stick", "--candidates", "1", "--workers", "1", "--no-rrd")
    assert run_inline("benchmarks.run", *args, "--out", str(out)).returncode == 0
    conflicting = run_inline("benchmarks.run", "--resume", str(out), "--backend", "mujoco", "--objects",
                             "bottle", "--candidates", "5", "--seed", "7", "--set", "pybullet.solver_iterations=20")
    assert conflicting.returncode == 2 and len(conflicting.stderr.strip().splitlines()) == 1
    for part in ("--backend mujoco (the run has pybullet)", "--objects bottle (the run has stick)",
                 "--candidates 5 (the run has 1)", "--seed 7 (the run has 0)",
                 "--set pybullet.solver_iterations=20 (the run has 150)"):
        assert part in conflicting.stderr
    same = run_inline("benchmarks.run", "--resume", str(out), *args, "--set", "pybullet.solver_iterations=150")
    assert same.returncode == 0, same.stderr
    assert "0 episodes to run" in same.stderr


def _write(path, data: bytes):
    path.write_bytes(data)
    return str(path)


@pytest.mark.parametrize(
    ("make_args", "message"),
    [
        (lambda d: ["--backend", "gazebo"], f"unknown backend 'gazebo'; choose from {', '.join(BACKEND_NAMES)} or all"),
        (lambda d: ["--objects", "bottle,mug"], "unknown object 'mug'; choose from bottle"),
        (lambda d: ["--object-mesh", str(d / "missing.obj")], "mesh file not found"),
        (lambda d: ["--object-mesh", _write(d / "notes.txt", b"hi")], "is not a mesh file"),
        (lambda d: ["--object-mesh", _write(d / "bad.stl", b"solid x\nfacet nonsense\n")], "cannot read mesh"),
        (lambda d: ["--object-mesh", _write(d / "flat.obj", b"v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n")],
         "degenerate"),
        (lambda d: ["--candidates", "0"], "--candidates must be between 1 and 15000 (100 times the paper preset's "
                                          "150), got 0"),
        # A typo that would fill the memory (22 GB, then the kernel's kill, at 10^9).
        (lambda d: ["--candidates", "1000000000"], "--candidates must be between 1 and 15000"),
        (lambda d: ["--preset", "huge"], "unknown preset 'huge'; choose from smoke, standard, paper"),
        (lambda d: ["--robot", "ur5"], "unknown robot 'ur5'; choose from baxter, gripper"),
        (lambda d: ["--resume", str(d)], "is not a hagbench run directory"),
        (lambda d: ["--candidates", "many"], "invalid int value: 'many'"),
        (lambda d: ["--workers", "0"], "argument --workers: must be at least 1, got 0"),
        (lambda d: ["--seed", "-1"], "argument --seed: must be a whole number >= 0, got -1"),
        # Engine settings are checked for type and range before anything is written.
        (lambda d: ["--set", "pybullet.timestep_s=0"], "setting pybullet.timestep_s must be in [1e-05, 0.02], got 0"),
        # A step so short that an episode would never end (10^10 steps).
        (lambda d: ["--set", "mujoco.timestep_s=1e-9"],
         "setting mujoco.timestep_s must be in [1e-05, 0.02], got 1e-09"),
        (lambda d: ["--set", "mujoco.timestep_s=nan"], "setting mujoco.timestep_s must be a finite number"),
        (lambda d: ["--set", "pybullet.timestep_s=-1"], "setting pybullet.timestep_s must be in [1e-05, 0.02], got -1"),
        (lambda d: ["--set", "pybullet.solver_iterations=2.5"], "pybullet.solver_iterations must be a whole number"),
        (lambda d: ["--set", "pybullet.friction_anchor=5"], "pybullet.friction_anchor is a flag: true or false"),
        (lambda d: ["--set", "mujoco.cone=round"], "mujoco.cone must be one of pyramidal, elliptic"),
        # A user's mesh options without a user's mesh, and a mesh too big for the workspace.
        (lambda d: ["--objects", "stick", "--object-scale", "2"], "--object-scale applies to --object-mesh only"),
        (lambda d: ["--object-mass", "0.2"], "--object-mass applies to --object-mesh only"),
        (lambda d: ["--object-mesh", _box(d / "box.stl"), "--object-scale", "1e6"],
         "the grasp workspace takes objects up to 0.5 m across and 0.15 m tall"),
    ],
)
def test_bad_input_gets_one_clear_line_and_exit_code_2(tmp_path, capsys, make_args, message):
    out = tmp_path / "out"
    code, stderr = run_here(capsys, "benchmarks.run", *make_args(tmp_path), "--out", str(out))
    assert code == 2, stderr
    assert message in stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_more_workers_than_cores_start_as_many_as_there_are_cores_and_say_so(tmp_path, capsys):
    cores = os.cpu_count()
    code, stderr = run_here(capsys, "benchmarks.run", "--backend", "mujoco", "--objects", "stick", "--candidates", "1",
                            "--no-rrd", "--workers", "1000", "--out", str(tmp_path / "run"))
    assert code == 0, stderr
    assert f"--workers 1000 is more than this machine's {cores} cores; starting {cores}" in stderr


def test_a_run_estimated_past_an_hour_says_how_long_before_it_starts():
    assert long_run_line({"pybullet": 22_500}, 2).startswith(
        "hagbench: a long run: about 1.2 hours for 22500 episodes on 2 workers")
    # The paper preset in all three engines, on two workers: under the hour, no line.
    assert long_run_line({"mujoco": 750, "pybullet": 750, "physx": 750}, 2) is None


def test_a_refusal_ends_the_process_with_exit_code_2_and_one_line(tmp_path):
    """The refusals above run in this process; the command itself exits 2, and prints nothing
    else on stderr (no warning from an import, no traceback)."""
    out = tmp_path / "out"
    done = run_cli("benchmarks.run", "--backend", "gazebo", "--out", str(out), timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    choices = ", ".join(BACKEND_NAMES)
    assert done.stderr == f"python -m benchmarks.run: error: unknown backend 'gazebo'; choose from {choices} or all\n"
    assert not out.exists()


@pytest.mark.parametrize("suite", ["study", "multi-object", "train"])
@pytest.mark.parametrize(
    ("option", "line"),
    [(["--workers", "0"], "argument --workers: must be at least 1, got 0"),
     (["--seed", "-2"], "argument --seed: must be a whole number >= 0, got -2")],
)
def test_every_suite_checks_workers_and_seed_where_they_are_parsed(tmp_path, capsys, suite, option, line):
    out = tmp_path / "out"
    code, stderr = run_here(capsys, "benchmarks.run", "--suite", suite, *option, "--out", str(out))
    assert code == 2, stderr
    # One line, `<the suite's prog>: error: <line>`.
    assert len(stderr.splitlines()) == 1 and stderr.endswith(f": error: {line}\n"), stderr
    assert not out.exists()


def test_an_unwritable_out_is_refused_before_any_simulation(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--out", str(blocker / "run"))
    assert done.returncode == 2 and "cannot write to --out" in done.stderr
    assert "episodes to run" not in done.stderr


def test_a_user_mesh_runs_through_the_cli(tmp_path):
    mesh = tmp_path / "block.stl"
    trimesh.creation.box(extents=(0.025, 0.06, 0.03)).export(mesh)
    out = tmp_path / "run"
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--object-mesh", str(mesh), "--object-mass",
                      "0.1", "--candidates", "2", "--workers", "1", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert list(json.loads((out / "results.json").read_text())["objects"]) == ["block"]


def _children(pid: int) -> list[int]:
    path = f"/proc/{pid}/task/{pid}/children"
    try:
        with open(path) as handle:
            return [int(p) for p in handle.read().split()]
    except OSError:
        return []


def _wait_for_lines(log, count: int, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if log.exists() and len(log.read_text().splitlines()) >= count:
            return
        time.sleep(0.1)
    raise AssertionError(f"{log} never reached {count} lines")


def _start_run(out, *extra, candidates: int = 6, backend: str = "pybullet"):
    return subprocess.Popen(
        [sys.executable, "-m", "benchmarks.run", "--backend", backend, "--objects", "stick,bottle",
         "--candidates", str(candidates), "--out", str(out), *extra],
        cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # As from a terminal: a shell without job control starts background jobs with SIGINT
        # ignored, and the run would inherit that.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def test_a_worker_that_dies_has_its_episodes_run_again(tmp_path):
    out = tmp_path / "run"
    process = _start_run(out, "--workers", "2")
    _wait_for_lines(out / "episodes.jsonl", 2)
    # The pool's workers are the run's children, beside multiprocessing's resource tracker.
    victims = [p for p in _children(process.pid) if "resource_tracker" not in open(f"/proc/{p}/cmdline").read()]
    os.kill(victims[-1], signal.SIGKILL)
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert sorted((r["object"], r["candidate"]) for r in records) == sorted(
        (o, c) for o in ("stick", "bottle") for c in range(6)
    )
    assert not any(r["reason"] == "worker_died" for r in records)


def test_ctrl_c_stops_cleanly_and_the_run_resumes(tmp_path):
    out = tmp_path / "run"
    # Enough episodes (a few seconds of them after the second) that the interrupt comes mid-run.
    process = _start_run(out, "--workers", "1", "--no-rrd", candidates=8, backend="mujoco")
    _wait_for_lines(out / "episodes.jsonl", 2)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130
    assert "continue with --resume" in stderr and "Traceback" not in stderr
    finished = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert 2 <= len(finished) < 16
    resumed = run_inline("benchmarks.run", "--resume", str(out), "--workers", "1", "--no-rrd")
    assert resumed.returncode == 0, resumed.stderr
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 16 and len({(r["object"], r["candidate"]) for r in records}) == 16


def test_an_engine_setting_can_be_overridden_and_a_wrong_one_is_refused(tmp_path):
    out = tmp_path / "run"
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--objects", "stick", "--candidates", "1",
                      "--no-rrd", "--workers", "1", "--set", "mujoco.timestep_s=0.001", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert json.loads((out / "results.json").read_text())["settings"]["mujoco"]["timestep_s"] == 0.001
    bad = run_inline("benchmarks.run", "--backend", "mujoco", "--set", "mujoco.step=1", "--out",
                     str(tmp_path / "b"))
    assert bad.returncode == 2 and "mujoco has no setting 'step'; choose from timestep_s" in bad.stderr
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("engine", [b for b in ("mujoco", "physx") if b in BACKEND_NAMES])
def test_the_train_suite_runs_through_benchmarks_run(tmp_path, engine):
    """One training condition end to end (pretraining, Algorithm 1, validation, test), in MuJoCo and
    in PhysX; the whole study table runs in MuJoCo and PyBullet in test_study.py."""
    out = tmp_path / "train"
    # Every phase at its least: one batch of two episodes, one validation and two test episodes.
    done = run_inline("benchmarks.run", "--suite", "train", "--backend", engine, "--object", "stick",
                      "--adversary", "random", "--preset", "smoke", "--batches", "1", "--episodes-per-batch", "2",
                      "--validation-episodes", "1", "--test-episodes", "2", "--workers", "1", "--out", str(out))
    assert done.returncode == 0, done.stderr
    results = json.loads((out / "results.json").read_text())
    entry = results["conditions"][f"{engine}/stick/random/seed0"]
    assert {"before", "after"} <= set(entry["test"]) and set(entry["test"]["after"]) >= {"rate", "ci95", "n"}


def test_a_simulation_that_blows_up_is_a_sim_unstable_episode_and_the_run_goes_on(tmp_path):
    # The longest step the settings allow (20 ms), explicit Euler, and pyramidal cones at an
    # absurd impratio (1e12) make MuJoCo diverge for real: no mock, no injected fault.
    out = tmp_path / "run"
    settings = ("mujoco.timestep_s=0.02", "mujoco.integrator=Euler", "mujoco.cone=pyramidal", "mujoco.impratio=1e12")
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--objects", "stick", "--candidates", "2",
                      "--no-rrd", "--workers", "1", *(arg for text in settings for arg in ("--set", text)), "--out",
                      str(out))
    assert done.returncode == 0, done.stderr
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert [r["reason"] for r in records] == ["sim_unstable", "sim_unstable"]
    summary = json.loads((out / "results.json").read_text())["objects"]["stick"]["mujoco"]
    assert summary["failure_reasons"] == {"sim_unstable": 2} and summary["grasp_success"]["rate"] == 0.0


def test_every_suite_name_has_its_command_line():
    """benchmarks.run dispatches every suite the help names, and no other."""
    assert tuple(SUITE_MODULES) == SUITE_NAMES
    done = run_inline("benchmarks.run", "--suite", "sweep", "--backend", "mujoco")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == (
        "python -m benchmarks.run: error: unknown suite 'sweep'; choose from protocol, train, study, multi-object")

