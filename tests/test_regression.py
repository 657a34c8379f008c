"""Cross-engine agreement as a regression test, and a check against the committed baseline."""

from __future__ import annotations

import json

import pytest

from benchmarks.baseline import (
    BASELINE_PATH,
    baseline_violations,
    cross_engine,
    cross_engine_violations,
    make_baseline,
    run_sweep,
)


@pytest.fixture(scope="module")
def sweep():
    return run_sweep(workers=2)


def test_the_engines_agree_within_tolerance(sweep):
    assert cross_engine_violations(sweep) == []
    agreement = cross_engine(sweep)
    assert agreement["grasp"]["n"] == 40 and agreement["push"]["n"] == 240


def test_nothing_moved_past_its_noise_against_the_baseline(sweep):
    baseline = json.loads(BASELINE_PATH.read_text())
    assert baseline_violations(sweep, baseline) == []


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
