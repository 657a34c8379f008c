"""The commands the README and the docs show are the commands' own: every option they name is one
of its command's, with a value it takes.

Each documented `python -m benchmarks...` line is given to that command's main(), in this
process, up to its parser (argparse's parse_args) and no further: nothing runs, so the check is
cheap. A documented option that was renamed or removed fails here, naming the page and the line.
The dated measurements under docs/results/ are records of their day and are not checked.
"""

from __future__ import annotations

import argparse

import pytest

from objects.support.errors import HagbenchError
from tests.docs_commands import DOCUMENTED, main_of


class _Parsed(Exception):
    """Raised once the command's parser has read its arguments: the check stops there."""


def test_the_docs_show_the_commands():
    modules = {module for _, module, _ in DOCUMENTED}
    assert {"benchmarks.run", "benchmarks.calibrate", "benchmarks.perf", "benchmarks.human"} <= modules
    assert len(DOCUMENTED) >= 20


@pytest.mark.parametrize(("where", "module", "args"), DOCUMENTED, ids=[w for w, _, _ in DOCUMENTED])
def test_a_documented_command_is_one_its_parser_takes(monkeypatch, capsys, where, module, args):
    parse_args = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, argv=None, namespace=None):
        parse_args(self, argv, namespace)
        raise _Parsed

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)
    try:
        code = main_of(module)(args)
    except _Parsed:
        return
    except SystemExit as stop:  # --help, or argparse's own error
        assert stop.code == 0, f"{where}: {module} {' '.join(args)}: {capsys.readouterr().err.strip()}"
        return
    except HagbenchError as error:
        pytest.fail(f"{where}: {module} {' '.join(args)}: {error}")
    assert code != 2, f"{where}: {module} {' '.join(args)}: {capsys.readouterr().err.strip()}"
