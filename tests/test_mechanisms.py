"""Disagreements classified by mechanism: the diagnostics' geometry, real engines computing them, the
rules on hand-made records, the push agreement over candidates lifted in both, and the recording's marks."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from backends import BACKEND_NAMES, make_backend
from backends.planning.candidates import Candidate
from backends.planning.planner import Grasp
from backends.protocol.diagnostics import (
    GRASP_MOTIONS,
    TURNED_DEG,
    GraspDiagnostics,
    MotionLimits,
    MotionSamples,
    PhaseMotion,
    PushDiagnostics,
    ToolKinematics,
    diagnose_pushes,
    grasp_diagnostics,
    push_diagnostics,
    push_diagnostics_of,
)
from backends.protocol.grasp_and_push import RELEASE_DISTANCE_M, Protocol, Timing, grasp_height
from backends.protocol.pushes import DIRECTION_BY_NAME, DIRECTION_NAMES
from backends.world.scene import make_scene
from backends.world.transforms import make_transform, matrix_to_quat, quat_to_matrix
from benchmarks.plumbing.records import RECORDING_FILE
from benchmarks.plumbing.trace import push_slot_s
from benchmarks.protocol_suite.mechanisms import (
    MECHANISMS,
    candidate_disagreements,
    classify_grasp,
    classify_push,
    engine_pairs,
)
from benchmarks.protocol_suite.recording import Recorder, episode_window_s
from benchmarks.protocol_suite.report import (
    EVERY_CANDIDATE,
    LIFTED_IN_BOTH,
    build_results,
    paired_agreement,
    results_markdown,
)
from benchmarks.protocol_suite.suite import ObjectSource, Task, TaskOutput, run_task
from objects.model import load_study_object
from tests.conftest import run_cli
from tests.test_recording import _chunks, _seconds

ROBOT = "gripper"

# -- hand-made records ----------------------------------------------------------------------------


def grasp_json(**first: float) -> dict:
    """A grasp's diagnostics in a record, with the given first-crossing times (seconds) and nothing else moving."""
    return GraspDiagnostics((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), 0.0,
                            {m: first.get(m) for m in GRASP_MOTIONS}).to_json()


def push_json(turned_s: float | None = None, left_hand_s: float | None = None) -> dict:
    return PushDiagnostics(0.0, turned_s, left_hand_s, (0.0, 0.0, 0.0), 0.0, 0.0).to_json()


def record(backend: str, candidate: int, reason: str = "", obj: str = "stick", grasp: dict | None = None,
           dropped: dict[str, tuple[str, dict]] | None = None) -> dict:
    """One line of episodes.jsonl. `dropped` maps a push direction to (its reason, its push diagnostics)."""
    lifted = not reason
    dropped = dropped or {}
    pushes = {d: {"held": d not in dropped, "reason": dropped.get(d, ("",))[0], "force_n": 3.0}
              for d in DIRECTION_NAMES} if lifted else {}
    landed = reason == "finger_landed"
    diagnostics = {"grasp": None if landed else (grasp or grasp_json()),
                   "pushes": {d: dropped[d][1] if d in dropped else push_json() for d in pushes}}
    return {"backend": backend, "robot": ROBOT, "object": obj, "candidate": candidate,
            "grasp": {"x": 0.0, "y": 0.0, "theta": 1.0, "z": 0.0225}, "angle_bin": 5, "finger_on_object": landed,
            "lifted": lifted, "reason": reason, "pushes": pushes, "sim_steps": 4000,
            "diagnostics": diagnostics, "wall_s": 0.1}


# -- the rules --------------------------------------------------------------------------------------


def test_a_finger_landing_in_one_engine_is_a_finger_landing():
    assert classify_grasp(record("pybullet", 0, "finger_landed"), record("mujoco", 0)) == "finger_landing"


@pytest.mark.parametrize(("first", "mechanism"), [
    ({"pivot": 0.9, "creep": 1.1}, "pivot"),
    ({"squeeze_out": 0.4, "pivot": 0.9, "creep": 1.0}, "squeeze_out"),
    ({"creep": 0.8, "squeeze_out": 1.3}, "creep"),
    # Crossed in the same control interval: the order of GRASP_MOTIONS decides.
    ({"creep": 0.9, "pivot": 0.9}, "pivot"),
    ({"creep": 0.9, "squeeze_out": 0.9}, "squeeze_out"),
])
def test_a_lost_grasp_is_the_first_motion_past_its_threshold(first, mechanism):
    for reason in ("not_lifted", "one_finger"):
        lost = record("mujoco", 0, reason, grasp=grasp_json(**first))
        assert classify_grasp(lost, record("pybullet", 0)) == mechanism


