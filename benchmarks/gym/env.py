"""The grasp game as a Gymnasium environment: one step is one round of the study's game.

    env = gymnasium.make("hagbench/BaxterGraspGame-v0", backend="mujoco", object="stick",
                         adversary="random", render_mode="rgb_array")

reset() places the object (the study's fixed pose with its noise, by default), takes the top-down
picture with the arm parked and samples the 128 candidate patches; the observation is the
picture and the patch centres. The action picks a patch and one of the 18 angle bins, exactly the
choice the project's grasp network makes. step() executes that grasp through the one protocol and
the one episode loop (benchmarks.learning.episodes.play_chosen): the robot grasps and lifts, the adversary
inside the environment may push once, and the reward is the study's target, 0 (not lifted),
1 (held) or 1 - alpha (snatched). Every episode is one step, so it always ends terminated.

Why MultiDiscrete([128, 18]) rather than a continuous (x, y, theta): it is the study's own
action space, so an agent's result compares with the grasp network's, and the grasps stay on the
candidates the picture offers. A planner with continuous grasps runs them through
`python -m benchmarks.run --grasps FILE` instead.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from adversaries.factory import make_adversary
from backends import BACKEND_NAMES, BackendError, make_backend
from backends.protocol.grasp_and_push import Protocol, grasp_height
from backends.world.robot import check_robot
from backends.world.scene import make_scene
from benchmarks.learning.episodes import ChosenGrasp, View, WorldState, draw_world_state, look, play_chosen
from benchmarks.protocol_suite.calibrate import (
    MAX_FACTOR,
    PUSH_MAGNITUDE_CHOICES,
    CalibrationSettings,
    resolve_push_magnitudes,
)
from grasp_net.patches import N_ANGLE_BINS, N_PATCHES
from grasp_net.policy import GraspPolicy
from objects.catalog import OBJECT_NAMES, PushMagnitudes
from objects.model import ObjectModel, load_study_object
from objects.support.errors import HagbenchError
from objects.support.seeds import stream

POSES = ("study", "random", "rest")
"""Where reset() puts the object: "study", the fixed pose plus the study's noise (+-1 cm,
+-10 degrees); "random", anywhere in the camera's square, any yaw; "rest", the fixed pose exactly
(the protocol suite's pose, where its candidates are drawn)."""


RENDER_EYE = (0.8, -0.8, 0.65)
"""Where render() looks from (world metres): in front of the table, to the robot's side."""

RENDER_TARGET = (-0.05, 0.0, 0.1)
"""What it looks at: the table's centre, a little towards the robot."""


class GraspGameError(HagbenchError, ValueError):
    """An environment option that the game cannot take."""


def _say(line: str) -> None:
    """What the environment is doing when it takes long (building an object's parts, calibrating)."""
    print(f"hagbench env: {line}", file=sys.stderr)


def _magnitudes(option: str | dict | PushMagnitudes, backend: str, obj: ObjectModel, robot: str) -> PushMagnitudes:
    if isinstance(option, PushMagnitudes):
        return _checked_magnitudes(option, obj)
    if isinstance(option, dict):
        try:
            given = PushMagnitudes(float(option["sideways_n"]), float(option["up_n"]), float(option["down_n"]))
        except (KeyError, TypeError, ValueError):
            raise GraspGameError("push_magnitudes as a dict takes sideways_n, up_n and down_n, in newtons") from None
        return _checked_magnitudes(given, obj)
    if option in PUSH_MAGNITUDE_CHOICES:
        # A calibration not yet cached takes minutes: its progress goes to stderr, as the commands' does.
        return resolve_push_magnitudes(option, obj, backend, settings=CalibrationSettings(robot=robot), echo=_say)
    raise GraspGameError(f"push_magnitudes must be 'study', 'calibrated' or a dict of newtons, got {option!r}")


def _checked_magnitudes(magnitudes: PushMagnitudes, obj: ObjectModel) -> PushMagnitudes:
    """A user's magnitudes, each finite, >= 0 and at most MAX_FACTOR times the object's study
    magnitude for that direction: the largest a calibration ever tries (a push far beyond it
    flings the object, and the engine's failure would read as a snatch)."""
    study = obj.study_magnitudes
    for name in ("sideways_n", "up_n", "down_n"):
        value, bound = getattr(magnitudes, name), MAX_FACTOR * getattr(study, name)
        if not (math.isfinite(value) and 0.0 <= value <= bound):
            raise GraspGameError(f"push_magnitudes {name} must be a number in [0, {bound:g}] N for the "
                                 f"{obj.name} ({MAX_FACTOR:g} times its study magnitude), got {value!r}")
    return magnitudes


class GraspGameEnv(gymnasium.Env):
    """The study's grasp game in one engine, with the adversary inside the environment.

    Observation: {"image": (S, S, 3) uint8 top-down picture, "patch_centres": (128, 2) int64
    (row, col) pixel centres of the candidate patches}. Action: [patch, angle bin]. Reward: the
    study's target. info: lifted, grasp_reason, push (direction name or None), held (None without
    a push), push_reason, reason (why the round failed, "" if the grasp held), target, grasp
    (x, y, theta, z in metres and radians, world frame, as episodes.jsonl records candidates),
    world (the object's x, y, yaw) and alpha.

    Args:
        backend: An engine of backends.BACKEND_NAMES.
        object: A study object.
        adversary: "none", "random", "learned", "human-model" (this object's, or
            "human-model:<object>"), or "replay:<session>".
        robot: "baxter" or "gripper".
        pose: One of POSES.
        engine_settings: Overrides of the engine's settings (as --set takes them), by key.
        push_magnitudes: "study" (the logged magnitudes, default), "calibrated"
            (benchmarks.protocol_suite.calibrate, cached) or {"sideways_n", "up_n", "down_n"}.
        alpha: Weight of the adversary's reward in the target; None: the object's study value.
        human_logs: Folder of the study's logs (replay and human-model); None reads HAGBENCH_HUMAN_LOGS.
        adversary_seed: Seeds the learned adversary's network.
        render_mode: None or "rgb_array" (the top-down camera, as the scene now is).

    The learned and human-model adversaries learn from every push, across the episodes of one
    environment, as in Algorithm 1; reset(seed=...) fixes the episode's pose and patches.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        backend: str = "mujoco",
        object: str = "stick",  # noqa: A002 - the name gymnasium.make users pass
        adversary: str = "random",
        robot: str = "baxter",
        pose: str = "study",
        engine_settings: dict | None = None,
        push_magnitudes: str | dict | PushMagnitudes = "study",
        alpha: float | None = None,
        human_logs: str | Path | None = None,
        adversary_seed: int = 0,
        render_mode: str | None = None,
    ):
        if backend not in BACKEND_NAMES:
            raise BackendError(f"unknown backend {backend!r}; choose from {', '.join(BACKEND_NAMES)}")
        if object not in OBJECT_NAMES:
            raise GraspGameError(f"unknown object {object!r}; choose from {', '.join(OBJECT_NAMES)}")
        check_robot(robot)
        if pose not in POSES:
            raise GraspGameError(f"unknown pose {pose!r}; choose from {', '.join(POSES)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise GraspGameError(f"unknown render_mode {render_mode!r}; choose from None, rgb_array")
        obj = load_study_object(object, echo=_say)  # a first use builds its parts: minutes, said on stderr
        self.alpha = obj.alpha if alpha is None else float(alpha)
        if not (math.isfinite(self.alpha) and 0.0 <= self.alpha <= 1.0):
            raise GraspGameError(f"alpha must lie in [0, 1], got {alpha}")
        self.magnitudes = _magnitudes(push_magnitudes, backend, obj, robot)
        scene = make_scene(robot, obj)
        spec = f"human-model:{object}" if adversary == "human-model" else adversary
        self.opponent = make_adversary(spec, scene.camera, grasp_height(scene.robot), adversary_seed, human_logs)
        self.protocol = Protocol(make_backend(backend, scene, engine_settings))
        self.policy = GraspPolicy(None, scene.camera)
        self.object_name, self.pose, self.render_mode = object, pose, render_mode
        size = scene.camera.size_px
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, (size, size, 3), np.uint8),
            "patch_centres": spaces.Box(0, size - 1, (N_PATCHES, 2), np.int64),
        })
        self.action_space = spaces.MultiDiscrete([N_PATCHES, N_ANGLE_BINS])
        self._view: View | None = None
        self._adversary_rng: np.random.Generator | None = None
        self._episode = 0
        self._lifts = 0

    def _checked_action(self, action) -> tuple[int, int]:
        """[patch, angle bin] as whole numbers within the action space; anything else is refused
        (a float is not truncated, a number out of range not wrapped)."""
        values = np.asarray(action, dtype=object).reshape(-1) if np.ndim(action) else np.asarray([action])
        limits = self.action_space.nvec
        whole = [not isinstance(v, bool | np.bool_) and (isinstance(v, int | np.integer) or (
            isinstance(v, float | np.floating) and float(v).is_integer())) for v in values]
        if len(values) != len(limits) or not all(whole):
            raise GraspGameError(f"an action is [patch, angle bin], two whole numbers, got {action!r}")
        patch, angle_bin = (int(v) for v in values)
        if not (0 <= patch < limits[0] and 0 <= angle_bin < limits[1]):
            raise GraspGameError(f"an action is [patch in 0..{limits[0] - 1}, angle bin in 0..{limits[1] - 1}], "
                                 f"got {action!r}")
        return patch, angle_bin

    def _world(self, rng: np.random.Generator) -> WorldState:
        if self.pose == "rest":
            return WorldState(0.0, 0.0, 0.0)
        return draw_world_state(rng, random_pose=self.pose == "random")

    @staticmethod
    def _observation(view: View) -> dict[str, np.ndarray]:
        """The observation of a view, as copies (gymnasium's checker refuses shared memory)."""
        return {"image": view.image.copy(), "patch_centres": np.array(view.candidates.centres_rc, dtype=np.int64)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(2**62))
        rng = stream(episode_seed, "gym", self.object_name, "episode")
        self._view = look(self.protocol, self.policy, self._world(rng), rng)
        self._adversary_rng = stream(episode_seed, "gym", self.object_name, "adversary")
        return self._observation(self._view), {"world": self._view.world.to_json()}

    def step(self, action):
        if self._view is None:
            raise gymnasium.error.ResetNeeded("call reset() before step(): every episode is one step")
        patch, angle_bin = self._checked_action(action)
        view, self._view = self._view, None
        choice = self.policy.choice_at(view.candidates, patch, angle_bin, view.grasp_z)
        played = play_chosen(self.protocol, ChosenGrasp(view, choice), self.opponent, self._adversary_rng,
                             self.alpha, self._episode, self._lifts, magnitudes=self.magnitudes)
        self._episode += 1
        self._lifts += int(played.attempt.lifted)
        result = played.attempt.result
        grasp = result.grasp
        reason = result.reason if not result.success else played.push_reason
        info = {
            "lifted": result.success, "grasp_reason": result.reason,
            "push": None if played.push is None else played.push.name, "held": played.held,
            "push_reason": played.push_reason, "reason": reason, "target": played.target,
            "grasp": {"x": grasp.x, "y": grasp.y, "theta": grasp.theta, "z": grasp.z},
            "world": view.world.to_json(), "alpha": self.alpha,
        }
        if played.attempt.error:
            info["error"] = played.attempt.error
        return self._observation(view), float(played.target), True, False, info

    def render(self) -> np.ndarray | None:
        """The scene as it now is (after reset: the object on the table, the arm parked; after a
        step: where the round left the robot and the object), seen from RENDER_EYE, 480 x 360."""
        if self.render_mode != "rgb_array":
            return None
        return self.protocol.backend.render_view(np.array(RENDER_EYE), np.array(RENDER_TARGET))

    def close(self) -> None:
        protocol = getattr(self, "protocol", None)
        if protocol is not None:
            protocol.backend.close()
            self.protocol = None
        super().close()
