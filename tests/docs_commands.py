"""The commands that the README and the docs show: found once, for the tests that check them
(tests/test_docs_commands.py: each is one its parser takes; tests/test_docs_commands_run.py: each
runs, at its smallest sizes)."""

from __future__ import annotations

import importlib
import importlib.util
import re
import shlex

from tests.conftest import REPO_ROOT

PAGES = [REPO_ROOT / "README.md", *sorted(p for p in (REPO_ROOT / "docs").glob("*.md"))]
COMMAND = re.compile(r"python -m (benchmarks[\w.]*)((?: +[^`|#\n]*)?)")
PLACEHOLDER = re.compile(r"\b[A-Z][A-Z_]{2,}\b")


def documented() -> list[tuple[str, str, list[str]]]:
    """(where, module, arguments) of each documented command with nothing left to fill in."""
    found = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8").replace("\\\n", " ")
        for number, line in enumerate(text.splitlines(), 1):
            for module, rest in COMMAND.findall(line):
                rest = rest.strip().rstrip(")`.,;:")
                # Synopses ("[--objects ...]", "--suite ..."), commands with a placeholder to fill in
                # (RUN_A, DIR, FILE, HOST) and bare mentions of a module are not commands as written.
                if not rest or any(mark in rest for mark in ("[", "...", "<", "|")) or rest.startswith(":") \
                        or PLACEHOLDER.search(rest):
                    continue
                try:
                    args = shlex.split(rest)
                except ValueError:
                    continue
                found.append((f"{page.relative_to(REPO_ROOT)}:{number}", module, args))
    return found


def main_of(module: str):
    """The main() of `python -m module`."""
    name = f"{module}.__main__" if importlib.util.find_spec(module).submodule_search_locations else module
    return importlib.import_module(name).main


DOCUMENTED = documented()
"""(where, module, arguments) of every documented command, README first, then docs/*.md by name."""