def test_a_lost_grasp_that_did_not_move_takes_the_held_engines_motion():
    held = record("pybullet", 0, grasp=grasp_json(squeeze_out=0.7))
    assert classify_grasp(record("mujoco", 0, "not_lifted"), held) == "squeeze_out"


def test_a_grasp_lost_to_an_engine_error_or_with_no_motion_is_unclassified():
    assert classify_grasp(record("mujoco", 0, "sim_unstable", grasp=grasp_json(creep=0.9)), record("pybullet", 0)) \
        == "unclassified"
    assert classify_grasp(record("mujoco", 0, "not_lifted"), record("pybullet", 0)) == "unclassified"
    old = {**record("mujoco", 0, "not_lifted"), "diagnostics": None}  # a record from before the diagnostics
    assert classify_grasp(old, record("pybullet", 0)) == "unclassified"


@pytest.mark.parametrize(("push", "mechanism"), [
    (push_json(turned_s=0.2, left_hand_s=0.3), "twist_out"),
    (push_json(turned_s=0.3, left_hand_s=0.3), "twist_out"),
    (push_json(turned_s=0.4), "twist_out"),
    (push_json(turned_s=0.5, left_hand_s=0.3), "slide_out"),
    (push_json(left_hand_s=0.3), "slide_out"),
    (push_json(), "unclassified"),
])
def test_a_dropped_push_twists_or_slides_out_by_what_came_first(push, mechanism):
    failed = record("mujoco", 0, dropped={"left": ("not_lifted", push)})
    assert classify_push(failed, record("pybullet", 0), "left") == mechanism


def test_a_push_on_two_different_grasps_is_the_grasps_mechanism():
    crept = record("pybullet", 0, grasp=grasp_json(creep=1.4), dropped={"down": ("not_lifted", push_json(0.1, 0.2))})
    assert classify_push(crept, record("mujoco", 0), "down") == "creep"
    # The held engine's grasp pivoted, the failed one's did not: the grasps differ all the same.
    failed = record("mujoco", 0, dropped={"down": ("not_lifted", push_json(left_hand_s=0.2))})
    assert classify_push(failed, record("pybullet", 0, grasp=grasp_json(pivot=1.0)), "down") == "pivot"
    # Both pivoted: the grasps alike, the push decides.
    failed = record("mujoco", 0, grasp=grasp_json(pivot=0.9), dropped={"down": ("not_lifted", push_json(0.1, 0.2))})
    assert classify_push(failed, record("pybullet", 0, grasp=grasp_json(pivot=1.2)), "down") == "twist_out"


def test_a_push_the_engine_could_not_simulate_is_unclassified():
    failed = record("mujoco", 0, dropped={"up": ("sim_unstable", push_json(0.1, 0.2))})
    assert classify_push(failed, record("pybullet", 0), "up") == "unclassified"


def test_the_rules_name_no_engine_and_hold_for_every_pair():
    engines = (*BACKEND_NAMES, "physx")
    assert engine_pairs(engines) == [(a, b) for i, a in enumerate(engines) for b in engines[i + 1:]]
    for first, second in engine_pairs(engines):
        a = record(first, 3, dropped={"left": ("not_lifted", push_json(0.1, 0.3)),
                                      "up": ("one_finger", push_json(left_hand_s=0.2))})
        b = record(second, 3, dropped={"right": ("not_lifted", push_json())})
        found = {(d.push, d.failed_in, d.held_in, d.mechanism) for d in candidate_disagreements(a, b)}
        assert found == {("left", first, second, "twist_out"), ("up", first, second, "slide_out"),
                         ("right", second, first, "unclassified")}
        assert found == {(d.push, d.failed_in, d.held_in, d.mechanism) for d in candidate_disagreements(b, a)}
        landed = candidate_disagreements(record(first, 4), record(second, 4, "finger_landed"))
        assert [(d.push, d.failed_in, d.mechanism) for d in landed] == [(None, second, "finger_landing")]
        # Failed in both: they agree, whatever the reasons.
        assert candidate_disagreements(record(first, 5, "finger_landed"), record(second, 5, "not_lifted")) == []


# -- the push agreement and the report ---------------------------------------------------------------


