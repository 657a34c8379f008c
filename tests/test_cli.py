"""The one CLI wrapper: any user-facing error is one line and exit code 2; a bug keeps its traceback."""

from __future__ import annotations

import pytest

from adversaries.factory import AdversaryError
from adversaries.human_logs.sessions import HumanLogsError
from backends import BackendError
from backends.world.robot import UnknownRobotError, check_robot, get_robot
from benchmarks.plumbing.cli import OneLineParser, non_negative_int, positive_int, run_main
from benchmarks.plumbing.presets import PresetError, train_settings
from grasp_net.checkpoint import CheckpointError
from objects.support.errors import HagbenchError, ObjectError


@pytest.mark.parametrize("error", [AdversaryError, HumanLogsError, BackendError, PresetError, CheckpointError,
                                   ObjectError])
def test_every_user_error_is_one_line_and_exit_code_2(error, capsys):
    def body(argv):
        raise error("what was wrong; choose from a, b")

    assert run_main("python -m some.command", body, []) == 2
    assert capsys.readouterr().err == "python -m some.command: error: what was wrong; choose from a, b\n"


def test_a_bug_is_not_hidden():
    def body(argv):
        raise RuntimeError("a bug")

    with pytest.raises(RuntimeError, match="a bug"):
        run_main("prog", body, [])


def test_a_bad_option_and_a_bad_preset_share_the_base(capsys):
    parser = OneLineParser(prog="prog")
    parser.add_argument("--n", type=int)
    assert run_main("prog", lambda argv: parser.parse_args(argv), ["--n", "x"]) == 2
    assert capsys.readouterr().err.startswith("prog: error: argument --n: invalid int value")
    with pytest.raises(HagbenchError, match="unknown preset 'huge'; choose from smoke, standard, paper"):
        train_settings("huge")


def test_an_unknown_robot_is_refused_in_one_place_naming_the_valid_ones(capsys):
    for call in (check_robot, get_robot):
        with pytest.raises(UnknownRobotError) as raised:
            call("ur5")
        assert str(raised.value) == "unknown robot 'ur5'; choose from baxter, gripper"
    assert issubclass(UnknownRobotError, ValueError)  # what get_robot raised before
    assert run_main("prog", lambda argv: get_robot("ur5"), []) == 2
    assert capsys.readouterr().err == "prog: error: unknown robot 'ur5'; choose from baxter, gripper\n"


@pytest.mark.parametrize(
    ("option", "kind", "value", "line"),
    [
        ("--workers", positive_int, "0", "prog: error: argument --workers: must be at least 1, got 0\n"),
        ("--workers", positive_int, "-3", "prog: error: argument --workers: must be at least 1, got -3\n"),
        ("--workers", positive_int, "two", "prog: error: argument --workers: invalid int value: 'two'\n"),
        ("--seed", non_negative_int, "-1", "prog: error: argument --seed: must be a whole number >= 0, got -1\n"),
        ("--seed", non_negative_int, "1.5", "prog: error: argument --seed: invalid int value: '1.5'\n"),
    ],
)
def test_a_count_option_is_checked_where_it_is_parsed(capsys, option, kind, value, line):
    parser = OneLineParser(prog="prog")
    parser.add_argument(option, type=kind)
    assert run_main("prog", lambda argv: parser.parse_args(argv), [option, value]) == 2
    assert capsys.readouterr().err == line


def test_a_count_option_takes_its_least_value():
    assert (positive_int("1"), non_negative_int("0"), non_negative_int("7")) == (1, 0, 7)


def test_the_body_s_exit_code_passes_through():
    assert run_main("prog", lambda argv: None, []) == 0
    assert run_main("prog", lambda argv: 130, []) == 130
