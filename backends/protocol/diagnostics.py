"""How the object moved in the hand: a few numbers per grasp and per push, from poses sampled cheaply.

The protocol samples the object's pose and the arm's joint positions once per control interval
during the close, the lift and hold, and each push (push and settling): two cheap queries. Here,
once per phase, the tool frame's pose at each sample comes from the robot model's forward
kinematics of those joint positions (the same kinematics every engine builds from the model: it
matches the engines' own link poses to 1e-7 m), and the samples are reduced to a few numbers.
Everything is measured relative to the tool frame
(RobotModel.tool_offset on RobotModel.tool_link: the origin between the fingertip centres, y along
the closing axis, z along the fingers, pointing down in a top-down grasp, x = y cross z across the
pads' faces), so that the hand's own motion (the lift) does not count as the object's.

Two measures of the object's motion from a reference sample:
- its rotation in the hand: the rotation that takes its orientation in the tool frame at the
  reference to its orientation now. Its angle about the closing axis (the twist of a swing-twist
  decomposition about tool y) is the *pivot*; what is left (a turn about an axis across the
  closing axis, which needs the object to leave the pads' faces) is the *swing*;
- the displacement of its *held point*: the point of the object that sat at the tool frame's
  origin (between the pads) at the reference, in tool axes. A turn about that point moves it not
  at all, so a pivot does not read as a slide.

Thresholds, fixed from the gripper's geometry before any run was looked at (MotionLimits), turn
these into first-crossing times: when the object first pivoted, moved across the pads, slid down
them, turned, or left the hand. benchmarks/protocol_suite/mechanisms.py classifies disagreements from them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from backends.world.robot import RobotModel
from backends.world.transforms import quat_multiply

# Two of the grasp network's 10-degree angle bins: an object turned this far in the hand is held at
# another grasp than the one chosen. A firm grasp turns by a few degrees under the lift or a push.
TURNED_DEG = 20.0
# Grasp-phase motions, in the order that breaks a tie (two crossed in the same control interval):
# a pivot moves the held point a little too, while a slide does not turn the object.
GRASP_MOTIONS = ("pivot", "squeeze_out", "creep")
# Samples are a few hundred per episode; these digits keep episodes.jsonl short.
MM_DIGITS, DEG_DIGITS, S_DIGITS = 1, 1, 3


@dataclass(frozen=True)
class MotionLimits:
    """The thresholds of the first-crossing times, from the gripper's geometry.

    Attributes:
        turned_deg: A pivot (grasp) or a turn (push) of the object in the hand: TURNED_DEG.
        squeeze_out_m: The held point moved this far across the pads (tool x): the fingertip's
            radius, so the object's held point has gone from the pads' centre line to their edge
            and the squeeze no longer passes through it.
        creep_m: The held point slid this far down the pads (tool +z): half the fingertip's length,
            so the contact has moved half a pad from where the grasp was made.
        out_of_hand_m: The held point is this far from where it was: the object has left the hand
            (the protocol's release distance, at which a push stops).
    """

    turned_deg: float
    squeeze_out_m: float
    creep_m: float
    out_of_hand_m: float

    @classmethod
    def of(cls, robot: RobotModel, out_of_hand_m: float) -> MotionLimits:
        return cls(TURNED_DEG, robot.tip_radius(), robot.tip_half_length, out_of_hand_m)


class ToolKinematics:
    """The tool frame's world pose as a function of the arm's joint positions, for many samples at once.

    Args:
        robot: The robot model (its joints from the root to tool_link, and tool_offset).
        base: 4x4 world pose of the robot's root link.
    """

    def __init__(self, robot: RobotModel, base: np.ndarray):
        by_child = {j.child: j for j in robot.joints}
        chain, link = [], robot.tool_link
        while link in by_child:
            chain.append(by_child[link])
            link = by_child[link].parent
        # Per joint, its origin's rotation A and translation, and for a revolute joint A K and A K^2
        # (K the axis' cross-product matrix), so that A Rot(axis, q) = A + sin q A K + (1 - cos q) A K^2.
        self._chain = []
        for joint in reversed(chain):
            column = robot.arm_joints.index(joint.name) if joint.name in robot.arm_joints else None
            axis = joint.axis / np.linalg.norm(joint.axis)
            rotation, translation = joint.origin[:3, :3], joint.origin[:3, 3]
            x, y, z = axis
            cross = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
            self._chain.append((joint.kind == "prismatic", column, rotation, translation, rotation @ axis,
                                rotation @ cross, rotation @ cross @ cross))
        self._base = np.asarray(base, dtype=float)
        self._offset = robot.tool_offset

    def frames(self, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (n, 3) and rotation matrices (n, 3, 3) of the tool frame at (n, arm joints) values."""
        n = len(q_arm)
        position = np.broadcast_to(self._base[:3, 3], (n, 3))
        orientation = np.broadcast_to(self._base[:3, :3], (n, 3, 3))
        for prismatic, column, rotation, translation, moved_axis, sine_part, cosine_part in self._chain:
            value = np.zeros(n) if column is None else q_arm[:, column]
            position = position + orientation @ translation
            if prismatic:
                position = position + orientation @ moved_axis * value[:, None]
                orientation = orientation @ rotation
            else:
                joint = (rotation + np.sin(value)[:, None, None] * sine_part
                         + (1.0 - np.cos(value))[:, None, None] * cosine_part)
                orientation = orientation @ joint
        return position + orientation @ self._offset[:3, 3], orientation @ self._offset[:3, :3]


class MotionSamples:
    """What one phase sampled: times, and per sample the object's position and quaternion and the
    arm's joint positions, one vector (Backend.motion_state)."""

    def __init__(self) -> None:
        # Kept as Python lists until the phase ends: an append is far cheaper than an array per sample.
        self.times_s: list[float] = []
        self.states: list[np.ndarray] = []
        self.marks: dict[str, int] = {}

    def add(self, t_s: float, state: np.ndarray) -> None:
        self.times_s.append(t_s)
        self.states.append(state)

    def position(self, i: int = -1) -> np.ndarray:
        """The object's position at sample i (the last by default)."""
        return self.states[i][:3]

    def quaternion(self, i: int = -1) -> np.ndarray:
        return self.states[i][3:7]

    def q_arm(self, i: int = -1) -> np.ndarray:
        return self.states[i][7:]

    def mark(self, name: str) -> None:
        """Name the last sample (e.g. the end of the close)."""
        self.marks[name] = len(self.times_s) - 1

    def arrays(self, window: slice = slice(None)) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Seconds from the window's first sample (n,), object positions (n, 3), quaternions (n, 4),
        arm joints (n, k), each its own contiguous array; the whole phase by default."""
        times = np.array(self.times_s[window], dtype=float)
        states = np.array(self.states[window], dtype=float)
        return (times - times[0], np.ascontiguousarray(states[:, :3]), np.ascontiguousarray(states[:, 3:7]),
                np.ascontiguousarray(states[:, 7:]))


@dataclass(frozen=True)
class GraspDiagnostics:
    """How the object moved in the hand from the start of the close to the grasp's judgement.

    Attributes:
        object_in_tool_mm: The object's centre of mass in the tool frame at the end of the close.
        close_held_point_mm: How far the close moved the held point (from the close's start).
        close_rotation_deg: How far the close turned the object.
        max_pivot_deg: Largest pivot over the lift and hold (from the end of the close), either way.
        max_swing_deg: Largest swing over the lift and hold.
        max_across_mm: Largest move of the held point across the pads (|tool x|), from the close's
            start, over the close, lift and hold.
        max_down_mm: Largest slide of the held point down the pads (tool +z) over the lift and hold.
        end_held_point_mm: The held point's displacement at the judgement (from the end of the close).
        end_rotation_deg: The object's rotation at the judgement (from the end of the close).
        first_exceeded_s: For each of GRASP_MOTIONS, seconds from the close's start to the first
            sample past its limit (pivot, creep: over the lift and hold; squeeze_out: from the
            close's start), or None.
    """

    object_in_tool_mm: tuple[float, float, float]
    close_held_point_mm: tuple[float, float, float]
    close_rotation_deg: float
    max_pivot_deg: float
    max_swing_deg: float
    max_across_mm: float
    max_down_mm: float
    end_held_point_mm: tuple[float, float, float]
    end_rotation_deg: float
    first_exceeded_s: dict[str, float | None]

    def to_json(self) -> dict:
        return _rounded_fields(self)


@dataclass(frozen=True)
class PushDiagnostics:
    """How the object moved in the hand from a push's start (the post-lift state) to its judgement.

    Attributes:
        max_rotation_in_hand_deg: Largest rotation while the held point stayed within
            out_of_hand_m (every sample, if it never left).
        turned_s: Seconds from the push's start to the first rotation past turned_deg, or None.
        left_hand_s: Seconds to the first sample with the held point beyond out_of_hand_m, or None.
        end_held_point_mm: The held point's displacement at the judgement, tool axes.
        end_rotation_deg: The rotation at the judgement.
        end_pivot_deg: Its part about the closing axis.
    """

    max_rotation_in_hand_deg: float
    turned_s: float | None
    left_hand_s: float | None
    end_held_point_mm: tuple[float, float, float]
    end_rotation_deg: float
    end_pivot_deg: float

    def to_json(self) -> dict:
        return _rounded_fields(self)


@dataclass(eq=False)
class PhaseMotion:
    """A phase's motion samples, with the kinematics and limits that reduce them to its diagnostics.

    The diagnostics are computed when first asked for, once: a record asks for them, a training
    episode (which keeps only held or dropped) never does, and computing them costs more than
    the sampling itself. diagnose_pushes computes several pushes' at once.
    """

    samples: MotionSamples
    tool: ToolKinematics
    limits: MotionLimits
    _push: PushDiagnostics | None = field(default=None, init=False, repr=False)

    @cached_property
    def grasp(self) -> GraspDiagnostics:
        return grasp_diagnostics(self.samples, self.tool, self.limits)

    @property
    def push(self) -> PushDiagnostics:
        if self._push is None:
            diagnose_pushes([self])
        return self._push


def diagnose_pushes(motions: list[PhaseMotion]) -> None:
    """Compute the push diagnostics of those of `motions` that have none yet, in one batch (an
    episode's six pushes): the numbers of push_diagnostics, bit for bit, with its fixed cost paid once."""
    pending = [m for m in motions if m._push is None]
    while pending:
        # One batch per protocol (the same kinematics and limits); an episode's pushes share one.
        tool, limits = pending[0].tool, pending[0].limits
        batch = [m for m in pending if m.tool is tool and m.limits is limits]
        for motion, diagnostics in zip(batch, push_diagnostics_of([m.samples for m in batch], tool, limits),
                                       strict=True):
            motion._push = diagnostics
        pending = [m for m in pending if m._push is None]


def grasp_diagnostics(samples: MotionSamples, tool: ToolKinematics, limits: MotionLimits) -> GraspDiagnostics:
    """The grasp's diagnostics from samples taken from the close's start to the hold's end.

    Args:
        samples: At least the close's first and last samples, the last one marked "close_end".
        tool: The tool frame's kinematics.
        limits: The first-crossing thresholds.
    """
    t_s, *poses = samples.arrays()
    end = samples.marks["close_end"]
    position, quaternion = object_in_tool(*poses, tool)
    from_start = held_point_motion(position, quaternion, 0)
    from_close = held_point_motion(position, quaternion, end)
    after = slice(end, None)
    pivot, swing, angle = (a[after] for a in rotation_angles_deg(from_close[1]))
    across = np.abs(from_start[0][:, 0])
    down = from_close[0][after, 2]
    first = {
        "pivot": _first_time(t_s[after], np.abs(pivot) >= limits.turned_deg),
        "squeeze_out": _first_time(t_s, across >= limits.squeeze_out_m),
        "creep": _first_time(t_s[after], down >= limits.creep_m),
    }
    return GraspDiagnostics(
        object_in_tool_mm=_mm(position[end]),
        close_held_point_mm=_mm(from_start[0][end]),
        close_rotation_deg=float(rotation_angles_deg(from_start[1][end:end + 1])[2][0]),
        max_pivot_deg=float(np.max(np.abs(pivot))),
        max_swing_deg=float(np.max(swing)),
        max_across_mm=1000.0 * float(np.max(across)),
        max_down_mm=1000.0 * float(np.max(down)),
        end_held_point_mm=_mm(from_close[0][-1]),
        end_rotation_deg=float(angle[-1]),
        first_exceeded_s=first,
    )


def push_diagnostics(samples: MotionSamples, tool: ToolKinematics, limits: MotionLimits) -> PushDiagnostics:
    """A push's diagnostics from samples taken from its start (the restored post-lift state) to its judgement."""
    return push_diagnostics_of([samples], tool, limits)[0]


def push_diagnostics_of(pushes: list[MotionSamples], tool: ToolKinematics,
                        limits: MotionLimits) -> list[PushDiagnostics]:
    """push_diagnostics of each of several pushes, their samples stacked: every step below works
    row by row, so a push's numbers do not depend on the others in the stack."""
    parts = [samples.arrays() for samples in pushes]
    counts = [len(part[0]) for part in parts]
    starts = np.cumsum([0, *counts[:-1]])
    position, quaternion = object_in_tool(*(np.concatenate([part[k] for part in parts]) for k in (1, 2, 3)), tool)
    held_point, rotation = held_point_motion(position, quaternion, np.repeat(starts, counts))
    pivot, _, angle = rotation_angles_deg(rotation)
    out = np.linalg.norm(held_point, axis=1) > limits.out_of_hand_m
    diagnostics = []
    for (t_s, *_), start, count in zip(parts, starts.tolist(), counts, strict=True):
        rows = slice(start, start + count)
        push_angle, push_out = angle[rows], out[rows]
        in_hand = push_angle[: int(np.argmax(push_out))] if push_out.any() else push_angle
        diagnostics.append(PushDiagnostics(
            max_rotation_in_hand_deg=float(np.max(in_hand)) if len(in_hand) else 0.0,
            turned_s=_first_time(t_s, push_angle >= limits.turned_deg),
            left_hand_s=_first_time(t_s, push_out),
            end_held_point_mm=_mm(held_point[start + count - 1]),
            end_rotation_deg=float(push_angle[-1]),
            end_pivot_deg=float(pivot[start + count - 1]),
        ))
    return diagnostics


# -- the geometry, vectorised over samples -------------------------------------------------------


def object_in_tool(object_position: np.ndarray, object_quaternion: np.ndarray, q_arm: np.ndarray,
                   tool: ToolKinematics) -> tuple[np.ndarray, np.ndarray]:
    """The object's position and orientation quaternion (w, x, y, z) in the tool frame, per sample."""
    tool_position, tool_rotation = tool.frames(q_arm)
    position = np.einsum("nji,nj->ni", tool_rotation, object_position - tool_position)
    return position, quaternion_products(conjugates(matrix_quaternions(tool_rotation)), object_quaternion)


def held_point_motion(position: np.ndarray, quaternion: np.ndarray,
                      reference: int | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """From the reference sample on: the held point's displacement (tool axes) and the rotation quaternion.

    The rotation, expressed in the tool frame, takes the object's orientation in the tool frame at
    the reference to its orientation at each sample; the held point is the object's point that sat
    at the tool frame's origin at the reference. reference: one sample for all, or each row's own
    (several phases stacked).
    """
    reference = np.broadcast_to(reference, len(quaternion))
    rotation = quaternion_products(quaternion, conjugates(quaternion[reference]))
    held_point = position - (quaternion_matrices(rotation) @ position[reference][:, :, None])[:, :, 0]
    return held_point, rotation


def rotation_angles_deg(rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pivot, swing, angle) of rotation quaternions, in degrees.

    pivot: the signed twist about the closing axis (tool y) in (-180, 180]; swing: the angle of
    what is left; angle: the whole rotation's angle, in [0, 180].
    """
    q = np.where(rotation[:, :1] < 0.0, -rotation, rotation)
    w, y = q[:, 0], q[:, 2]
    pivot = np.degrees(2.0 * np.arctan2(y, w))
    swing = np.degrees(2.0 * np.arccos(np.clip(np.sqrt(w * w + y * y), 0.0, 1.0)))
    angle = np.degrees(2.0 * np.arccos(np.clip(w, 0.0, 1.0)))
    return pivot, swing, angle


def quaternion_products(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton products a * b of (n, 4) quaternions (w, x, y, z)."""
    return quat_multiply(a.T, b.T).T


def conjugates(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of (n, 4) quaternions (w, x, y, z), normalised first."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    m = np.empty((len(q), 3, 3))
    m[:, 0, 0], m[:, 0, 1], m[:, 0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    m[:, 1, 0], m[:, 1, 1], m[:, 1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    m[:, 2, 0], m[:, 2, 1], m[:, 2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    return m


def matrix_quaternions(rotation: np.ndarray) -> np.ndarray:
    """(n, 4) quaternions (w, x, y, z), w >= 0, of (n, 3, 3) rotation matrices (Shepperd's method, row by row)."""
    m = rotation
    d0, d1, d2 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    # Four times the square of each component; the largest gives a well-conditioned division.
    squares = np.stack([1 + d0 + d1 + d2, 1 + d0 - d1 - d2, 1 - d0 + d1 - d2, 1 - d0 - d1 + d2], axis=1)
    largest = np.argmax(squares, axis=1)
    s = np.sqrt(np.maximum(squares[np.arange(len(m)), largest], 1e-300))
    a, b, c = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    e, f, g = m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    # Each row's candidate for its largest component, of the seven distinct terms:
    # [s s, a, b, c], [a, s s, e, f], [b, e, s s, g] or [c, f, g, s s], over 2 s.
    terms = np.stack([s * s, a, b, c, e, f, g], axis=1)
    q = terms[np.arange(len(m))[:, None], _SHEPPERD_TERMS[largest]] / (2.0 * s)[:, None]
    return np.where(q[:, :1] < 0.0, -q, q)


_SHEPPERD_TERMS = np.array([[0, 1, 2, 3], [1, 0, 4, 5], [2, 4, 0, 6], [3, 5, 6, 0]])


def _first_time(t_s: np.ndarray, crossed: np.ndarray) -> float | None:
    return float(t_s[int(np.argmax(crossed))]) if crossed.any() else None


def _mm(vector: np.ndarray) -> tuple[float, float, float]:
    x, y, z = 1000.0 * np.asarray(vector, dtype=float)
    return float(x), float(y), float(z)


def _rounded_fields(diagnostics) -> dict:
    """The dataclass as JSON: mm and degrees to 0.1, seconds to 1 ms, a non-finite value (a blow-up) as None."""
    def rounded(name: str, value):
        if isinstance(value, dict):
            return {k: rounded(name, v) for k, v in value.items()}
        if isinstance(value, tuple):
            return [rounded(name, v) for v in value]
        if value is None or not math.isfinite(value):
            return None
        digits = S_DIGITS if name.endswith("_s") else DEG_DIGITS if name.endswith("_deg") else MM_DIGITS
        return round(float(value), digits) + 0.0

    return {name: rounded(name, getattr(diagnostics, name)) for name in diagnostics.__dataclass_fields__}
