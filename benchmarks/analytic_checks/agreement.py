"""python -m benchmarks.agreement: the engines' agreement over several runs, and what the analytic checks explain.

    python -m benchmarks.agreement runs/agree/* --checks runs/checks --floor runs/floor/* --json FILE

Each RUN is a protocol run of two or more engines (`benchmarks.run --backend all`), one per robot
and seed. For every pair of engines it reports, per run and as the mean (sample standard
deviation) over the seeds of each robot, the grasp agreement (over candidates) and the push
agreement (over the pushes of candidates lifted in both), the disagreements by mechanism
(benchmarks.protocol_suite.mechanisms) and, with --checks (a `benchmarks.analytic_checks` run of
the same engine settings), which of them an engine's documented limitation explains
(benchmarks.analytic_checks.limitations) and the agreement with those counted as agreements.
Each --floor run is one engine at another setting on a RUN's candidates: that engine's noise
floor on that seed and robot (its agreement with itself); where both engines of a pair have one,
the report also says how many of the unexplained grasp disagreements each finer setting changes
and how many the two finer settings agree on. The goal (docs/analytic-checks.md) is
met for a pair and robot when the explained agreement's mean over the seeds is at or above the
lower of the two engines' mean floors. Markdown goes to standard output.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from backends.planning.candidates import finger_reach_m, footprint, world_mesh
from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import LANDING_NORMAL_Z
from backends.world.robot import get_robot
from backends.world.scene import Scene, make_scene
from benchmarks.analytic_checks.limitations import Limitation, explaining, limitations
from benchmarks.analytic_checks.thresholds import walk_reach_m
from benchmarks.analytic_checks.trials import ABOVE, BELOW, SQUEEZE_OBJECT, Trial, squeeze_radius_m, threshold
from benchmarks.plumbing.cli import OneLineParser, UsageError, run_main
from benchmarks.plumbing.stats import mean_interval
from benchmarks.protocol_suite.compare import load_run
from benchmarks.protocol_suite.mechanisms import MECHANISMS, engine_pairs, paired_disagreements
from benchmarks.protocol_suite.report import paired_agreement, paired_records, pool_candidates
from benchmarks.protocol_suite.suite import ObjectSource
from objects.catalog import STUDY_OBJECTS
from objects.support.errors import HagbenchError
from objects.support.files import write_json

PROG = "python -m benchmarks.agreement"
OUTCOMES = ("grasp", "push")


def load_limitations(checks_dir: Path) -> tuple[dict, tuple[Limitation, ...]]:
    """A checks run's results.json, and the limitations its trials show."""
    try:
        results = json.loads((checks_dir / "results.json").read_text())
        trials = [Trial(**t) for t in results["trials"]]
    except (OSError, ValueError, KeyError, TypeError):
        raise UsageError(f"--checks {checks_dir} is not a finished analytic checks run (no readable results.json)") \
            from None
    return results, limitations(trials)


@dataclass(frozen=True)
class _Placed:
    """A run's object as it rests: its scene, its silhouette and its landable top, seen from above."""

    scene: Scene
    silhouette: BaseGeometry
    landable: BaseGeometry


