"""One study folder from several: the runs of each engine, run apart, in one report.

A paper study takes hours per engine, so the engines are often run one at a time, into folders
of their own (or on different days). `merge_study_folders` puts such folders' runs into a new
folder, which then reads as if one `--backend a,b` run had made it. The study's report is then
rebuilt there without running anything (benchmarks.study.runner.run_study with report_only), with every
cross-engine section: the difference table and where the engines disagree.

The folders must be finished or partial study runs of the same preset, seed, push magnitudes and objects,
each of its own engines. Their run files are hard-linked where the file system allows (else
copied). The study never changes a recorded file in place (a rerun replaces its run's folder,
and records are written to a new file and renamed), so the sources stay as they are. The new
folder is assembled under a temporary name beside it and renamed into place only once complete.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from backends import BACKEND_NAMES
from benchmarks.study.options import OPTIONS_FILE, PINNED_FILE, study_objects
from objects.support.errors import HagbenchError
from objects.support.files import write_json

RUNS_FOLDER = "conditions"
SHARED_OPTIONS = ("suite", "preset", "seed", "push_magnitudes", "objects")
"""Options every merged folder must share; the engines must differ."""


class MergeError(HagbenchError, ValueError):
    """Folders that cannot be merged: the message names the folder and what is wrong."""


def _read_json(path: Path, what: str) -> dict:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise MergeError(f"{path.parent} is not a study run folder: it has no {path.name} ({what})") from None
    except (OSError, ValueError) as exc:
        raise MergeError(f"{path} is not readable JSON ({what}): {exc}") from None
    if not isinstance(data, dict):
        raise MergeError(f"{path} does not hold a JSON object ({what})")
    return data


def _source(folder: Path) -> tuple[dict, dict, dict]:
    """A source folder's options, run entries and pinned pretrained networks, checked."""
    if not (folder / OPTIONS_FILE).exists() and (folder / RUNS_FOLDER / "results.json").exists():
        raise MergeError(f"{folder} has no {OPTIONS_FILE} (it predates them): --resume it once with the "
                         "--backend and --preset it was started with, which writes one and runs nothing new")
    options = _read_json(folder / OPTIONS_FILE, "the options the run was started with")
    if options.get("suite") != "study":
        raise MergeError(f"{folder} holds a {options.get('suite')!r} run; only study folders merge")
    if not isinstance(options.get("backends"), list) or not options["backends"]:
        raise MergeError(f"{folder / OPTIONS_FILE} names no engines")
    entries = _read_json(folder / RUNS_FOLDER / "results.json", "its recorded runs").get("conditions")
    if not isinstance(entries, dict):
        raise MergeError(f"{folder / RUNS_FOLDER / 'results.json'} lists no runs")
    for key, entry in entries.items():
        if not isinstance(entry, dict) or not (folder / RUNS_FOLDER / str(entry.get("run_dir", "?"))).is_dir():
            raise MergeError(f"{folder}: the run {key} has no folder under {RUNS_FOLDER}/")
    return options, entries, _read_json(folder / PINNED_FILE, "its pretrained networks")


def merged_options(sources: list[dict], names: list[Path]) -> dict:
    """The merged folder's options: the sources' shared ones and the union of their engines.

    Raises:
        MergeError: If they differ in preset, seed, push magnitudes or objects, or two share an engine.
    """
    # A folder from before --objects ran all five.
    sources = [{**options, "objects": list(study_objects(options))} for options in sources]
    first = sources[0]
    for options, name in zip(sources[1:], names[1:], strict=True):
        for key in SHARED_OPTIONS:
            if options.get(key) != first.get(key):
                raise MergeError(f"{name} has {key} {options.get(key)!r} and {names[0]} {first.get(key)!r}; "
                                 "only runs of the same study merge")
    owner: dict[str, Path] = {}
    for options, name in zip(sources, names, strict=True):
        for backend in options["backends"]:
            if backend in owner:
                raise MergeError(f"both {owner[backend]} and {name} hold {backend} runs; merge folders of "
                                 "different engines")
            owner[backend] = name
    return {**first, "backends": [b for b in BACKEND_NAMES if b in owner]}


def _link_tree(source: Path, target: Path) -> None:
    """Hard-link every file of source into target (a copy where links are not possible)."""
    for folder, _, files in os.walk(source):
        into = target / Path(folder).relative_to(source)
        into.mkdir(parents=True, exist_ok=True)
        for name in files:
            try:
                os.link(Path(folder) / name, into / name)
            except OSError:
                shutil.copy2(Path(folder) / name, into / name)


@dataclass(frozen=True)
class MergePlan:
    """Checked folders, ready to be written into `out`.

    Attributes:
        folders: The source folders.
        out: The new folder.
        options: Its options (merged_options).
        entries: Every run's record, by condition key.
        pinned: Each engine's pinned pretrained network.
        runs: Each run's folder in its source, and its name under out/conditions.
    """

    folders: list[Path]
    out: Path
    options: dict
    entries: dict[str, dict]
    pinned: dict[str, dict]
    runs: list[tuple[Path, str]]


def plan_merge(folders: list[Path], out: Path) -> MergePlan:
    """Read and check the folders and the target; writes nothing.

    Raises:
        MergeError: Fewer than two folders, a folder that is not a study run, folders of
            different studies or of the same engine, or an `out` that already holds anything.
    """
    folders = [Path(f) for f in folders]
    out = Path(out)
    if len(folders) < 2:
        raise MergeError("--merge needs at least two study folders")
    if len({f.resolve() for f in folders}) < len(folders):
        raise MergeError("--merge names the same folder twice")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise MergeError(f"{out} already exists and is not empty; merge into a new folder")
    read = [_source(f) for f in folders]
    options = merged_options([r[0] for r in read], folders)
    entries: dict[str, dict] = {}
    pinned: dict[str, dict] = {}
    run_folders: list[tuple[Path, str]] = []
    for folder, (options_of, runs, pins) in zip(folders, read, strict=True):
        entries.update(runs)
        pinned.update({b: pins[b] for b in options_of["backends"] if b in pins})
        run_folders += [(folder / RUNS_FOLDER / entry["run_dir"], entry["run_dir"]) for entry in runs.values()]
    return MergePlan(folders, out, options, entries, pinned, run_folders)


def write_merge(plan: MergePlan) -> None:
    """Link every run of the plan's folders into its `out`, with the merged records; `out`
    appears complete or not at all."""
    out = plan.out
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.merging-", dir=out.parent))
    try:
        for source, name in plan.runs:
            _link_tree(source, staging / RUNS_FOLDER / name)
        (staging / RUNS_FOLDER).mkdir(exist_ok=True)
        write_json(staging / RUNS_FOLDER / "results.json", {"suite": "train", "conditions": plan.entries})
        write_json(staging / PINNED_FILE, plan.pinned)
        write_json(staging / OPTIONS_FILE, {**plan.options, "merged_from": [str(f) for f in plan.folders]})
        if out.exists():
            out.rmdir()  # empty, checked by plan_merge
        staging.rename(out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def merge_study_folders(folders: list[Path], out: Path) -> dict:
    """Put the runs of several study folders into the new folder `out`; returns its options.

    Nothing is written until every folder has been checked (plan_merge).

    Raises:
        MergeError: As plan_merge.
    """
    plan = plan_merge(folders, out)
    write_merge(plan)
    return plan.options
