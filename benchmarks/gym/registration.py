"""The grasp game's Gymnasium registration, kept apart from the environment so that it is light.

Gymnasium calls register_envs() when it is imported (pyproject.toml names it in the
`gymnasium.envs` entry point group, under the namespace "hagbench"), so that
gymnasium.make(ENV_ID, ...) works without importing hagbench first. Only the environment's
entry point string is registered here; the engines load when an environment is made.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

ENV_ID = "hagbench/BaxterGraspGame-v0"
"""The grasp game: one step is one round (grasp, adversary's push, reward)."""


def register_envs() -> None:
    """Register ENV_ID (once: a second call keeps the first registration)."""
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="benchmarks.gym.env:GraspGameEnv")
