"""Merging study folders of different engines: what is refused, and that nothing is half-written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.study import cli as study_cli
from benchmarks.study.merge import MergeError, merge_study_folders


def _folder(root: Path, name: str, backend: str, preset: str = "smoke", seed: int = 0) -> Path:
    """A study folder with one recorded run of `backend` (its files are not read by a merge)."""
    folder = root / name
    run = f"{backend}-stick-learned-seed{seed}"
    (folder / "conditions" / run).mkdir(parents=True)
    (folder / "conditions" / run / "episodes.jsonl").write_text('{"phase": "train"}\n')
    entries = {f"{backend}/stick/learned/seed{seed}": {"backend": backend, "run_dir": run}}
    (folder / "conditions" / "results.json").write_text(json.dumps({"suite": "train", "conditions": entries}))
    (folder / "pretrained.json").write_text(json.dumps({backend: {"checkpoint": f"{backend}.safetensors"}}))
    (folder / "options.json").write_text(json.dumps({"suite": "study", "backends": [backend], "preset": preset,
                                                     "seed": seed, "push_magnitudes": "calibrated"}))
    return folder


def test_the_runs_and_records_of_both_folders_land_in_the_new_one(tmp_path):
    a, b = _folder(tmp_path, "a", "pybullet"), _folder(tmp_path, "b", "mujoco")
    options = merge_study_folders([a, b], tmp_path / "both")
    assert options["backends"] == ["mujoco", "pybullet"]  # the project's order of engines
    both = tmp_path / "both"
    entries = json.loads((both / "conditions" / "results.json").read_text())["conditions"]
    assert set(entries) == {"mujoco/stick/learned/seed0", "pybullet/stick/learned/seed0"}
    assert (both / "conditions" / "mujoco-stick-learned-seed0" / "episodes.jsonl").read_text() == '{"phase": "train"}\n'
    assert set(json.loads((both / "pretrained.json").read_text())) == {"mujoco", "pybullet"}
    assert json.loads((both / "options.json").read_text())["merged_from"] == [str(a), str(b)]
    assert (a / "conditions" / "pybullet-stick-learned-seed0" / "episodes.jsonl").exists()  # the sources stay
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging folder left


@pytest.mark.parametrize("second, message", [
    (("b", "pybullet"), "both"),                           # the same engine twice
    (("b", "mujoco", "standard"), "preset"),               # another study
    (("b", "mujoco", "smoke", 1), "seed"),
])
def test_folders_of_different_studies_or_the_same_engine_are_refused(tmp_path, second, message):
    a, b = _folder(tmp_path, "a", "pybullet"), _folder(tmp_path, *second)
    with pytest.raises(MergeError, match=message):
        merge_study_folders([a, b], tmp_path / "both")
    assert not (tmp_path / "both").exists()


def test_a_folder_without_its_options_or_a_used_target_is_refused(tmp_path):
    a, b = _folder(tmp_path, "a", "pybullet"), _folder(tmp_path, "b", "mujoco")
    (b / "options.json").unlink()
    with pytest.raises(MergeError, match="--resume it once"):
        merge_study_folders([a, b], tmp_path / "both")
    b = _folder(tmp_path, "c", "mujoco")
    used = tmp_path / "used"
    used.mkdir()
    (used / "mine.txt").write_text("kept")
    with pytest.raises(MergeError, match="not empty"):
        merge_study_folders([a, b], used)
    assert [p.name for p in used.iterdir()] == ["mine.txt"]
    with pytest.raises(MergeError, match="at least two"):
        merge_study_folders([a], tmp_path / "both")


def test_the_command_line_refuses_a_bad_merge_in_one_line(tmp_path, capsys):
    a, b = _folder(tmp_path, "a", "pybullet"), _folder(tmp_path, "b", "pybullet")
    assert study_cli.main(["--suite", "study", "--merge", str(a), str(b), "--out", str(tmp_path / "x")]) == 2
    assert study_cli.main(["--suite", "study", "--merge", str(a), str(b)]) == 2
    assert study_cli.main(["--suite", "study", "--merge", str(a), str(b), "--preset", "paper",
                           "--out", str(tmp_path / "y")]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 3 and all(line.startswith(study_cli.PROG + ": error: ") for line in errors)
    assert "both" in errors[0] and "pybullet runs" in errors[0]  # the same engine twice
    assert "--preset" in errors[2] and "--out" in errors[1]
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
