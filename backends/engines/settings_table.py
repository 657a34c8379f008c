"""The engine-settings page, docs/engine-settings.md, generated from the code it describes.

Each engine's section is its settings dataclass (backends/engines/*_engine.py): every field,
its default, the unit its name gives, the values `--set` takes (backends.engines.settings) and
the first sentence of its entry in the class's "Attributes:" section. The last section is the
physical facts every engine shares, from backends/world/scene.py. A field without an entry, or
an entry without a field, is an error, so the page cannot leave a setting out.

    python -m backends.engines.settings_table --write   # regenerate the page
    python -m backends.engines.settings_table           # say whether it is current (exit 1 if not)

PhysX's module needs SAPIEN; where it is not installed, its section is left out of the text
(render() says so) and the page is not written.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import inspect
import re
import sys
from dataclasses import MISSING, fields
from pathlib import Path
from types import ModuleType, SimpleNamespace

from backends.engines.settings import Limits
from backends.world import scene as scene_module
from backends.world.robot import ROBOTS, get_robot

PAGE = Path(__file__).resolve().parents[2] / "docs" / "engine-settings.md"
COMMAND = "python -m backends.engines.settings_table --write"

# (--set prefix, title, module, the Python package the module needs)
ENGINES: tuple[tuple[str, str, str, str], ...] = (
    ("mujoco", "MuJoCo", "backends.engines.mujoco_engine", "mujoco"),
    ("pybullet", "PyBullet", "backends.engines.pybullet_engine", "pybullet"),
    ("physx", "PhysX (SAPIEN 3)", "backends.engines.physx_engine", "sapien"),
)
SCENE_HEADING = "## Shared by every engine: the scene"

# Units by the end of a setting's name, longest first.
_UNITS = (("_n_s_per_m", "N s/m"), ("_n_per_m", "N/m"), ("_rad_s", "rad/s"), ("_m_s", "m/s"), ("_s", "s"),
          ("_m", "m"), ("_n", "N"))
_ENTRY = re.compile(r"^ {4}(\w+): (.*)$")


class SettingsDocError(ValueError):
    """A settings field without its documentation, or documentation of no field."""


def attribute_docs(cls: type) -> dict[str, str]:
    """The entries of a class docstring's "Attributes:" section, by name, each on one line."""
    lines = (inspect.getdoc(cls) or "").splitlines()
    if "Attributes:" not in lines:
        return {}
    docs: dict[str, list[str]] = {}
    name = None
    for line in lines[lines.index("Attributes:") + 1 :]:
        if not line.strip():
            continue
        if not line.startswith(" "):
            break
        entry = _ENTRY.match(line)
        if entry:
            name = entry.group(1)
            docs[name] = [entry.group(2).strip()]
        elif name is not None and line.startswith(" " * 8):
            docs[name].append(line.strip())
        else:
            raise SettingsDocError(f"{cls.__name__}'s Attributes section has a line it cannot read: {line!r}")
    return {key: " ".join(parts) for key, parts in docs.items()}


def first_sentence(text: str) -> str:
    """Up to and including the first full stop that ends a sentence (one followed by a space or the end)."""
    text = " ".join(text.split())
    match = re.match(r"(.*?[.!?])(?:\s|$)", text)
    return (match.group(1) if match else text).strip()


def unit(name: str) -> str:
    """The unit a name ends in (timestep_s: s), or "" if it names none."""
    return next((symbol for suffix, symbol in _UNITS if name.endswith(suffix)), "")


