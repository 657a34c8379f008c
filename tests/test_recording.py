"""recording.rrd as a user gets it: a real smoke run, read back with the rerun CLI that ships with the SDK."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

from backends import BACKEND_NAMES
from backends.protocol.grasp_and_push import Timing
from benchmarks.plumbing.records import RECORDING_FILE
from benchmarks.protocol_suite.recording import Recorder, episode_window_s
from tests.conftest import run_cli, run_here, run_inline

ENGINES = BACKEND_NAMES
CHUNK_LINE = re.compile(r"^Chunk\(\S+\) with (\d+) rows \([^)]*\) - (\S+) - ")


def _chunks(printed: str) -> list[dict]:
    """`rerun rrd print -vvv` output as chunks: entity path, index names, components, rows."""
    chunks: list[dict] = []
    columns: list[str] = []
    for line in printed.splitlines():
        match = CHUNK_LINE.match(line)
        if match:
            chunks.append({"path": match.group(2), "indexes": set(), "components": set(), "rows": []})
            columns = []
        elif chunks and "index_name:" in line:
            chunks[-1]["indexes"] |= set(re.findall(r"index_name: (\w+)", line))
        elif chunks and "component:" in line:
            chunks[-1]["components"] |= set(re.findall(r"component: ([\w:]+)", line))
        elif chunks and line.startswith("│ │ RowId"):
            columns = [cell.strip(" │") for cell in line.split("┆")]
        elif chunks and line.startswith("│ │ row_"):
            chunks[-1]["rows"].append(dict(zip(columns, (cell.strip(" │") for cell in line.split("┆")), strict=False)))
    return chunks


def _seconds(iso_duration: str) -> float:
    """Rerun prints durations as ISO 8601 (PT15.22S, PT1M3.5S)."""
    match = re.fullmatch(r"PT(?:(\d+)H)?(?:(\d+)M)?(?:([\d.]+)S)?", iso_duration)
    hours, minutes, seconds = (float(g) if g else 0.0 for g in match.groups())
    return 3600 * hours + 60 * minutes + seconds


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "smoke"
    done = run_inline("benchmarks.run", "--backend", "all", "--preset", "smoke", "--objects", "stick",
                      "--out", str(out), "--workers", "2")
    assert done.returncode == 0, done.stderr
    printed = run_cli("rerun", "rrd", "print", "-vvv", str(out / RECORDING_FILE))
    assert printed.returncode == 0, printed.stderr
    return out, _chunks(printed.stdout)


def test_the_recording_verifies(recorded):
    out, _ = recorded
    verified = run_cli("rerun", "rrd", "verify", str(out / RECORDING_FILE))
    assert verified.returncode == 0, verified.stderr


def test_each_engine_has_its_tree_with_scene_images_and_outcomes(recorded):
    _, chunks = recorded
    paths = {c["path"] for c in chunks}
    for engine in ENGINES:
        assert {f"/{engine}/table", f"/{engine}/object", f"/{engine}/object/parts", f"/{engine}/contacts",
                f"/{engine}/push", f"/{engine}/outcome", f"/{engine}/robot/right_wrist",
                f"/{engine}/robot/r_gripper_l_finger/collision"} <= paths
        components = set().union(*(c["components"] for c in chunks if c["path"] == f"/{engine}/camera"))
        assert {"EncodedImage:blob", "Pinhole:image_from_camera"} <= components
        assert any(c["path"] == f"/{engine}/object/parts" and "Mesh3D:vertex_positions" in c["components"]
                   for c in chunks)
    assert {f"/metrics/grasp_success/{engine}" for engine in ENGINES} <= paths


def test_frames_are_on_the_episode_candidate_and_sim_time_timelines(recorded):
    _, chunks = recorded
    poses = [c for c in chunks if c["path"] == "/pybullet/robot/right_wrist" and c["rows"]]
    assert poses and all({"episode", "candidate", "sim_time"} <= c["indexes"] for c in poses)
    # The same candidate of the same object has the same episode number in every engine.
    episodes = {e: {r["episode"] for c in chunks if c["path"] == f"/{e}/outcome" for r in c["rows"]} for e in ENGINES}
    assert all(numbers == {"0", "1", "2", "3"} for numbers in episodes.values())


def test_pushes_are_arrows_shown_while_they_act(recorded):
    _, chunks = recorded
    for engine in ENGINES:
        rows = [r for c in chunks if c["path"] == f"/{engine}/push" for r in c["rows"] if "Arrows3D:vectors" in r]
        acting = [r for r in rows if r["Arrows3D:vectors"] != "[]"]
        assert acting, f"no push arrow in /{engine}/push"
        assert any(r["Arrows3D:vectors"] == "[]" for r in rows), "an arrow must be cleared when its push stops"
        for row in acting:
            within_episode = _seconds(row["sim_time"]) - int(row["episode"]) * episode_window_s(Timing())
            assert Timing().grasp_s <= within_episode < episode_window_s(Timing())
            assert re.fullmatch(r"\[(left|outward|right|inside|up|down) \d+\.\d N\]", row["Arrows3D:labels"])


def test_no_rrd_writes_no_recording_and_its_resume_none_either(tmp_path, capsys):
    out = tmp_path / "run"
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--objects", "stick", "--candidates", "1",
                      "--workers", "1", "--no-rrd", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert (out / "episodes.jsonl").exists() and not list(out.glob("*.rrd"))
    (out / "episodes.jsonl").write_text("")
    # The resume does not say --no-rrd again: the run's own choice holds.
    code, stderr = run_here(capsys, "benchmarks.run", "--resume", str(out), "--workers", "1")
    assert code == 0 and "1 episodes to run" in stderr, stderr
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 1 and not list(out.glob("*.rrd"))


def test_a_resumed_run_merges_into_one_recording(recorded, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(recorded[0], out)
    log = out / "episodes.jsonl"
    log.write_text("".join(line + "\n" for line in log.read_text().splitlines()[:-1]))
    resumed = run_inline("benchmarks.run", "--resume", str(out), "--workers", "1")
    assert resumed.returncode == 0, resumed.stderr
    assert "1 episodes to run" in resumed.stderr
    assert sorted(p.name for p in out.glob("*.rrd")) == [RECORDING_FILE]
    assert run_cli("rerun", "rrd", "verify", str(out / RECORDING_FILE)).returncode == 0
    printed = run_cli("rerun", "rrd", "print", str(out / RECORDING_FILE)).stdout
    assert len(set(re.findall(r"StoreId\(\s*Recording,\s*\"hagbench\",\s*\"([^\"]+)\"", printed))) == 1


def test_an_unwritable_recording_is_refused_before_any_simulation(tmp_path):
    # A run with an episode left to run, whose recording's path is taken by a folder: its resume
    # (which records) must stop before simulating anything. (A new run's --out may not hold a
    # stranger's files at all.)
    out = tmp_path / "run"
    first = run_inline("benchmarks.run", "--backend", "mujoco", "--objects", "stick", "--candidates", "2",
                       "--workers", "1", "--out", str(out))
    assert first.returncode == 0, first.stderr
    log = out / "episodes.jsonl"
    kept = log.read_text().splitlines()[:1]
    log.write_text(kept[0] + "\n")
    (out / RECORDING_FILE).unlink()
    (out / RECORDING_FILE).mkdir()
    done = run_inline("benchmarks.run", "--resume", str(out))
    assert done.returncode == 2, done.stderr
    assert f"cannot write the recording {out / RECORDING_FILE}" in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert log.read_text().splitlines() == kept


def test_the_learning_loop_hooks_log_batches_and_score_matrices(recorded, tmp_path):
    run = json.loads((recorded[0] / "run.json").read_text())
    path = tmp_path / RECORDING_FILE
    with Recorder(path, run) as recorder:
        recorder.log_batch(0, loss=0.7, success_rate=0.25)
        recorder.log_scores("mujoco", "stick", 1, np.zeros((128, 18)))
        with pytest.raises(ValueError, match=r"scores must be 128 x 18 \(patches x angle bins\), got \(18, 128\)"):
            recorder.log_scores("mujoco", "stick", 1, np.zeros((18, 128)))
    chunks = _chunks(run_cli("rerun", "rrd", "print", "-vv", str(path)).stdout)
    assert any(c["path"] == "/metrics/train/loss" and "batch" in c["indexes"] for c in chunks)
    assert any(c["path"] == "/mujoco/scores" and "Tensor:data" in c["components"] for c in chunks)