RUN = {"suite": "protocol", "backends": ["mujoco", "pybullet"], "robot": ROBOT, "seed": 0, "preset": "smoke",
       "settings": {"mujoco": {}, "pybullet": {}}, "versions": {"hagbench": "0"}, "objects": ["stick"],
       "candidates": 6}


def six_candidates() -> list[dict]:
    """Candidate 0 lifted in MuJoCo only (it pivoted out in PyBullet); candidate 1's left push dropped in PyBullet
    by twisting out; candidate 2 failed in both; the rest alike."""
    records = [record("mujoco", 0), record("pybullet", 0, "not_lifted", grasp=grasp_json(pivot=0.8, creep=1.0)),
               record("mujoco", 1), record("pybullet", 1, dropped={"left": ("not_lifted", push_json(0.1, 0.2))}),
               record("mujoco", 2, "finger_landed"), record("pybullet", 2, "not_lifted")]
    return records + [record(engine, c) for c in range(3, 6) for engine in RUN["backends"]]


def test_push_agreement_is_over_the_candidates_lifted_in_both():
    records = six_candidates()
    mujoco, pybullet = ([r for r in records if r["backend"] == b] for b in RUN["backends"])
    push = paired_agreement(mujoco, pybullet, push_over=LIFTED_IN_BOTH)["push"]
    # Candidates 1, 3, 4 and 5 were lifted in both: 24 pushes, one of them dropped in PyBullet only.
    assert (push["n"], push["table"], push["over"]) == (24, [[23, 1], [0, 0]], LIFTED_IN_BOTH)
    assert push["agreement"] == pytest.approx(23 / 24)
    # Counting a failed grasp as six pushes not held repeats candidate 0's grasp disagreement six times.
    every = paired_agreement(mujoco, pybullet, push_over=EVERY_CANDIDATE)["push"]
    assert (every["n"], every["table"]) == (36, [[23, 7], [0, 6]])
    with pytest.raises(ValueError, match="push_over must be 'lifted_in_both' or 'every_candidate', got 'all'"):
        paired_agreement(mujoco, pybullet, push_over="all")


def test_results_count_each_disagreement_by_its_mechanism():
    results = json.loads(json.dumps(build_results(RUN, six_candidates())))
    for name in ("stick", "overall"):
        entry = results["agreement"][name]
        assert entry["pair"] == ["mujoco", "pybullet"] and entry["push"]["n"] == 24
        assert entry["mechanisms"] == {**dict.fromkeys(MECHANISMS, 0), "pivot": 1, "twist_out": 1}
        assert entry["mechanisms_by_outcome"]["grasp"] == {**dict.fromkeys(MECHANISMS, 0), "pivot": 1}
        assert entry["mechanisms_by_outcome"]["push"] == {**dict.fromkeys(MECHANISMS, 0), "twist_out": 1}
    assert results["agreement"]["stick"]["disagreements"] == [
        {"candidate": 0, "push": None, "failed_in": "pybullet", "held_in": "mujoco", "mechanism": "pivot"},
        {"candidate": 1, "push": "left", "failed_in": "pybullet", "held_in": "mujoco", "mechanism": "twist_out"}]
    markdown = results_markdown(results)
    assert "## Why mujoco and pybullet disagree" in markdown
    assert ("| object | disagreements | pivot | squeeze_out | creep | finger_landing | twist_out | slide_out | "
            "unclassified |") in markdown
    assert "| stick | 1 / 1 | 1 / 0 | 0 / 0 | 0 / 0 | 0 / 0 | 0 / 1 | 0 / 0 | 0 / 0 |" in markdown
    assert "- `twist_out`: under the push the object turned out of the pads" in markdown
    assert "a disagreement that remains is a genuine difference between the engines' physics" in markdown
    assert "same push outcome on 96% of 24 (candidate, push) pairs lifted in both" in markdown


