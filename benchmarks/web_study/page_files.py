"""The page's files: the only files the web study serves, by a fixed table of names."""

from __future__ import annotations

from pathlib import Path

PAGE_DIR = Path(__file__).resolve().parent / "page"
THREE_DIR = PAGE_DIR / "node_modules" / "three"
STATIC: dict[str, tuple[Path, str]] = {
    "app.js": (PAGE_DIR / "app.js", "text/javascript"),
    "style.css": (PAGE_DIR / "style.css", "text/css"),
    "three.module.js": (THREE_DIR / "build" / "three.module.js", "text/javascript"),
    "three.core.js": (THREE_DIR / "build" / "three.core.js", "text/javascript"),
    "OrbitControls.js": (THREE_DIR / "examples" / "jsm" / "controls" / "OrbitControls.js", "text/javascript"),
}
"""Name in /static/<name> -> (file, media type): the page's own files and the pinned three.js
(page/package.json, installed by `npm ci --prefix benchmarks/web_study/page`, never from a CDN)."""


def missing_page_files() -> list[str]:
    """The names of STATIC whose files are not there (three.js before npm ci)."""
    return [name for name, (path, _) in STATIC.items() if not path.is_file()]
