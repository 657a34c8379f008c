"""Digests of the project's own source, for cache keys: a cached result is reused only by the code
that made it.

Every cache of the project (pretrained networks, calibrations, stored episode outcomes) puts
`source_digest` of the code its result depends on into its key. An entry is a package folder,
whose Python files are all read at any depth, or a single file; each file's path relative to the
repository is hashed with its bytes, so an edited, added, moved or removed file changes the key.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
"""The repository's root: the folder that holds the top-level packages."""


def source_files(entries: Iterable[str], root: Path = REPO_ROOT) -> list[Path]:
    """The Python files the entries name (folders recursively), in a fixed order.

    Raises:
        FileNotFoundError: An entry names nothing, so a renamed package cannot drop out unseen.
    """
    files: list[Path] = []
    for entry in entries:
        path = root / entry
        if path.is_dir():
            files.extend(sorted(p for p in path.rglob("*.py") if "__pycache__" not in p.parts))
        elif path.is_file():
            files.append(path)
        else:
            raise FileNotFoundError(f"source digest: {entry} is neither a folder nor a file under {root}")
    return files


def source_digest(entries: Iterable[str], root: Path = REPO_ROOT) -> str:
    """SHA-256 (hex) of the named source: every file's relative path and bytes, in order."""
    digest = hashlib.sha256()
    for path in source_files(entries, root):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def arrays_sha256(*arrays) -> str:
    """SHA-256 (hex) of arrays' bytes, in order: a fingerprint of computed numbers."""
    digest = hashlib.sha256()
    for array in arrays:
        digest.update(array.tobytes())
    return digest.hexdigest()
