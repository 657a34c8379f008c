"""The grasp game as a Gymnasium environment, in the real engines."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from backends import BACKEND_NAMES
from benchmarks.gym.env import GraspGameEnv, GraspGameError
from benchmarks.gym.registration import ENV_ID, register_envs
from grasp_net.patches import N_PATCHES
from objects.support.errors import HagbenchError
from tests.conftest import run_inline


def _central_patch(observation: dict) -> int:
    """The candidate nearest the image centre: on the object at its fixed pose."""
    centres = observation["patch_centres"]
    middle = np.array(observation["image"].shape[:2]) / 2
    return int(np.argmin(((centres - middle) ** 2).sum(axis=1)))


@pytest.mark.parametrize("backend", BACKEND_NAMES)
def test_the_environment_passes_gymnasiums_checker(backend):
    register_envs()
    env = gymnasium.make(ENV_ID, backend=backend, object="stick", adversary="random", render_mode="rgb_array")
    try:
        check_env(env.unwrapped)
        observation, _ = env.reset(seed=0)
        assert env.observation_space.contains(observation)
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert terminated and not truncated and reward in (0.0, 1.0, 1.0 - info["alpha"])
        assert {"lifted", "push", "held", "reason"} <= set(info)
        picture = env.render()
        assert picture.dtype == np.uint8 and picture.shape == (360, 480, 3)
        assert picture.std() > 10, "the render shows a scene, not a blank"
        with pytest.raises(gymnasium.error.ResetNeeded):
            env.unwrapped.step(np.array([0, 0]))
    finally:
        env.close()


def test_gymnasium_finds_the_environment_without_importing_hagbench(tmp_path):
    script = (
        "import sys, gymnasium\n"
        "assert 'benchmarks.gym.env' not in sys.modules, 'registration must not load the engines'\n"
        "env = gymnasium.make('hagbench/BaxterGraspGame-v0', backend='mujoco', object='stick', adversary='random',"
        " render_mode='rgb_array')\n"
        "print(type(env.unwrapped).__module__)\n"
        "env.close()\n"
    )
    # Run from a folder outside the repository, so that only the installed package is importable.
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "benchmarks.gym.env"


def _episode(seed: int, action: tuple[int, int] | None = None) -> tuple:
    env = GraspGameEnv(backend="mujoco", object="stick", adversary="random")
    try:
        observation, _ = env.reset(seed=seed)
        chosen = (_central_patch(observation), 9) if action is None else action
        _, reward, _, _, info = env.step(np.array(chosen))
        return observation, reward, info
    finally:
        env.close()


def test_the_same_seed_gives_the_same_episode():
    first, again, other = _episode(5), _episode(5), _episode(6)
    assert np.array_equal(first[0]["image"], again[0]["image"])
    assert np.array_equal(first[0]["patch_centres"], again[0]["patch_centres"])
    assert first[1:] == again[1:]
    assert first[2]["world"] != other[2]["world"], "another seed, another pose"


def test_the_environments_outcome_is_the_protocol_suites_for_the_same_grasp(tmp_path):
    env = GraspGameEnv(backend="mujoco", object="stick", adversary="random", pose="rest")
    outcomes = []
    try:
        for seed, angle_bin in ((1, 9), (2, 8), (3, 0)):  # across the stick (two) and along it
            observation, _ = env.reset(seed=seed)
            _, _, _, _, info = env.step(np.array([_central_patch(observation), angle_bin]))
            outcomes.append(info)
    finally:
        env.close()
    assert any(o["lifted"] for o in outcomes) and not all(o["lifted"] for o in outcomes)
    grasps = tmp_path / "grasps.jsonl"
    grasps.write_text("".join(json.dumps({"object": "stick", **o["grasp"]}) + "\n" for o in outcomes))
    out = tmp_path / "run"
    done = run_inline("benchmarks.run", "--backend", "mujoco", "--grasps", str(grasps), "--out", str(out), "--no-rrd",
                      "--workers", "1")
    assert done.returncode == 0, done.stderr
    records = sorted((json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()),
                     key=lambda r: r["candidate"])
    assert len(records) == len(outcomes)
    for record, info in zip(records, outcomes, strict=True):
        assert record["lifted"] == info["lifted"]
        assert record["reason"] == info["grasp_reason"]
        if info["push"] is not None:
            assert record["pushes"][info["push"]]["held"] == info["held"]


def test_the_environment_runs_in_a_vector_of_two():
    envs = gymnasium.vector.AsyncVectorEnv(
        [lambda: GraspGameEnv(backend="mujoco", object="stick", adversary="random") for _ in range(2)],
        context="spawn")
    try:
        observations, _ = envs.reset(seed=[11, 12])
        assert observations["image"].shape == (2, 224, 224, 3)
        actions = np.array([[_central_patch({k: v[i] for k, v in observations.items()}), 9] for i in range(2)])
        _, rewards, terminated, _, infos = envs.step(actions)
        assert rewards.shape == (2,) and terminated.all()
        # Every episode ends at its first step, so the vector resets each environment at once and
        # hands the finished episode's info over as final_info.
        assert all(isinstance(final["lifted"], bool) for final in infos["final_info"])
    finally:
        envs.close()


@pytest.mark.parametrize(("options", "message"), [
    ({"backend": "gazebo"}, "unknown backend 'gazebo'"),
    ({"object": "mug"}, "unknown object 'mug'"),
    ({"pose": "upside-down"}, "unknown pose 'upside-down'"),
    ({"push_magnitudes": "huge"}, "push_magnitudes must be 'study', 'calibrated' or a dict"),
    ({"alpha": 2.0}, "alpha must lie in [0, 1]"),
    # The stick's study magnitude is 3 N sideways and up, 0.5 N down: at most 4 times that.
    ({"push_magnitudes": {"sideways_n": float("nan"), "up_n": 3.0, "down_n": 0.5}}, "sideways_n must be a number"),
    ({"push_magnitudes": {"sideways_n": 3.0, "up_n": -1.0, "down_n": 0.5}}, "up_n must be a number in [0, 12] N"),
    ({"push_magnitudes": {"sideways_n": 3.0, "up_n": 3.0, "down_n": 1e6}}, "down_n must be a number in [0, 2] N"),
])
def test_a_bad_option_is_refused_with_its_reason(options, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")) as caught:
        GraspGameEnv(**options)
    assert isinstance(caught.value, HagbenchError), "a bad option is a user's mistake: one line, exit code 2"


def test_an_action_that_is_not_two_whole_numbers_in_range_is_refused():
    env = GraspGameEnv(backend="mujoco", object="stick")
    try:
        env.reset(seed=0)
        for action in ([3.7, 2], [3, 2, 1], [N_PATCHES, 0], [0, -1], [True, 2], "3,2"):
            with pytest.raises(GraspGameError, match="an action is"):
                env.step(action)
        # A refused action leaves the episode waiting: a good one then plays it.
        _, reward, terminated, _, info = env.step([3.0, 2])
        assert terminated and isinstance(info["lifted"], bool)
    finally:
        env.close()


def test_a_first_make_says_that_it_builds_the_objects_parts(fresh_cache, capsys):
    """A first use builds the object's convex parts with CoACD, which can take minutes: the
    environment says so on stderr; once they are cached it says nothing."""
    gymnasium.make(ENV_ID, backend="mujoco", object="stick", adversary="random").close()
    assert f"hagbench env: building the convex parts of the stick with CoACD (once: they are cached in " \
           f"{fresh_cache / 'coacd'})" in capsys.readouterr().err
    gymnasium.make(ENV_ID, backend="mujoco", object="stick", adversary="random").close()
    assert "building" not in capsys.readouterr().err
