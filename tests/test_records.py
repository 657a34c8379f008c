"""The episode record every writer shares (benchmarks.plumbing.records.EpisodeRecord)."""

from __future__ import annotations

import errno
import json

import pytest

from benchmarks.plumbing.cli import ERROR_LOG, run_main
from benchmarks.plumbing.records import EPISODES_FILE, EpisodeLog, EpisodeRecord, PushOutcome, read_episodes


def test_a_record_round_trips_through_the_log(tmp_path):
    record = EpisodeRecord({"x": 0.01, "y": -0.02, "theta": 1.5, "z": 0.02}, 8, True, "ok",
                           {"left": PushOutcome(False, "not_lifted", 3.5), "up": PushOutcome(True, "", 3.5)})
    with EpisodeLog(tmp_path) as log:
        log.append({"backend": "mujoco", **record.to_json()})
    [line] = read_episodes(tmp_path)
    assert line["lifted"] is True and "grasp_success" not in line
    assert line["pushes"]["left"] == {"held": False, "reason": "not_lifted", "force_n": 3.5}
    assert EpisodeRecord.from_json(line) == record


def test_a_writer_without_pushes_and_an_error_records_them_so():
    fields = EpisodeRecord({"x": 0.0, "y": 0.0, "theta": 0.0}, 0, False, "sim_unstable", error="boom").to_json()
    assert "pushes" not in fields and fields["error"] == "boom"
    assert EpisodeRecord.from_json(fields).pushes is None


def test_a_run_written_before_the_shared_record_reads_as_lifted(tmp_path):
    old = {"backend": "pybullet", "grasp": {"x": 0.0, "y": 0.0, "theta": 0.0}, "angle_bin": 0,
           "grasp_success": True, "reason": "ok", "pushes": {}}
    (tmp_path / EPISODES_FILE).write_text(json.dumps(old) + "\n")
    [line] = read_episodes(tmp_path)
    assert line["lifted"] is True and "grasp_success" not in line


def test_a_full_disk_is_one_line_that_names_the_log_and_the_traceback_is_kept(tmp_path, capsys):
    """/dev/full answers every write with ENOSPC, as a full disk does."""
    log_path = tmp_path / EPISODES_FILE
    log_path.symlink_to("/dev/full")
    with pytest.raises(OSError) as failed, EpisodeLog(tmp_path) as log:
        log.append({"episode": 0})
    assert failed.value.errno == errno.ENOSPC and failed.value.filename == str(log_path)

    def body(argv):
        with EpisodeLog(tmp_path) as log:
            log.append({"episode": 0})

    assert run_main("prog", body, []) == 1
    stderr = capsys.readouterr().err
    assert stderr.count("\n") == 1 and "Traceback" not in stderr
    assert stderr.startswith(f"prog: error: cannot write or read {log_path}: No space left on device. What finished "
                             "is kept")
    assert f"the traceback is in {tmp_path / ERROR_LOG}" in stderr
    assert "Traceback" in (tmp_path / ERROR_LOG).read_text()
