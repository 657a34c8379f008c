"""The analytic checks as trials an engine runs: the box slip, the squeeze-outs, the twist-out and the pivot.

Each trial builds its own small scene on the floating gripper (which keeps the arm's control out
of it), runs the protocol's own grasp (and push), and reports what the object did against the
threshold of benchmarks/analytic_checks/thresholds.py. What counts as "held" and "lost" was fixed
with the thresholds, before any engine ran (docs/analytic-checks.md):

- slip: held if the box slid less than SLIP_HELD_M during the push, lost if more than SLIP_LOST_M;
- squeeze-out: judged at the end of the close, with the cylinder still on the table: held if the
  fingers stand open on it (each finger more than CLOSED_M from its closed stop) and its axis
  moved less than SQUEEZE_HELD_M across the pads during the close, lost if the pads closed past it
  (the fingers within CLOSED_M of their stop: nothing left between them) or its axis moved more
  than SQUEEZE_LOST_M (the fingertip's radius, the mechanisms' squeeze-out bound);
- lifted squeeze-out: the same cylinder, gripped off its axis and lifted by the protocol: held if
  it lifted and, over the close, lift and hold, turned less than TWIST_HELD_DEG about the closing
  axis, moved less than SQUEEZE_HELD_M across the pads and slid less than CREEP_HELD_M down them;
  lost if it did not lift, or turned more than TWIST_LOST_DEG, moved more than SQUEEZE_LOST_M
  across or slid more than the fingertip's half length down;
- twist-out: held if the box turned less than TWIST_HELD_DEG in the hand, lost (turned) if more
  than TWIST_LOST_DEG;
- pivot: the study's stick, gripped at the protocol's height with its centre of mass the load away
  along its length, and lifted by the protocol; judged as the lifted squeeze-out is (held, lost
  or between by the same bounds);
- walk: the cylinder stands WALK_ACROSS_M across the pads and a fraction of the reach (the largest
  offset along the closing axis that the open finger clears) along it, so that one finger meets
  it first and pushes it to the other; "walked" if its axis moved sideways, by the time the other
  finger met it, at least BELOW times the least walk a rigid base can give (thresholds.walk_m,
  its front rim bearing), "stayed" if less;
- landing: a box stands centred under the grasp, each of its faces along the closing axis the
  trial's load inside its finger's axis; "landed" if the protocol aborted the descent with
  finger_landed, "cleared" if not. The analytic answer: landed below the threshold (the
  fingertip's radius), cleared above it.

A trial between the two bounds is "between": neither held nor lost.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import cache

import numpy as np

from backends import make_backend
from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import (
    FINGER_CLOSE_TARGET,
    TIP_CLEARANCE_M,
    EpisodeResult,
    Protocol,
    grasp_height,
)
from backends.protocol.pushes import DIRECTION_BY_NAME
from backends.world.robot import get_robot
from backends.world.scene import Scene, make_scene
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
from objects.catalog import STUDY_OBJECTS
from objects.meshes.shapes import box_mesh, cylinder_mesh
from objects.model import ObjectModel, make_object

CHECKS: tuple[str, ...] = ("slip", "squeeze_out", "lifted_squeeze", "twist_out", "pivot", "walk", "landing")
FRICTIONS: tuple[float, ...] = (0.5, 0.8)
"""The two friction coefficients each check runs at: the study's 0.8, and 0.5."""
BELOW, ABOVE = 0.8, 1.2
"""The fractions of the threshold at which an engine must hold, and must lose the object."""

# The outcome bounds, fixed with the thresholds before any engine ran.
SLIP_HELD_M, SLIP_LOST_M = 0.005, 0.03
SQUEEZE_HELD_M, SQUEEZE_LOST_M = 0.002, 0.008
CLOSED_M = 0.0005
CREEP_HELD_M = 0.005
TWIST_HELD_DEG, TWIST_LOST_DEG = 2.0, 10.0
SLIP_PUSH_S = 0.3