def value_text(value: object) -> str:
    """A value as the page shows it: floats exactly (Python's shortest repr), flags as --set takes them."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float | int):
        return repr(value)
    if isinstance(value, tuple):
        return "(" + ", ".join(value_text(v) for v in value) + ")"
    return str(value)


def _takes(kind: type, limits: Limits) -> str:
    return "true or false" if kind is bool else limits.describe()


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return lines + ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]


def settings_rows(cls: type) -> list[tuple[str, str, str, str, str]]:
    """(name, default, unit, values taken, first sentence) for every field of a settings dataclass.

    Raises:
        SettingsDocError: If a field has no entry in the class's Attributes section, or an entry
            names no field.
    """
    docs = attribute_docs(cls)
    defaults = cls()
    names = [f.name for f in fields(cls)]
    missing = [name for name in names if name not in docs]
    extra = [name for name in docs if name not in names]
    if missing or extra:
        raise SettingsDocError(f"{cls.__name__}: fields without an Attributes entry: {missing or 'none'}; "
                               f"entries without a field: {extra or 'none'}")
    rows = []
    for f in fields(cls):
        value = getattr(defaults, f.name)
        limits = f.metadata.get("limits", Limits())
        rows.append((f"`{f.name}`", f"`{value_text(value)}`", unit(f.name), _takes(type(value), limits),
                     first_sentence(docs[f.name])))
    return rows


def module_attribute_doc(module: ModuleType, name: str) -> str:
    """The docstring written right after a module-level assignment `name = ...`."""
    body = ast.parse(inspect.getsource(module)).body
    for statement, following in zip(body, body[1:], strict=False):
        targets = statement.targets if isinstance(statement, ast.Assign) else []
        if any(isinstance(t, ast.Name) and t.id == name for t in targets) and isinstance(following, ast.Expr) \
                and isinstance(following.value, ast.Constant) and isinstance(following.value.value, str):
            return inspect.cleandoc(following.value.value)
    raise SettingsDocError(f"{module.__name__}.{name} has no docstring after its assignment")


def scene_rows() -> list[tuple[str, str, str, str]]:
    """(name, value, unit, first sentence) for the physical facts of backends/world/scene.py:
    gravity, the Scene's numeric fields and its torsional friction."""
    scene_cls = scene_module.Scene
    docs = attribute_docs(scene_cls)
    rows = [("`GRAVITY`", f"`{value_text(scene_module.GRAVITY)}`", "",
             first_sentence(module_attribute_doc(scene_module, "GRAVITY")))]
    for f in fields(scene_cls):
        if f.default is MISSING or isinstance(f.default, bool) or not isinstance(f.default, float | int):
            continue
        if f.name not in docs:
            raise SettingsDocError(f"Scene.{f.name} has no Attributes entry")
        rows.append((f"`Scene.{f.name}`", f"`{value_text(f.default)}`", unit(f.name), first_sentence(docs[f.name])))
    # Per unit of the object's friction, from the property itself, for each robot's fingertips.
    per_mu = [f"`{value_text(_torsional_per_unit_friction(name))}` x mu ({name})" for name in ROBOTS]
    rows.append(("`Scene.torsional_friction_m`", "; ".join(per_mu), "m",
                 first_sentence(inspect.cleandoc(scene_cls.torsional_friction_m.__doc__))))
    return rows


def _torsional_per_unit_friction(robot: str) -> float:
    stand_in = SimpleNamespace(obj=SimpleNamespace(friction=1.0), robot=get_robot(robot))
    return scene_module.Scene.torsional_friction_m.fget(stand_in)


def engine_section(prefix: str, title: str, module: ModuleType) -> str:
    cls = module.SETTINGS
    lines = [f"## {title}", "",
             f"`{module.__name__}.{cls.__name__}`; set any of them with `--set {prefix}.NAME=VALUE`.", ""]
    lines += _table(("Setting", "Default", "Unit", "Takes", "What it is"), settings_rows(cls))
    return "\n".join(lines) + "\n"


def scene_section() -> str:
    lines = [SCENE_HEADING, "",
             "`backends/world/scene.py`: what every engine must agree on, so no engine's settings hold it.", ""]
    lines += _table(("Fact", "Value", "Unit", "What it is"), scene_rows())
    return "\n".join(lines) + "\n"


def header() -> str:
    return (f"# Engine settings\n\n"
            f"Generated by `{COMMAND}` from the engines' settings dataclasses "
            f"(backends/engines/*_engine.py) and backends/world/scene.py; do not edit it by hand: "
            f"tests/test_engine_settings.py fails when this page and the code differ. Each setting's "
            f"full reasoning is its entry in its class's docstring.\n")


def installed(package: str) -> bool:
    return importlib.util.find_spec(package) is not None


def sections() -> list[tuple[str, str | None]]:
    """The page's sections in order, (heading, text); an engine whose package is not installed
    has text None."""
    out: list[tuple[str, str | None]] = [("", header())]
    for prefix, title, module_name, package in ENGINES:
        text = engine_section(prefix, title, importlib.import_module(module_name)) if installed(package) else None
        out.append((f"## {title}", text))
    out.append((SCENE_HEADING, scene_section()))
    return out


def join(texts: list[str]) -> str:
    return "\n".join(texts)


def render() -> str:
    """The whole page.

    Raises:
        SettingsDocError: If an engine's package is missing (its section cannot be made), or a
            setting is not documented.
    """
    parts = sections()
    missing = [heading for heading, text in parts if text is None]
    if missing:
        raise SettingsDocError(f"cannot make the sections {', '.join(missing)}: their engines are not installed")
    return join([text for _, text in parts])


def drop_section(page: str, heading: str) -> str:
    """The page without one "## " section (its heading up to the next one), as join() would have
    made it without that section."""
    lines = page.split("\n")
    start = lines.index(heading)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    return "\n".join(lines[:start] + lines[end:])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m backends.engines.settings_table",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--write", action="store_true", help=f"write {PAGE.relative_to(PAGE.parents[1])}")
    args = parser.parse_args(argv)
    text = render()
    if args.write:
        PAGE.write_text(text)
        print(f"wrote {PAGE}")
        return 0
    current = PAGE.exists() and PAGE.read_text() == text
    print(f"{PAGE} is {'current' if current else f'stale: run {COMMAND}'}")
    return 0 if current else 1


if __name__ == "__main__":
    sys.exit(main())
