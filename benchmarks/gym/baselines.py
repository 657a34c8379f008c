"""python -m benchmarks.gym_baselines: two agents through the Gymnasium environment, and its speed.

For each engine it plays the grasp game (benchmarks.gym.env, the study's pose with its noise,
the random adversary) with two agents on every study object:

- greedy: the project's grasp network, as the study starts from it (the pretrained network of
  --preset, the standard preset's by default, for that engine), taking the arg-max of its scores;
- random: a uniformly random patch and angle bin.

It reports, per object and over all, how often the grasp lifted the object, how often it was
still held after the adversary's push, and the mean reward. Then it times the environment
against the protocol suite on the same grasps, in one process: the greedy agent's grasps at the
object's rest pose, played through the environment (reset and step: a picture, one grasp, one
push) and through the suite's episode runner (benchmarks.protocol_suite.suite.run_task: one grasp and all six
pushes), alternating, several times; the ratio of their episodes per second is the figure.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from backends import BACKEND_NAMES, parse_backends
from backends.planning.candidates import Candidate
from backends.planning.planner import Grasp
from benchmarks.gym.env import GraspGameEnv
from benchmarks.learning.pretrain import ensure_pretrained
from benchmarks.plumbing.cli import OneLineParser, non_negative_int, positive_int, run_main
from benchmarks.plumbing.presets import TRAIN_PRESETS, train_settings
from benchmarks.protocol_suite.suite import ObjectSource, Task, run_task
from grasp_net.checkpoint import load_checkpoint
from grasp_net.model import GRASP_CONFIG, score_patches
from grasp_net.patches import crop_patches
from objects.catalog import OBJECT_NAMES
from objects.support.files import write_json

PROG = "python -m benchmarks.gym_baselines"


def greedy_action(model: torch.nn.Module, observation: dict) -> np.ndarray:
    """The grasp network's arg-max (patch, angle bin) for an observation of the environment."""
    scores = score_patches(model, crop_patches(observation["image"], observation["patch_centres"]))
    return np.array(np.unravel_index(int(np.argmax(scores)), scores.shape))


def play(backend: str, object_name: str, agent: str, model: torch.nn.Module, episodes: int, seed: int) -> dict:
    """`episodes` rounds of one agent on one object; lifted, held and reward counts."""
    env = GraspGameEnv(backend=backend, object=object_name, adversary="random")
    env.action_space.seed(seed)
    lifted = held = 0
    reward = 0.0
    try:
        for episode in range(episodes):
            observation, _ = env.reset(seed=seed * 100_003 + episode)
            action = greedy_action(model, observation) if agent == "greedy" else env.action_space.sample()
            _, r, _, _, info = env.step(action)
            lifted += int(info["lifted"])
            held += int(bool(info["held"]))
            reward += r
    finally:
        env.close()
    return {"episodes": episodes, "lifted": lifted, "held": held, "mean_reward": round(reward / episodes, 4)}


def speed(backend: str, object_name: str, model: torch.nn.Module, episodes: int, repeats: int) -> dict:
    """Episodes per second of the environment and of the suite's runner on the same grasps."""
    env = GraspGameEnv(backend=backend, object=object_name, adversary="random", pose="rest")
    try:
        actions, grasps = [], []
        for episode in range(episodes):
            observation, _ = env.reset(seed=episode)
            actions.append(greedy_action(model, observation))
            _, _, _, _, info = env.step(actions[-1])
            grasps.append(Grasp(**info["grasp"]))
        tasks = [Task(backend, "baxter", ObjectSource(object_name), Candidate(i, g, 0, False))
                 for i, g in enumerate(grasps)]
        run_task(tasks[0])  # builds the suite's engine before the clock starts, as the env's is built
        env_s, suite_s = [], []
        for _ in range(repeats):
            tick = time.perf_counter()
            for episode, action in enumerate(actions):
                env.reset(seed=episode)
                env.step(action)
            env_s.append(time.perf_counter() - tick)
            tick = time.perf_counter()
            for task in tasks:
                run_task(task)
            suite_s.append(time.perf_counter() - tick)
    finally:
        env.close()
    env_rate, suite_rate = episodes / statistics.median(env_s), episodes / statistics.median(suite_s)
    return {"object": object_name, "episodes": episodes, "repeats": repeats,
            "env_episodes_per_s": round(env_rate, 3), "suite_episodes_per_s": round(suite_rate, 3),
            "env_to_suite_ratio": round(env_rate / suite_rate, 3),
            "ratios": [round(s / e, 3) for e, s in zip(env_s, suite_s, strict=True)]}


def _main(argv: list[str]) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0].split(": ", 1)[1])
    parser.add_argument("--backend", default="all", help=f"{', '.join(BACKEND_NAMES)} or all (default all)")
    parser.add_argument("--episodes", type=positive_int, default=20, help="episodes per agent and object (default 20)")
    parser.add_argument("--speed-episodes", type=positive_int, default=10, help="grasps in the speed test (default 10)")
    parser.add_argument("--repeats", type=positive_int, default=3, help="times the speed test runs (default 3)")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--preset", default="standard", choices=sorted(TRAIN_PRESETS),
                        help="whose pretrained network the greedy agent plays (default standard)")
    parser.add_argument("--json", required=True, metavar="FILE", help="where to write the figures")
    args = parser.parse_args(argv)
    backends = parse_backends(args.backend)
    torch.set_num_threads(1)
    figures: dict = {"episodes": args.episodes, "adversary": "random", "pose": "study", "preset": args.preset,
                     "backends": {}}
    for backend in backends:
        settings = train_settings(args.preset).pretrain
        # The network is pretrained on first use (minutes) and cached: say so, and show its progress.
        print(f"{backend}: the greedy agent's network: reading the cached pretraining, or pretraining it "
              f"({settings.episodes} episodes, cached afterwards)", file=sys.stderr)
        pretrained = ensure_pretrained(backend, "baxter", settings, echo=lambda line: print(line, file=sys.stderr))
        model = load_checkpoint(pretrained.path, GRASP_CONFIG).model.eval()
        agents = {}
        for agent in ("greedy", "random"):
            per_object = {name: play(backend, name, agent, model, args.episodes, args.seed) for name in OBJECT_NAMES}
            total = {key: sum(o[key] for o in per_object.values()) for key in ("episodes", "lifted", "held")}
            total["mean_reward"] = round(statistics.fmean(o["mean_reward"] for o in per_object.values()), 4)
            agents[agent] = {"objects": per_object, "all": total}
            print(f"{backend} {agent}: lifted {total['lifted']}/{total['episodes']}, held {total['held']}, "
                  f"mean reward {total['mean_reward']:.3f}", file=sys.stderr)
        timing = speed(backend, "stick", model, args.speed_episodes, args.repeats)
        print(f"{backend}: environment {timing['env_episodes_per_s']:.2f} episodes/s, suite "
              f"{timing['suite_episodes_per_s']:.2f} (ratio {timing['env_to_suite_ratio']:.2f})", file=sys.stderr)
        figures["backends"][backend] = {"agents": agents, "speed": timing}
    write_json(Path(args.json), figures)
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