def test_a_run_of_three_engines_reports_every_pair():
    # A third engine that fails candidate 1's grasp by twisting it out and agrees with MuJoCo elsewhere.
    third = [{**r, "backend": "physx"} for r in six_candidates() if r["backend"] == "mujoco"]
    third[1] = record("physx", 1, "not_lifted", grasp=grasp_json(pivot=0.8, creep=1.0))
    run = {**RUN, "backends": ["mujoco", "pybullet", "physx"], "settings": {"mujoco": {}, "pybullet": {}, "physx": {}}}
    results = json.loads(json.dumps(build_results(run, six_candidates() + third)))
    pairs = results["agreement_pairs"]
    assert list(pairs) == ["mujoco/pybullet", "mujoco/physx", "pybullet/physx"]
    assert results["agreement"] == pairs["mujoco/pybullet"]
    assert pairs["mujoco/physx"]["stick"]["pair"] == ["mujoco", "physx"]
    assert pairs["mujoco/physx"]["stick"]["mechanisms"] == {**dict.fromkeys(MECHANISMS, 0), "pivot": 1}
    assert pairs["mujoco/physx"]["stick"]["disagreements"] == [
        {"candidate": 1, "push": None, "failed_in": "physx", "held_in": "mujoco", "mechanism": "pivot"}]
    # Candidate 0 failed in PyBullet only, candidate 1 in PhysX only: two grasp disagreements between them.
    assert pairs["pybullet/physx"]["overall"]["grasp"]["agreement"] == pytest.approx(4 / 6)
    markdown = results_markdown(results)
    for first, second in (("mujoco", "pybullet"), ("mujoco", "physx"), ("pybullet", "physx")):
        assert f"### {first} and {second}" in markdown and f"## Why {first} and {second} disagree" in markdown


# -- the diagnostics' geometry, on made-up motion ------------------------------------------------------


@pytest.fixture(scope="module")
def gripper_scene():
    return make_scene(ROBOT, load_study_object("stick"))


def _samples(scene, relative_poses: list[np.ndarray], dt_s: float = 0.02, close_end: int | None = None) -> tuple:
    """Samples of an object at the given 4x4 poses in a still tool frame (the gripper at its park posture)."""
    tool = ToolKinematics(scene.robot, scene.base)
    q = np.asarray(scene.park_q, dtype=float)
    position, rotation = (a[0] for a in tool.frames(q[None, :]))
    world = make_transform(rotation, position)
    samples = MotionSamples()
    for i, pose in enumerate(relative_poses):
        at = world @ pose
        samples.add(i * dt_s, np.concatenate([at[:3, 3], matrix_to_quat(at[:3, :3]), q]))
        if i == close_end:
            samples.mark("close_end")
    return samples, tool


def _about_y(angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    return np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])


def _about_x(angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    return np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]])


def test_pushes_stacked_give_each_push_its_own_diagnostics_bit_for_bit(gripper_scene):
    # An episode's pushes are diagnosed in one batch; each must come out as if alone.
    limits = MotionLimits.of(gripper_scene.robot, RELEASE_DISTANCE_M)
    pushes = []
    for k, count in enumerate((7, 3, 12)):
        com = make_transform(_about_x(4.0 * k), np.array([0.002 * k, 0.0, -0.01]))
        poses = [make_transform(_about_y(2.5 * i * (k + 1)), np.array([0.0, 0.0, 0.004 * i * k])) @ com
                 for i in range(count)]
        pushes.append(_samples(gripper_scene, poses))
    tool = pushes[0][1]
    alone = [push_diagnostics(samples, tool, limits) for samples, _ in pushes]
    assert push_diagnostics_of([samples for samples, _ in pushes], tool, limits) == alone
    assert len({d.end_rotation_deg for d in alone}) == 3  # three different pushes, not one repeated
    # Pushes of two protocols (equal limits, other objects) diagnosed together: each by its own.
    other_limits = MotionLimits.of(gripper_scene.robot, RELEASE_DISTANCE_M)
    motions = [PhaseMotion(samples, tool, limits if i % 2 else other_limits) for i, (samples, _) in enumerate(pushes)]
    diagnose_pushes(motions)
    assert [m.push for m in motions] == alone


def test_a_pivot_about_the_closing_axis_is_a_pivot_not_a_slide(gripper_scene):
    # The centre of mass 30 mm along the pads from the held point, the object turning about the closing axis
    # through the held point by 3 degrees a sample after a 5-sample close: it swings the centre of mass 16 mm.
    com = make_transform(np.eye(3), np.array([0.03, 0.0, -0.005]))
    poses = [com] * 6 + [make_transform(_about_y(3.0 * k), np.zeros(3)) @ com for k in range(1, 11)]
    samples, tool = _samples(gripper_scene, poses, close_end=5)
    limits = MotionLimits.of(gripper_scene.robot, RELEASE_DISTANCE_M)
    diagnostics = grasp_diagnostics(samples, tool, limits)
    assert diagnostics.max_pivot_deg == pytest.approx(30.0)
    assert diagnostics.max_swing_deg == pytest.approx(0.0, abs=1e-4)  # arccos near 1 amplifies round-off
    assert diagnostics.max_across_mm == pytest.approx(0.0, abs=1e-6)
    assert diagnostics.max_down_mm == pytest.approx(0.0, abs=1e-6)
    assert diagnostics.object_in_tool_mm == pytest.approx((30.0, 0.0, -5.0))
    # 21 degrees (the first at or past 20) is the 7th turning sample, 12 control intervals after the close began.
    assert diagnostics.first_exceeded_s == {"pivot": pytest.approx(0.24), "squeeze_out": None, "creep": None}


