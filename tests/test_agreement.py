"""Which disagreements an analytic check explains (benchmarks/analytic_checks/limitations.py), and
`python -m benchmarks.agreement`, which counts them over several runs beside the noise floors.

The runs here are hand-made episode records (the rules read records, not engines); the engines'
own verdicts are tests/test_analytic_checks.py's.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from backends.planning.candidates import finger_reach_m
from backends.planning.planner import Grasp
from backends.world.scene import make_scene
from benchmarks.analytic_checks.agreement import landable_top
from benchmarks.analytic_checks.limitations import CHECK_MECHANISMS, Limitation, explaining, limitations
from benchmarks.analytic_checks.trials import CHECKS, HOLDS_TOO_MUCH, LOSES_TOO_EARLY, Trial, verdict
from benchmarks.protocol_suite.mechanisms import Disagreement
from benchmarks.protocol_suite.suite import ObjectSource
from tests.conftest import run_inline
from tests.test_mechanisms import grasp_json, push_json, record


def trial(engine: str, check: str, fraction: float, outcome: str, friction: float = 0.8) -> Trial:
    return Trial(check, engine, friction, fraction, 0.0, 1.0, outcome, 0.0, {"front_rim_mm": 0.5})


def test_a_limitation_is_a_check_failed_on_one_side_and_the_verdict_agrees():
    trials = [
        trial("a", "twist_out", 0.8, "held"), trial("a", "twist_out", 1.2, "between"),  # holds too much
        trial("b", "squeeze_out", 0.8, "between", 0.5), trial("b", "squeeze_out", 1.2, "lost"),  # loses too early
        trial("c", "slip", 0.8, "lost"), trial("c", "slip", 1.0, "held"), trial("c", "slip", 1.2, "held"),  # both
        trial("d", "walk", 0.5, "stayed"),  # a walk that stayed holds the object where it should have walked
        trial("e", "twist_out", 0.8, "held"), trial("e", "twist_out", 1.0, "held"),
        trial("e", "twist_out", 1.2, "lost"),
        trial("f", "landing", 0.8, "cleared"), trial("f", "landing", 1.2, "landed"),  # misses one, lands wide
        trial("g", "landing", 0.8, "landed"), trial("g", "landing", 1.2, "cleared"),
    ]
    assert limitations(trials) == (
        Limitation("a", "twist_out", HOLDS_TOO_MUCH), Limitation("b", "squeeze_out", LOSES_TOO_EARLY),
        Limitation("c", "slip", HOLDS_TOO_MUCH), Limitation("c", "slip", LOSES_TOO_EARLY),
        Limitation("d", "walk", HOLDS_TOO_MUCH), Limitation("f", "landing", HOLDS_TOO_MUCH),
        Limitation("f", "landing", LOSES_TOO_EARLY))
    for engine, check in {(t.engine, t.check) for t in trials}:
        ours = [t for t in trials if (t.engine, t.check) == (engine, check)]
        assert verdict(ours)["passes"] == (not limitations(ours)), (engine, check)
    assert set(CHECK_MECHANISMS) == set(CHECKS)


def disagreement(mechanism: str, failed: str = "mujoco", held: str = "pybullet", push: str | None = "left"):
    return Disagreement("stick", 0, push, failed, held, mechanism)


def test_a_limitation_explains_its_checks_mechanisms_on_its_own_side_only():
    holds = Limitation("pybullet", "twist_out", HOLDS_TOO_MUCH)
    assert holds.explains(disagreement("twist_out")) and holds.explains(disagreement("pivot", push=None))
    assert not holds.explains(disagreement("twist_out", failed="pybullet", held="mujoco"))  # PyBullet let go
    assert not holds.explains(disagreement("squeeze_out"))  # not what the twist-out check judges
    early = Limitation("physx", "squeeze_out", LOSES_TOO_EARLY)
    assert early.explains(disagreement("squeeze_out", failed="physx", held="mujoco", push=None))
    assert not early.explains(disagreement("squeeze_out", failed="mujoco", held="physx", push=None))
    assert not any(Limitation("mujoco", c, s).explains(disagreement("unclassified", failed="mujoco", held="mujoco"))
                   for c in CHECKS for s in (HOLDS_TOO_MUCH, LOSES_TOO_EARLY))
    # The landing's sides: an engine that misses landings is the one that went on (held).
    misses = Limitation("mujoco", "landing", HOLDS_TOO_MUCH)
    assert misses.explains(disagreement("finger_landing", failed="physx", held="mujoco", push=None))
    assert not misses.explains(disagreement("finger_landing", failed="mujoco", held="physx", push=None))
    assert explaining(disagreement("twist_out"), [early, holds]) == (holds,)


ENGINES = ("mujoco", "pybullet")
SETTINGS = {"mujoco": {"timestep_s": 0.002}, "pybullet": {"timestep_s": 1 / 240}}


def write_run(folder, records: list[dict], seed: int, backends=ENGINES, settings=None, candidates: int = 6):
    folder.mkdir(parents=True)
    run = {"suite": "protocol", "backends": list(backends), "robot": "gripper", "seed": seed, "objects": ["stick"],
           "candidates": candidates, "candidate_sets": {"stick": [[seed, c] for c in range(candidates)]},
           "settings": {b: (settings or SETTINGS)[b] for b in backends}}
    (folder / "run.json").write_text(json.dumps(run))
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return folder


def six(dropped_by: str, landing: bool = False) -> list[dict]:
    """Six candidates in both engines: candidate 0's left push twisted out in `dropped_by`, candidate 1's
    grasp squeezed out of PyBullet (or landed on, with `landing`); the rest alike."""
    other = next(e for e in ENGINES if e != dropped_by)
    records = [record(dropped_by, 0, dropped={"left": ("not_lifted", push_json(0.1, 0.2))}), record(other, 0),
               record("mujoco", 1),
               record("pybullet", 1, "finger_landed") if landing
               else record("pybullet", 1, "not_lifted", grasp=grasp_json(squeeze_out=0.3))]
    return records + [record(e, c) for c in range(2, 6) for e in ENGINES]


def write_checks(folder, settings=None):
    # PyBullet held the box at 1.2 of the twist-out threshold: it holds too much.
    trials = [trial("mujoco", "twist_out", 0.8, "held"), trial("mujoco", "twist_out", 1.2, "lost"),
              trial("pybullet", "twist_out", 0.8, "held"), trial("pybullet", "twist_out", 1.2, "held")]
    folder.mkdir()
    (folder / "results.json").write_text(json.dumps({"trials": [t.to_json() for t in trials],
                                                     "settings": settings or SETTINGS}))
    return folder


def test_the_command_counts_what_the_checks_explain_beside_each_engines_floor(tmp_path):
    one = write_run(tmp_path / "one", six(dropped_by="mujoco"), seed=1)  # PyBullet held the twist: explained
    two = write_run(tmp_path / "two", six(dropped_by="pybullet", landing=True), seed=2)  # PyBullet let go: not
    checks = write_checks(tmp_path / "checks")
    # Each engine's floor: itself at another setting on a run's candidates (PyBullet's seed 2 drops one grasp,
    # MuJoCo's seed 1 the one PyBullet squeezed out, so that their finer settings agree on it).
    moved = {("pybullet", 2): 3, ("mujoco", 1): 1}
    floors = [write_run(tmp_path / f"floor-{e}-{s}", [{**r, "backend": e} for r in six("mujoco") if r["backend"] == e
                                                         and r["candidate"] != moved.get((e, s))]
                        + ([record(e, moved[(e, s)], "not_lifted")] if (e, s) in moved else []),
                        seed=s, backends=[e], settings={e: {"timestep_s": 0.001}})
              for e in ENGINES for s in (1, 2)]
    out = tmp_path / "agreement.json"
    done = run_inline("benchmarks.agreement", str(one), str(two), "--checks", str(checks),
                      "--floor", *map(str, floors), "--json", str(out))
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["limitations"] == ["pybullet twist-out: holds too much"]
    seed_one, seed_two = result["runs"]
    assert (seed_one["grasp"]["disagreements"], seed_one["grasp"]["explained"]) == (1, 0)  # a squeeze-out both pass
    assert (seed_one["push"]["n"], seed_one["push"]["disagreements"], seed_one["push"]["explained"]) == (30, 1, 1)
    assert seed_one["push"]["explained_agreement"] == 1.0
    assert seed_one["push"]["mechanisms"]["twist_out"] == [1, 1]
    assert seed_two["push"]["explained"] == 0 and seed_two["grasp"]["mechanisms"]["finger_landing"] == [1, 0]
    # The landing's grasp against the landing check's band, from the stick's own landable top.
    scene = make_scene("gripper", ObjectSource("stick").load())
    overlap_mm = finger_reach_m(landable_top(scene), scene.robot, Grasp(**record("mujoco", 1)["grasp"])) * 1000.0
    landings = seed_two["grasp"]["landings"]
    assert (landings["n"], landings["overlaps_mm"]) == (1, [round(overlap_mm, 3)])
    assert landings["in_band"] == int(abs(overlap_mm) < landings["band_mm"]) and landings["band_mm"] == 1.6
    (row,) = result["summary"]
    assert (row["robot"], row["pair"], row["seeds"]) == ("gripper", "mujoco/pybullet", [1, 2])
    assert row["grasp"]["agreement"]["mean"] == pytest.approx(5 / 6)
    assert row["push"]["explained_agreement"]["values"] == pytest.approx([1.0, 29 / 30])
    assert row["push"]["mechanisms"]["twist_out"] == [2, 1]
    # Each engine's floor moved one grasp of six on one seed: 11/12 of grasps on average.
    assert row["grasp"]["lower_floor"] == pytest.approx((1 + 5 / 6) / 2)
    # The grasp left unexplained on each seed is candidate 1: MuJoCo's finer setting drops it on seed 1, where
    # the two finer settings then agree; on seed 2 neither moves (PyBullet's finer setting squeezes it out).
    assert [r["grasp"]["unexplained"] for r in result["runs"]] == [[{"candidate": "stick/1", "mechanism": m}]
                                                                   for m in ("squeeze_out", "finger_landing")]
    assert [r["grasp"]["at_finer_settings"] for r in result["runs"]] == [
        {"n": 1, "changed": [1, 0], "agree": 1}, {"n": 1, "changed": [0, 0], "agree": 0}]
    assert row["grasp"]["at_finer_settings"] == {"n": 2, "changed": [1, 0], "agree": 1}
    assert "| gripper | mujoco/pybullet | 2 | mujoco 1, pybullet 0 | 1 |" in done.stdout
    assert row["grasp"]["meets_goal"] is False and row["push"]["meets_goal"] is True
    # The margin, seed by seed against the lower-floor engine (a tie: the first, MuJoCo): 5/6 - 5/6 and
    # 5/6 - 1, with a t interval over two seeds (t(0.975, 1) = 12.706, standard error 1/12).
    margin = row["grasp"]["goal_margin"]
    assert margin["mean"] == pytest.approx(-1 / 12) and margin["n"] == 2
    assert margin["ci95"] == pytest.approx([-1 / 12 - 12.7062 / 12, -1 / 12 + 12.7062 / 12], abs=1e-4)
    assert {(f["engine"], f["seed"]): f["settings"] for f in result["floors"]}[("mujoco", 1)] == {"timestep_s": 0.001}
    raw_then_explained = "| 0.967, 0.967: 0.967 (0.000) | 1.000, 0.967: 0.983 (0.024) |"
    assert f"| gripper | mujoco/pybullet | push {raw_then_explained}" in done.stdout
    assert "| gripper | mujoco/pybullet | grasp |" in done.stdout and "not met" in done.stdout


def test_the_command_refuses_what_it_cannot_pair(tmp_path):
    one = write_run(tmp_path / "one", six("mujoco"), seed=1)
    alone = write_run(tmp_path / "alone", [r for r in six("mujoco") if r["backend"] == "mujoco"], 1, ["mujoco"])
    other = write_run(tmp_path / "other", six("mujoco"), seed=3)
    for args, says in (
        ([str(alone)], "ran one engine (mujoco): give it with --floor"),
        ([str(one), str(one)], "are both robot gripper, seed 1"),
        ([str(one), "--floor", str(other)], "a floor run is one engine"),
        ([str(one), "--floor", str(write_run(tmp_path / "f3", [], 3, ["mujoco"]))], "seed 3, which no RUN is"),
        ([str(one), "--checks", str(write_checks(tmp_path / "c1", {"mujoco": {}, "pybullet": {}}))],
         "--checks ran mujoco at other settings than"),
        ([str(one), "--checks", str(tmp_path)], "is not a finished analytic checks run"),
        ([str(tmp_path / "nowhere")], "is not a hagbench run directory"),
    ):
        refused = run_inline("benchmarks.agreement", *args, "--json", str(tmp_path / "out.json"))
        assert refused.returncode == 2 and says in refused.stderr, (args, refused.stderr)
        assert len(refused.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "out.json").exists()


# The open Baxter finger (both robots' fingers), seen from above along the closing axis: the tip's
# disc spans 24.08 to 40.08 mm from the grasp's centre (its axis at 32.08, radius 8), the paddle
# 29.83 to 43.33 mm (5 mm either side across the pads) and reaches 1.6 mm lower.
@pytest.mark.parametrize(("span_mm", "reach_mm", "disc_over"), [
    ((-10.0, 10.0), -14.08, False),  # between the tips: the gap to each disc's inner edge
    ((4.0, 24.5), 0.42, True),  # just under the +x disc's inner edge
    ((10.0, 30.0), 5.92, True),  # deep under the disc (the paddle, from 29.83 mm, reaches 0.17)
    ((41.0, 61.0), 2.33, False),  # beyond the finger: the disc clear by 0.92, the paddle 2.33 over it
    ((44.0, 64.0), -0.67, False),  # beyond the paddle too: its gap
])
def test_the_fingers_reach_over_a_square_is_the_deepest_of_the_tip_and_the_paddle(span_mm, reach_mm, disc_over):
    from shapely.geometry import box as square

    from backends.planning.candidates import finger_lands_on_object
    from backends.world.robot import get_robot

    robot = get_robot("gripper")
    silhouette = square(span_mm[0] / 1000.0, -0.03, span_mm[1] / 1000.0, 0.03)  # along the closing axis (x)
    grasp = Grasp(0.0, 0.0, 0.0, 0.0225)
    assert finger_reach_m(silhouette, robot, grasp) * 1000.0 == pytest.approx(reach_mm, abs=0.02)
    assert finger_lands_on_object(silhouette, robot, grasp) == disc_over  # the flag reads the tip's disc alone
    turned = Grasp(0.0, 0.0, math.pi / 2.0, 0.0225)  # the same, the grasp and the square turned a quarter
    upright = square(-0.03, span_mm[0] / 1000.0, 0.03, span_mm[1] / 1000.0)
    assert finger_reach_m(upright, robot, turned) * 1000.0 == pytest.approx(reach_mm, abs=0.02)


def test_the_landable_top_is_the_faces_a_landing_can_happen_on():
    # A box's is its top; the study bottle's is its neck's top (radius 8 mm): its shoulder slopes
    # more steeply than 45 degrees, so a finger on it pushes and does not land.
    from benchmarks.analytic_checks.trials import _box

    box = make_scene("gripper", _box(0.8, 0.03))
    assert landable_top(box).area == pytest.approx(0.03 * 0.03, rel=1e-9)
    bottle = make_scene("gripper", ObjectSource("bottle").load())
    top = landable_top(bottle)
    assert top.area == pytest.approx(math.pi * 0.008**2, rel=0.02)
    centre = np.asarray(top.centroid.coords[0])
    assert np.allclose(centre, bottle.object_position[:2], atol=1e-6)