# The slip and twist boxes: 50 g, 30 mm along the closing axis and along the pads.
BOX_MASS_KG = 0.05
BOX_SIDE_M = 0.03
# The twist box is 140 mm tall and held with the fingertips' centre TWIST_LEVER_M above its
# centre of mass, its top above the tips' upper ends, so that the whole tip presses on it.
TWIST_BOX_HEIGHT_M = 0.14
TWIST_LEVER_M = 0.05
TWIST_PUSH = "inside"  # +y: along the pads of a grasp that closes along x

# The walk: the cylinder's axis 8 mm across the pads (0.46 and 0.64 of the on-table squeeze-out
# offsets at mu 0.8 and 0.5), at these fractions of the reach along the closing axis; its walk is
# read at the first frame with its axis within WALK_CENTRED_M of the grasp's centre along the axis
# (the other finger has met it there), or at the close's end if it never got there.
WALK_ACROSS_M = 0.008
WALK_FRACTIONS: tuple[float, ...] = (0.5, 0.75, 0.95)
WALK_CENTRED_M = 0.0005

# The landing box: 30 mm across the pads and 30 mm tall (its top between where the open tips start
# their descent and where they stop, 4 mm above the table); its width along the closing axis puts
# each face the trial's load inside its finger's axis.
LANDING_BOX_ACROSS_M = 0.03
LANDING_BOX_HEIGHT_M = 0.03

# The pivot: the study's stick (a 200 x 20 x 20 mm bar), its length across the pads, gripped at the
# protocol's grasp height, where the pads cover only the part of the tips below its top.
PIVOT_OBJECT = "stick"

UNITS: dict[str, tuple[str, float]] = {"slip": ("N", 1.0), "squeeze_out": ("mm", 1000.0),
                                       "lifted_squeeze": ("mm", 1000.0), "twist_out": ("N", 1.0),
                                       "pivot": ("mm", 1000.0),
                                       "walk": ("mm", 1000.0), "landing": ("mm", 1000.0)}
"""Each check's load as results and recordings show it: its unit, and the factor from SI."""


@dataclass(frozen=True)
class Trial:
    """One engine's run of one check at one friction and one fraction of the threshold.

    Attributes:
        check: One of CHECKS.
        engine: The engine.
        friction: The object's friction coefficient mu.
        fraction: The load (push, offset) as a fraction of the analytic threshold (the walk: of
            the reach).
        load: The load itself: the push in newtons (slip, twist-out) or the offset in metres
            (squeeze-outs; the pivot: from the bar's centre to the pads, along the bar; the walk:
            along the closing axis; the landing: the box's face inside the finger's axis).
        threshold: The analytic threshold, in the same unit (the walk: the reach).
        outcome: "held", "lost" or "between" (by the bounds above); the walk: "walked" or "stayed";
            the landing: "landed" or "cleared".
        measure: What the outcome was read from: the slide in metres (slip), how far the
            cylinder's axis moved across the pads during the close in metres (squeeze-out), the
            largest turn about the closing axis in degrees (lifted squeeze-out and pivot; their
            other measures are in detail), the largest rotation in the hand in degrees (twist-out), how far the
            cylinder's axis moved sideways in metres (walk; the analytic walks are in detail), the
            landing: 1 if it landed, 0 if it cleared.
        detail: Further figures of the trial (the protocol's reason, diagnostics).
    """

    check: str
    engine: str
    friction: float
    fraction: float
    load: float
    threshold: float
    outcome: str
    measure: float
    detail: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return asdict(self)


@cache
def pivot_bar(friction: float) -> ObjectModel:
    """The pivot's bar: the study stick's size and mass, lying along y (across the pads of a grasp
    that closes along x)."""
    stick = STUDY_OBJECTS[PIVOT_OBJECT]
    length, across, height = (float(x) for x in stick.build_mesh().extents)
    return make_object("check-bar", box_mesh((across, length, height)), stick.mass_kg, friction=friction)