class Bands:
    """Where a run's disagreements stand against the checks' bands (strictly between a check's
    margins, where it counts no engine wrong), from each candidate's geometry:

    - a finger landing: how far the open fingers reach over the object's landable top
      (backends.planning.candidates.finger_reach_m over `landable_top`: the shadow of the faces a
      finger's contact can land on by the protocol's rule), against the landing check's band, an
      overlap or a gap under (ABOVE - 1) tip radii;
    - a squeeze-out of the squeeze-out checks' own object (their cylinder is the study bottle's
      radius, height and mass): how far the bottle's axis stood across the pads from the grasp,
      against the union of the two squeeze-out checks' bands at the bottle's friction (from BELOW
      times the lifted offset to ABOVE times the on-table one); below it every engine should hold
      the centred cylinder, above it every engine should lose it. Its offset along the closing
      axis is kept beside it (beyond the walk's reach the descending finger meets the bottle).
    """

    def __init__(self, run: dict):
        self._robot = run["robot"]
        self._sources = {s["name"]: ObjectSource(**s) for s in run.get("object_sources", [])}
        self._objects: dict[str, _Placed | None] = {}

    def _placed(self, name: str) -> _Placed | None:
        """The object's scene and its two shadows, built once; None where it cannot be built here."""
        if name not in self._objects:
            try:
                scene = make_scene(self._robot, self._sources.get(name, ObjectSource(name)).load())
            except HagbenchError:
                self._objects[name] = None
            else:
                self._objects[name] = _Placed(scene, footprint(scene), landable_top(scene))
        return self._objects[name]

    def overlap_m(self, record: dict) -> float | None:
        """How far the record's open fingers reach over its object's landable top, or None where the
        object cannot be built here."""
        placed = self._placed(record["object"])
        return None if placed is None else finger_reach_m(placed.landable, placed.scene.robot, Grasp(**record["grasp"]))

    def landing_half_width_m(self) -> float:
        return (ABOVE - 1.0) * get_robot(self._robot).tip_radius()

    def squeeze_offsets_m(self, record: dict) -> tuple[float, float] | None:
        """(across, along): the bottle's axis from the grasp, across the pads and along the closing
        axis; None for another object (or one of another shape under the bottle's name)."""
        if record["object"] != SQUEEZE_OBJECT or self._sources.get(SQUEEZE_OBJECT, ObjectSource(SQUEEZE_OBJECT)) \
                != ObjectSource(SQUEEZE_OBJECT):
            return None
        placed = self._placed(SQUEEZE_OBJECT)
        if placed is None:
            return None
        axis = np.asarray(placed.silhouette.centroid.coords[0])
        grasp = Grasp(**record["grasp"])
        closing = np.array([math.cos(grasp.theta), math.sin(grasp.theta)])
        offset = axis - np.array([grasp.x, grasp.y])
        return abs(float(offset @ np.array([-closing[1], closing[0]]))), abs(float(offset @ closing))

    def reach_m(self, across_m: float) -> float:
        """The walk's reach at this offset across: beyond it along the closing axis the open finger
        comes down on the bottle."""
        robot = self._placed(SQUEEZE_OBJECT).scene.robot
        touching = squeeze_radius_m() + robot.tip_radius()  # farther across, the finger misses the bottle
        return walk_reach_m(squeeze_radius_m(), robot.tip_radius(), min(across_m, touching),
                            robot.tip_axis_distance(robot.finger_open))

    @staticmethod
    def squeeze_band_m() -> tuple[float, float]:
        friction = STUDY_OBJECTS[SQUEEZE_OBJECT].friction
        return BELOW * threshold("lifted_squeeze", friction), ABOVE * threshold("squeeze_out", friction)


def landable_top(scene: Scene) -> BaseGeometry:
    """The shadow, seen from above, of the object's faces (its mesh, as it rests) whose normals lie
    within 45 degrees of vertical: where a finger's contact can be a landing by the protocol's rule
    (backends.protocol.grasp_and_push.LANDING_NORMAL_Z). A box's is its top; the bottle's, its
    neck's top (its shoulder slopes 62 degrees)."""
    mesh = world_mesh(scene)
    up = mesh.faces[mesh.face_normals[:, 2] > LANDING_NORMAL_Z]
    return unary_union([shadow for face in up if (shadow := Polygon(mesh.vertices[face][:, :2])).area > 0.0])


