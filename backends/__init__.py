"""Physics engines behind one small interface (backends.base.Backend).

Engines are imported on first use, so naming one does not load the other.
"""

from __future__ import annotations

from types import ModuleType

from backends.base import Backend, BackendError
from backends.scene import Scene

BACKEND_NAMES: tuple[str, ...] = ("mujoco", "pybullet")


def _engine_module(name: str) -> ModuleType:
    if name == "mujoco":
        from backends import mujoco_engine as module
    elif name == "pybullet":
        from backends import pybullet_engine as module
    else:
        raise BackendError(f"unknown backend {name!r}; choose from {', '.join(BACKEND_NAMES)}")
    return module


def make_backend(name: str, scene: Scene) -> Backend:
    """Build `scene` in the named engine with its converged default settings.

    Raises:
        BackendError: If the name is not a known backend.
    """
    return _engine_module(name).ENGINE(scene)


def engine_settings(name: str) -> dict:
    """The named engine's default settings and version, as results files record them."""
    return _engine_module(name).describe_settings()


def parse_backends(value: str) -> tuple[str, ...]:
    """Parse a --backend value: one name, or "all".

    Raises:
        BackendError: If the value names no known backend.
    """
    if value == "all":
        return BACKEND_NAMES
    if value not in BACKEND_NAMES:
        raise BackendError(f"unknown backend {value!r}; choose from {', '.join(BACKEND_NAMES)} or all")
    return (value,)


__all__ = ["BACKEND_NAMES", "Backend", "BackendError", "engine_settings", "make_backend", "parse_backends"]
