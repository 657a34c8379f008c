"""One source digest for every cache key (objects.support.digest): recursive, path-aware, tested."""

from __future__ import annotations

import pytest

from objects.support.digest import REPO_ROOT, source_digest, source_files


def _tree(root):
    (root / "pkg" / "sub").mkdir(parents=True)
    (root / "pkg" / "__init__.py").write_text("")
    (root / "pkg" / "sub" / "engine.py").write_text("STEP_S = 0.002\n")
    (root / "single.py").write_text("X = 1\n")


def test_a_file_added_in_a_sub_folder_changes_the_key(tmp_path):
    _tree(tmp_path)
    before = source_digest(["pkg", "single.py"], tmp_path)
    (tmp_path / "pkg" / "sub" / "deeper").mkdir()
    (tmp_path / "pkg" / "sub" / "deeper" / "new_engine.py").write_text("")
    assert source_digest(["pkg", "single.py"], tmp_path) != before


def test_an_edit_or_a_move_changes_the_key_and_nothing_else_does(tmp_path):
    _tree(tmp_path)
    before = source_digest(["pkg"], tmp_path)
    assert source_digest(["pkg"], tmp_path) == before
    (tmp_path / "pkg" / "notes.txt").write_text("not source")
    assert source_digest(["pkg"], tmp_path) == before, "only Python files are source"
    (tmp_path / "pkg" / "sub" / "engine.py").write_text("STEP_S = 0.001\n")
    edited = source_digest(["pkg"], tmp_path)
    assert edited != before
    (tmp_path / "pkg" / "sub" / "engine.py").rename(tmp_path / "pkg" / "engine.py")
    assert source_digest(["pkg"], tmp_path) != edited, "the same bytes at another path are other source"


def test_an_entry_that_names_nothing_is_refused(tmp_path):
    _tree(tmp_path)
    with pytest.raises(FileNotFoundError, match="missing"):
        source_digest(["pkg", "missing"], tmp_path)


def test_the_outcome_stores_digest_reads_the_engines_in_their_sub_folder():
    files = {p.relative_to(REPO_ROOT).as_posix() for p in source_files(["backends"])}
    assert {"backends/engines/mujoco_engine.py", "backends/protocol/grasp_and_push.py"} <= files
