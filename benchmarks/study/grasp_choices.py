"""Which grasps each row of the study chose, and how well each grasp angle holds in each engine.

A row's held-after-push rate has two parts: which grasps its network picks at test time, and how
well those grasps resist the pushes in that engine. This module separates them. For each engine
and object it takes the test episodes of the selected checkpoints of every row and seed, and groups
them by the grasp angle the network chose. It gives:

- for each row, the angles it chose most often and their shares of its test episodes;
- for each angle, over all rows together, the expected hold after a push (after_expected: the mean
  over the six pushes from the post-lift state, 0 for a grasp that did not lift).

All rows face the same test episodes (the shared random streams), so an angle's hold rate pools
the same world states whichever row chose it. The angle is the grasp's angle in the table's frame;
the object's resting yaw varies by a few degrees between episodes.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict

from grasp_net.patches import bin_to_angle

TOP_ANGLES = 3
"""Angles listed per row: its most frequent ones."""

MIN_EPISODES_SHOWN = 10
"""An angle's hold rate is listed only when at least this many test episodes chose it."""


def angle_degrees(angle_bin: int) -> int:
    """The executed grasp angle of a bin, in whole degrees (the bin's centre, 5 + 10k)."""
    return round(math.degrees(bin_to_angle(angle_bin)))


def grasp_choices(results: dict) -> dict:
    """Per engine and object: each row's angle shares and each angle's expected hold.

    Returns:
        {backend: {object: {"rows": {condition: {"episodes": n, "angles": {degrees: share}}},
        "by_angle": {degrees: {"episodes": n, "lifted": k, "after_expected": mean}}}}}, the
        angles of a row by falling share, those of by_angle in increasing degrees. A run
        summarised without its test angles contributes nothing.
    """
    choices: dict = {}
    for backend in results["backends"]:
        per_object = {}
        for name in results["objects"]:
            rows, held_by_angle = {}, defaultdict(list)
            lifted_by_angle: Counter = Counter()
            for condition, by_object in results["conditions"].items():
                cell = by_object.get(name, {}).get(backend)
                if not cell:
                    continue
                angles: Counter = Counter()
                for run in cell["runs"].values():
                    if "angle_bin" not in run:
                        continue
                    for angle_bin, lifted, held in zip(run["angle_bin"], run["before"], run["after_expected"],
                                                      strict=True):
                        degrees = angle_degrees(angle_bin)
                        angles[degrees] += 1
                        held_by_angle[degrees].append(float(held))
                        lifted_by_angle[degrees] += bool(lifted)
                total = sum(angles.values())
                if total:
                    rows[condition] = {"episodes": total,
                                       "angles": {d: n / total for d, n in angles.most_common()}}
            per_object[name] = {
                "rows": rows,
                "by_angle": {d: {"episodes": len(v), "lifted": lifted_by_angle[d], "after_expected": sum(v) / len(v)}
                             for d, v in sorted(held_by_angle.items())},
            }
        choices[backend] = per_object
    return choices


def _row_cell(row: dict | None) -> str:
    if not row:
        return "n/a"
    return ", ".join(f"{d}° {share:.0%}" for d, share in list(row["angles"].items())[:TOP_ANGLES])


def grasp_choices_markdown(choices: dict, labels: dict[str, str] | None = None) -> list[str]:
    """The section of results.md: per engine, a row x object table of the most chosen angles, and
    per object the expected hold of each angle chosen at least MIN_EPISODES_SHOWN times."""
    if not choices:
        return []
    labels = labels or {}
    lines = ["## Which grasps each row chose", "",
             "A row's result is which grasps its network picks and how well those hold in the engine. Each "
             f"cell gives the {TOP_ANGLES} grasp angles (table frame) the row chose most often in its test "
             "episodes (selected checkpoints, all seeds) and their shares. Below each table, every angle's "
             "expected hold after a push (after_expected, 0 for a grasp that did not lift) over all rows' "
             f"test episodes that chose it, for angles chosen at least {MIN_EPISODES_SHOWN} times.", ""]
    for backend, per_object in choices.items():
        objects = list(per_object)
        conditions = list(dict.fromkeys(c for entry in per_object.values() for c in entry["rows"]))
        lines += [f"### {backend}", "", "| row | " + " | ".join(objects) + " |", "| --- |" + " --- |" * len(objects)]
        lines += [f"| {labels.get(c, c)} | " + " | ".join(_row_cell(per_object[o]["rows"].get(c)) for o in objects)
                  + " |" for c in conditions]
        lines.append("")
        for name, entry in per_object.items():
            shown = [f"{d}° {a['after_expected']:.0%} (n {a['episodes']})"
                     for d, a in entry["by_angle"].items() if a["episodes"] >= MIN_EPISODES_SHOWN]
            lines.append(f"- {name}: " + ("; ".join(shown) if shown else "no angle chosen often enough"))
        lines.append("")
    return lines
