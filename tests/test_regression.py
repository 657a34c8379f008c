"""Cross-engine agreement as a regression test, and a check against the committed baseline."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from backends import BACKEND_NAMES
from benchmarks.protocol_suite.baseline import (
    BASELINE_PATH,
    ENGINE_PACKAGES,
    baseline_failure,
    baseline_violations,
    cross_engine,
    cross_engine_violations,
    installed_engine_versions,
    make_baseline,
    run_sweep,
    version_mismatches,
)

CONSTRAINTS_PATH = Path(__file__).resolve().parents[1] / "constraints.txt"


class EngineVersionWarning(UserWarning):
    """The installed engines are not the versions the baseline was made with."""


@pytest.fixture(scope="module")
def sweep():
    return run_sweep(workers=1)


def test_the_engines_agree_within_tolerance(sweep):
    assert cross_engine_violations(sweep) == []
    pairs = cross_engine(sweep)
    assert len(pairs) == len(BACKEND_NAMES) * (len(BACKEND_NAMES) - 1) // 2
    for pair, agreement in pairs.items():
        lifted = [{(r["object"], r["candidate"]) for r in sweep if r["backend"] == b and r["lifted"]}
                  for b in pair.split("/")]
        assert agreement["grasp"]["n"] == 40 and agreement["push"]["n"] == 6 * len(lifted[0] & lifted[1]) > 0


def test_nothing_moved_past_its_noise_against_the_baseline(sweep):
    baseline = json.loads(BASELINE_PATH.read_text())
    # Other engine versions are compared all the same (one that moves nothing past the noise floor
    # is no regression), but said: as a warning, and first in the message of a failure.
    mismatches = version_mismatches(baseline, installed_engine_versions())
    if mismatches:
        warnings.warn("; ".join(mismatches), EngineVersionWarning, stacklevel=1)
    problems = baseline_violations(sweep, baseline)
    assert not problems, baseline_failure(problems, mismatches)


def test_the_baseline_records_the_engine_versions():
    baseline = json.loads(BASELINE_PATH.read_text())
    assert sorted(baseline["versions"]) == sorted(ENGINE_PACKAGES)
    assert all(baseline["versions"].values())


def test_the_constraints_install_the_baselines_engine_versions():
    baseline = json.loads(BASELINE_PATH.read_text())
    pins = dict(line.split("==", 1) for line in CONSTRAINTS_PATH.read_text().split() if "==" in line)
    assert {name: pins.get(name) for name in ENGINE_PACKAGES} == baseline["versions"], (
        "constraints.txt pins other engine versions than the baseline was made with: refresh the baseline "
        "(python -m benchmarks.baseline --refresh) with the pinned engines installed")


def test_a_differing_engine_version_is_named_first():
    baseline = {"versions": {"mujoco": "4.0.1", "pybullet": "3.2.7"}}
    assert version_mismatches(baseline, {"mujoco": "4.0.1", "pybullet": "3.2.7"}) == []
    mismatches = version_mismatches(baseline, {"mujoco": "4.1.0", "pybullet": "3.2.7"})
    assert mismatches == ["installed mujoco 4.1.0 differs from the baseline's 4.0.1"]
    assert version_mismatches({"versions": {"mujoco": "4.0.1"}}, {"mujoco": "4.0.1", "pybullet": "3.2.7"}) == [
        "installed pybullet 3.2.7 differs from the baseline's (none recorded)"]
    moved = ["mujoco: 25% of grasp outcomes changed since the baseline"]
    assert baseline_failure(moved, mismatches) == (
        "installed mujoco 4.1.0 differs from the baseline's 4.0.1; so the engine, not the code, may have moved "
        "these outcomes: mujoco: 25% of grasp outcomes changed since the baseline")
    assert baseline_failure(moved, []) == moved[0]


def test_the_baseline_check_catches_a_real_change(sweep):
    baseline = make_baseline(sweep)
    # Flip a fifth of MuJoCo's grasp outcomes: past the 15% floor, so it must be reported.
    flipped = 0
    for per_object in baseline["outcomes"]["mujoco"].values():
        for outcome in list(per_object.values())[:2]:
            outcome["grasp"] = not outcome["grasp"]
            flipped += 1
    assert flipped == 10
    problems = baseline_violations(sweep, baseline)
    assert problems and problems[0].startswith("mujoco: 25% of grasp outcomes changed")
