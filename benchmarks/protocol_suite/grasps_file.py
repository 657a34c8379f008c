"""Grasps a user brings (`python -m benchmarks.run --grasps FILE`), run in place of the seeded candidates.

A grasps file is CSV (a header row naming the columns) or JSON Lines (one object per line), with
one grasp per row:

    object,x,y,theta,z
    stick,0.012,-0.003,1.571,
    bottle,0.0,0.01,0.35,0.02

- object: the object the grasp is for (a study object, or the name of --object-mesh's file stem).
- x, y: the grasp point on the table, metres, in the world frame of episodes.jsonl's candidates:
  the table's centre is the origin, z up, with the object resting at its fixed pose there.
- theta: the closing direction of the fingers, radians from +x towards +y, in [0, pi) (the
  gripper is symmetric, so theta and theta + pi are one grasp: give it modulo pi).
- z: optional, the height of the fingertips' centre at the grasp, metres; empty or absent takes
  the robot's grasp height, as the seeded candidates do.

Every row is checked before anything runs; a bad one is refused with its file and line.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from backends.planning.planner import Grasp
from backends.world.scene import Workspace
from objects.support.errors import HagbenchError

COLUMNS = ("object", "x", "y", "theta", "z")
REQUIRED = ("object", "x", "y", "theta")


class GraspsFileError(HagbenchError, ValueError):
    """A grasps file that cannot be read, or a row that is not a grasp the run can take."""


def _rows(path: Path) -> list[tuple[int, dict]]:
    """(line number, row) pairs of a CSV or JSON Lines file."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GraspsFileError(f"cannot read the grasps file {path}: {getattr(exc, 'strerror', None) or exc}") from None
    suffix = path.suffix.lower()
    if suffix == ".csv":
        reader = csv.DictReader(io.StringIO(text))
        missing = [c for c in REQUIRED if c not in (reader.fieldnames or [])]
        if missing:
            raise GraspsFileError(f"{path} line 1: the header must name the columns {', '.join(REQUIRED)} "
                                  f"(and optionally z); it lacks {', '.join(missing)}")
        unknown = [c for c in reader.fieldnames if c not in COLUMNS]
        if unknown:
            raise GraspsFileError(f"{path} line 1: unknown column {unknown[0]!r}; the columns are {', '.join(COLUMNS)}")
        rows = []
        for row in reader:
            if None in row:
                raise GraspsFileError(f"{path} line {reader.line_num}: more values than the header has columns")
            if any(v not in (None, "") for v in row.values()):
                rows.append((reader.line_num, row))
        return rows
    if suffix in (".jsonl", ".ndjson"):
        rows = []
        for number, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except ValueError:
                raise GraspsFileError(f"{path} line {number}: not a JSON object") from None
            if not isinstance(row, dict):
                raise GraspsFileError(f"{path} line {number}: not a JSON object")
            unknown = [k for k in row if k not in COLUMNS]
            if unknown:
                raise GraspsFileError(f"{path} line {number}: unknown field {unknown[0]!r}; the fields are "
                                      f"{', '.join(COLUMNS)}")
            rows.append((number, row))
        return rows
    raise GraspsFileError(f"the grasps file {path} must end in .csv or .jsonl")


def _number(path: Path, line: int, row: dict, name: str) -> float:
    value = row.get(name)
    if value is None or value == "":
        raise GraspsFileError(f"{path} line {line}: {name} is missing")
    if isinstance(value, bool):
        raise GraspsFileError(f"{path} line {line}: {name} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise GraspsFileError(f"{path} line {line}: {name} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise GraspsFileError(f"{path} line {line}: {name} must be a finite number, got {value!r}")
    return number


def read_grasps(path: str | Path, objects: tuple[str, ...], default_z: dict[str, float],
                workspace: Workspace = Workspace()) -> dict[str, list[Grasp]]:
    """Every grasp of the file, by object, in the file's order.

    Args:
        path: The CSV or JSON Lines file.
        objects: The objects a row may name.
        default_z: Each object's grasp height, for rows without z.
        workspace: The table region a grasp must lie in.

    Raises:
        GraspsFileError: For a file that cannot be read, or the first bad row (unknown object,
            a value that is not a number, theta outside [0, pi), a grasp outside the workspace),
            named by file and line; also for a file without any grasp.
    """
    path = Path(path)
    grasps: dict[str, list[Grasp]] = {}
    for line, row in _rows(path):
        name = row.get("object")
        if not isinstance(name, str) or not name.strip():
            raise GraspsFileError(f"{path} line {line}: object is missing")
        name = name.strip()
        if name not in objects:
            raise GraspsFileError(f"{path} line {line}: unknown object {name!r}; this run takes {', '.join(objects)}")
        x, y, theta = (_number(path, line, row, k) for k in ("x", "y", "theta"))
        z = default_z[name] if row.get("z") in (None, "") else _number(path, line, row, "z")
        if not 0.0 <= theta < math.pi:
            raise GraspsFileError(f"{path} line {line}: theta {theta:g} is out of range; give it in [0, pi) radians "
                                  "(theta and theta + pi are the same grasp)")
        grasp = Grasp(x, y, theta, z)
        if not workspace.contains(grasp):
            raise GraspsFileError(
                f"{path} line {line}: the grasp ({x:g}, {y:g}, z {z:g}) lies outside the workspace "
                f"(x in {list(workspace.x_range)}, y in {list(workspace.y_range)}, z in {list(workspace.z_range)} m)")
        grasps.setdefault(name, []).append(grasp)
    if not grasps:
        raise GraspsFileError(f"the grasps file {path} holds no grasps")
    return grasps
