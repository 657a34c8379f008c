"""The analytic checks (docs/analytic-checks.md): thresholds that trust no engine, and each engine's verdict.

The thresholds are checked against closed forms; each engine is run at 0.8 and 1.2 of every
threshold, at both frictions, and its verdict must be the one docs/analytic-checks.md records
(VERDICTS). A change that moves an engine across a threshold fails here, whichever way it moves:
then the docs' verdict and its cause are to be written again.
"""

from __future__ import annotations

import json
import math

import pytest

from backends import BACKEND_NAMES
from benchmarks.analytic_checks.thresholds import (
    WALK_SUPPORTS,
    lifted_squeeze_offset_m,
    pivot_offset_m,
    slip_force_n,
    squeeze_out_offset_m,
    twist_out_threshold,
    walk_m,
    walk_reach_m,
)
from benchmarks.analytic_checks.trials import (
    ABOVE,
    BELOW,
    CHECKS,
    FRICTIONS,
    WALK_FRACTIONS,
    fractions_for,
    run_trial,
    verdict,
)
from tests.conftest import run_cli, run_inline

GRIP_N, TIP_LENGTH_M = 6.0, 0.037

# Each engine's verdict per check, as docs/analytic-checks.md gives it with its cause.
VERDICTS = {
    ("slip", "mujoco"): True, ("slip", "pybullet"): True, ("slip", "physx"): True,
    ("squeeze_out", "mujoco"): True, ("squeeze_out", "pybullet"): True, ("squeeze_out", "physx"): False,
    ("lifted_squeeze", "mujoco"): True, ("lifted_squeeze", "pybullet"): True, ("lifted_squeeze", "physx"): False,
    ("twist_out", "mujoco"): False, ("twist_out", "pybullet"): False, ("twist_out", "physx"): True,
    ("pivot", "mujoco"): True, ("pivot", "pybullet"): False, ("pivot", "physx"): False,
    ("walk", "mujoco"): True, ("walk", "pybullet"): True, ("walk", "physx"): True,
    ("landing", "mujoco"): True, ("landing", "pybullet"): True, ("landing", "physx"): True,
}


def test_the_twist_threshold_is_the_line_contacts_torsional_grip_with_no_push_force():
    # A lever so long that the push's force is nothing beside its torque: 2 pads x mu N L / 4.
    far = twist_out_threshold(0.8, GRIP_N, TIP_LENGTH_M, 100.0, 1e-9)
    assert far.torque_nm == pytest.approx(2 * 0.8 * GRIP_N * TIP_LENGTH_M / 4, rel=1e-4)
    assert far.pure_torque_nm == pytest.approx(2 * 0.8 * GRIP_N * TIP_LENGTH_M / 4)
    # No lever: the push slides the box, at the pads' 2 mu N.
    near = twist_out_threshold(0.8, GRIP_N, TIP_LENGTH_M, 1e-6, 1e-9)
    assert near.force_n == pytest.approx(2 * 0.8 * GRIP_N, rel=1e-3)


def test_the_twist_threshold_follows_the_line_contacts_limit_curve():
    # Weightless, rotation about a point on the line: M / M0 + (F / F0)^2 = 1 per pad, with
    # M0 = mu N L / 4 and F0 = mu N.
    mu, lever = 0.5, 0.05
    force = twist_out_threshold(mu, GRIP_N, TIP_LENGTH_M, lever, 1e-9).force_n
    per_pad_force, per_pad_moment = force / 2, force * lever / 2
    assert per_pad_moment / (mu * GRIP_N * TIP_LENGTH_M / 4) + (per_pad_force / (mu * GRIP_N)) ** 2 == \
        pytest.approx(1.0, abs=2e-3)
    # Weight to carry leaves less for the push.
    assert twist_out_threshold(mu, GRIP_N, TIP_LENGTH_M, lever, 0.2).force_n < force


def test_the_squeeze_out_offset_is_the_friction_cone_without_the_table():
    radius, tip = 0.017, 0.008
    bare = squeeze_out_offset_m(radius, tip, 0.8, GRIP_N, 1e-12)
    assert bare == pytest.approx((radius + tip) * 0.8 / math.sqrt(1 + 0.8**2))
    # The table's friction holds a heavier cylinder against a larger offset; a higher mu too.
    assert squeeze_out_offset_m(radius, tip, 0.8, GRIP_N, 0.15) > bare
    assert squeeze_out_offset_m(radius, tip, 0.5, GRIP_N, 0.15) < squeeze_out_offset_m(radius, tip, 0.8, GRIP_N, 0.15)
    with pytest.raises(ValueError):
        squeeze_out_offset_m(radius, tip, 50.0, GRIP_N, 1e6)


