"""Push calibration: the bisection's rule, a real calibration meeting its target, its cache and CLI."""

from __future__ import annotations

import json

import pytest

from backends import BACKEND_NAMES, make_backend
from backends.protocol.grasp_and_push import Protocol
from backends.protocol.pushes import PUSH_DIRECTIONS, SIDEWAYS, VERTICAL
from backends.world.scene import make_scene
from benchmarks.protocol_suite.calibrate import (
    MAX_FACTOR,
    TARGET_ROBUST,
    TARGET_TOLERANCE,
    CalibrationSettings,
    bisect,
    calibrate,
    reference_set,
    robust_fraction,
)
from objects.catalog import PushMagnitudes
from objects.model import load_study_object
from tests.conftest import run_here, run_inline


def test_the_bisection_lands_within_tolerance_of_the_target():
    # A robust fraction falling linearly from 1 at 0 N to 0 at 10 N: 5 N gives 0.5.
    search = bisect(lambda m: max(0.0, 1.0 - m / 10.0), study_n=2.0)
    assert search.calibrated and abs(search.robust_fraction - TARGET_ROBUST) <= TARGET_TOLERANCE
    assert search.tried[0] == (2.0, 0.8) and search.bound_n == MAX_FACTOR * 2.0
    # Too strong at the study magnitude: it searches below it.
    weaker = bisect(lambda m: max(0.0, 1.0 - m / 10.0), study_n=9.0)
    assert weaker.calibrated and weaker.magnitude_n < 9.0


def test_a_fraction_that_jumps_across_the_band_keeps_the_study_magnitude():
    search = bisect(lambda m: 1.0 if m < 5.0 else 0.0, study_n=3.0)
    assert not search.calibrated and search.magnitude_n == 3.0 and search.robust_fraction == 1.0
    assert len(search.tried) > 3


def test_an_object_that_no_push_up_to_the_bound_snatches_is_not_calibratable():
    search = bisect(lambda m: 1.0 if m < 100.0 else 0.0, study_n=3.0)
    assert not search.calibrated
    assert search.magnitude_n == 3.0, "it keeps its study magnitude"
    assert [m for m, _ in search.tried] == [3.0, MAX_FACTOR * 3.0]


@pytest.fixture(scope="module")
def stick_protocol():
    return Protocol(make_backend("mujoco", make_scene("gripper", load_study_object("stick"))))


def test_pushes_from_a_saved_state_match_the_same_pushes_run_from_scratch(stick_protocol):
    (result,), _ = reference_set(stick_protocol, 1, seed=0)
    magnitudes = PushMagnitudes(2.5, 1.5, 0.8)
    in_a_row = [stick_protocol.push(result, d, magnitudes.of(d)) for d in PUSH_DIRECTIONS]
    for direction, earlier in zip(PUSH_DIRECTIONS, in_a_row, strict=True):
        fresh = stick_protocol.grasp(result.grasp)  # the whole episode again, from the initial state
        assert fresh.success
        again = stick_protocol.push(fresh, direction, magnitudes.of(direction))
        assert (again.held, again.reason, again.force_n) == (earlier.held, earlier.reason, earlier.force_n)


def test_a_calibration_on_a_small_reference_set_meets_its_target(tmp_path):
    settings = CalibrationSettings(reference_lifts=6, seed=0, robot="gripper")
    result = calibrate(("mujoco",), ("stick",), settings, cache=tmp_path)
    entry = result["calibration"]["stick"]["mujoco"]
    assert entry["n_reference"] == 6 and entry["candidates_tried"] >= 6
    fields = {"sideways_n", "vertical_n", "robust_fraction", "n_reference", "study_sideways_n", "calibrated"}
    assert set(entry) >= fields
    if entry["calibrated"]:
        assert abs(entry["robust_fraction"] - TARGET_ROBUST) <= TARGET_TOLERANCE
        # The magnitude it chose gives that fraction when measured again, from a fresh reference set.
        protocol = Protocol(make_backend("mujoco", make_scene("gripper", load_study_object("stick"))))
        lifted, _ = reference_set(protocol, 6, seed=0)
        assert robust_fraction(protocol, lifted, SIDEWAYS, entry["sideways_n"]) == entry["robust_fraction"]
    else:
        assert entry["sideways_n"] == entry["study_sideways_n"]
    if entry["vertical_calibrated"]:
        assert abs(entry["vertical_robust_fraction"] - TARGET_ROBUST) <= TARGET_TOLERANCE
        assert entry["magnitudes"]["up_n"] == entry["magnitudes"]["down_n"] == entry["vertical_n"]
    assert [d.name for d in VERTICAL] == ["up", "down"]
    # The second call reads the cache: the same entry, nothing recomputed.
    again = calibrate(("mujoco",), ("stick",), settings, cache=tmp_path)
    assert again["calibration"]["stick"]["mujoco"] == entry
    assert len(list(tmp_path.glob("*.json"))) == 1


@pytest.mark.parametrize("engine", BACKEND_NAMES)
def test_every_engine_collects_a_reference_set(engine):
    protocol = Protocol(make_backend(engine, make_scene("gripper", load_study_object("stick"))))
    lifted, tried = reference_set(protocol, 2, seed=0)
    assert len(lifted) == 2 and tried >= 2 and all(r.success and r.lift_state is not None for r in lifted)


def test_the_cli_writes_the_calibration_and_refuses_bad_input(tmp_path, fresh_cache, capsys):
    out = tmp_path / "calibration.json"
    done = run_inline("benchmarks.calibrate", "--backend", "mujoco", "--objects", "stick", "--robot", "gripper",
                      "--reference-lifts", "2", "--out", str(out))
    assert done.returncode == 0, done.stderr
    written = json.loads(out.read_text())
    assert list(written["calibration"]) == ["stick"] and list(written["calibration"]["stick"]) == ["mujoco"]
    assert written["rule"]["target_robust_fraction"] == TARGET_ROBUST
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    for args, message in ((["--reference-lifts", "0"], "--reference-lifts must be between 1 and 3000"),
                          (["--reference-lifts", "100000"], "--reference-lifts must be between 1 and 3000 (100 "
                                                            "times the paper preset's 30), got 100000"),
                          (["--objects", "teapot"], "teapot"),
                          (["--backend", "bullet"], "unknown backend 'bullet'"),
                          # The output is checked before the calibration runs, not after it.
                          (["--out", str(tmp_path)], f"--out {tmp_path} is a folder"),
                          (["--out", str(a_file / "x.json")], f"{a_file} is not a folder")):
        code, stderr = run_here(capsys, "benchmarks.calibrate", "--backend", "mujoco", "--objects", "stick", "--out",
                                str(tmp_path / "bad.json"), *args)
        assert code == 2 and message in stderr and len(stderr.strip().splitlines()) == 1, stderr
        assert not (tmp_path / "bad.json").exists()


def test_the_learning_rate_choice_names_one_engine(tmp_path):
    bad = run_inline("benchmarks.learning_rate", "--backend", "all", "--out", str(tmp_path / "lr.json"))
    assert bad.returncode == 2 and "--backend names one engine" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and not (tmp_path / "lr.json").exists()