def pair_figures(records_a: list[dict], records_b: list[dict], known: Sequence[Limitation],
                 bands: Bands | None = None) -> dict:
    """One pair's agreement over one run's candidates (every object pooled), and what is explained.

    Returns, per outcome (grasp, push): n, agreement, disagreements, explained (how many a
    limitation explains), explained_agreement (1 - unexplained / n), and mechanisms: each
    mechanism's [disagreements, explained]; grasp.unexplained: the grasp disagreements no
    limitation explains, each its pooled key ("object/candidate") and mechanism; with `bands`,
    grasp.landings: the finger-landing disagreements' overlaps (mm) and how many lie within the
    landing check's band, and
    grasp.squeezes: the bottle's squeeze-out disagreements' offsets (mm, across and along) and
    how many stood below, within and above the squeeze-out checks' band.
    """
    a, b = pool_candidates(records_a), pool_candidates(records_b)
    figures = paired_agreement(a, b)
    found = paired_disagreements(paired_records(a, b))
    result = {}
    for outcome in OUTCOMES:
        ours = [d for d in found if (d.push is None) == (outcome == "grasp")]
        n = figures[outcome]["n"]
        explained = [d for d in ours if explaining(d, known)]
        mechanisms = {m: [sum(d.mechanism == m for d in ours), sum(d.mechanism == m for d in explained)]
                      for m in MECHANISMS}
        result[outcome] = {"n": n, "agreement": figures[outcome]["agreement"], "disagreements": len(ours),
                           "explained": len(explained),
                           "explained_agreement": None if not n else 1.0 - (len(ours) - len(explained)) / n,
                           "mechanisms": mechanisms}
    # The grasp disagreements no limitation explains: what is left to place.
    left = [d for d in found if d.push is None and not explaining(d, known)]
    result["grasp"]["unexplained"] = [{"candidate": d.candidate, "mechanism": d.mechanism} for d in left]
    if bands is not None:
        by_candidate = {r["candidate"]: r for r in a}  # the pooled keys the disagreements carry
        grasps = [(d, by_candidate[d.candidate]) for d in left]
        overlaps = [bands.overlap_m(r) for d, r in grasps if d.mechanism == "finger_landing"]
        known_overlaps = [o for o in overlaps if o is not None]
        half = bands.landing_half_width_m()
        result["grasp"]["landings"] = {
            "n": len(overlaps), "overlaps_mm": [round(o * 1000.0, 3) for o in known_overlaps],
            "in_band": sum(bool(abs(o) < half) for o in known_overlaps), "band_mm": round(half * 1000.0, 3)}
        offsets = [o for d, r in grasps if d.mechanism == "squeeze_out" and (o := bands.squeeze_offsets_m(r))]
        low, high = bands.squeeze_band_m()
        result["grasp"]["squeezes"] = {
            "n": len(offsets), "band_mm": [round(low * 1000.0, 3), round(high * 1000.0, 3)],
            "offsets_mm": [[round(a * 1000.0, 2), round(b * 1000.0, 2)] for a, b in offsets],
            "below": sum(bool(a <= low) for a, _ in offsets), "in_band": sum(bool(low < a < high) for a, _ in offsets),
            "above": sum(bool(a >= high) for a, _ in offsets),
            "below_beyond_reach": sum(bool(a <= low and b > bands.reach_m(a)) for a, b in offsets)}
    return result


def summarise(runs: list[tuple[Path, dict, list[dict]]], floors: list[tuple[Path, dict, list[dict]]],
              known: Sequence[Limitation]) -> dict:
    """The per-run figures, the floors, and per robot and pair the means, spreads and the goal; where
    both engines of a pair have a floor run on a seed, that run's grasp.at_finer_settings."""
    by_key = {}
    for path, run, records in runs:
        if len(run["backends"]) < 2:
            raise UsageError(f"{path} ran one engine ({run['backends'][0]}): give it with --floor, "
                             "or a run of two or more")
        key = (run["robot"], run["seed"])
        if key in by_key:
            raise UsageError(f"{path} and {by_key[key][0]} are both robot {key[0]}, seed {key[1]}")
        by_key[key] = (path, run, records)
    floor_rows = [_floor(path, run, records, by_key) for path, run, records in floors]
    finer = {(row["robot"], row["seed"], row["engine"]): _lifted(records)
             for row, (_, _, records) in zip(floor_rows, floors, strict=True)}
    per_run = []
    for (robot, seed), (path, run, records) in sorted(by_key.items()):
        bands = Bands(run)
        for first, second in engine_pairs(run["backends"]):
            side = {e: [r for r in records if r["backend"] == e] for e in (first, second)}
            figures = pair_figures(side[first], side[second], known, bands)
            fine = (finer.get((robot, seed, first)), finer.get((robot, seed, second)))
            if None not in fine:
                figures["grasp"]["at_finer_settings"] = at_finer_settings(
                    (_lifted(side[first]), _lifted(side[second])), fine,
                    [d["candidate"] for d in figures["grasp"]["unexplained"]])
            per_run.append({"run": str(path), "robot": robot, "seed": seed, "pair": f"{first}/{second}", **figures})
    seen = {}
    for row in floor_rows:
        key = (row["robot"], row["seed"], row["engine"])
        if key in seen:
            raise UsageError(f"{row['run']} and {seen[key]} are both {key[2]}'s floor for robot {key[0]}, "
                             f"seed {key[1]}")
        seen[key] = row["run"]
    return {"limitations": [limit.words() for limit in known], "runs": per_run, "floors": floor_rows,
            "summary": _summary(per_run, floor_rows)}


