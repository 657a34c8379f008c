"""Any adversary from its command-line name: `make_adversary`."""

from __future__ import annotations

from pathlib import Path

from adversaries.base import Adversary
from adversaries.human_logs.log_reader import read_human_logs, resolve_logs_dir
from adversaries.learned import LearnedAdversary
from adversaries.replay import HumanModelAdversary, ReplayAdversary
from adversaries.simple import NoAdversary, RandomAdversary
from backends.world.camera import TopDownCamera
from objects.support.errors import HagbenchError

BUILT_IN_ADVERSARIES: tuple[str, ...] = ("none", "random", "learned")
"""Adversaries that need nothing but their name."""

ADVERSARY_CHOICES = "none, random, learned, replay:<session> or human-model:<object>"

class AdversaryError(HagbenchError, ValueError):
    """An adversary name that is not one this project builds."""


def make_adversary(
    spec: str,
    camera: TopDownCamera,
    grasp_z_m: float,
    seed: int,
    logs_dir: str | Path | None = None,
) -> Adversary:
    """Build an adversary from its name.

    Args:
        spec: "none", "random", "learned", "replay:<session>" (one participant's pushes, e.g.
            replay:101) or "human-model:<object>" (pushes drawn from all participants' choices on
            that object, e.g. human-model:bottle).
        camera: The scene's camera (the learned adversary crops its images).
        grasp_z_m: Height the robot's grasp points are back-projected onto.
        seed: Seeds the learned adversary's network.
        logs_dir: Folder holding the study's logs/, for replay and human-model; None reads
            HAGBENCH_HUMAN_LOGS.

    Returns:
        The adversary.

    Raises:
        AdversaryError: If `spec` names no adversary, or a replay session is not a number.
        HumanLogsError: If the logs are needed and cannot be found, or lack the session or object.
    """
    if spec == "none":
        return NoAdversary()
    if spec == "random":
        return RandomAdversary()
    if spec == "learned":
        return LearnedAdversary(camera, grasp_z_m, seed)
    kind, _, argument = spec.partition(":")
    if kind in ("replay", "human-model") and argument:
        if kind == "replay" and not argument.isdigit():
            raise AdversaryError(f"adversary {spec!r}: the session must be a number, e.g. replay:101")
        logs = read_human_logs(resolve_logs_dir(None if logs_dir is None else str(logs_dir)))
        if kind == "replay":
            return ReplayAdversary(logs.sessions, int(argument))
        return HumanModelAdversary(logs.sessions, argument)
    raise AdversaryError(f"unknown adversary {spec!r}; choose from {ADVERSARY_CHOICES}")
