"""Engine settings: each field of an engine's settings dataclass says what values it takes, and
`checked` refuses anything else, in one line, before an engine or a file is made.

A field's metadata holds a `Limits`: a numeric range (either end open or closed) or a set of
choices. The field's type says the rest: a float takes any finite number, an int a whole
number (one of its choices, if it has any), a bool true/false (or 1/0), a str one of its choices.

Every number an engine's physics uses is a field of that engine's settings dataclass, documented
in the class's "Attributes:" section (what it is, and why that value); the facts every engine
shares are the scene's (backends/world/scene.py). docs/engine-settings.md is generated from both
(backends/engines/settings_table.py), and tests/test_engine_settings.py fails if it is stale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from backends.base import BackendError

# An engine's physics step must fit in the protocol's control interval (Timing.control_dt_s),
# which sends one joint target per interval; a longer step would skip targets.
MAX_TIMESTEP_S = 0.02

# The shortest step a run may take, from the protocol's cost: an episode simulates about 10 s (a
# grasp and six pushes), so a 10 us step is a million steps an episode, 30 s to a few minutes of
# one core in these engines: a fine reference for a convergence check (the references used
# have been 0.25-1 ms), and no longer a run that cannot end. A step of 1e-9 s would be 10^10.
MIN_TIMESTEP_S = 1e-5

_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


@dataclass(frozen=True)
class Limits:
    """The values a setting takes.

    Attributes:
        low: Smallest value (None: no bound); excluded when low_open.
        high: Largest value (None: no bound); excluded when high_open.
        choices: For a text setting, the values it takes; for a whole-number setting, the
            numbers it takes (MuJoCo's condim: 1, 3, 4 or 6).
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str | int, ...] = ()

    def describe(self) -> str:
        if self.choices:
            return "one of " + ", ".join(str(choice) for choice in self.choices)
        if self.low is not None and self.high is not None:
            return f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}{')' if self.high_open else ']'}"
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {self.low:g}"
        if self.high is not None:
            return f"{'<' if self.high_open else '<='} {self.high:g}"
        return "finite"

    def admits(self, value: float) -> bool:
        if self.choices and value not in self.choices:
            return False
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            return False
        return not (self.high is not None and (value > self.high or (self.high_open and value == self.high)))


def setting(default: Any, limits: Limits = Limits()) -> Any:
    """A settings dataclass field with its limits."""
    return field(default=default, metadata={"limits": limits})


def timestep(default: float) -> Any:
    """A physics step: at least MIN_TIMESTEP_S, and at most the protocol's control interval."""
    return setting(default, Limits(MIN_TIMESTEP_S, MAX_TIMESTEP_S))


def checked(engine: str, defaults: Any, overrides: dict | None) -> Any:
    """The engine's settings: `defaults` with `overrides`, each checked for name, type and range.

    Raises:
        BackendError: Naming the first override that is not a setting or not a value it takes.
    """
    by_name = {f.name: f for f in fields(defaults)}
    values = {}
    for key, value in (overrides or {}).items():
        if key not in by_name:
            raise BackendError(f"{engine} has no setting {key!r}; choose from {', '.join(by_name)}")
        kind = type(getattr(defaults, key))
        limits = by_name[key].metadata.get("limits", Limits())
        values[key] = _value(f"{engine}.{key}", kind, limits, value)
    return replace(defaults, **values)


def _value(name: str, kind: type, limits: Limits, value: Any) -> Any:
    if kind is bool:
        text = str(value).strip().lower()
        if isinstance(value, bool) or text in _TRUE + _FALSE:
            return value if isinstance(value, bool) else text in _TRUE
        raise BackendError(f"setting {name} is a flag: true or false, got {value!r}")
    if kind is str:
        if limits.choices and value not in limits.choices:
            raise BackendError(f"setting {name} must be {limits.describe()}, got {value!r}")
        return str(value)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise BackendError(f"setting {name} must be a number {limits.describe()}, got {value!r}")
    if kind is int:
        if isinstance(value, float) and not value.is_integer():
            raise BackendError(f"setting {name} must be a whole number {limits.describe()}, got {value!r}")
        value = int(value)
    elif not math.isfinite(value):
        raise BackendError(f"setting {name} must be a finite number {limits.describe()}, got {value!r}")
    if not limits.admits(value):
        raise BackendError(f"setting {name} must be {limits.describe()}, got {value!r}")
    return kind(value)