def _lifted(records: list[dict]) -> dict[str, bool]:
    """Each pooled candidate's grasp outcome: lifted or not."""
    return {r["candidate"]: bool(r["lifted"]) for r in pool_candidates(records)}


def at_finer_settings(lifted: tuple[dict, dict], finer: tuple[dict, dict], candidates: Sequence[str]) -> dict:
    """The grasp disagreements `candidates` (keys of both engines' `lifted`) at each engine's finer
    setting, its floor run (`finer`, keyed alike): n, the ones both floor runs hold; changed, how many
    each engine's finer setting turns to the other outcome; agree, on how many the two finer settings
    give the same outcome (a disagreement the finer settings remove lies within the engines' own
    convergence)."""
    ours = [c for c in candidates if c in finer[0] and c in finer[1]]
    changed = [sum(fine[c] != base[c] for c in ours) for base, fine in zip(lifted, finer, strict=True)]
    return {"n": len(ours), "changed": changed, "agree": sum(finer[0][c] == finer[1][c] for c in ours)}


def _floor(path: Path, run: dict, records: list[dict], by_key: dict) -> dict:
    """One engine's agreement with itself at another setting, on an agreement run's candidates."""
    if len(run["backends"]) != 1:
        raise UsageError(f"--floor {path} ran {', '.join(run['backends'])}: a floor run is one engine")
    engine, key = run["backends"][0], (run["robot"], run["seed"])
    if key not in by_key:
        raise UsageError(f"--floor {path} is robot {key[0]}, seed {key[1]}, which no RUN is")
    other_path, other, other_records = by_key[key]
    if engine not in other["backends"] or other["candidate_sets"] != run["candidate_sets"]:
        raise UsageError(f"--floor {path} did not run {other_path}'s candidates in {engine}")
    changed = {k: v for k, v in run["settings"][engine].items() if other["settings"][engine].get(k) != v}
    figures = paired_agreement(pool_candidates([r for r in other_records if r["backend"] == engine]),
                               pool_candidates(records))
    return {"run": str(path), "robot": key[0], "seed": key[1], "engine": engine, "settings": changed,
            "grasp": figures["grasp"]["agreement"], "push": figures["push"]["agreement"]}


def _mean_sd(values: list[float]) -> dict:
    values = [v for v in values if v is not None]
    return {"values": values, "mean": statistics.fmean(values) if values else None,
            "sd": statistics.stdev(values) if len(values) > 1 else None}


def _summary(per_run: list[dict], floor_rows: list[dict]) -> list[dict]:
    rows = []
    for robot, pair in sorted({(r["robot"], r["pair"]) for r in per_run}):
        ours = [r for r in per_run if r["robot"] == robot and r["pair"] == pair]
        row = {"robot": robot, "pair": pair, "seeds": [r["seed"] for r in ours]}
        for outcome in OUTCOMES:
            floors = {e: _mean_sd([f[outcome] for f in floor_rows if f["robot"] == robot and f["engine"] == e
                                   and f["seed"] in row["seeds"]]) for e in pair.split("/")}
            lower = min((f["mean"] for f in floors.values() if f["mean"] is not None), default=None)
            explained = _mean_sd([r[outcome]["explained_agreement"] for r in ours])
            complete = all(len(f["values"]) == len(ours) for f in floors.values())
            margin = None
            if lower is not None and complete:
                # Seed by seed, the explained agreement less the floor of the engine with the lower
                # mean floor (the first of the pair on a tie): the goal's margin, with its interval.
                engine = next(e for e, f in floors.items() if f["mean"] == lower)
                floor_of = {f["seed"]: f[outcome] for f in floor_rows if f["robot"] == robot and f["engine"] == engine}
                margin = mean_interval([r[outcome]["explained_agreement"] - floor_of[r["seed"]] for r in ours
                                        if r[outcome]["explained_agreement"] is not None
                                        and floor_of.get(r["seed"]) is not None])
            row[outcome] = {
                "agreement": _mean_sd([r[outcome]["agreement"] for r in ours]),
                "explained_agreement": explained,
                "disagreements": sum(r[outcome]["disagreements"] for r in ours),
                "explained": sum(r[outcome]["explained"] for r in ours),
                "mechanisms": {m: [sum(r[outcome]["mechanisms"][m][i] for r in ours) for i in (0, 1)]
                               for m in MECHANISMS},
                "floors": floors, "lower_floor": lower if complete else None,
                "meets_goal": None if lower is None or not complete else explained["mean"] >= lower,
                "goal_margin": margin,
            }
            if outcome == "grasp" and all("landings" in r["grasp"] for r in ours):
                row[outcome]["landings"] = {
                    "n": sum(r["grasp"]["landings"]["n"] for r in ours),
                    "in_band": sum(r["grasp"]["landings"]["in_band"] for r in ours),
                    "overlaps_mm": sorted(o for r in ours for o in r["grasp"]["landings"]["overlaps_mm"])}
                row[outcome]["squeezes"] = {key: sum(r["grasp"]["squeezes"][key] for r in ours)
                                            for key in ("n", "below", "below_beyond_reach", "in_band", "above")}
            if outcome == "grasp" and all("at_finer_settings" in r["grasp"] for r in ours):
                runs_finer = [r["grasp"]["at_finer_settings"] for r in ours]
                row[outcome]["at_finer_settings"] = {
                    "n": sum(f["n"] for f in runs_finer), "agree": sum(f["agree"] for f in runs_finer),
                    "changed": [sum(f["changed"][i] for f in runs_finer) for i in (0, 1)]}
        rows.append(row)
    return rows


