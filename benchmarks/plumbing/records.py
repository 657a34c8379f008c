"""Run directories on disk: atomic writes, the append-only episode log, and reading it back.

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
from pathlib import Path

EPISODES_FILE = "episodes.jsonl"
RUN_FILE = "run.json"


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
        self._handle.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._handle.flush()
        os.fsync(self._handle.fileno())

    def close(self) -> None:
        self._handle.close()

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
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue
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
