"""The grasp-and-push protocol, written once against the backend interface.

An episode: park the arm out of view and take the top-down picture; put the arm above the
grasp; descend; close; lift; hold; judge. A grasp succeeds only if the object is lifted above a
height threshold and touches both fingers. Then, from the saved post-lift state, each push acts
for a fixed time at the object's fixed magnitude, the object settles, and the same judgement
says held or dropped. Nothing here knows which engine runs it.

Every episode also samples the object's pose and the tool's once per control interval during the
close, the lift and hold, and each push, and reduces them to a few numbers on how the object moved
in the hand (backends.protocol.diagnostics): the report classifies the engines' disagreements by them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from backends.base import Backend
from backends.planning.planner import Grasp, GraspPlan, planner_for
from backends.protocol.diagnostics import (
    GraspDiagnostics,
    MotionLimits,
    MotionSamples,
    PhaseMotion,
    PushDiagnostics,
    ToolKinematics,
)
from backends.protocol.pushes import PUSH_DIRECTIONS, PushDirection
from backends.world.robot import RobotModel
from backends.world.transforms import quat_to_matrix
from objects.support.errors import HagbenchError

# The driven finger is commanded this far past its closed limit, so that the actuator's force
# limit, not its position gain, sets the grip.
FINGER_CLOSE_TARGET = -0.005
# A grasp or a hold counts when the centre of mass is this far above where it rested.
LIFT_THRESHOLD_M = 0.05
# Fingertip centres this far above the table plus the tips' half-length: the tips stop 4 mm
# short of the table.
TIP_CLEARANCE_M = 0.004
# When tracing, a frame is kept after every TRACE_STRIDE-th control interval (25 Hz).
TRACE_STRIDE = 2
# A finger contact whose normal is this close to vertical (cos 45 deg) is a finger landing on top.
LANDING_NORMAL_Z = math.cos(math.radians(45.0))
# A pushed object this far from where it was held has left the hand: the push stops.
RELEASE_DISTANCE_M = 0.03
# An object farther than this from the table centre, or faster, was flung by a numerical
# blow-up: a snatched object released at RELEASE_DISTANCE_M cannot get there.
SCENE_RADIUS_M = 3.0
MAX_SPEED_M_S = 20.0
# A push's settle ends early once its outcome can no longer change: the object has dropped below
# the lift threshold and lain at rest for REST_INTERVALS control intervals in a row (0.1 s). At
# rest, each interval moved the object's centre less than REST_POSITION_M (5 mm/s), changed its
# unit quaternion by less than REST_QUATERNION (about 0.06 degrees, 3 degrees/s) and every arm
# joint by less than REST_JOINT_RAD. An object at rest below the threshold, under an arm that
# holds still high above it, cannot be lifted again: it is "not_lifted" at any later judgement.
# A held object is never cut short: the first rule, which ended any settle at rest, changed 2 of
# 2,004 MuJoCo pushes, bottles that crept at under 0.03 mm an interval and then slipped out
# (docs/results/2026-12-21-engine-speed.md).
REST_INTERVALS = 5
REST_POSITION_M = 1e-4
REST_QUATERNION = 5e-4
REST_JOINT_RAD = 1e-4
# A grasp's lift and hold end early on the same ground: once the object lies at rest below the
# lift threshold and the fingertips have risen CLEAR_MARGIN_M clear above its highest point. The
# lift only raises the hand from there, so nothing touches the object again, and an object at rest
# with nothing touching it cannot rise above the threshold: "not_lifted" at any later judgement.
CLEAR_MARGIN_M = 0.005


class ProtocolError(HagbenchError, ValueError):
    """A protocol input that cannot be used (force, duration, angle)."""


@dataclass(frozen=True)
class Timing:
    """Durations of the protocol's phases, in simulated seconds.

    Attributes:
        control_dt_s: Interval between joint-target updates along a plan.
        settle_s: Wait after putting the arm above the grasp.
        descend_s: From above the grasp down to it.
        close_s: Closing the fingers.
        lift_s: Lifting.
        hold_s: Holding still before judging the grasp.
        push_s: How long each push acts at most (it stops once the object has left the hand).
        push_settle_s: Wait after a push before judging held or dropped.
    """

    control_dt_s: float = 0.02
    settle_s: float = 0.2
    descend_s: float = 1.0
    close_s: float = 0.6
    lift_s: float = 1.0
    hold_s: float = 0.4
    push_s: float = 0.5
    push_settle_s: float = 0.5

    @property
    def grasp_s(self) -> float:
        """Simulated seconds from the start of a grasp to its judgement (a grasp that goes on to the lift)."""
        return self.settle_s + self.descend_s + self.close_s + self.lift_s + self.hold_s

    def to_json(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, fields: dict | None) -> Timing:
        """The timing a run.json recorded; the default timing for a run that recorded none."""
        return cls(**fields) if fields else cls()


@dataclass(frozen=True)
class PushOutcome:
    """One push's outcome.

    Attributes:
        direction: The push direction's name.
        force_n: Its magnitude.
        held: Whether the object was still held at the judgement.
        reason: Why not ("" when held), in the words of a grasp's reasons.
        diagnostics: How the object moved in the hand from the push's start to the judgement
            (computed from `motion` when first read).
    """

    direction: str
    force_n: float
    held: bool
    reason: str = ""
    motion: PhaseMotion | None = field(default=None, repr=False, compare=False)

    @property
    def diagnostics(self) -> PushDiagnostics | None:
        return None if self.motion is None else self.motion.push

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PushOutcome):
            return NotImplemented
        return ((self.direction, self.force_n, self.held, self.reason, self.diagnostics)
                == (other.direction, other.force_n, other.held, other.reason, other.diagnostics))


@dataclass(frozen=True)
class Frame:
    """The scene at one instant of an episode, for recordings.

    Attributes:
        segment: "grasp", or "push:<direction>" for a push from the post-lift state.
        t_s: Simulated time; each push starts at the time the grasp ended.
        links: World pose (position, quaternion w x y z) of each robot link.
        object_position: Object centre of mass, world frame.
        object_quaternion: Object orientation (w, x, y, z).
        force_n: The push force acting on the object, world frame.
        contact_points: World positions of the object's contacts.
    """

    segment: str
    t_s: float
    links: dict[str, tuple[np.ndarray, np.ndarray]]
    object_position: np.ndarray
    object_quaternion: np.ndarray
    force_n: np.ndarray
    contact_points: tuple[tuple[float, float, float], ...]


@dataclass
class EpisodeResult:
    """What one grasp candidate did in one engine.

    Attributes:
        grasp: The candidate.
        success: Whether the grasp lifted the object with both fingers on it.
        reason: Why it failed ("" on success): ik_failed, out_of_workspace, finger_landed
            (a finger touched the object on the way down), not_lifted, one_finger, sim_unstable.
        pushes: One outcome per push direction, after a successful grasp.
        sim_steps: Physics steps taken, pushes included.
        image: The pre-grasp camera image, when asked for.
        lift_state: Engine snapshot after the lift (not serialised).
        hold_q: The arm's joint targets at the end of the lift, which every push holds.
        lifted_position: Object position after the lift.
        lift_time_s: Simulated time at the end of the grasp; pushes start from there.
        trace: Frames of the grasp and its pushes, when asked for.
        motion: The samples from the start of the close to the judgement; None for a grasp
            that never closed (a failed plan, a finger landing).
        diagnostics: How the object moved in the hand over them (computed when first read).
    """

    grasp: Grasp
    success: bool
    reason: str
    pushes: list[PushOutcome] = field(default_factory=list)
    sim_steps: int = 0
    image: np.ndarray | None = None
    lift_state: object | None = None
    hold_q: np.ndarray | None = None
    lifted_position: np.ndarray | None = None
    lift_time_s: float = 0.0
    trace: list[Frame] | None = None
    motion: PhaseMotion | None = field(default=None, repr=False, compare=False)

    @property
    def diagnostics(self) -> GraspDiagnostics | None:
        return None if self.motion is None else self.motion.grasp


def grasp_height(robot: RobotModel) -> float:
    """Height of the fingertip centres at the grasp."""
    return robot.tip_half_length + TIP_CLEARANCE_M


def steps_per_control(control_dt_s: float, timestep_s: float) -> int:
    """The physics steps of one control interval: control_dt_s / timestep_s, rounded, at least one.

    A step that does not divide the interval makes the real interval this many steps, not
    control_dt_s (PyBullet's 1/240 s: 5 steps, 20.8 ms); runs record the real one
    (`control_interval_s`)."""
    return max(1, round(control_dt_s / timestep_s))


def _drive_until(drive: Callable[[np.ndarray], None], references: np.ndarray,
                 stop: Callable[[], bool]) -> tuple[int, bool]:
    """One physics step per row of `references`, asking `stop` after each: (steps taken, stopped)."""
    for k in range(len(references)):
        drive(references[k : k + 1])
        if stop():
            return k + 1, True
    return len(references), False


class Protocol:
    """Runs grasps and pushes on one backend."""

    def __init__(self, backend: Backend, timing: Timing = Timing(), abort_on_landing: bool = True,
                 settle_until_rest: bool = True):
        """
        Args:
            backend: The engine holding the scene.
            timing: Phase durations.
            abort_on_landing: Stop the descent and fail the grasp ("finger_landed") when a finger
                comes down on top of the object before the fingers close, as a robot with contact
                sensing would. Off, the arm keeps descending: MuJoCo's soft contact then shoves the
                object aside and often grasps it, while PyBullet's stiff contact leaves the
                gripper standing on it, which was the largest source of disagreement.
            settle_until_rest: End a push's settle, and a grasp's hold, once the object has
                dropped and lies at rest (REST_INTERVALS); end a grasp's lift once the object
                lies at rest below the lift threshold with the fingertips clear above it
                (CLEAR_MARGIN_M); and skip the wait after a finger lands on the object: the same
                outcomes in fewer steps. Off, every lift, settle and wait runs its full time (the
                unshortened protocol that the shortened one is checked against).
        """
        self.backend = backend
        self.timing = timing
        self.abort_on_landing = abort_on_landing
        self.settle_until_rest = settle_until_rest
        self.planner = planner_for(backend.scene)
        self._steps_per_control = steps_per_control(timing.control_dt_s, backend.timestep_s)
        self.sim_steps = 0
        self._trace: list[Frame] | None = None
        self._segment = "grasp"
        self._segment_time_s = 0.0
        self._force = np.zeros(3)
        self._chunks = 0
        self._limits = MotionLimits.of(backend.scene.robot, RELEASE_DISTANCE_M)
        self._tool = ToolKinematics(backend.scene.robot, backend.scene.base)
        # The object's vertices in its body frame (centre of mass at the origin), for its highest
        # point; and how far below the tool point the fingertips can reach (their half length, and
        # their radius should the hand tilt).
        self._object_vertices = np.vstack([np.asarray(part.vertices, dtype=float) for part in backend.scene.obj.parts])
        self._tip_reach_m = backend.scene.robot.tip_half_length + backend.scene.robot.tip_radius()
        self._samples: MotionSamples | None = None

    # -- stepping ---------------------------------------------------------------------------

    def _advance(self, n_steps: int, drive: Callable[[np.ndarray], None] | None = None,
                 references: np.ndarray | None = None, stop: Callable[[], bool] | None = None) -> bool:
        """Step the engine in control intervals: while sampling, a motion sample after each (the
        object's pose and the arm's joints); when tracing, a frame after every TRACE_STRIDE-th (a
        recording at 25 Hz shows the motion; each frame costs many queries). Stepping in pieces is
        the same physics.

        Args:
            n_steps: Physics steps.
            drive: If given, the backend's drive_arm or drive_fingers, which steps once per
                reference.
            references: With drive, the motors' reference for each of the n_steps steps.
            stop: If given (with drive), asked after every physics step, as a contact sensor would
                be (an event between two control intervals is not missed); the stepping ends after
                the first step at which it says yes, with that part interval sampled and counted as
                one.

        Returns:
            Whether `stop` said yes.
        """
        # Runs after every control interval: the attributes it reads are looked up once.
        backend, spc, dt, samples, trace = (self.backend, self._steps_per_control, self.backend.timestep_s,
                                            self._samples, self._trace)
        done, stopped = 0, False
        while done < n_steps and not stopped:
            chunk = min(spc, n_steps - done)
            if drive is None:
                backend.step(chunk)
            elif stop is None:
                drive(references[done : done + chunk])
            else:
                chunk, stopped = _drive_until(drive, references[done : done + chunk], stop)
            done += chunk
            self.sim_steps += chunk
            self._segment_time_s += chunk * dt
            self._chunks += 1
            if samples is not None:
                self._sample()
            if trace is not None and self._chunks % TRACE_STRIDE == 0:
                trace.append(self._frame())
        return stopped

    def _sample(self) -> None:
        self._samples.add(self._segment_time_s, self.backend.motion_state())

    def _start_sampling(self) -> MotionSamples:
        """Sample the object's and the tool's motion from now on, with a first sample now."""
        self._samples = MotionSamples()
        self._sample()
        return self._samples

    def _stop_sampling(self) -> None:
        self._samples = None

    def _mark(self) -> None:
        """A frame now, when tracing: at a push's start and end and at the end of each segment."""
        if self._trace is not None:
            self._trace.append(self._frame())

    def _frame(self) -> Frame:
        position, quaternion = self.backend.object_pose()
        return Frame(
            segment=self._segment,
            t_s=self._segment_time_s,
            links=self.backend.link_poses(),
            object_position=position,
            object_quaternion=quaternion,
            force_n=self._force.copy(),
            contact_points=self.backend.contacts().points,
        )

    def _set_force(self, force_n: np.ndarray) -> None:
        self._mark()
        self._force = np.asarray(force_n, dtype=float)
        self.backend.apply_object_force(self._force)

    # -- phases ---------------------------------------------------------------------------

    def _updates(self, duration_s: float) -> int:
        """How many control intervals (at least one) make up duration_s."""
        return max(1, round(duration_s / (self._steps_per_control * self.backend.timestep_s)))

    def _run(self, duration_s: float) -> None:
        self._advance(max(1, round(duration_s / self.backend.timestep_s)))

    def _settle(self, duration_s: float) -> None:
        """Wait duration_s for the object to come to rest; with settle_until_rest, stop as soon as
        the motion samples say that it has dropped and lies at rest (REST_INTERVALS), the arm
        holding still."""
        if not self.settle_until_rest or self._samples is None:
            self._run(duration_s)
            return
        remaining, intervals = max(1, round(duration_s / self.backend.timestep_s)), 0
        while remaining > 0:
            chunk = min(self._steps_per_control, remaining)
            self._advance(chunk)
            remaining, intervals = remaining - chunk, intervals + 1
            # The intervals at rest must all be the settle's own, after the force has stopped.
            if intervals >= REST_INTERVALS and self._dropped() and _at_rest(self._samples):
                return

    def _follow(
        self, start: np.ndarray, knots: tuple[np.ndarray, ...], duration_s: float, stop_on_touch: bool = False,
        until: Callable[[], bool] | None = None,
    ) -> bool:
        """Track the piecewise-linear joint path start -> knots over duration_s.

        Args:
            until: If given, asked after each control interval; the path stops where it is once it
                says yes.

        Returns:
            False if stop_on_touch was set and a finger touched the object on the way (the arm
            then holds where it is), or if `until` said yes; else True.
        """
        path = np.vstack([start, *knots])
        updates = self._updates(duration_s)
        spc = self._steps_per_control
        knot, weight = _smoothstep_knots(updates, spc, len(path) - 1)
        references = path[knot] + weight[:, None] * (path[knot + 1] - path[knot])
        for i in range(updates):
            # The target moves on every physics step, as a robot's joint controller interpolates its
            # reference: held for a whole control interval, it jumped 50 times a second, and each
            # jump jerked the arm (the servo is stiff), which shook a held object out of the pads.
            # A landing is sensed at every physics step, as a contact sensor senses it: sampled only
            # once an interval, MuJoCo's soft contact had often sunk a tip past a thin overlap of
            # the top by the time it looked, and the deepest penetration's normal then pointed
            # sideways (docs/analytic-checks.md, the landing check).
            if self._advance(spc, self.backend.drive_arm, references[i * spc : (i + 1) * spc],
                             stop=self._finger_landed if stop_on_touch else None):
                self.backend.command_arm(self.backend.arm_positions())
                return False
            if until is not None and until():
                return False
        return True

    def _push_while_held(self, force_n: np.ndarray, duration_s: float) -> None:
        """Apply the push for duration_s, or until the object has left the hand.

        The adversary pushes the object out of the hand; once it is RELEASE_DISTANCE_M from where
        it was held the force stops, so a snatched object falls instead of being carried off.
        """
        backend = self.backend
        held_at, _ = backend.object_pose()
        self._set_force(force_n)
        updates = self._updates(duration_s)
        for _ in range(updates):
            self._advance(self._steps_per_control)
            # The motion sample just taken holds the object's position; without one, ask.
            position = self._samples.position() if self._samples is not None else backend.object_pose()[0]
            if _distance(position, held_at) > RELEASE_DISTANCE_M:
                break
        self._set_force(np.zeros(3))

    def _left_behind(self) -> bool:
        """The object lies at rest below the lift threshold (the last REST_INTERVALS intervals) and
        the fingertips are CLEAR_MARGIN_M above its highest point: the lift cannot touch it again."""
        samples = self._samples
        if not self._dropped() or not _object_at_rest(samples):
            return False
        position, quaternion = samples.position(), samples.quaternion()
        top = float(np.max(self._object_vertices @ quat_to_matrix(quaternion)[2]) + position[2])
        tool, _ = self._tool.frames(samples.q_arm()[None, :])
        return float(tool[0, 2]) - self._tip_reach_m - CLEAR_MARGIN_M > top

    def _dropped(self) -> bool:
        """The last motion sample has the object below the lift threshold (the judgement's "not_lifted")."""
        position = self._samples.position()
        return position[2] - self.backend.object_rest_position[2] < LIFT_THRESHOLD_M

    def _finger_landed(self) -> bool:
        """A finger touches the object from above (a contact normal within 45 degrees of vertical).

        Brushing the object's side on the way down is part of grasping; coming down on top of
        it is not.
        """
        return any(abs(n[2]) > LANDING_NORMAL_Z for n in self.backend.finger_normals())

    def _close(self, opening: float, duration_s: float) -> None:
        updates = self._updates(duration_s)
        spc = self._steps_per_control
        # Close in the first half, squeeze in the second; like the arm's, the fingers' reference
        # moves on every physics step.
        references = _close_references(opening, updates, spc)
        for i in range(updates):
            self._advance(spc, self.backend.drive_fingers, references[i * spc : (i + 1) * spc])

    # -- judging --------------------------------------------------------------------------

    def _judge(self) -> tuple[bool, str]:
        position, _ = self.backend.object_pose()
        speed = _norm(self.backend.object_velocity()[0])
        if self.backend.diverged() or np.linalg.norm(position) > SCENE_RADIUS_M or speed > MAX_SPEED_M_S:
            return False, "sim_unstable"
        if position[2] - self.backend.object_rest_position[2] < LIFT_THRESHOLD_M:
            return False, "not_lifted"
        left, right = self.backend.fingers_touching()
        if not (left and right):
            return False, "one_finger"
        return True, ""

    # -- the episode ----------------------------------------------------------------------

    def take_picture(self) -> np.ndarray:
        """Park the arm out of the camera's view with the fingers open, and take the top-down picture.

        Returns:
            The (H, W, 3) uint8 image of the scene as it now is.
        """
        backend = self.backend
        backend.set_configuration(backend.scene.park_q, backend.scene.robot.finger_open)
        return backend.render()

    def grasp(
        self, grasp: Grasp, plan: GraspPlan | None = None, with_image: bool = False, trace: bool = False,
        lift: bool = True,
    ) -> EpisodeResult:
        """Run one grasp from the scene's initial state; keeps the post-lift snapshot.

        Args:
            grasp: The grasp to execute.
            plan: Its joint plan, if already planned.
            with_image: Also take the top-down picture (arm parked out of view) first.
            trace: Record frames (link and object poses, force, contacts) at the control rate,
                in result.trace, for recordings.
            lift: Lift and hold after the close (a grasp). Without, the episode stops once the
                fingers have closed, with the object still on the table, and is judged there
                ("not_lifted", with the close's diagnostics): what the squeeze-out check reads.
        """
        _check_grasp(grasp)
        backend, robot, timing = self.backend, self.backend.scene.robot, self.timing
        self.sim_steps = 0
        self._trace = [] if trace else None
        self._segment, self._segment_time_s, self._force, self._chunks = "grasp", 0.0, np.zeros(3), 0
        self._samples = None  # an engine error may have left an earlier phase's sampling on
        plan = plan if plan is not None else self.planner.plan(grasp)
        backend.reset()
        image = self.take_picture() if with_image else None
        if not plan.ok:
            return EpisodeResult(grasp, False, plan.reason, image=image)
        backend.set_configuration(plan.approach, robot.finger_open)
        self._run(timing.settle_s)
        if not self._follow(plan.approach, plan.descent, timing.descend_s, stop_on_touch=self.abort_on_landing):
            if not self.settle_until_rest:
                self._run(timing.hold_s)  # the outcome is decided: this wait only shows it
            self._mark()
            return EpisodeResult(grasp, False, "finger_landed", sim_steps=self.sim_steps, image=image,
                                 trace=self._trace)
        samples = self._start_sampling()
        self._close(robot.finger_open, timing.close_s)
        samples.mark("close_end")
        if lift:
            left_behind = self._left_behind if self.settle_until_rest else None
            if self._follow(plan.descent[-1], plan.lift, timing.lift_s, until=left_behind):
                self._settle(timing.hold_s)
        self._stop_sampling()
        self._mark()
        success, reason = self._judge()
        result = EpisodeResult(grasp, success, reason, sim_steps=self.sim_steps, image=image, trace=self._trace,
                               hold_q=np.array(plan.lift[-1], dtype=float),
                               motion=PhaseMotion(samples, self._tool, self._limits))
        result.lift_time_s = self._segment_time_s
        if success:
            result.lift_state = backend.save_state()
            result.lifted_position = backend.object_pose()[0]
        return result

    def push(self, result: EpisodeResult, direction: PushDirection, force_n: float | None = None) -> PushOutcome:
        """Push the lifted object from the saved post-lift state and judge held or dropped.

        Everything the push starts from (the snapshot, the hold posture) is in `result`, so any
        earlier result can be pushed, after other grasps, with the same outcome as right after
        its own grasp.

        Args:
            result: A successful grasp from `grasp()`.
            direction: The push direction.
            force_n: Magnitude; defaults to the object's study magnitude for that direction.

        Raises:
            ProtocolError: If the force is negative or not finite, or the grasp had failed.
        """
        if not result.success or result.lift_state is None or result.hold_q is None:
            raise ProtocolError("a push needs a successful grasp to start from")
        obj = self.backend.scene.obj
        magnitude = obj.study_magnitudes.of(direction) if force_n is None else force_n
        _check_force(magnitude)
        backend, timing = self.backend, self.timing
        steps_before = self.sim_steps
        self._trace = result.trace
        self._segment, self._segment_time_s, self._chunks = f"push:{direction.name}", result.lift_time_s, 0
        self._samples = None
        backend.restore_state(result.lift_state)
        backend.command_arm(result.hold_q)
        backend.command_fingers(FINGER_CLOSE_TARGET)
        samples = self._start_sampling()
        self._push_while_held(direction.vector * magnitude, timing.push_s)
        self._settle(timing.push_settle_s)
        self._stop_sampling()
        self._mark()
        held, reason = self._judge()
        result.sim_steps += self.sim_steps - steps_before
        return PushOutcome(direction.name, float(magnitude), held, reason,
                           PhaseMotion(samples, self._tool, self._limits))

    def episode(self, grasp: Grasp, with_image: bool = False, trace: bool = False) -> EpisodeResult:
        """A grasp and, if it lifted the object, all six pushes."""
        result = self.grasp(grasp, with_image=with_image, trace=trace)
        if result.success:
            result.pushes = [self.push(result, d) for d in PUSH_DIRECTIONS]
        return result


# -- the phases' references: the same for every episode of a timing, computed once ----------------


@functools.cache
def _step_fractions(updates: int, spc: int) -> tuple[float, ...]:
    """How far along a phase of `updates` control intervals of `spc` physics steps each of its
    steps ends, from just above 0 to 1."""
    return tuple((i + k / spc) / updates for i in range(updates) for k in range(1, spc + 1))


@functools.cache
def _smoothstep_knots(updates: int, spc: int, last: int) -> tuple[np.ndarray, np.ndarray]:
    """Per physics step of a path of last + 1 knots, its segment and how far along it: smoothstep
    timing, so that the arm starts and stops at rest instead of jerking into motion (which made
    the held object slip in PyBullet)."""
    along = [(3.0 * u**2 - 2.0 * u**3) * last for u in _step_fractions(updates, spc)]
    knot = np.array([min(int(a), last - 1) for a in along])
    weight = np.array([a - k for a, k in zip(along, knot.tolist(), strict=True)])
    return _read_only(knot), _read_only(weight)


@functools.cache
def _close_references(opening: float, updates: int, spc: int) -> np.ndarray:
    """The finger's reference per physics step of the close: closing in the first half, squeezing
    in the second."""
    return _read_only(np.array([opening + min(1.0, 2.0 * u) * (FINGER_CLOSE_TARGET - opening)
                                for u in _step_fractions(updates, spc)]))


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def _norm(vector: np.ndarray) -> float:
    """np.linalg.norm of a 1-D float vector, bit for bit (its own sqrt of the dot product), at a
    fraction of its cost: it is asked after every control interval."""
    return math.sqrt(vector.dot(vector))


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    return _norm(a - b)


# Far enough past a rest threshold that the rounding of any way of computing a norm cannot bring it
# back under: a motion this large settles the rest check without computing it exactly.
_CLEARLY_MOVING = 1.001


def _object_at_rest(samples: MotionSamples) -> bool:
    """Whether the last REST_INTERVALS control intervals each moved the object less than the rest
    thresholds."""
    if len(samples.times_s) <= REST_INTERVALS:
        return False
    # The last interval alone is the cheap answer while the object moves, the usual case.
    if (_distance(samples.position(-1), samples.position(-2)) > _CLEARLY_MOVING * REST_POSITION_M
            or _distance(samples.quaternion(-1), samples.quaternion(-2)) > _CLEARLY_MOVING * REST_QUATERNION):
        return False
    window = slice(-REST_INTERVALS - 1, None)
    _, positions, quaternions, _ = samples.arrays(window)
    return bool(np.linalg.norm(np.diff(positions, axis=0), axis=1).max() < REST_POSITION_M
                and np.linalg.norm(np.diff(quaternions, axis=0), axis=1).max() < REST_QUATERNION)


def _at_rest(samples: MotionSamples) -> bool:
    """Whether the last REST_INTERVALS control intervals each moved the object and the arm less
    than the rest thresholds."""
    if not _object_at_rest(samples):
        return False
    joints = samples.arrays(slice(-REST_INTERVALS - 1, None))[3]
    return bool(np.abs(np.diff(joints, axis=0)).max() < REST_JOINT_RAD)


def _check_force(force_n: float) -> None:
    if not (isinstance(force_n, int | float) and math.isfinite(force_n) and force_n >= 0):
        raise ProtocolError(f"push force must be a finite number >= 0 N, got {force_n!r}")


def _check_grasp(grasp: Grasp) -> None:
    values = (grasp.x, grasp.y, grasp.theta, grasp.z)
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        raise ProtocolError(f"grasp coordinates must be finite numbers, got {values}")
    if not 0.0 <= grasp.theta < math.pi:
        raise ProtocolError(f"grasp angle must be in [0, pi) radians, got {grasp.theta!r}")