def _three(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _margin(entry: dict | None) -> str:
    if entry is None or entry["mean"] is None:
        return "-"
    lo, hi = entry["ci95"]
    return f"{entry['mean']:+.3f} ({lo:+.3f} to {hi:+.3f})"


def _spread(entry: dict) -> str:
    if entry["mean"] is None:
        return "-"
    values = ", ".join(f"{v:.3f}" for v in entry["values"])
    sd = "" if entry["sd"] is None else f" ({entry['sd']:.3f})"
    return f"{values}: {entry['mean']:.3f}{sd}"


def markdown(result: dict) -> str:
    """The report: limitations, agreement per robot and pair, mechanisms, floors."""
    lines = ["# The engines' agreement, and what the analytic checks explain", "",
             "Limitations (a check an engine fails, and the side it fails on): "
             + ("; ".join(result["limitations"]) or "none (no --checks, or every engine passes)") + ".", "",
             "Per seed, then the mean (sd) over seeds. Explained: the disagreements a limitation explains "
             "counted as agreements. Goal: the explained mean at or above the lower of the two engines' floors.", "",
             "Margin: seed by seed, the explained agreement less the floor of the engine with the lower floor, "
             "its mean and 95% interval over the seeds (an interval across zero: the goal's verdict could go either "
             "way on other seeds).", "",
             "| robot | pair | outcome | agreement | explained agreement | disagreements (explained) | "
             "lower floor | goal | margin (95% interval) |", "|---|---|---|---|---|---|---|---|---|"]
    for row in result["summary"]:
        for outcome in OUTCOMES:
            entry = row[outcome]
            goal = {None: "-", True: "met", False: "not met"}[entry["meets_goal"]]
            lines.append(f"| {row['robot']} | {row['pair']} | {outcome} | {_spread(entry['agreement'])} | "
                         f"{_spread(entry['explained_agreement'])} | {entry['disagreements']} ({entry['explained']}) | "
                         f"{_three(entry['lower_floor'])} | {goal} | {_margin(entry['goal_margin'])} |")
    lines += ["", "Disagreements by mechanism, summed over the seeds: grasp / push, each as count (explained).", "",
              "| robot | pair | " + " | ".join(MECHANISMS) + " |", "|---|---|" + "---|" * len(MECHANISMS)]
    for row in result["summary"]:
        cells = [" / ".join(f"{row[o]['mechanisms'][m][0]} ({row[o]['mechanisms'][m][1]})" for o in OUTCOMES)
                 for m in MECHANISMS]
        lines.append(f"| {row['robot']} | {row['pair']} | " + " | ".join(cells) + " |")
    landings = [row for row in result["summary"] if "landings" in row["grasp"]]
    if landings:
        band = next(r["grasp"]["landings"]["band_mm"] for r in result["runs"] if "landings" in r["grasp"])
        lines += ["", "Finger-landing disagreements against the landing check's band: how far the open fingers "
                  "(their tips, and a paddle where it reaches as low) reached over the object's landable top (its "
                  f"faces within 45 degrees of level, seen from above; mm; negative: a gap); within the band (under "
                  f"{band:g} mm either way) the check counts no engine wrong.", "",
                  "| robot | pair | finger landings | within the band | overlaps (mm) |", "|---|---|---|---|---|"]
        for row in landings:
            entry = row["grasp"]["landings"]
            shown = ", ".join(f"{o:.2f}" for o in entry["overlaps_mm"])
            lines.append(f"| {row['robot']} | {row['pair']} | {entry['n']} | {entry['in_band']} | {shown} |")
        low, high = next(r["grasp"]["squeezes"]["band_mm"] for r in result["runs"] if "squeezes" in r["grasp"])
        lines += ["", f"The {SQUEEZE_OBJECT}'s unexplained squeeze-out disagreements against the squeeze-out checks' "
                  f"band: how far its axis stood across the pads from the grasp (the band: {low:g} to {high:g} mm); "
                  "below it, how many stood beyond the walk's reach along the closing axis (the descending finger "
                  "meets the bottle).", "",
                  "| robot | pair | squeeze-outs of the bottle | below the band (beyond the reach) | within | above |",
                  "|---|---|---|---|---|---|"]
        for row in landings:
            entry = row["grasp"]["squeezes"]
            lines.append(f"| {row['robot']} | {row['pair']} | {entry['n']} | {entry['below']} "
                         f"({entry['below_beyond_reach']}) | {entry['in_band']} | {entry['above']} |")
    finer = [row for row in result["summary"] if "at_finer_settings" in row["grasp"]]
    if finer:
        lines += ["", "The unexplained grasp disagreements at each engine's finer setting (its floor run), summed over "
                  "the seeds: how many each engine's finer setting turns to its other outcome, and on how many the two "
                  "finer settings agree (those lie within the engines' own convergence).", "",
                  "| robot | pair | unexplained grasp disagreements | changed at the finer setting | "
                  "the finer settings agree |", "|---|---|---|---|---|"]
        for row in finer:
            entry = row["grasp"]["at_finer_settings"]
            changed = ", ".join(f"{e} {n}" for e, n in zip(row["pair"].split("/"), entry["changed"], strict=True))
            lines.append(f"| {row['robot']} | {row['pair']} | {entry['n']} | {changed} | {entry['agree']} |")
    if result["floors"]:
        lines += ["", "Noise floors (an engine against itself at another setting, on a run's candidates):", "",
                  "| robot | seed | engine | setting | grasp | push |", "|---|---|---|---|---|---|"]
        for f in sorted(result["floors"], key=lambda f: (f["robot"], f["engine"], f["seed"])):
            setting = ", ".join(f"{k}={v}" for k, v in f["settings"].items()) or "the same"
            lines.append(f"| {f['robot']} | {f['seed']} | {f['engine']} | {setting} | {_three(f['grasp'])} | "
                         f"{_three(f['push'])} |")
    return "\n".join(lines) + "\n"


def _check_settings(checks: dict, runs: list[tuple[Path, dict, list[dict]]]) -> None:
    """The checks must have run each engine at the runs' settings, or their limitations are another model's."""
    for path, run, _ in runs:
        for engine in run["backends"]:
            if engine not in checks.get("settings", {}):
                raise UsageError(f"--checks did not run {engine}, which {path} ran")
            if checks["settings"][engine] != run["settings"][engine]:
                raise UsageError(f"--checks ran {engine} at other settings than {path}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: Sequence[str] | None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", metavar="RUN", help="protocol runs of two or more engines")
    parser.add_argument("--checks", type=Path, default=None, metavar="DIR",
                        help="an analytic checks run (its results.json) of the same engine settings")
    parser.add_argument("--floor", type=Path, action="extend", nargs="+", default=[], metavar="DIR",
                        help="one-engine runs of a RUN's candidates at another setting (the noise floors)")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE")
    args = parser.parse_intermixed_args(argv)
    runs = [(path, *load_run(path)) for path in args.runs]
    floors = [(path, *load_run(path)) for path in args.floor]
    known: tuple[Limitation, ...] = ()
    if args.checks is not None:
        checks, known = load_limitations(args.checks)
        _check_settings(checks, runs)
    try:
        result = summarise(runs, floors, known)
    except KeyError as exc:
        raise UsageError(f"a run's files lack the field {exc}") from None
    print(markdown(result), end="")
    if args.json:
        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
