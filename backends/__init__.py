"""Physics engines behind one small interface (backends.base.Backend).

Engines are imported on first use, so naming one does not load the other. PhysX comes with the
`physx` extra (SAPIEN 3, whose wheels exist for Linux x86_64, macOS 12+ and Windows only): where
it is not installed, BACKEND_NAMES holds the other two, "all" means them, and naming physx is
refused in one line that says how to install it.
"""

from __future__ import annotations

import importlib.util
from types import ModuleType

import objects  # noqa: F401 - first: importing it pins numpy's code path before numpy loads
from backends.base import Backend, BackendError
from backends.engines.settings import checked
from backends.world.scene import Scene

KNOWN_BACKENDS: tuple[str, ...] = ("mujoco", "pybullet", "physx")
# The Python package that provides each engine.
ENGINE_PACKAGES: dict[str, str] = {"mujoco": "mujoco", "pybullet": "pybullet", "physx": "sapien"}
PHYSX_MISSING = ("physx needs SAPIEN 3, which is not installed: pip install -e '.[physx]' (wheels for Linux x86_64, "
                 "macOS 12+ and Windows)")


def _installed(name: str) -> bool:
    return name != "physx" or importlib.util.find_spec(ENGINE_PACKAGES[name]) is not None


BACKEND_NAMES: tuple[str, ...] = tuple(name for name in KNOWN_BACKENDS if _installed(name))
"""The engines this installation can run, in the order runs and reports use."""


def check_backend(name: str, where: str = "", alternatives: str = "") -> None:
    """Refuse a name that is not an engine this installation runs.

    Raises:
        BackendError: Naming the engines there are (and `alternatives`), or how to install PhysX.
    """
    if name in BACKEND_NAMES:
        return
    if name in KNOWN_BACKENDS:
        raise BackendError(PHYSX_MISSING)
    raise BackendError(f"unknown backend {name!r}{where}; choose from {', '.join(BACKEND_NAMES)}{alternatives}")


def engine_module(name: str) -> ModuleType:
    """The named engine's module (imported on first use): its ENGINE class and SETTINGS dataclass.

    Raises:
        BackendError: If the name is not a known backend, or its engine is not installed.
    """
    check_backend(name)
    if name == "mujoco":
        from backends.engines import mujoco_engine as module
    elif name == "pybullet":
        from backends.engines import pybullet_engine as module
    elif name == "physx":
        from backends.engines import physx_engine as module
    return module


def make_backend(name: str, scene: Scene, overrides: dict | None = None) -> Backend:
    """Build `scene` in the named engine, with its converged default settings except `overrides`.

    Raises:
        BackendError: If the name is not a known backend, or an override is not a setting or not
            a value that setting takes (backends.engines.settings).
    """
    module = engine_module(name)
    return module.ENGINE(scene, _settings(module, name, overrides))


def engine_settings(name: str, overrides: dict | None = None) -> dict:
    """The named engine's settings (defaults except `overrides`) and version, for results files."""
    module = engine_module(name)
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
    check_backend(engine, " in --set")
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
    check_backend(value, alternatives=" or all")
    return (value,)


__all__ = [
    "BACKEND_NAMES", "ENGINE_PACKAGES", "KNOWN_BACKENDS", "Backend", "BackendError", "check_backend", "engine_settings",
    "make_backend", "parse_backends", "parse_setting",
]
