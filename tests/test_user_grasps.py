"""A user's own grasps in the protocol suite (python -m benchmarks.run --grasps FILE)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from benchmarks.plumbing.records import read_episodes
from benchmarks.protocol_suite.grasps_file import GraspsFileError, read_grasps
from tests.conftest import REPO_ROOT, run_inline

EXAMPLE = REPO_ROOT / "benchmarks" / "examples" / "grasps.csv"
Z = {"stick": 0.02, "bottle": 0.02}


def _file(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(("name", "text", "message"), [
    ("g.csv", "object,x,y,theta\nstick,0,0,1.0\nmug,0,0,1.0\n", "g.csv line 3: unknown object 'mug'"),
    ("g.csv", "object,x,y,theta\nstick,zero,0,1.0\n", "g.csv line 2: x must be a number, got 'zero'"),
    ("g.csv", "object,x,y,theta\nstick,0,0,3.5\n", "g.csv line 2: theta 3.5 is out of range"),
    ("g.csv", "object,x,y,theta\nstick,0,0,-0.1\n", "g.csv line 2: theta -0.1 is out of range"),
    ("g.csv", "object,x,y,theta\nstick,0.4,0,1.0\n", "line 2: the grasp (0.4, 0, z 0.02) lies outside"),
    ("g.csv", "object,x,y,theta,z\nstick,0,0,1.0,0.5\n", "g.csv line 2: the grasp (0, 0, z 0.5) lies outside"),
    ("g.csv", "object,x,y,theta\nstick,nan,0,1.0\n", "g.csv line 2: x must be a finite number"),
    ("g.csv", "object,x,theta\nstick,0,1.0\n", "g.csv line 1: the header must name the columns"),
    ("g.csv", "object,x,y,theta,w\nstick,0,0,1,2\n", "g.csv line 1: unknown column 'w'"),
    ("g.csv", "object,x,y,theta\n", "holds no grasps"),
    ("g.jsonl", '{"object": "stick", "x": 0, "y": 0, "theta": 1}\n[1, 2]\n', "g.jsonl line 2: not a JSON object"),
    ("g.jsonl", '{"object": "stick", "x": 0, "y": true, "theta": 1}\n', "g.jsonl line 1: y must be a number, got True"),
    ("g.jsonl", '{"object": "stick", "x": 0, "y": 0}\n', "g.jsonl line 1: theta is missing"),
    ("g.txt", "stick 0 0 1\n", "must end in .csv or .jsonl"),
])
def test_a_bad_row_is_named_by_file_and_line(tmp_path, name, text, message):
    with pytest.raises(GraspsFileError) as caught:
        read_grasps(_file(tmp_path, name, text), ("stick", "bottle"), Z)
    assert message in str(caught.value)


def test_rows_keep_their_order_and_an_absent_z_takes_the_grasp_height(tmp_path):
    path = _file(tmp_path, "g.csv", "object,x,y,theta,z\nstick,0.01,0,1.5,\nbottle,0,0.02,0.5,0.03\nstick,0,0,0,\n")
    grasps = read_grasps(path, ("stick", "bottle"), Z)
    assert [(g.x, g.theta, g.z) for g in grasps["stick"]] == [(0.01, 1.5, 0.02), (0.0, 0.0, 0.02)]
    assert grasps["bottle"][0].z == 0.03


def test_a_bad_grasps_file_stops_the_cli_before_anything_runs(tmp_path):
    out = tmp_path / "out"
    bad = _file(tmp_path, "grasps.csv", "object,x,y,theta\nstick,0,0,1.0\nstick,0,0,4\n")
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--grasps", str(bad), "--out", str(out))
    assert done.returncode == 2, done.stderr
    assert f"{bad} line 3: theta 4 is out of range" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
    assert not out.exists()


def test_grasps_written_from_a_runs_episodes_give_its_outcomes_again(tmp_path):
    first = tmp_path / "first"
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--objects", "stick,bottle", "--preset", "smoke",
                      "--out", str(first), "--no-rrd", "--workers", "1")
    assert done.returncode == 0, done.stderr
    records = sorted(read_episodes(first), key=lambda r: (r["object"], r["candidate"]))
    grasps = tmp_path / "grasps.csv"
    with grasps.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["object", "x", "y", "theta", "z"])
        for r in records:
            writer.writerow([r["object"], *(repr(r["grasp"][k]) for k in ("x", "y", "theta", "z"))])
    again = tmp_path / "again"
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--grasps", str(grasps), "--out", str(again),
                      "--workers", "1")
    assert done.returncode == 0, done.stderr
    rerun = sorted(read_episodes(again), key=lambda r: (r["object"], r["candidate"]))

    def outcome(r: dict) -> tuple:
        return (r["object"], r["candidate"], r["grasp"], r["angle_bin"], r["finger_on_object"], r["lifted"],
                r["reason"], {d: p["held"] for d, p in r["pushes"].items()})

    assert [outcome(r) for r in rerun] == [outcome(r) for r in records]
    run = json.loads((again / "run.json").read_text())
    assert run["objects"] == ["bottle", "stick"] and run["grasps_file"]["path"] == str(grasps)
    results = json.loads((again / "results.json").read_text())
    assert results["complete"] and results["grasps_file"]["sha256"] == run["grasps_file"]["sha256"]
    assert (again / "recording.rrd").stat().st_size > 0


def test_the_example_grasps_file_runs(tmp_path):
    out = tmp_path / "example"
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--grasps", str(EXAMPLE), "--out", str(out), "--no-rrd",
                      "--workers", "1")
    assert done.returncode == 0, done.stderr
    assert len(read_episodes(out)) == len(EXAMPLE.read_text().strip().splitlines()) - 1
