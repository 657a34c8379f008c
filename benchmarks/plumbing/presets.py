"""Every preset of the project in one place: the sizes of protocol runs, training runs and studies.

`smoke` is a check that everything runs (what the tests use), `standard` the default, and
`paper` the study's protocol. A preset's name means the same size in every command that takes it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from objects.pretraining import PretrainObjectSet
from objects.support.errors import HagbenchError

PRESET_NAMES: tuple[str, ...] = ("smoke", "standard", "paper")


class PresetError(HagbenchError, ValueError):
    """A preset name that is not one of PRESET_NAMES, or a size override out of its bounds (check_size)."""


def _check(preset: str, table: dict) -> None:
    if preset not in table:
        raise PresetError(f"unknown preset {preset!r}; choose from {', '.join(table)}")


SIZE_LIMIT_FACTOR = 100
"""A size a user types (candidates, batches, episodes, reference lifts) may be at most this many
times the paper preset's: the largest run the project documents, with room for a run 100 times its
size and none for a typo that would fill the memory or never end (10^9 candidates)."""


def size_limit(paper_value: int) -> int:
    """The largest value a size may take: SIZE_LIMIT_FACTOR times the paper preset's."""
    return SIZE_LIMIT_FACTOR * paper_value


def check_size(option: str, value: int, paper_value: int) -> int:
    """A size a user typed, between 1 and size_limit(paper_value).

    Raises:
        PresetError: Naming the option, its bounds and the value.
    """
    if not 1 <= value <= size_limit(paper_value):
        raise PresetError(f"{option} must be between 1 and {size_limit(paper_value)} ({SIZE_LIMIT_FACTOR} times "
                          f"the paper preset's {paper_value}), got {value}")
    return value


# -- the protocol suite (python -m benchmarks.run) -------------------------------------------------


@dataclass(frozen=True)
class ProtocolPreset:
    """A size of protocol run.

    Attributes:
        candidates: Grasp candidates per object.
        purpose: What the preset is for.
    """

    candidates: int
    purpose: str


PROTOCOL_PRESETS: dict[str, ProtocolPreset] = {
    "smoke": ProtocolPreset(4, "a check that everything runs: under a minute, what the tests use"),
    "standard": ProtocolPreset(40, "the default: a few minutes per engine"),
    "paper": ProtocolPreset(150, "the full protocol: 150 candidates per object, as the feasibility probe"),
}


def protocol_preset(preset: str) -> ProtocolPreset:
    """The protocol suite's preset.

    Raises:
        PresetError: If the name is unknown.
    """
    _check(preset, PROTOCOL_PRESETS)
    return PROTOCOL_PRESETS[preset]


# -- one training condition (Algorithm 1, benchmarks.learning.train_suite) ------------------------------------

FINE_TUNE_LEARNING_RATE = 3e-4
"""RMSProp step size of a session's updates (with 5 epochs per update), chosen on held-out
pretraining objects only by the rule of benchmarks.learning.learning_rate: the highest mean greedy grasp
success after one session of self-training. Measured (MuJoCo, standard pretraining, six held-out
objects, 20 test episodes each, `python -m benchmarks.learning_rate --backend mujoco --workers 2`):
untrained start 0.500; 1e-5: 0.658 / 0.750 (2 / 5 epochs); 3e-5: 0.833 / 0.825; 1e-4: 0.825 /
0.775; 3e-4: 0.825 / 0.967; 1e-3: 0.817 / 0.650. The margin comes from one held-out object
(its grasp success 0.9 at 3e-4 with 5 epochs, 0.0 to 0.35 with the others)."""

FINE_TUNE_EPOCHS = 5
"""Epochs per update of a session, chosen with FINE_TUNE_LEARNING_RATE."""


@dataclass(frozen=True)
class PretrainSettings:
    """Self-supervised pretraining; every field is part of the cache key (benchmarks.learning.pretrain).

    Attributes:
        objects: How many boxes, cylinders and random meshes, and their seed.
        episodes: Pretraining episodes (each on one object drawn at random, at a random pose).
        episodes_per_update: Episodes between network updates.
        epochs: Passes over all records so far at each update.
        epsilon_start: Exploration at the first episode (1: uniform over patches and angles).
        epsilon_end: Exploration from three quarters of the episodes on.
        evaluation_episodes: Greedy episodes on the pretraining objects, run with the initial and
            with the pretrained network, to report what pretraining did.
        seed: Seed of the episodes, the network's initialisation and its training.
    """

    objects: PretrainObjectSet
    episodes: int
    episodes_per_update: int
    epochs: int
    epsilon_start: float = 1.0
    epsilon_end: float = 0.1
    evaluation_episodes: int = 24
    seed: int = 0


@dataclass(frozen=True)
class TrainSettings:
    """The size of one condition's run.

    Attributes:
        batches: B, batches of Algorithm 1 (study: 5).
        episodes_per_batch: M, episodes per batch (study: 9).
        validation_episodes: Validation episodes per checkpoint, for early stopping.
        test_episodes: Test episodes of the chosen checkpoint (study: 50).
        update_epochs: Passes over all records so far at each batch's update.
        learning_rate: RMSProp step size of the session's updates.
        pretrain: The pretraining every condition starts from.
    """

    batches: int
    episodes_per_batch: int
    validation_episodes: int
    test_episodes: int
    update_epochs: int
    learning_rate: float
    pretrain: PretrainSettings