def pivot_contact_length_m() -> float:
    """The length of each pad's line contact on the pivot's bar: from the tip's lower end, at the
    protocol's clearance above the table, to the bar's top (or the tip's upper end)."""
    robot = get_robot("gripper")
    height = float(pivot_bar(FRICTIONS[0]).mesh.extents[2])
    return min(height, grasp_height(robot) + robot.tip_half_length) - TIP_CLEARANCE_M


def _pivot_reach_m() -> float:
    """The largest offset at which the whole fingertip still presses on the bar (its end beyond the tip)."""
    return float(pivot_bar(FRICTIONS[0]).mesh.extents[1]) / 2.0 - get_robot("gripper").tip_radius()


@cache
def _box(friction: float, height_m: float) -> ObjectModel:
    return make_object(f"check-box-{height_m * 1000:.0f}mm", box_mesh((BOX_SIDE_M, BOX_SIDE_M, height_m)),
                       BOX_MASS_KG, friction=friction)


def _radius_m(mesh) -> float:
    """Half an upright cylinder's (or the bottle's) width."""
    return float(mesh.extents[0]) / 2.0


def squeeze_radius_m() -> float:
    """The squeeze-out checks' cylinder's radius: the study bottle's."""
    return _radius_m(squeeze_cylinder(FRICTIONS[0]).mesh)


SQUEEZE_OBJECT = "bottle"
"""The study object whose radius, height and mass the squeeze-out checks' cylinder takes."""


@cache
def squeeze_cylinder(friction: float) -> ObjectModel:
    """An upright cylinder of the study bottle's radius, height and mass."""
    bottle = STUDY_OBJECTS[SQUEEZE_OBJECT]
    mesh = bottle.build_mesh()
    return make_object("check-cylinder", cylinder_mesh(_radius_m(mesh), float(mesh.extents[2])),
                       bottle.mass_kg, friction=friction)


def fractions_for(check: str, fractions: tuple[float, ...], friction: float) -> tuple[float, ...]:
    """The fractions a check runs at: those asked for, but the walk's own (its load cannot pass
    the reach: beyond it the open finger comes down on the cylinder), and for the pivot those whose
    offset leaves the fingertips on the bar."""
    if check == "walk":
        return WALK_FRACTIONS
    if check == "pivot":
        return tuple(f for f in fractions if f * threshold(check, friction) <= _pivot_reach_m())
    return fractions


def threshold(check: str, friction: float) -> float:
    """The check's analytic threshold at this friction: newtons (slip, twist-out) or metres
    (squeeze-outs, the pivot; the walk: its reach along the closing axis; the landing: the fingertip's radius,
    the distance inside the finger's axis at which a face of the box meets the tip's edge)."""
    cylinder = squeeze_cylinder(friction)
    scene = make_scene("gripper", cylinder)
    grip_n = scene.gripper_force_n / 2.0
    robot = scene.robot
    radius = squeeze_radius_m()
    if check == "slip":
        return slip_force_n(friction, grip_n, BOX_MASS_KG)
    if check == "squeeze_out":
        return squeeze_out_offset_m(radius, robot.tip_radius(), friction, grip_n, cylinder.mass_kg)
    if check == "lifted_squeeze":
        return lifted_squeeze_offset_m(radius, robot.tip_radius(), friction, grip_n, cylinder.mass_kg,
                                       2.0 * robot.tip_half_length)
    if check == "twist_out":
        return twist_out_threshold(friction, grip_n, 2.0 * robot.tip_half_length, TWIST_LEVER_M, BOX_MASS_KG).force_n
    if check == "pivot":
        return pivot_offset_m(friction, grip_n, pivot_contact_length_m(), pivot_bar(friction).mass_kg)
    if check == "walk":
        return walk_reach_m(radius, robot.tip_radius(), WALK_ACROSS_M, robot.tip_axis_distance(robot.finger_open))
    if check == "landing":
        return robot.tip_radius()
    raise ValueError(f"unknown check {check!r}; the checks are {', '.join(CHECKS)}")