def test_the_lifted_squeeze_offset_lies_below_the_friction_cone_and_falls_with_the_weight():
    radius, tip = 0.017, 0.008
    # Weightless, nothing turns the cylinder and the pads carry nothing along the line: the cone.
    bare = lifted_squeeze_offset_m(radius, tip, 0.8, GRIP_N, 1e-9, TIP_LENGTH_M)
    assert bare == pytest.approx((radius + tip) * 0.8 / math.sqrt(1 + 0.8**2), rel=1e-3)
    # The weight, carried and turning the cylinder about the contacts, leaves less offset, and less
    # than the weight alone would (the cone with the weight in the pads' plane).
    lifted = lifted_squeeze_offset_m(radius, tip, 0.8, GRIP_N, 0.15, TIP_LENGTH_M)
    w = 0.15 * 9.81 / (2 * GRIP_N)
    assert lifted < (radius + tip) * math.sqrt((0.8**2 - w**2) / (1 + 0.8**2)) < bare
    assert lifted_squeeze_offset_m(radius, tip, 0.8, GRIP_N, 0.3, TIP_LENGTH_M) < lifted


@pytest.mark.parametrize("mu", [0.5, 0.8])
def test_the_pivot_offset_is_the_short_lines_grip_about_the_point_where_it_turns(mu):
    # A line of length l turning about a point c beside it: F along it and M about the normal in
    # closed form; c carries half the weight, and the weight's moment there is the threshold.
    length, mass = 0.016, 0.10
    a, p, weight = length / 2.0, mu * GRIP_N / length, mass * 9.81

    def along(c):
        return 2.0 * p * c * math.asinh(a / c)

    low, high = 1e-9, 10.0
    for _ in range(200):
        c = (low + high) / 2.0
        low, high = (c, high) if along(c) < weight / 2.0 else (low, c)
    moment = p * (a * math.sqrt(a * a + c * c) - c * c * math.asinh(a / c))
    assert pivot_offset_m(mu, GRIP_N, length, mass) == pytest.approx(2.0 * moment / weight, rel=1e-3)
    # Lighter, the weight along the lines counts for less and the threshold nears the short
    # line's torsional grip, which is less than the whole tip's by their lengths' ratio.
    light = 1e-4
    assert pivot_offset_m(mu, GRIP_N, length, light) * light * 9.81 == pytest.approx(
        2.0 * mu * GRIP_N * length / 4.0, rel=1e-3)
    assert pivot_offset_m(mu, GRIP_N, TIP_LENGTH_M, mass) > pivot_offset_m(mu, GRIP_N, length, mass)


def test_the_slip_threshold_shares_the_pads_friction_with_the_weight():
    assert slip_force_n(0.8, GRIP_N, 0.0) == pytest.approx(2 * 0.8 * GRIP_N)
    assert slip_force_n(0.8, GRIP_N, 0.05) == pytest.approx(math.sqrt((2 * 0.8 * GRIP_N) ** 2 - (0.05 * 9.81) ** 2))


def test_the_walk_follows_its_closed_forms_and_orders_the_supports():
    # Small offsets: dy/dx = y / (k (R + r)) with k = 4 (front rim), 2 (opposite rim), 1 (centre).
    radius, tip, start, along = 0.017, 0.008, 1e-5, 0.01
    for support, k in (("front_rim", 4.0), ("opposite_rim", 2.0), ("centre", 1.0)):
        assert walk_m(radius, tip, start, along, support) == pytest.approx(
            start * (math.exp(along / (k * (radius + tip))) - 1.0), rel=1e-4)
    # A base spinning freely is pushed along the line of centres: dy/dx = tan(theta) exactly, so
    # x = integral of sqrt(g^2 - y^2) / y dy from the start to the end.
    gap, end = radius + tip, 0.008 + walk_m(radius, tip, 0.008, 0.008, "centre")

    def primitive(y):
        root = math.sqrt(gap**2 - y**2)
        return root - gap * math.log((gap + root) / y)

    assert primitive(end) - primitive(0.008) == pytest.approx(0.008, rel=1e-6)
    walks = [walk_m(radius, tip, 0.008, 0.006, s) for s in ("front_rim", "opposite_rim", "centre")]
    assert 0.0 < walks[0] < walks[1] < walks[2]
    assert set(WALK_SUPPORTS) == {"front_rim", "opposite_rim", "centre"}
    # The reach: the open finger's axis at the half span, the contact at R + r.
    assert walk_reach_m(radius, tip, 0.0, 0.03) == pytest.approx(0.03 - gap)
    assert walk_reach_m(radius, tip, 0.008, 0.03) == pytest.approx(0.03 - math.sqrt(gap**2 - 0.008**2))


def test_pybullets_table_spinning_friction_keeps_the_cylinder_from_walking():
    # The model until 2026-12-24 (the object's spinning friction on its table contacts too): the
    # cylinder slid without turning, the walk check's failure that the change mended.
    old = {"table_spinning_friction": True}
    trial, _, _ = run_trial("walk", "pybullet", 0.8, WALK_FRACTIONS[-1], old)
    assert trial.outcome == "stayed" and trial.measure < 0.3e-3, trial
    assert not verdict([trial])["passes"]


