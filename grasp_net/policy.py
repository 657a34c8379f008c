"""The grasp policy: score the N_g x N_a matrix of (patch, angle) candidates and pick one.

At test time the policy is greedy (the arg-max). During training it is epsilon-greedy: with
probability epsilon it executes another pair than the arg-max. What it draws depends on what the
network knows. Pretraining starts from an untrained network, whose scores say nothing, so it
draws uniformly from the whole matrix (top_k None). A study session starts from the pretrained
network, where a uniform draw would mostly execute grasps the network already rates hopeless
(off the object, across its long axis), so it draws uniformly among the SESSION_TOP_K best-scored
pairs after the arg-max: plausible alternatives, which the study's rule allows ("sampling among
the top k"). Epsilon-greedy rather than sampling in proportion to the scores because the sigmoid
outputs are independent per-pair success estimates, not a distribution: sampling by them would
explore almost uniformly while every output is near 0.5, whereas epsilon sets the share of
exploratory episodes explicitly and the arg-max is what the test protocol will execute.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from torch import nn

from backends.world.camera import TopDownCamera
from grasp_net.model import score_patches
from grasp_net.patches import (
    DILATE_PX,
    N_ANGLE_BINS,
    N_PATCHES,
    NET_INPUT_PX,
    PATCH_SIZE_PX,
    PatchSet,
    bin_to_angle,
    extract_patch_set,
    patch_centre_to_table,
)


@dataclass(frozen=True)
class EpsilonSchedule:
    """Exploration rate decaying linearly with the training episode, then constant.

    The defaults suit one study session (45 episodes from the pretrained network): a third of the
    first episodes explore, falling to 5% by the last batch, so late batches mostly train on the
    grasps the policy would execute at test time. Pretraining from scratch wants a higher start
    (e.g. 1.0) and a longer decay.

    Attributes:
        start: Epsilon at episode 0.
        end: Epsilon from `decay_episodes` on.
        decay_episodes: Episodes over which epsilon falls from `start` to `end`.
        top_k: An exploratory draw picks uniformly among the top_k best-scored pairs after the
            arg-max; None: uniformly from the whole matrix.
    """

    start: float = 0.3
    end: float = 0.05
    decay_episodes: int = 45
    top_k: int | None = None

    def __post_init__(self) -> None:
        if not (0.0 <= self.end <= 1.0 and 0.0 <= self.start <= 1.0):
            raise ValueError(f"epsilon must lie in [0, 1], got start={self.start} end={self.end}")
        if self.decay_episodes < 1:
            raise ValueError(f"decay_episodes must be >= 1, got {self.decay_episodes}")
        if self.top_k is not None and self.top_k < 1:
            raise ValueError(f"top_k must be >= 1 or None, got {self.top_k}")

    def epsilon(self, episode: int) -> float:
        """Exploration probability for a 0-based training episode index."""
        if episode < 0:
            raise ValueError(f"episode index must be >= 0, got {episode}")
        progress = min(episode / self.decay_episodes, 1.0)
        return self.start + (self.end - self.start) * progress


SESSION_TOP_K = 10
"""How many of the best-scored alternatives a session's exploratory draw picks among: the best
0.4% of the 128 x 18 matrix. Fixed before any study ran with it, not tuned on any outcome."""

SESSION_SCHEDULE = EpsilonSchedule(top_k=SESSION_TOP_K)
"""Exploration for one 45-episode session started from the pretrained network."""


@dataclass(frozen=True)
class GraspChoice:
    """The grasp a decision executes, with what it was chosen from.

    Attributes:
        patch_index: Row of the chosen patch in the candidate set.
        angle_bin: Chosen angle bin, 0..17.
        row: Image row of the patch centre.
        col: Image column of the patch centre.
        x: World x of the grasp point, metres.
        y: World y of the grasp point, metres.
        theta: Grasp angle (closing axis, from +x towards +y), radians in [0, pi).
        scores: (N_g, 18) float32 success probabilities of every candidate.
        explored: True if an exploratory draw replaced the arg-max.
    """

    patch_index: int
    angle_bin: int
    row: int
    col: int
    x: float
    y: float
    theta: float
    scores: np.ndarray
    explored: bool


def choose_from_scores(scores: np.ndarray, epsilon: float, rng: np.random.Generator,
                       top_k: int | None = None) -> tuple[int, int, bool]:
    """Pick a (patch, angle bin) from a score matrix, epsilon-greedily.

    Args:
        scores: (N, 18) success probabilities.
        epsilon: Probability of an exploratory draw instead of the arg-max; 0 is greedy.
        rng: Source of randomness; not consumed when epsilon is 0, so a greedy decision leaves
            the generator where it was.
        top_k: An exploratory draw is uniform among the top_k best pairs after the arg-max
            (ranked by score, ties in row-major order); None: uniform over the whole matrix.

    Returns:
        (patch index, angle bin, explored). Ties in the arg-max go to the first in row-major order.
    """
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon}")
    if epsilon > 0.0 and rng.random() < epsilon:
        if top_k is None:
            flat = int(rng.integers(scores.size))
        else:
            ranked = np.argsort(-scores.ravel(), kind="stable")
            alternatives = ranked[1 : 1 + top_k] if scores.size > 1 else ranked
            flat = int(alternatives[int(rng.integers(len(alternatives)))])
        explored = True
    else:
        flat = int(np.argmax(scores))
        explored = False
    patch_index, angle_bin = np.unravel_index(flat, scores.shape)
    return int(patch_index), int(angle_bin), explored


class GraspPolicy:
    """Chooses top-down grasps from a camera image with a grasp network."""

    def __init__(
        self,
        model: nn.Module,
        camera: TopDownCamera,
        schedule: EpsilonSchedule = SESSION_SCHEDULE,
        n_patches: int = N_PATCHES,
        dilate_px: float = DILATE_PX,
        patch_size_px: int = PATCH_SIZE_PX,
        input_size_px: int = NET_INPUT_PX,
    ) -> None:
        """
        Args:
            model: Grasp network with 18 outputs.
            camera: The camera whose images the policy receives.
            schedule: Exploration rate during training.
            n_patches: Candidates per decision, N_g.
            dilate_px: How far outside the object mask a candidate centre may fall, pixels.
            patch_size_px: Side of a candidate patch in image pixels.
            input_size_px: Side of a patch once resized for the network.
        """
        self.model = model
        self.camera = camera
        self.schedule = schedule
        self.n_patches = n_patches
        self.dilate_px = dilate_px
        self.patch_size_px = patch_size_px
        self.input_size_px = input_size_px

    def candidates(
        self,
        image: np.ndarray,
        rng: np.random.Generator,
        object_mask: np.ndarray | None = None,
        table_rgb: tuple[int, int, int] | None = None,
    ) -> PatchSet:
        """Sample this decision's candidate patches (see patches.extract_patch_set)."""
        return extract_patch_set(
            image,
            rng,
            object_mask=object_mask,
            table_rgb=table_rgb,
            n_patches=self.n_patches,
            dilate_px=self.dilate_px,
            patch_size_px=self.patch_size_px,
            input_size_px=self.input_size_px,
        )

    def decide(
        self,
        candidates: PatchSet,
        rng: np.random.Generator,
        training: bool,
        episode: int = 0,
        z_m: float = 0.0,
    ) -> GraspChoice:
        """Score the candidates and choose the grasp to execute.

        Args:
            candidates: Patches from `candidates`; keep them to build the training record.
            rng: Source of randomness for exploration.
            training: True to explore per the schedule; False for the greedy test-time choice.
            episode: 0-based training episode, which sets epsilon; ignored at test time.
            z_m: Height of the plane the grasp point is back-projected onto, metres.

        Returns:
            The chosen grasp and the full score matrix.
        """
        scores = score_patches(self.model, candidates.patches)
        epsilon = self.schedule.epsilon(episode) if training else 0.0
        patch_index, angle_bin, explored = choose_from_scores(scores, epsilon, rng, self.schedule.top_k)
        return self.choice_at(candidates, patch_index, angle_bin, z_m, scores, explored)

    def choice_at(
        self,
        candidates: PatchSet,
        patch_index: int,
        angle_bin: int,
        z_m: float = 0.0,
        scores: np.ndarray | None = None,
        explored: bool = False,
    ) -> GraspChoice:
        """The grasp of one (patch, angle bin) of the candidates, whoever chose it.

        Args:
            candidates: The decision's patches.
            patch_index: Row of the chosen patch.
            angle_bin: The chosen angle bin, 0..17.
            z_m: Height of the plane the grasp point is back-projected onto, metres.
            scores: The score matrix the choice came from; None (a choice made without the
                network) records NaN scores.
            explored: Whether an exploratory draw made the choice.

        Raises:
            ValueError: If the patch or the bin is out of range.
        """
        if not 0 <= patch_index < len(candidates):
            raise ValueError(f"patch index must lie in [0, {len(candidates)}), got {patch_index}")
        if not 0 <= angle_bin < N_ANGLE_BINS:
            raise ValueError(f"angle bin must lie in [0, {N_ANGLE_BINS}), got {angle_bin}")
        if scores is None:
            scores = np.full((len(candidates), N_ANGLE_BINS), np.nan, dtype=np.float32)
        row, col = (int(v) for v in candidates.centres_rc[patch_index])
        x, y = patch_centre_to_table(self.camera, row, col, z_m)
        return GraspChoice(
            patch_index=int(patch_index),
            angle_bin=int(angle_bin),
            row=row,
            col=col,
            x=float(x),
            y=float(y),
            theta=bin_to_angle(int(angle_bin)),
            scores=scores,
            explored=explored,
        )