def run_trial(check: str, engine: str, friction: float, fraction: float, overrides: dict | None = None,
              trace: bool = False) -> tuple[Trial, EpisodeResult | None, Scene]:
    """Run one check in one engine at `fraction` of its threshold.

    Returns:
        The trial; the protocol's episode (its grasp, and the push where there is one, with their
        frames when traced; None for the slip, which steps the engine itself); and the scene.
    """
    limit = threshold(check, friction)
    load = fraction * limit
    if check == "squeeze_out":
        return _squeeze(engine, friction, fraction, load, limit, overrides, trace)
    if check == "lifted_squeeze":
        return _lifted_squeeze(engine, friction, fraction, load, limit, overrides, trace)
    if check == "slip":
        return _slip(engine, friction, fraction, load, limit, overrides, trace)
    if check == "walk":
        return _walk(engine, friction, fraction, load, limit, overrides, trace)
    if check == "landing":
        return _landing(engine, friction, fraction, load, limit, overrides, trace)
    if check == "pivot":
        return _pivot(engine, friction, fraction, load, limit, overrides, trace)
    return _twist(engine, friction, fraction, load, limit, overrides, trace)


def _squeeze(engine, friction, fraction, offset, limit, overrides, trace):
    # The cylinder's axis stands `offset` from the fingertips' axes, across the pads: world y for a
    # grasp that closes along x, which is the tool frame's x.
    scene = make_scene("gripper", squeeze_cylinder(friction), xy=(0.0, offset))
    protocol = Protocol(make_backend(engine, scene, overrides))
    result = protocol.grasp(Grasp(0.0, 0.0, 0.0, grasp_height(scene.robot)), trace=trace, lift=False)
    left, right = protocol.backend.finger_positions()
    protocol.backend.close()
    if result.diagnostics is None:
        raise RuntimeError(f"{engine} did not close on the check's cylinder ({result.reason})")
    across = abs(result.diagnostics.object_in_tool_mm[0] / 1000.0 - offset)
    opening = (left - right) / 2.0  # each finger's travel from its closed stop (the right one mirrors)
    if opening < CLOSED_M or across > SQUEEZE_LOST_M:
        outcome = "lost"
    elif across < SQUEEZE_HELD_M:
        outcome = "held"
    else:
        outcome = "between"
    detail = {"axis_moved_mm": round(across * 1000.0, 3), "finger_opening_mm": round(opening * 1000.0, 3)}
    return Trial("squeeze_out", engine, friction, fraction, offset, limit, outcome, across, detail), result, scene


def _lifted_squeeze(engine, friction, fraction, offset, limit, overrides, trace):
    return _lifted_off_centre("lifted_squeeze", squeeze_cylinder(friction), engine, friction, fraction, offset,
                              limit, overrides, trace)


def _pivot(engine, friction, fraction, offset, limit, overrides, trace):
    return _lifted_off_centre("pivot", pivot_bar(friction), engine, friction, fraction, offset, limit, overrides,
                              trace)


def _lifted_off_centre(check, obj, engine, friction, fraction, offset, limit, overrides, trace):
    """Grip `obj` with its centre `offset` from the fingertips' axes, across the pads (world y for a
    grasp that closes along x), lift it by the protocol and judge how it moved in the hand."""
    scene = make_scene("gripper", obj, xy=(0.0, offset))
    protocol = Protocol(make_backend(engine, scene, overrides))
    result = protocol.grasp(Grasp(0.0, 0.0, 0.0, grasp_height(scene.robot)), trace=trace)
    protocol.backend.close()
    diagnostics = result.diagnostics
    if diagnostics is None:
        raise RuntimeError(f"{engine} did not close on the {check} check's object ({result.reason})")
    turned, across = diagnostics.max_pivot_deg, diagnostics.max_across_mm / 1000.0
    down = diagnostics.max_down_mm / 1000.0
    if (not result.success or turned > TWIST_LOST_DEG or across > SQUEEZE_LOST_M
            or down > scene.robot.tip_half_length):
        outcome = "lost"
    elif turned < TWIST_HELD_DEG and across < SQUEEZE_HELD_M and down < CREEP_HELD_M:
        outcome = "held"
    else:
        outcome = "between"
    detail = {"lifted": result.success, "reason": result.reason, "max_pivot_deg": round(turned, 3),
              "max_across_mm": round(across * 1000.0, 3), "max_down_mm": round(down * 1000.0, 3)}
    return Trial(check, engine, friction, fraction, offset, limit, outcome, float(turned), detail), result, scene