TRAIN_PRESETS: dict[str, TrainSettings] = {
    # Tiny: a check that everything runs, well under a minute per engine; what the tests use.
    "smoke": TrainSettings(2, 3, 2, 4, 3, FINE_TUNE_LEARNING_RATE,
                           PretrainSettings(PretrainObjectSet(1, 1, 1), 12, 6, 2, evaluation_episodes=3)),
    # The study's session (B = 5, M = 9, 50 test episodes) from a moderate pretraining.
    "standard": TrainSettings(5, 9, 20, 50, FINE_TUNE_EPOCHS, FINE_TUNE_LEARNING_RATE,
                              PretrainSettings(PretrainObjectSet(4, 4, 4), 600, 50, 5)),
    # The study's session with a larger pretraining and validation set.
    "paper": TrainSettings(5, 9, 50, 50, FINE_TUNE_EPOCHS, FINE_TUNE_LEARNING_RATE,
                           PretrainSettings(PretrainObjectSet(8, 8, 8), 2000, 100, 5, evaluation_episodes=72)),
}


def train_settings(
    preset: str,
    batches: int | None = None,
    episodes_per_batch: int | None = None,
    validation_episodes: int | None = None,
    test_episodes: int | None = None,
    pretrain_episodes: int | None = None,
) -> TrainSettings:
    """The preset's training settings, with each size given here overriding the preset's.

    Raises:
        PresetError: If the preset is unknown or a size is out of its bounds (check_size).
    """
    _check(preset, TRAIN_PRESETS)
    settings = TRAIN_PRESETS[preset]
    sizes = {
        "--batches": ("batches", batches),
        "--episodes-per-batch": ("episodes_per_batch", episodes_per_batch),
        "--validation-episodes": ("validation_episodes", validation_episodes),
        "--test-episodes": ("test_episodes", test_episodes),
    }
    paper = TRAIN_PRESETS["paper"]
    for option, (name, value) in sizes.items():
        if value is not None:
            settings = dataclasses.replace(settings, **{name: check_size(option, value, getattr(paper, name))})
    if pretrain_episodes is not None:
        check_size("--pretrain-episodes", pretrain_episodes, paper.pretrain.episodes)
        settings = dataclasses.replace(settings, pretrain=dataclasses.replace(settings.pretrain,
                                                                              episodes=pretrain_episodes))
    return settings


# -- the study (benchmarks.study.runner, benchmarks.study.multi_object) ---------------------------------------------


@dataclass(frozen=True)
class StudyPreset:
    """The size of a study run.

    Attributes:
        train_preset: Training preset whose pretraining every condition starts from.
        batches: B of Algorithm 1.
        episodes_per_batch: M of Algorithm 1.
        validation_episodes: Validation episodes per checkpoint (early stopping).
        test_episodes: Test episodes of the chosen checkpoint.
        seeds: Seeds of every row, each from its own pretrained network.
        multi_train_episodes: Training episodes of the multi-object experiment.
        multi_test_episodes: Test episodes of the multi-object experiment.
        multi_update_every: Episodes between network updates in the multi-object experiment.
        purpose: What the preset is for, with its measured size.
        calibration_lifts: Lifted grasps in each push calibration's reference set
            (benchmarks.protocol_suite.calibrate; the rule asks for at least 30, smoke only checks that it runs).
    """

    train_preset: str
    batches: int
    episodes_per_batch: int
    validation_episodes: int
    test_episodes: int
    seeds: int
    multi_train_episodes: int
    multi_test_episodes: int
    multi_update_every: int
    purpose: str
    calibration_lifts: int = 30

    def train_settings(self) -> TrainSettings:
        """What every training run of the study uses: its training preset with this study's counts."""
        return train_settings(self.train_preset, self.batches, self.episodes_per_batch, self.validation_episodes,
                              self.test_episodes)


STUDY_PRESETS: dict[str, StudyPreset] = {
    # Every row and field with tiny episode counts (B=1, M=2, 2 validation and 2 test episodes, a
    # calibration on 2 reference grasps; the multi-object experiment 4 training and 4 test episodes,
    # an update every 2): the table's full shape, numbers meaningless. 2 is the
    # smallest reference set whose robust fraction can land in the rule's band (1 of 2 is 0.5; with
    # 3 it is 0.33 or 0.67, so every search ran to its end and no object ever calibrated).
    "smoke": StudyPreset("smoke", 1, 2, 2, 2, 1, 4, 4, 2,
                         "the full table shape with tiny episode counts: about a minute per engine (MuJoCo)",
                         calibration_lifts=2),
    # B=3, M=5, 20 validation and 20 test episodes, three seeds (each its own 600-episode
    # pretraining): the fewest with which the paired analysis over seeds has any spread to test.
    "standard": StudyPreset("standard", 3, 5, 20, 20, 3, 40, 40, 10,
                            "a reduced protocol (B=3, M=5, 20 validation and 20 test episodes, three seeds)"),
    # The protocol: B=5, M=9, 20 validation episodes per checkpoint, every lifted validation and
    # test grasp pushed in all six directions; 17 seeds for every row (each seed its own
    # pretraining) and 20 test episodes per network, the design the pilot's rule chose
    # (docs/study-design.md#sizing-the-paper-preset; the pilot: MuJoCo, 6 seeds, A/A pairs' pooled
    # differences sd 9.25 points at 50 test episodes, docs/results/2026-12-23-study-statistics-and-
    # portable-networks.md): a 10-point pooled difference at alpha 0.05 / 9 with 81% power.
    "paper": StudyPreset("paper", 5, 9, 20, 20, 17, 200, 200, 20,
                         "the study's protocol (B=5, M=9, 20 validation and 20 test episodes, 17 seeds)"),
}


def study_preset(preset: str) -> StudyPreset:
    """The study's preset.

    Raises:
        PresetError: If the name is unknown.
    """
    _check(preset, STUDY_PRESETS)
    return STUDY_PRESETS[preset]
