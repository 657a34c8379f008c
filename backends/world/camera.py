"""The top-down camera, defined once: every engine renders through the same intrinsics and pose.

Image convention: the camera looks straight down (-z) from `height_m` above the table point
`(centre_x, centre_y)`. Image columns run along world +x and image rows along world -y, so a
picture reads like a map with +y up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TopDownCamera:
    """A pinhole camera looking straight down at the table.

    Attributes:
        centre_x: World x of the table point under the optical axis, metres.
        centre_y: World y of that point, metres.
        height_m: Height of the optical centre above the table top, metres.
        fovy_deg: Vertical (and horizontal: images are square) field of view, degrees.
        size_px: Width and height of the image, pixels.
        near_m: Near clip distance, metres.
        far_m: Far clip distance, metres.
    """

    centre_x: float = 0.0
    centre_y: float = 0.0
    height_m: float = 0.55
    fovy_deg: float = 30.0
    size_px: int = 224
    near_m: float = 0.05
    far_m: float = 2.0

    @property
    def eye(self) -> np.ndarray:
        return np.array([self.centre_x, self.centre_y, self.height_m])

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (the same on both axes)."""
        return 0.5 * self.size_px / math.tan(math.radians(self.fovy_deg) / 2.0)

    def metres_per_px(self, z: float = 0.0) -> float:
        """Size of one pixel on the plane at height z."""
        return (self.height_m - z) / self.focal_px

    def table_to_pixel(self, x: float, y: float, z: float = 0.0) -> tuple[float, float]:
        """Project a world point to continuous pixel coordinates (column u, row v)."""
        depth = self.height_m - z
        u = self.size_px / 2.0 + self.focal_px * (x - self.centre_x) / depth
        v = self.size_px / 2.0 - self.focal_px * (y - self.centre_y) / depth
        return u, v

    def pixel_to_table(self, u: float, v: float, z: float = 0.0) -> tuple[float, float]:
        """Back-project pixel coordinates (column u, row v) onto the plane at height z."""
        depth = self.height_m - z
        x = self.centre_x + (u - self.size_px / 2.0) * depth / self.focal_px
        y = self.centre_y - (v - self.size_px / 2.0) * depth / self.focal_px
        return x, y