def _walk(engine, friction, fraction, along, reach, overrides, trace):
    # The cylinder stands `along` towards the +x finger, which meets it first and pushes it to -x.
    scene = make_scene("gripper", squeeze_cylinder(friction), xy=(along, WALK_ACROSS_M))
    protocol = Protocol(make_backend(engine, scene, overrides))
    result = protocol.grasp(Grasp(0.0, 0.0, 0.0, grasp_height(scene.robot)), trace=True, lift=False)
    protocol.backend.close()
    frames = [f for f in result.trace if f.segment == "grasp"]
    centred = next((f for f in frames if abs(f.object_position[0]) <= WALK_CENTRED_M), None)
    seen = centred if centred is not None else frames[-1]
    walked = float(seen.object_position[1]) - WALK_ACROSS_M
    radius = _radius_m(scene.obj.mesh)
    analytic = {name: walk_m(radius, scene.robot.tip_radius(), WALK_ACROSS_M, along, name)
                for name in WALK_SUPPORTS}
    outcome = "walked" if walked >= BELOW * analytic["front_rim"] else "stayed"
    detail = {"walk_mm": round(walked * 1000.0, 3), "centred": centred is not None,
              **{f"{name}_mm": round(value * 1000.0, 3) for name, value in analytic.items()}}
    return Trial("walk", engine, friction, fraction, along, reach, outcome, walked, detail), \
        (result if trace else None), scene


@cache
def _landing_box(friction: float, inside_m: float) -> ObjectModel:
    """The landing's box: each face along the closing axis `inside_m` inside its open finger's axis."""
    robot = get_robot("gripper")
    width = 2.0 * (robot.tip_axis_distance(robot.finger_open) - inside_m)
    return make_object(f"check-landing-box-{width * 1000:.2f}mm",
                       box_mesh((width, LANDING_BOX_ACROSS_M, LANDING_BOX_HEIGHT_M)), BOX_MASS_KG, friction=friction)


def _landing(engine, friction, fraction, inside, limit, overrides, trace):
    scene = make_scene("gripper", _landing_box(friction, inside))
    protocol = Protocol(make_backend(engine, scene, overrides))
    result = protocol.grasp(Grasp(0.0, 0.0, 0.0, grasp_height(scene.robot)), trace=trace, lift=False)
    protocol.backend.close()
    landed = result.reason == "finger_landed"
    detail = {"reason": result.reason, "overlap_mm": round((limit - inside) * 1000.0, 3)}
    return Trial("landing", engine, friction, fraction, inside, limit, "landed" if landed else "cleared",
                 float(landed), detail), result, scene


def _held_box(engine, friction, height_m, grasp_z, overrides, trace):
    scene = make_scene("gripper", _box(friction, height_m))
    protocol = Protocol(make_backend(engine, scene, overrides))
    result = protocol.grasp(Grasp(0.0, 0.0, 0.0, grasp_z), trace=trace)  # the pads face +-x
    if not result.success:
        protocol.backend.close()
        raise RuntimeError(f"{engine} did not lift the check's box ({result.reason})")
    return protocol, result, scene


def _slip(engine, friction, fraction, force, limit, overrides, trace):
    # A box whose centre of mass sits at the fingertips' centres, so the push makes no torque.
    tip_z = grasp_height(get_robot("gripper"))
    protocol, result, scene = _held_box(engine, friction, 2.0 * tip_z, tip_z, overrides, trace)
    backend = protocol.backend
    backend.restore_state(result.lift_state)
    backend.command_arm(result.hold_q)
    backend.command_fingers(FINGER_CLOSE_TARGET)
    backend.apply_object_force(np.array([0.0, force, 0.0]))
    backend.step(round(SLIP_PUSH_S / backend.timestep_s))
    backend.apply_object_force(np.zeros(3))
    slide = float(np.linalg.norm(backend.object_pose()[0] - result.lifted_position))
    backend.close()
    outcome = "held" if slide < SLIP_HELD_M else "lost" if slide > SLIP_LOST_M else "between"
    return Trial("slip", engine, friction, fraction, force, limit, outcome, slide,
                 {"slide_mm": round(slide * 1000.0, 3)}), None, scene