def test_slides_across_and_down_the_pads_are_squeeze_out_and_creep(gripper_scene):
    limits = MotionLimits.of(gripper_scene.robot, RELEASE_DISTANCE_M)
    assert (limits.turned_deg, limits.squeeze_out_m, limits.creep_m, limits.out_of_hand_m) == pytest.approx(
        (TURNED_DEG, 0.008, 0.0185, 0.03))
    # Across the pads by 3 mm a sample during the close: past 8 mm, the fingertip's radius, on the 3rd sample.
    across = [make_transform(np.eye(3), np.array([0.003 * k, 0.0, 0.0])) for k in range(6)]
    samples, tool = _samples(gripper_scene, across, close_end=5)
    squeezed = grasp_diagnostics(samples, tool, limits)
    assert squeezed.first_exceeded_s == {"pivot": None, "squeeze_out": pytest.approx(0.06), "creep": None}
    assert squeezed.close_held_point_mm == pytest.approx((15.0, 0.0, 0.0))
    # Down the fingers (tool +z) by 5 mm a sample after the close: past 18.5 mm, half the tip, on the 4th.
    down = [np.eye(4)] * 3 + [make_transform(np.eye(3), np.array([0.0, 0.0, 0.005 * k])) for k in range(1, 6)]
    samples, tool = _samples(gripper_scene, down, close_end=2)
    crept = grasp_diagnostics(samples, tool, limits)
    assert crept.first_exceeded_s == {"pivot": None, "squeeze_out": None, "creep": pytest.approx(0.12)}
    assert crept.max_down_mm == pytest.approx(25.0) and crept.end_held_point_mm == pytest.approx((0.0, 0.0, 25.0))


def test_a_push_that_turns_first_and_one_that_slides_first(gripper_scene):
    limits = MotionLimits.of(gripper_scene.robot, RELEASE_DISTANCE_M)
    # Turning about the lateral axis (tool x) by 12 degrees a sample while the held point moves 4 mm a sample
    # across the pads: past 20 degrees on the 2nd sample, out of the hand (beyond 30 mm) on the 8th.
    turns = [make_transform(_about_x(12.0 * k), np.array([0.004 * k, 0.0, 0.0])) for k in range(9)]
    samples, tool = _samples(gripper_scene, turns)
    pushed = push_diagnostics(samples, tool, limits)
    assert pushed.turned_s == pytest.approx(0.04) and pushed.left_hand_s == pytest.approx(0.16)
    assert pushed.max_rotation_in_hand_deg == pytest.approx(84.0) and pushed.end_pivot_deg == pytest.approx(0.0)
    # Sliding down the fingers 12 mm a sample without turning: out of the hand on the 3rd.
    slides = [make_transform(np.eye(3), np.array([0.0, 0.0, 0.012 * k])) for k in range(5)]
    samples, tool = _samples(gripper_scene, slides)
    slid = push_diagnostics(samples, tool, limits)
    assert slid.turned_s is None and slid.left_hand_s == pytest.approx(0.06)
    assert slid.end_held_point_mm == pytest.approx((0.0, 0.0, 48.0))