@pytest.mark.parametrize(("fraction", "meets"), [(0.25, {"tip", "paddle"}), (BELOW, {"tip"}), (ABOVE, set())])
def test_the_landing_box_is_met_by_the_fingertips_alone_and_only_within_their_radius(fraction, meets):
    # The derivation's premise, on the robot model's own collision shapes, fingers open, seen from
    # above (backends.planning.candidates.finger_shadows: the tips' discs and the paddles): the
    # box's top is met by the tips' discs while its faces stand within the tip's radius of their
    # axes, and by the finger's paddle only far inside that.
    from shapely.affinity import affine_transform
    from shapely.geometry import box as rectangle

    from backends.planning.candidates import finger_shadows
    from backends.world.robot import get_robot
    from benchmarks.analytic_checks.trials import LANDING_BOX_ACROSS_M, threshold

    robot = get_robot("gripper")
    assert threshold("landing", 0.5) == threshold("landing", 0.8) == robot.tip_radius()
    half = robot.tip_axis_distance(robot.finger_open) - fraction * threshold("landing", 0.8)
    top = rectangle(-half, -LANDING_BOX_ACROSS_M / 2.0, half, LANDING_BOX_ACROSS_M / 2.0)
    met = set()
    for shadow in finger_shadows(robot):
        # The tool frame's y (the closing axis) is the world's x for the checks' grasp (theta 0).
        placed = affine_transform(shadow, [0.0, 1.0, 1.0, 0.0, 0.0, 0.0])
        if placed.intersection(top).area > 1e-9:
            across = placed.bounds[3] - placed.bounds[1]  # a tip's disc is 16 mm across, the paddle 10
            met.add("tip" if across == pytest.approx(2.0 * robot.tip_radius(), rel=1e-3) else "paddle")
    assert met == meets, fraction


@pytest.mark.parametrize("fraction", [0.94, 0.96])
def test_a_thin_overlap_that_mujoco_lands_on_between_two_control_intervals_is_a_landing(fraction):
    # Read once a control interval, MuJoCo missed these (its tip sank past the 0.3-0.5 mm overlap
    # before the protocol looked, and the normal then pointed sideways); read after every physics
    # step, as the protocol reads landings since 2026-12-24, it lands to 0.99 of the radius.
    trial, _, _ = run_trial("landing", "mujoco", 0.8, fraction)
    assert trial.outcome == "landed", trial


def test_the_verdict_reads_only_the_loads_at_and_beyond_the_margins():
    from benchmarks.analytic_checks.trials import Trial

    def trial(fraction, outcome):
        return Trial("slip", "mujoco", 0.8, fraction, 0.0, 1.0, outcome, 0.0)

    assert verdict([trial(0.8, "held"), trial(1.0, "between"), trial(1.2, "lost")])["passes"]
    failed = verdict([trial(0.8, "between"), trial(1.2, "held")])
    assert not failed["passes"] and len(failed["failures"]) == 2


@pytest.mark.parametrize("engine", BACKEND_NAMES)
@pytest.mark.parametrize("check", CHECKS)
def test_each_engine_gets_the_verdict_the_docs_record(check, engine):
    trials = [run_trial(check, engine, mu, fraction)[0] for mu in FRICTIONS
              for fraction in fractions_for(check, (BELOW, ABOVE), mu)]
    judged = verdict(trials)
    outcomes = {(t.friction, t.fraction): (t.outcome, round(t.measure, 4)) for t in trials}
    assert judged["passes"] == VERDICTS[(check, engine)], (judged, outcomes)


def test_the_command_writes_its_results_and_refuses_bad_options(tmp_path):
    out = tmp_path / "checks"
    command = ["benchmarks.analytic_checks", "--backend", "mujoco", "--checks", "twist_out", "--fractions", "0.8,1.2",
               "--out", str(out)]
    done = run_inline(*command)
    assert done.returncode == 0, done.stderr
    results = json.loads((out / "results.json").read_text())
    assert set(results["verdicts"]) == {"twist_out"}
    assert results["verdicts"]["twist_out"]["mujoco"]["passes"] == VERDICTS[("twist_out", "mujoco")]
    assert len((out / "trials.jsonl").read_text().splitlines()) == 4
    assert run_cli("rerun", "rrd", "verify", str(out / "recording.rrd")).returncode == 0
    printed = run_cli("rerun", "rrd", "print", "-vvv", str(out / "recording.rrd")).stdout
    for path in ("/mujoco/object/parts", "/mujoco/object", "/mujoco/outcome", "/mujoco/push", "/mujoco/robot/"):
        assert f"- {path}" in printed, path
    assert "index_name: trial" in printed
    assert "| mujoco | 0.5 |" in (out / "results.md").read_text()
    assert (out / "results.png").stat().st_size > 10_000
    for bad, says in ((["--checks", "wobble"], "--checks takes"), (["--fractions", "0.8,-1"], "--fractions must"),
                      (["--fractions", "x"], "comma-separated numbers")):
        refused = run_inline(*command[:-2], *bad, "--out", str(tmp_path / "fresh"))
        assert refused.returncode == 2 and says in refused.stderr and len(refused.stderr.splitlines()) == 1
        assert not (tmp_path / "fresh").exists()
    again = run_inline(*command)
    assert again.returncode == 2 and "not a new or empty folder" in again.stderr
