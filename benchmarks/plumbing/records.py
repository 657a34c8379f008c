"""Run directories on disk: the episode record, the append-only episode log, and reading it back.

Every suite's episodes.jsonl line carries one `EpisodeRecord`: the grasp, its angle bin, whether
it lifted the object (`lifted`, the protocol's judgement), why not, and each push's outcome. The
protocol suite, the learning loop (training, validation and test episodes) and the human session
write it the same way, and each adds its own fields beside it (the suite its engine, object and
candidate; the learning loop its phase, world state and the policy's choice).

`episodes.jsonl` gets one line per finished episode, flushed and fsynced as it finishes, so a
run that is killed keeps everything that finished; a torn last line (a kill mid-write) is
ignored on reading. Every other file is written whole and atomically (objects.support.files).
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from objects.support.files import write_atomic

EPISODES_FILE = "episodes.jsonl"
RUN_FILE = "run.json"
RECORDING_FILE = "recording.rrd"
"""A protocol run's Rerun recording (benchmarks.protocol_suite.recording writes it)."""


LEGACY_LIFTED_KEY = "grasp_success"
"""What the protocol suite called `lifted` in runs written before the record was shared; such a
run's lines are read (and resumed) as if they said `lifted`."""


@dataclass(frozen=True)
class PushOutcome:
    """One push of a lifted grasp.

    Attributes:
        held: Whether the object was still held after the push and the settle.
        reason: Why it was judged dropped ("" if held).
        force_n: The push's force magnitude, newtons (None where the writer does not know it).
    """

    held: bool
    reason: str = ""
    force_n: float | None = None

    def to_json(self) -> dict:
        fields = {"held": self.held, "reason": self.reason}
        if self.force_n is not None:
            fields["force_n"] = self.force_n
        return fields


@dataclass(frozen=True)
class EpisodeRecord:
    """The outcome of one episode, as every writer of episodes.jsonl records it.

    Attributes:
        grasp: Where and how it grasped: x, y, theta (and z where the writer knows it), world frame.
        angle_bin: The grasp's angle bin (backends.planning.angle_bins).
        lifted: Whether the grasp lifted the object and both fingers touched it (the protocol's judgement).
        reason: Why it did not ("" or "ok" when it did, as the protocol says).
        pushes: Each push of a lifted grasp by direction name; None if the writer pushes nothing
            (training episodes record their one push beside the record instead).
        error: An engine's or a task's error, "" if none.
    """

    grasp: dict
    angle_bin: int
    lifted: bool
    reason: str
    pushes: dict[str, PushOutcome] | None = field(default=None)
    error: str = ""

    def to_json(self) -> dict:
        record = {"grasp": dict(self.grasp), "angle_bin": self.angle_bin, "lifted": self.lifted, "reason": self.reason}
        if self.pushes is not None:
            record["pushes"] = {name: push.to_json() for name, push in self.pushes.items()}
        if self.error:
            record["error"] = self.error
        return record

    def held(self, direction: str) -> bool:
        """Whether the grasp lifted the object and held it through the push in `direction` (a
        direction not pushed, or a failed grasp, is not held)."""
        push = (self.pushes or {}).get(direction)
        return self.lifted and push is not None and push.held

    @classmethod
    def from_json(cls, record: dict) -> EpisodeRecord:
        """The record part of an episodes.jsonl line (its other fields are ignored)."""
        pushes = record.get("pushes")
        return cls(dict(record["grasp"]), int(record["angle_bin"]), bool(record["lifted"]), str(record["reason"]),
                   None if pushes is None else {name: PushOutcome(bool(p["held"]), str(p.get("reason", "")),
                                                                  p.get("force_n")) for name, p in pushes.items()},
                   str(record.get("error", "")))


def episode_line(record: dict) -> str:
    """A record as its line of episodes.jsonl (compact JSON, one line)."""
    return json.dumps(record, separators=(",", ":")) + "\n"


def rewrite_episodes(run_dir: Path, records: list[dict]) -> None:
    """Replace a run's episodes.jsonl by `records`, atomically (readers see the old file or the new)."""
    write_atomic(run_dir / EPISODES_FILE, "".join(episode_line(record) for record in records))


class EpisodeLog:
    """Appends episode records to a run's episodes.jsonl.

    Args:
        run_dir: The run's folder.
        worker: If given, every record gets it as "worker" (who ran the episode: a dask worker's
            name and host, or host:pid; objects.support.executors.worker_name).
    """

    def __init__(self, run_dir: Path, worker: str | None = None):
        self.path = run_dir / EPISODES_FILE
        self.worker = worker
        _drop_torn_tail(self.path)
        self._handle = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()

    def append(self, record: dict) -> None:
        if self.worker is not None:
            record = {**record, "worker": self.worker}
        try:
            self._handle.write(episode_line(record))
            self._handle.flush()
            os.fsync(self._handle.fileno())
        except OSError as exc:
            # A full disk: named, so that the command's one line says which file (plumbing.cli.run_main).
            raise OSError(exc.errno, exc.strerror, str(self.path)) from exc

    def close(self) -> None:
        try:
            self._handle.close()
        except OSError:
            pass  # only a record that failed to write is left to flush, and its append raised, naming the file

    def __enter__(self) -> EpisodeLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _drop_torn_tail(path: Path) -> None:
    """Cut a partial last line (left by a kill mid-write) so the next record starts clean."""
    if not path.exists() or path.stat().st_size == 0:
        return
    with open(path, "rb+") as handle:
        data = handle.read()
        if data.endswith(b"\n"):
            return
        handle.truncate(data.rfind(b"\n") + 1)


def read_episodes(run_dir: Path) -> list[dict]:
    """Every complete record in a run's episodes.jsonl (a torn last line is skipped)."""
    path = run_dir / EPISODES_FILE
    if not path.exists():
        return []
    records = []
    with open(path, encoding="utf-8") as handle:
        for line in handle:
            line = line.strip()
            if not line:
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue
            if LEGACY_LIFTED_KEY in record and "lifted" not in record:
                record["lifted"] = record.pop(LEGACY_LIFTED_KEY)
            records.append(record)
    return records


@contextmanager
def locked(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on `path` (created if missing): one writer at a time, across processes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
