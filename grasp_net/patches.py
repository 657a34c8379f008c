"""Grasp candidates: patch centres sampled near the object, the patches cropped around them, and
the 18 angle bins of the grasp (Pinto & Gupta 2016; defined once in backends.planning.angle_bins,
shared with the planner's candidates, and re-exported here).

Pixel convention: a centre is an integer pixel (row, col); its continuous image coordinates are
(u, v) = (col + 0.5, row + 0.5), the centre of that pixel, in the convention of
`backends.world.camera.TopDownCamera` (the optical axis crosses u = v = size_px / 2, a pixel corner).

Angle convention (backends.planning.angle_bins): a grasp angle is the direction of the gripper's
closing axis in the world frame, measured from +x towards +y, in [0, pi) because a parallel gripper
is symmetric under a half turn. The image rows run along world -y, so in the picture that angle
turns counter-clockwise from the column axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy import ndimage

from backends.planning.angle_bins import (  # noqa: F401 - the action space, re-exported for grasp_net's users
    ANGLE_BIN_WIDTH_RAD,
    N_ANGLE_BINS,
    AngleBinError,
    angle_to_bin,
    bin_to_angle,
)
from backends.world.camera import TopDownCamera
from objects.support.errors import HagbenchError

N_PATCHES = 128
"""N_g: candidate grasp points per decision (study)."""

PATCH_SIZE_PX = 64
"""Side of a cropped patch in image pixels: about 8.4 cm on the table with the default camera
(0.55 m high, 30 degree field of view, 224 px), room for the object around the fingers."""

NET_INPUT_PX = 32
"""Side of a patch once resized for the network; chosen so a 128-patch decision stays within
50 ms on one CPU core (see grasp_net.model.time_decision)."""

DILATE_PX = 6
"""How far outside the object's silhouette a grasp centre may fall, pixels (about 8 mm): a
centre just off the rim can still close on the object."""


class GraspNetError(HagbenchError):
    """Base class of the errors raised by grasp_net."""


class PatchError(GraspNetError, ValueError):
    """An image, mask or centre that cannot be turned into patches."""


@dataclass(frozen=True)
class PatchSet:
    """The candidate grasps of one decision.

    Attributes:
        centres_rc: (N, 2) int64 array of patch centres as (row, col) image pixels.
        patches: (N, 3, S, S) float32 tensor, values in [0, 1], S the network input size.
    """

    centres_rc: np.ndarray
    patches: torch.Tensor

    def __len__(self) -> int:
        return int(self.centres_rc.shape[0])


def _check_image(image: np.ndarray) -> None:
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise PatchError(
            f"image must be an (H, W, 3) uint8 RGB array, got shape {image.shape} dtype {image.dtype}"
        )


def estimate_table_rgb(image: np.ndarray) -> tuple[int, int, int]:
    """Guess the table colour as the per-channel median of the image border.

    The camera is centred over the table and objects sit near the middle, so the border is
    mostly bare table; the median ignores the few object pixels that reach it.

    Args:
        image: (H, W, 3) uint8 RGB image.

    Returns:
        The table colour as (r, g, b).

    Raises:
        PatchError: If `image` is not an (H, W, 3) uint8 array.
    """
    _check_image(image)
    border = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]], axis=0)
    r, g, b = np.median(border, axis=0)
    return int(r), int(g), int(b)


def object_mask_from_image(
    image: np.ndarray, table_rgb: tuple[int, int, int], tolerance: int = 30
) -> np.ndarray:
    """Mark the pixels that differ from the table colour.

    Args:
        image: (H, W, 3) uint8 RGB image.
        table_rgb: The table's colour as (r, g, b), 0..255.
        tolerance: Largest per-channel difference still counted as table; it absorbs shading.

    Returns:
        (H, W) bool mask, True on object pixels.

    Raises:
        PatchError: If `image` is not an (H, W, 3) uint8 array or `tolerance` is negative.
    """
    _check_image(image)
    if tolerance < 0:
        raise PatchError(f"tolerance must be >= 0, got {tolerance}")
    difference = np.abs(image.astype(np.int16) - np.asarray(table_rgb, dtype=np.int16))
    return difference.max(axis=2) > tolerance


def dilate_mask(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """Grow a mask by a disc: True where an original True pixel lies within `radius_px`.

    Args:
        mask: (H, W) bool mask.
        radius_px: Dilation radius in pixels, >= 0.

    Returns:
        (H, W) bool mask; all False if `mask` is all False.
    """
    if not mask.any():
        return np.zeros_like(mask, dtype=bool)
    return ndimage.distance_transform_edt(~mask) <= radius_px


def sample_patch_centres(
    mask: np.ndarray | None,
    image_shape: tuple[int, int],
    rng: np.random.Generator,
    n_patches: int = N_PATCHES,
    dilate_px: float = DILATE_PX,
) -> np.ndarray:
    """Draw candidate grasp centres uniformly over the dilated object mask.

    Centres are distinct while the dilated mask has enough pixels, repeated otherwise. With no
    mask, or an empty one (the object left the view), they are drawn uniformly over the image so
    that a decision can still be made.

    Args:
        mask: (H, W) bool object mask, or None for no restriction.
        image_shape: (H, W) of the image the centres index.
        rng: Source of randomness.
        n_patches: How many centres to draw.
        dilate_px: Dilation radius applied to `mask`, pixels.

    Returns:
        (n_patches, 2) int64 array of (row, col) pixels.

    Raises:
        PatchError: If `mask` does not have shape `image_shape` or `n_patches` < 1.
    """
    if n_patches < 1:
        raise PatchError(f"n_patches must be >= 1, got {n_patches}")
    height, width = image_shape
    if mask is not None and mask.shape != (height, width):
        raise PatchError(f"object mask has shape {mask.shape}, the image is {(height, width)}")
    allowed = None if mask is None else dilate_mask(mask.astype(bool), dilate_px)
    if allowed is None or not allowed.any():
        allowed = np.ones((height, width), dtype=bool)
    flat = np.flatnonzero(allowed)
    chosen = rng.choice(flat, size=n_patches, replace=flat.size < n_patches)
    rows, cols = np.divmod(chosen, width)
    return np.stack([rows, cols], axis=1).astype(np.int64)


def crop_patches(
    image: np.ndarray,
    centres_rc: np.ndarray,
    patch_size_px: int = PATCH_SIZE_PX,
    input_size_px: int = NET_INPUT_PX,
) -> torch.Tensor:
    """Cut square patches around pixel centres and resize them for the network.

    The centre pixel sits at offset patch_size_px // 2 in each patch. Beyond the image border the
    edge pixels are repeated: they are table, which a black border would not be.

    Args:
        image: (H, W, 3) uint8 RGB image.
        centres_rc: (N, 2) integer array of (row, col) pixels inside the image.
        patch_size_px: Side of a patch in image pixels.
        input_size_px: Side of a patch after resizing.

    Returns:
        (N, 3, input_size_px, input_size_px) float32 tensor, values in [0, 1].

    Raises:
        PatchError: If the image is malformed or a centre lies outside it.
    """
    _check_image(image)
    centres = np.asarray(centres_rc)
    if centres.ndim != 2 or centres.shape[1] != 2:
        raise PatchError(f"centres must be an (N, 2) array of (row, col), got shape {centres.shape}")
    height, width = image.shape[:2]
    rows, cols = centres[:, 0].astype(np.int64), centres[:, 1].astype(np.int64)
    if rows.min(initial=0) < 0 or cols.min(initial=0) < 0 or (rows >= height).any() or (cols >= width).any():
        raise PatchError(f"patch centres must lie inside the {height}x{width} image")
    half = patch_size_px // 2
    padded = np.pad(image, ((half, patch_size_px - half), (half, patch_size_px - half), (0, 0)), mode="edge")
    # In the padded image the patch centred on (r, c) starts at (r, c).
    if patch_size_px % input_size_px == 0:
        # Shrinking by a whole factor k is a k x k box mean sampled every k pixels: box-filter the
        # image once and slice, several times cheaper than resizing 128 overlapping crops.
        k = patch_size_px // input_size_px
        integral = np.zeros((padded.shape[0] + 1, padded.shape[1] + 1, 3), dtype=np.int64)
        integral[1:, 1:] = padded.cumsum(axis=0, dtype=np.int64).cumsum(axis=1)
        box_sum = integral[k:, k:] - integral[:-k, k:] - integral[k:, :-k] + integral[:-k, :-k]
        box_mean = box_sum.astype(np.float32) / np.float32(k * k * 255)
        crops = np.stack(
            [
                box_mean[r : r + patch_size_px : k, c : c + patch_size_px : k]
                for r, c in zip(rows, cols, strict=True)
            ]
        )
        # (N, S, S, 3) viewed as (N, 3, S, S): channels-last memory, which the network wants.
        return torch.from_numpy(crops).permute(0, 3, 1, 2)
    crops = np.stack(
        [padded[r : r + patch_size_px, c : c + patch_size_px] for r, c in zip(rows, cols, strict=True)]
    )
    batch = torch.from_numpy(crops).permute(0, 3, 1, 2).float().div_(255.0).contiguous()
    # Area averaging rather than nearest: a shrunk patch keeps thin edges as grey lines.
    return F.interpolate(batch, size=(input_size_px, input_size_px), mode="area")


def extract_patch_set(
    image: np.ndarray,
    rng: np.random.Generator,
    object_mask: np.ndarray | None = None,
    table_rgb: tuple[int, int, int] | None = None,
    tolerance: int = 30,
    n_patches: int = N_PATCHES,
    dilate_px: float = DILATE_PX,
    patch_size_px: int = PATCH_SIZE_PX,
    input_size_px: int = NET_INPUT_PX,
) -> PatchSet:
    """Sample the candidate grasps of one decision and crop their patches.

    Args:
        image: (H, W, 3) uint8 top-down RGB image.
        rng: Source of randomness for the centres.
        object_mask: (H, W) bool mask of the object's pixels; if None it is derived from the image
            by difference from `table_rgb`.
        table_rgb: Table colour used when `object_mask` is None; estimated from the image border
            when also None.
        tolerance: Per-channel colour tolerance for the derived mask.
        n_patches: Number of candidates, N_g.
        dilate_px: How far outside the mask a centre may fall, pixels.
        patch_size_px: Side of a patch in image pixels.
        input_size_px: Side of a patch after resizing.

    Returns:
        The centres and their patches.

    Raises:
        PatchError: If the image or mask is malformed.
    """
    _check_image(image)
    if object_mask is None:
        colour = estimate_table_rgb(image) if table_rgb is None else table_rgb
        object_mask = object_mask_from_image(image, colour, tolerance)
    centres = sample_patch_centres(object_mask, image.shape[:2], rng, n_patches, dilate_px)
    return PatchSet(centres, crop_patches(image, centres, patch_size_px, input_size_px))


def patch_centre_to_table(camera: TopDownCamera, row: int, col: int, z_m: float = 0.0) -> tuple[float, float]:
    """World (x, y) under a patch centre pixel, on the plane at height `z_m`.

    Args:
        camera: The camera that took the image.
        row: Pixel row of the centre.
        col: Pixel column of the centre.
        z_m: Height of the plane to back-project onto, metres above the table.

    Returns:
        (x, y) in metres.
    """
    return camera.pixel_to_table(col + 0.5, row + 0.5, z_m)


def table_to_patch_centre(camera: TopDownCamera, x: float, y: float, z_m: float = 0.0) -> tuple[int, int]:
    """The pixel (row, col) whose area contains the projection of world point (x, y, z_m).

    Args:
        camera: The camera that took the image.
        x: World x, metres.
        y: World y, metres.
        z_m: Height of the point above the table, metres.

    Returns:
        (row, col); may lie outside the image if the point is out of view.
    """
    u, v = camera.table_to_pixel(x, y, z_m)
    return math.floor(v), math.floor(u)


def patch_around(
    image: np.ndarray,
    camera: TopDownCamera,
    x: float,
    y: float,
    patch_size_px: int = PATCH_SIZE_PX,
    input_size_px: int = NET_INPUT_PX,
) -> torch.Tensor:
    """The network patch centred on a table point, e.g. the executed grasp for the adversary.

    Args:
        image: (H, W, 3) uint8 RGB image.
        camera: The camera that took it.
        x: World x of the point, metres.
        y: World y of the point, metres.
        patch_size_px: Side of the patch in image pixels.
        input_size_px: Side after resizing.

    Returns:
        (3, input_size_px, input_size_px) float32 tensor, values in [0, 1].

    Raises:
        PatchError: If the point projects outside the image.
    """
    row, col = table_to_patch_centre(camera, x, y)
    return crop_patches(image, np.array([[row, col]]), patch_size_px, input_size_px)[0]
