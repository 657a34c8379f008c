"""The grasp angle's action space: 18 bins of 10 degrees over [0, pi) (the study, after Pinto &
Gupta 2016), one definition for the planner's candidates and the grasp network's outputs.

Angle convention: a grasp angle is the direction of the gripper's closing axis in the world frame,
measured from +x towards +y, in [0, pi) because a parallel gripper is symmetric under a half turn.
Bin k covers [10k, 10k + 10) degrees; the angle executed for it is its centre, 5 + 10k degrees.
"""

from __future__ import annotations

import math

import numpy as np

from objects.support.errors import HagbenchError

N_ANGLE_BINS = 18
"""N_a: grasp angle bins over 180 degrees, 10 degrees each (study, after Pinto & Gupta 2016)."""

ANGLE_BIN_WIDTH_RAD = math.pi / N_ANGLE_BINS


class AngleBinError(HagbenchError, ValueError):
    """An angle bin outside 0..17, or an angle that is not a finite number."""


def angle_to_bin(theta_rad: float) -> int:
    """The angle bin of a grasp angle: bin k covers [10k, 10k + 10) degrees.

    Args:
        theta_rad: Grasp angle in radians; any finite value, taken modulo pi (the gripper is
            symmetric under a half turn).

    Returns:
        The bin index in 0..17.

    Raises:
        AngleBinError: If `theta_rad` is NaN or infinite.
    """
    theta = float(theta_rad)
    if not math.isfinite(theta):
        raise AngleBinError(f"grasp angle must be a finite number of radians, got {theta_rad!r}")
    wrapped = theta % math.pi
    # Rounding can put an angle just below pi into bin 18; it belongs to the last bin.
    return min(int(wrapped // ANGLE_BIN_WIDTH_RAD), N_ANGLE_BINS - 1)


def bin_to_angle(angle_bin: int) -> float:
    """The grasp angle executed for a bin: the bin's centre, 5 + 10k degrees.

    Args:
        angle_bin: Bin index, an integer in 0..17.

    Returns:
        The angle in radians, in [0, pi).

    Raises:
        AngleBinError: If `angle_bin` is not an integer in 0..17.
    """
    if isinstance(angle_bin, bool) or not isinstance(angle_bin, (int, np.integer)):
        raise AngleBinError(f"angle bin must be an integer in 0..{N_ANGLE_BINS - 1}, got {angle_bin!r}")
    if not 0 <= angle_bin < N_ANGLE_BINS:
        raise AngleBinError(f"angle bin {angle_bin} is outside the valid range 0..{N_ANGLE_BINS - 1}")
    # Rounded as (k + 0.5) * pi / 18, the protocol suite's candidates' angle since the first run:
    # the regression baseline, the calibrations and every protocol run were made at these floats.
    # (k + 0.5) * (pi / 18), which the grasp network once used, is one ulp away in 7 of the 18
    # bins, and an ulp moves a borderline PyBullet push.
    return (int(angle_bin) + 0.5) * math.pi / N_ANGLE_BINS