# -- real engines ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("engine", BACKEND_NAMES)
def test_a_held_stick_barely_moves_in_the_hand_in_every_engine(engine, gripper_scene):
    protocol = Protocol(make_backend(engine, gripper_scene))
    backend = protocol.backend
    result = protocol.grasp(Grasp(0.0, 0.0, math.pi / 2, grasp_height(gripper_scene.robot)))
    assert result.success, result.reason
    # The tool frame from the arm's joints is the engine's own (its link pose carried by the tool offset).
    tool = ToolKinematics(gripper_scene.robot, gripper_scene.base)
    position, rotation = (a[0] for a in tool.frames(backend.arm_positions()[None, :]))
    link_position, link_quaternion = backend.link_poses()[gripper_scene.robot.tool_link]
    engine_tool = make_transform(quat_to_matrix(link_quaternion), link_position) @ gripper_scene.robot.tool_offset
    np.testing.assert_allclose(position, engine_tool[:3, 3], atol=1e-6)
    np.testing.assert_allclose(rotation, engine_tool[:3, :3], atol=1e-6)
    grasp = result.diagnostics
    assert math.isfinite(grasp.max_pivot_deg) and grasp.max_pivot_deg < TURNED_DEG / 2
    assert grasp.max_down_mm < 5.0 and grasp.max_across_mm < 5.0
    assert abs(grasp.object_in_tool_mm[1]) < 3.0, "the stick sits between the pads"
    assert grasp.first_exceeded_s == dict.fromkeys(GRASP_MOTIONS)
    held = protocol.push(result, DIRECTION_BY_NAME["up"], force_n=0.2)
    assert held.held and held.diagnostics.left_hand_s is None and held.diagnostics.turned_s is None
    assert held.diagnostics.max_rotation_in_hand_deg < TURNED_DEG / 2
    backend.close()


def test_the_record_carries_rounded_diagnostics(gripper_scene):
    source = ObjectSource("stick")
    across = Candidate(0, Grasp(0.0, 0.0, math.pi / 2, grasp_height(gripper_scene.robot)), 9, False)
    record = json.loads(json.dumps(run_task(Task("mujoco", ROBOT, source, across)).record))
    assert record["lifted"], record["reason"]
    diagnostics = record["diagnostics"]
    assert set(diagnostics) == {"grasp", "pushes"}
    assert set(diagnostics["grasp"]) == set(GraspDiagnostics.__dataclass_fields__)
    assert set(diagnostics["pushes"]) == set(DIRECTION_NAMES)
    for push in diagnostics["pushes"].values():
        assert set(push) == set(PushDiagnostics.__dataclass_fields__)
    numbers = [diagnostics["grasp"]["max_pivot_deg"], diagnostics["grasp"]["max_down_mm"],
               *diagnostics["grasp"]["object_in_tool_mm"]]
    assert all(round(v, 1) == v for v in numbers)


# -- the recording -------------------------------------------------------------------------------------------


def test_the_recording_marks_each_disagreement_with_its_mechanism(tmp_path):
    run = {"backends": ["mujoco", "pybullet"], "robot": ROBOT, "timing": Timing().to_json(),
           "candidate_sets": {"stick": [{"index": 0}, {"index": 1}, {"index": 2}]},
           "object_sources": [{"name": "stick"}]}
    records = [record("mujoco", 0), record("pybullet", 0, "finger_landed"),
               record("mujoco", 1, dropped={"inside": ("not_lifted", push_json(0.1, 0.2))}), record("pybullet", 1),
               record("mujoco", 2), record("pybullet", 2)]
    path = tmp_path / RECORDING_FILE
    # Both engines of a candidate in any order, the mark only once both are in.
    with Recorder(path, run, finished=[records[0]]) as recorder:
        for i in (2, 5, 3, 1, 4):
            recorder.add(TaskOutput(records[i]))
    printed = run_cli("rerun", "rrd", "print", "-vvv", str(path))
    assert printed.returncode == 0, printed.stderr
    marks = {c["path"]: c["rows"] for c in _chunks(printed.stdout) if c["path"].startswith("/disagreements")}
    assert set(marks) == {"/disagreements/finger_landing", "/disagreements/twist_out"}
    timing = Timing()
    (landing,), (twist,) = marks["/disagreements/finger_landing"], marks["/disagreements/twist_out"]
    assert (landing["episode"], landing["candidate"]) == ("0", "0")
    assert _seconds(landing["sim_time"]) == pytest.approx(timing.settle_s + timing.descend_s)
    assert landing["TextLog:text"].startswith("[stick candidate 0, grasp: pybullet did not lift, mujoco lifted: "
                                              "finger_landing")
    # The inside push is the fourth: its slot starts three push slots after the grasp.
    assert twist["episode"] == "1"
    inside_starts_s = episode_window_s(timing) + timing.grasp_s + 3 * push_slot_s(timing)
    assert _seconds(twist["sim_time"]) == pytest.approx(inside_starts_s)
    assert "inside push: mujoco dropped, pybullet held: twist_out" in twist["TextLog:text"]
