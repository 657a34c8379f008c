"""Files on disk, shared by every package: atomic writes and the project's cache folder.

Every file the project writes whole goes through `write_atomic`: it is written to a temporary
name in the same folder, flushed to disk and renamed into place, so a reader (or a run killed
mid-write) sees the old file or the new one, never half of one.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

CACHE_ENV = "HAGBENCH_CACHE"
"""The environment variable that moves the cache folder."""


def cache_dir() -> Path:
    """Where CoACD decompositions, generated engine files and pretrained networks are kept:
    $HAGBENCH_CACHE, else ~/.cache/hagbench."""
    root = os.environ.get(CACHE_ENV)
    return Path(root) if root else Path.home() / ".cache" / "hagbench"


def _umask() -> int:
    """The process's umask, read without changing it where the system tells (Linux)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # elsewhere: set and put back at once
    os.umask(mask)
    return mask


def user_file_mode() -> int:
    """The mode a plainly created file gets: 0666 less the user's umask (0644 under umask 022)."""
    return 0o666 & ~_umask()


def write_with(path: Path, write: Callable[[IO[bytes]], None], mode: int | None = None) -> Path:
    """Write `path` atomically: `write` fills a temporary file beside it, which is then renamed.

    Args:
        path: The file to (re)place; its folder is created if missing.
        write: Writes the content to the binary handle it is given.
        mode: Permission bits of the new file; None gives it the usual mode under the user's
            umask, as open() would (mkstemp's own are private).

    Returns:
        `path`.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, user_file_mode() if mode is None else mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_bytes_atomic(path: Path, data: bytes) -> Path:
    """Write bytes to `path` so that readers see the old file or the new one, never half."""
    return write_with(path, lambda handle: handle.write(data))


def write_atomic(path: Path, text: str) -> Path:
    """Write UTF-8 text to `path` so that readers see the old file or the new one, never half."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json(path: Path, data: Any) -> Path:
    """Write `data` as indented JSON (with a final newline), atomically."""
    return write_atomic(path, json.dumps(data, indent=2, sort_keys=False) + "\n")
