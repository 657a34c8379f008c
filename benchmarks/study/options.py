"""A study folder's options, and the checks of the options every study suite shares.

Kept apart from the runner (which needs torch and the statistics) so that the command line checks
its options, and refuses a bad one, before the heavy imports.
"""

from __future__ import annotations

from backends import check_backend
from benchmarks.plumbing.presets import StudyPreset, study_preset
from objects.catalog import OBJECT_NAMES
from objects.support.errors import HagbenchError

OPTIONS_FILE = "options.json"
"""In a study or multi-object run folder: the options it was started with, which --resume keeps
(written by benchmarks.study.cli)."""

PINNED_FILE = "pretrained.json"
"""The study's record of the pretrained network each engine's runs start from."""


class StudyError(HagbenchError, ValueError):
    """A study option that cannot be used: the message says what was wrong and what is allowed."""


def study_objects(options: dict) -> tuple[str, ...]:
    """The objects a study folder's options name; all five for a folder from before --objects."""
    return tuple(options.get("objects") or OBJECT_NAMES)


def check_study_options(backends: tuple[str, ...], preset: str, workers: int, seed: int) -> StudyPreset:
    """The preset's settings, once the options every study suite shares are checked.

    Raises:
        PresetError, BackendError, StudyError: For a bad option.
    """
    settings = study_preset(preset)
    for backend in backends:
        check_backend(backend)
    if workers < 1:
        raise StudyError(f"--workers must be at least 1, got {workers}")
    if seed < 0:
        raise StudyError(f"--seed must be a whole number >= 0, got {seed}")
    return settings
