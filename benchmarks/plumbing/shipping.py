"""Folders that travel with a task to a worker that may run on another machine, and back.

A dask worker on another machine sees neither the driver's cache (the pretrained network) nor
its data (the study's human logs), and the driver alone writes a run's output. So a task takes
its input folders with it, as `Shipped` (the files' bytes and their digest): the worker lands
them in its own cache under that digest (once per machine; a landed folder is checked against
the digest) and works in a temporary folder, whose files it returns for the driver to write.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from objects.support.errors import HagbenchError
from objects.support.files import cache_dir, write_bytes_atomic

SHIPPED_FOLDER = "shipped"
"""Where a worker keeps landed folders, inside its cache (cache_dir())."""


class ShippingError(HagbenchError):
    """A landed folder whose files do not match what was shipped."""


def pack(folder: Path) -> dict[str, bytes]:
    """Every file under `folder`, by its path relative to it."""
    folder = Path(folder)
    return {path.relative_to(folder).as_posix(): path.read_bytes() for path in sorted(folder.rglob("*"))
            if path.is_file() and not path.name.endswith(".lock")}


def unpack(files: dict[str, bytes], folder: Path) -> None:
    """Write packed files under `folder`, each atomically."""
    for relative, data in files.items():
        write_bytes_atomic(Path(folder) / relative, data)


def _digest(files: dict[str, bytes]) -> str:
    digest = hashlib.sha256()
    for relative in sorted(files):
        digest.update(relative.encode())
        digest.update(hashlib.sha256(files[relative]).digest())
    return digest.hexdigest()


@dataclass(frozen=True)
class Shipped:
    """A folder's files and their digest."""

    files: dict[str, bytes] = field(repr=False, hash=False, compare=False)
    sha256: str = ""

    @classmethod
    def of(cls, folder: Path) -> Shipped:
        files = pack(folder)
        return cls(files, _digest(files))

    @classmethod
    def file(cls, path: Path) -> Shipped:
        """One file, landed under its own name."""
        files = {Path(path).name: Path(path).read_bytes()}
        return cls(files, _digest(files))

    def land(self) -> Path:
        """The folder on this machine: cache_dir()/shipped/<digest>, written the first time.

        Raises:
            ShippingError: If the files do not match the digest.
        """
        if _digest(self.files) != self.sha256:
            raise ShippingError(f"shipped folder {self.sha256[:12]}: its files do not match its digest")
        folder = cache_dir() / SHIPPED_FOLDER / self.sha256
        if not all((folder / relative).is_file() for relative in self.files):
            unpack(self.files, folder)
        return folder
