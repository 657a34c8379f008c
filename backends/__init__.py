"""Physics engines behind one small interface (backends.base.Backend).

Engines are imported on first use, so naming one does not load the other.
"""

from __future__ import annotations

from types import ModuleType

from backends.base import Backend, BackendError
from backends.scene import Scene
from backends.settings import checked

BACKEND_NAMES: tuple[str, ...] = ("mujoco", "pybullet", "physx")


def _engine_module(name: str) -> ModuleType:
    if name == "mujoco":
        from backends import mujoco_engine as module
    elif name == "pybullet":
        from backends import pybullet_engine as module
    elif name == "physx":
        from backends import physx_engine as module
    else:
        raise BackendError(f"unknown backend {name!r}; choose from {', '.join(BACKEND_NAMES)}")
    return module


def make_backend(name: str, scene: Scene, overrides: dict | None = None) -> Backend:
    """Build `scene` in the named engine, with its converged default settings except `overrides`.

    Raises:
        BackendError: If the name is not a known backend, or an override is not a setting or not
            a value that setting takes (backends.settings).
    """
    module = _engine_module(name)
    return module.ENGINE(scene, _settings(module, name, overrides))


def engine_settings(name: str, overrides: dict | None = None) -> dict:
    """The named engine's settings (defaults except `overrides`) and version, for results files."""
    module = _engine_module(name)
    return module.describe_settings(_settings(module, name, overrides))


def _settings(module: ModuleType, name: str, overrides: dict | None):
    return checked(name, module.SETTINGS(), overrides)


def parse_setting(text: str) -> tuple[str, str, float | int | str]:
    """Parse ENGINE.KEY=VALUE (for --set), the value as an int, a float or a string.

    Raises:
        BackendError: If the text is not of that form or names an unknown engine.
    """
    head, sep, raw = text.partition("=")
    engine, dot, key = head.partition(".")
    if not (sep and dot and key):
        raise BackendError(f"--set takes ENGINE.KEY=VALUE, for example mujoco.timestep_s=0.001; got {text!r}")
    if engine not in BACKEND_NAMES:
        raise BackendError(f"unknown backend {engine!r} in --set; choose from {', '.join(BACKEND_NAMES)}")
    for convert in (int, float):
        try:
            return engine, key, convert(raw)
        except ValueError:
            continue
    return engine, key, raw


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


__all__ = [
    "BACKEND_NAMES", "Backend", "BackendError", "engine_settings", "make_backend", "parse_backends", "parse_setting",
]
