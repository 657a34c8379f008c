"""CoACD convex decomposition with an on-disk cache keyed by the mesh's content, the parameters and
the manifold preprocessing mode.

A cache entry is one `.npz` file holding every hull's vertices and faces. A second load of the
same mesh with the same parameters reads it instead of running CoACD; an entry that cannot be
read back is rebuilt. Files are written atomically, so parallel workers never see half a file.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

import numpy as np
import trimesh

from objects.support.errors import ObjectError
from objects.support.files import cache_dir, write_with
from objects.support.processes import worker_pool

log = logging.getLogger(__name__)

PreprocessMode = Literal["auto", "on", "off"]
"""CoACD's manifold pre-pass, which remeshes the input on a voxel grid of `preprocess_resolution`
cells into a closed manifold (closing holes narrower than a cell): "auto" runs it only on a mesh that
CoACD finds non-manifold, "on" always, "off" never."""


@dataclass(frozen=True)
class CoacdParams:
    """The CoACD settings that shape the result; all of them are part of the cache key.

    Attributes:
        threshold: Concavity threshold; lower gives more, tighter parts.
        max_convex_hull: Upper bound on the number of parts (-1: no bound).
        preprocess_resolution: Voxel resolution of the manifold pre-pass.
        seed: CoACD's random seed, fixed so that decompositions are reproducible.
    """

    threshold: float = 0.05
    max_convex_hull: int = 12
    preprocess_resolution: int = 50
    seed: int = 0


@dataclass(frozen=True)
class Decomposition:
    """Convex parts of one mesh, in the mesh's frame, and whether they came from the cache."""

    parts: tuple[trimesh.Trimesh, ...]
    cache_path: Path
    from_cache: bool


def cache_key(mesh: trimesh.Trimesh, params: CoacdParams, preprocess_mode: PreprocessMode = "auto") -> str:
    """A content hash of the mesh geometry, the CoACD parameters and the preprocessing mode."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    digest.update(repr(params).encode())
    # "auto" was the only mode before the mode was chosen per mesh; leaving it out of the hash keeps
    # the entries written then (the study objects', every watertight mesh's) valid.
    if preprocess_mode != "auto":
        digest.update(f"preprocess_mode={preprocess_mode}".encode())
    return digest.hexdigest()[:32]


def decompose(
    mesh: trimesh.Trimesh, params: CoacdParams = CoacdParams(), preprocess_mode: PreprocessMode = "auto",
    echo: Callable[[str], None] | None = None, label: str = "a mesh",
) -> Decomposition:
    """Split a mesh into convex parts, reading and filling the cache.

    Args:
        mesh: A watertight mesh, or one that the manifold pre-pass is to close ("on").
        params: CoACD's settings.
        preprocess_mode: Whether CoACD remeshes the input into a closed manifold first.
        echo: Told, on a cache miss, that CoACD is about to run on `label` (it can take minutes).
        label: What the mesh is, for `echo`.

    Returns:
        The parts (none if CoACD found no solid in the mesh; such a result is not cached).

    Raises:
        ObjectError: If CoACD crashes on the mesh.
        ValueError: If `preprocess_mode` is not one of `PreprocessMode` (CoACD would take it as "auto").
    """
    if preprocess_mode not in get_args(PreprocessMode):
        raise ValueError(f"preprocess_mode must be one of {get_args(PreprocessMode)}, got {preprocess_mode!r}")
    path = cache_dir() / "coacd" / f"{cache_key(mesh, params, preprocess_mode)}.npz"
    parts = _read_entry(path)
    if parts is not None:
        return Decomposition(parts, path, from_cache=True)
    if echo is not None:
        echo(f"building the convex parts of {label} with CoACD (once: they are cached in {path.parent})")
    parts = _run_coacd_isolated(mesh, params, preprocess_mode)
    if parts:
        _write_entry(path, parts)
    return Decomposition(parts, path, from_cache=False)


def _run_coacd_isolated(
    mesh: trimesh.Trimesh, params: CoacdParams, preprocess_mode: PreprocessMode
) -> tuple[trimesh.Trimesh, ...]:
    """Run CoACD in a child process: on some meshes it aborts the whole process (a C++
    logic_error), which must become a clear error about the mesh, not a dead benchmark."""
    with worker_pool(1) as pool:
        try:
            hulls = pool.submit(
                _run_coacd, np.asarray(mesh.vertices), np.asarray(mesh.faces), params, preprocess_mode
            ).result()
        except BrokenProcessPool:
            raise ObjectError("CoACD crashed on this mesh; repair or simplify it and try again") from None
    return tuple(trimesh.Trimesh(v, f) for v, f in hulls)


def _run_coacd(
    vertices: np.ndarray, faces: np.ndarray, params: CoacdParams, preprocess_mode: PreprocessMode
) -> list[tuple[np.ndarray, np.ndarray]]:
    import coacd

    coacd.set_log_level("error")
    result = coacd.run_coacd(
        coacd.Mesh(vertices, faces),
        threshold=params.threshold,
        max_convex_hull=params.max_convex_hull,
        preprocess_mode=preprocess_mode,
        preprocess_resolution=params.preprocess_resolution,
        seed=params.seed,
    )
    # CoACD returns hulls; take trimesh's hull of each so every part is a clean convex solid.
    hulls = [trimesh.Trimesh(np.asarray(v), np.asarray(f)).convex_hull for v, f in result]
    return [(np.asarray(h.vertices), np.asarray(h.faces)) for h in hulls if h.volume > 0.0]


def _read_entry(path: Path) -> tuple[trimesh.Trimesh, ...] | None:
    if not path.exists():
        return None
    try:
        with np.load(path) as data:
            count = int(data["count"])
            parts = tuple(
                trimesh.Trimesh(data[f"v{i}"], data[f"f{i}"], process=False) for i in range(count)
            )
        if count == 0 or any(not p.is_volume for p in parts):
            raise ValueError("a part is not a closed solid")
        return parts
    except Exception as exc:  # noqa: BLE001 - any unreadable entry is rebuilt, not fatal
        log.warning("rebuilding corrupt CoACD cache entry %s (%s)", path, exc)
        return None


def _write_entry(path: Path, parts: tuple[trimesh.Trimesh, ...]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {"count": np.array(len(parts))}
    for i, part in enumerate(parts):
        arrays[f"v{i}"] = np.asarray(part.vertices)
        arrays[f"f{i}"] = np.asarray(part.faces)
    write_with(path, lambda handle: np.savez(handle, **arrays))
