"""Seed derivation, in one place: every random stream and derived seed of a run comes from here.

A run has one seed. Each purpose within it (the bottle's training world states, the test
episode 7, the update after batch 2) gets its own stream, derived from the seed and the
purpose's name, so the streams are independent of each other and of the order in which the
run uses them: a candidate's outcome does not depend on what ran before it.
"""

from __future__ import annotations

import zlib

import numpy as np

SEED_STRIDE = 1_000_003
"""A prime: the seeds derived from run seeds s and s + 1 do not collide for any part below it."""


def _word(part: str | int) -> int:
    return part if isinstance(part, int) else zlib.crc32(part.encode())


def stream(seed: int, *purpose: str | int) -> np.random.Generator:
    """The generator for one purpose of one run, e.g. stream(0, "bottle", "train-world").

    Args:
        seed: The run's seed (>= 0).
        purpose: Names (hashed) and numbers (taken as they are) that say what the stream is for.
    """
    return np.random.default_rng([seed, *(_word(part) for part in purpose)])


def derived_seed(seed: int, part: str | int) -> int:
    """An integer seed (below 2**32) for one part of a run, for APIs that take an integer.

    `part` is a number (the k-th update of a network) or a name (an object's candidate draw; a
    name counts as the polynomial sum of its characters' codes, base 31).
    """
    offset = part if isinstance(part, int) else sum(ord(c) * 31**i for i, c in enumerate(part))
    return (seed * SEED_STRIDE + offset) % 2**32