def _twist(engine, friction, fraction, force, limit, overrides, trace):
    protocol, result, scene = _held_box(engine, friction, TWIST_BOX_HEIGHT_M,
                                        TWIST_BOX_HEIGHT_M / 2.0 + TWIST_LEVER_M, overrides, trace)
    push = protocol.push(result, DIRECTION_BY_NAME[TWIST_PUSH], force_n=force)
    protocol.backend.close()
    result.pushes = [push]
    turned = push.diagnostics.max_rotation_in_hand_deg
    outcome = "held" if turned < TWIST_HELD_DEG else "lost" if turned > TWIST_LOST_DEG else "between"
    detail = {"reason": push.reason, "held_by_protocol": push.held,
              "end_pivot_deg": round(push.diagnostics.end_pivot_deg, 3),
              "torque_nm": round(force * TWIST_LEVER_M, 5)}
    return Trial("twist_out", engine, friction, fraction, force, limit, outcome, float(turned), detail), result, scene


HOLDS_TOO_MUCH, LOSES_TOO_EARLY = "holds_too_much", "loses_too_early"
"""The two sides a trial can break its check's rule on, by what it does to a grasp: not lost at or
above ABOVE (or a walk that stayed: the cylinder held where it should have walked), and not held
at or below BELOW. The landing's are the other way round: not landing at or below BELOW goes on
with a grasp the protocol aborts (holding too much), landing at or above ABOVE aborts one (losing
too early)."""

# Per check: the outcome the rule asks for at or below BELOW and at or above ABOVE, and the side a
# trial that breaks it there stands on.
EXPECTED: dict[str, tuple[tuple[str, str], tuple[str, str]]] = {
    check: (("held", LOSES_TOO_EARLY), ("lost", HOLDS_TOO_MUCH)) for check in CHECKS}
EXPECTED["landing"] = (("landed", HOLDS_TOO_MUCH), ("cleared", LOSES_TOO_EARLY))


def broken_side(trial: Trial) -> str | None:
    """The side on which a trial breaks its check's rule (HOLDS_TOO_MUCH or LOSES_TOO_EARLY), or None."""
    if trial.check == "walk":
        return HOLDS_TOO_MUCH if trial.outcome != "walked" else None
    (below, below_side), (above, above_side) = EXPECTED[trial.check]
    if trial.fraction <= BELOW + 1e-9 and trial.outcome != below:
        return below_side
    if trial.fraction >= ABOVE - 1e-9 and trial.outcome != above:
        return above_side
    return None


def verdict(trials: list[Trial]) -> dict:
    """Whether one engine passes one check: held at every trial at or below BELOW and lost at
    every trial at or above ABOVE (the landing: landed, then cleared), at every friction. The
    trials in between are shown, not judged. The walk passes if the cylinder walked in every trial.

    Returns:
        {"passes": bool, "failures": [sentences]} for the trials that broke the rule.
    """
    failures = []
    for trial in sorted(trials, key=lambda t: (t.friction, t.fraction)):
        if broken_side(trial) is None:
            continue
        if trial.check == "walk":
            failures.append(f"mu {trial.friction:g}: walked {trial.measure * 1000.0:.2f} mm at "
                            f"{trial.fraction:g} of the reach, less than {BELOW:g} of the least walk "
                            f"{trial.detail['front_rim_mm']:.2f} mm")
        else:
            failures.append(f"mu {trial.friction:g}: {trial.outcome} at {trial.fraction:g} of the threshold")
    return {"passes": not failures, "failures": failures}
