"""The human-log reader, the log-driven adversaries and their CLI, on the study's real logs.

Expected values are counted here from the raw files with plain string splitting, so the reader
is checked against an independent count, not against itself.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from adversaries.base import PostLiftObservation
from adversaries.human_logs.log_reader import LOGS_ENV_VAR, read_human_logs, resolve_logs_dir
from adversaries.human_logs.log_summary import summarize
from adversaries.human_logs.sessions import (
    HumanLogs,
    HumanLogsError,
    LogsNotFoundError,
    ReadIssue,
    UnknownObjectError,
    UnknownSessionError,
)
from adversaries.replay import HumanModelAdversary, ReplayAdversary
from backends.protocol.pushes import DIRECTION_BY_NAME, DIRECTION_NAMES
from tests.conftest import run_here, run_inline

REPO = Path(__file__).resolve().parents[1]

# Written out again here, on purpose: the test states the mapping it expects.
OBJECT_OF_XML = {
    "bottle.xml": "bottle",
    "cube.xml": "t-shape",
    "half-nut.xml": "half-nut",
    "round-nut.xml": "round-nut",
    "new_cube.xml": "stick",
}
PILOT_IDS = {4, 6, 16, 20, 21, 24, 26, 41, 43, 47, 51, 53, 56}


def raw_sessions(data: Path) -> dict[int, dict]:
    """Each study session's object and pushes (episode, kept, name) in the logs folder `data`, by
    plain splitting."""
    sessions = {}
    for config in (data / "logs" / "config").glob("config_log*.txt"):
        session_id = int(config.stem.removeprefix("config_log"))
        xml = next(
            line.split(":", 1)[1].strip()
            for line in config.read_text().splitlines()
            if line.startswith("object_xml:")
        )
        error_log = data / "logs" / "human" / f"human_error_log{session_id}.txt"
        pushes = [
            (int(fields[0]), float(fields[1]) == 1.0, fields[3])
            for fields in (line.split() for line in error_log.read_text().splitlines())
            if fields
        ]
        reward_log = data / "logs" / "human" / f"human_reward_log{session_id}.txt"
        episodes = [line for line in reward_log.read_text().splitlines() if line.strip()]
        sessions[session_id] = {"object": OBJECT_OF_XML[xml], "pushes": pushes, "episodes": len(episodes)}
    return sessions


def observation(lift_index: int) -> PostLiftObservation:
    return PostLiftObservation(
        image=np.zeros((4, 4, 3), dtype=np.uint8),
        object_position=np.zeros(3),
        object_quaternion=np.array([1.0, 0.0, 0.0, 0.0]),
        grasp_xy=(0.0, 0.0),
        grasp_theta=0.0,
        lift_index=lift_index,
    )


def frequency_tolerance(samples: int) -> float:
    """Four standard errors of a sampled frequency at its widest (p = 0.5).

    A correct sampler misses by more with probability below 1e-4 per direction; the seed is
    fixed anyway, so this only guards against a seed that happens to be unlucky.
    """
    return 4.0 * math.sqrt(0.25 / samples)


@pytest.fixture(scope="module")
def logs(human_logs_dir) -> HumanLogs:
    return read_human_logs(human_logs_dir)


@pytest.fixture(scope="module")
def raw(human_logs_dir) -> dict[int, dict]:
    return raw_sessions(human_logs_dir)


def test_totals_match_an_independent_count_of_the_raw_files(logs: HumanLogs, raw: dict[int, dict]) -> None:
    summary = summarize(logs)
    all_pushes = [push for session in raw.values() for push in session["pushes"]]
    raw_by_direction = Counter(name for _, _, name in all_pushes)

    assert logs.issues == ()
    assert summary["total"]["sessions"] == len(raw) == 25
    assert summary["total"]["pushes"] == len(all_pushes) == 580
    assert summary["total"]["by_direction"] == {name: raw_by_direction[name] for name in DIRECTION_NAMES}
    for name in OBJECT_OF_XML.values():
        on_object = [push for s in raw.values() if s["object"] == name for push in s["pushes"]]
        counts = Counter(direction for _, _, direction in on_object)
        assert summary["objects"][name]["sessions"] == 5
        assert summary["objects"][name]["pushes"] == len(on_object)
        assert summary["objects"][name]["by_direction"] == {d: counts[d] for d in DIRECTION_NAMES}
    for session_id, session in raw.items():
        row = summary["sessions"][str(session_id)]
        assert row["object"] == session["object"]
        assert row["pushes"] == len(session["pushes"])
        assert row["robot_held_rate"] == pytest.approx(
            sum(kept for _, kept, _ in session["pushes"]) / len(session["pushes"])
        )
    assert {session.session_id for session in logs.pilots} == PILOT_IDS
    assert all(session.object_name is None and not session.pushes for session in logs.pilots)
    assert set(summary["pilots"]) == {str(i) for i in PILOT_IDS}
    # Pilot 4: two columns, eight runs (its episode numbers restart at 0 seven times).
    assert summary["pilots"]["4"] == {
        "episodes": 69, "runs": 8, "grasp_success_rate": 34 / 69, "has_rewards": False
    }


def test_config_values_read_from_int_and_float_force_tables(logs: HumanLogs) -> None:
    round_nut = logs.session(110)  # Its force table is written in ints ("-6 0 0 0 0 0").
    assert (round_nut.object_name, round_nut.alpha, round_nut.force_n, round_nut.down_force_n) == (
        "round-nut", 0.2, 6.0, 1.0
    )
    t_shape = logs.session(125)  # Floats, and the one T-shape session pushed at 3.5.
    assert (t_shape.object_name, t_shape.alpha, t_shape.force_n, t_shape.down_force_n) == (
        "t-shape", 0.25, 3.5, 0.3
    )
    assert t_shape.force_table[2] == (0.0, -3.5, 0.0, 0.0, 0.0, 0.0)


def test_the_fifty_episode_session_is_read_whole(logs: HumanLogs, raw: dict[int, dict]) -> None:
    session = logs.session(125)
    assert raw[125]["episodes"] == 50
    assert [record.episode for record in session.episodes] == list(range(50))
    assert [(p.episode, p.robot_kept, p.direction.name) for p in session.pushes] == raw[125]["pushes"]
    assert [p.episode for p in session.pushes][-6:] == [44, 45, 46, 47, 48, 49]


def write_session(
    root: Path, session_id: int, error_lines: list[str], reward_lines: list[str], config: str | None
) -> None:
    (root / "logs" / "human").mkdir(parents=True, exist_ok=True)
    (root / "logs" / "config").mkdir(parents=True, exist_ok=True)
    human = root / "logs" / "human"
    (human / f"human_error_log{session_id}.txt").write_text("\n".join(error_lines) + "\n")
    (human / f"human_reward_log{session_id}.txt").write_text("\n".join(reward_lines) + "\n")
    if config is not None:
        (root / "logs" / "config" / f"config_log{session_id}.txt").write_text(config)


def config_text(object_xml: str = "bottle.xml", force: str = "3.5", down_row: str = "0 0 -1 0 0 0") -> str:
    rows = [
        "0 0 0 0 0 0",
        f"-{force} 0 0 0 0 0",
        f"0 -{force} 0 0 0 0",
        f"{force} 0 0 0 0 0",
        f"0 {force} 0 0 0 0",
        f"0 0 {force} 0 0 0",
        down_row,
    ]
    return "\n".join(
        ["Begin time: 2019-02-19 19:09:36", "", "Config params: ", f"object_xml: {object_xml}", "",
         "Other params: ", "alpha: 0.2", "", "Force config: ", *rows, "", "0:nothing", "1:left", "2:outward",
         "3:right", "4:inside", "5:up", "6:down", ""]
    )


def issue_lines(issues: tuple[ReadIssue, ...], file_name: str) -> list[int | None]:
    return sorted((issue.line_no for issue in issues if issue.path.name == file_name), key=lambda n: n or 0)


def test_every_malformed_line_is_named_and_skipped(tmp_path: Path) -> None:
    lifted = (0, 10, 11, 12, 14, 15, 17)
    rewards = [f"{e} {int(e in lifted)} {int(e in lifted)}" for e in range(20)]
    rewards[3] = "3 0 0 extra"  # line 4: four columns
    rewards[5] = "5 1 zz"  # line 6: reward not a number
    rewards[6] = "6 2 0"  # line 7: grasp success not 0/1
    rewards[7] = "7.5 0 0"  # line 8: episode not a whole number
    rewards[8] = "4 0 0"  # line 9: episode out of order
    errors = [
        "0 1 4 inside",  # 1: good
        "",  # 2: blank, skipped without an issue
        "10 0 2",  # 3: three columns
        "11 0.x 6 down",  # 4: bad float
        "12 0 9 nine",  # 5: unknown action index
        "13 0 0 nothing",  # 6: action 0 is no push
        "14 1 2 left",  # 7: index and name disagree
        "abc 1 2 outward",  # 8: episode not a number
        "   ",  # 9: blank
        "15 1.0 6 down",  # 10: good
        "15 0 3 right",  # 11: a second push on episode 15
        "16 0 3 right",  # 12: episode 16 was no lift
        "17 2 3 right",  # 13: outcome not 0/1
        "17 0 3 right 4",  # 14: five columns
    ]
    write_session(tmp_path, 201, errors, rewards, config_text())

    logs = read_human_logs(tmp_path)

    session = logs.session(201)
    assert [(p.episode, p.robot_kept, p.direction.name) for p in session.pushes] == [
        (0, True, "inside"),
        (15, True, "down"),
    ]
    assert issue_lines(logs.issues, "human_error_log201.txt") == [3, 4, 5, 6, 7, 8, 11, 12, 13, 14]
    assert issue_lines(logs.issues, "human_reward_log201.txt") == [4, 6, 7, 8, 9]
    assert [record.episode for record in session.episodes] == [0, 1, 2, 4, *range(9, 20)]
    by_line = {(i.path.name, i.line_no): i for i in logs.issues}
    assert by_line[("human_error_log201.txt", 5)].why == "action '9' is not a push index 1..6"
    assert by_line[("human_error_log201.txt", 5)].text == "12 0 9 nine"
    assert by_line[("human_error_log201.txt", 7)].why == (
        "action 2 is 'outward' in backends.protocol.pushes; the line says 'left'"
    )
    assert str(by_line[("human_reward_log201.txt", 6)]).endswith(
        "human_reward_log201.txt:6: reward 'zz' is not a number [5 1 zz]"
    )


def test_bad_configs_are_named_and_their_sessions_skipped_or_degraded(tmp_path: Path) -> None:
    write_session(tmp_path, 301, ["0 1 1 left"], ["0 1 1"], config_text(object_xml="teapot.xml"))
    write_session(tmp_path, 302, ["0 1 1 left"], ["0 1 1"], config_text(down_row="0 0 -1 0 0"))
    write_session(tmp_path, 303, ["0 1 1 left"], ["0 1 1"], config_text(down_row="0 1 0 0 0 0"))
    write_session(tmp_path, 304, ["0 1 1 left"], [], None)  # An error log with an empty reward log.

    logs = read_human_logs(tmp_path)

    assert [session.session_id for session in logs.sessions] == [302, 303, 304]
    by_file = {issue.path.name: issue for issue in logs.issues}
    assert by_file["config_log301.txt"].line_no == 4
    assert by_file["config_log301.txt"].why.startswith("unknown object_xml 'teapot.xml'")
    # A five-number row (line 16), which leaves the table one row short (named at its header).
    assert issue_lines(logs.issues, "config_log302.txt") == [9, 16]
    assert logs.session(302).force_n is None
    assert (by_file["config_log303.txt"].line_no, logs.session(303).force_table) == (16, None)
    assert logs.session(302).alpha == 0.2  # The rest of the config still counts.
    assert by_file["human_error_log304.txt"].line_no == 1  # A push without a lift.
    assert logs.pilots[0].session_id == 304


def test_ints_and_floats_are_both_accepted(tmp_path: Path) -> None:
    write_session(
        tmp_path,
        401,
        ["0 1 1 left", "1 0.0 2 outward", "2.0 1.0 3 right", "3 0 4.0 inside"],
        ["0 1 1", "1 1.0 0.8", "2.0 1 1.0", "3 1.0 0.8"],
        config_text(force="3"),
    )
    logs = read_human_logs(tmp_path)
    session = logs.session(401)
    assert logs.issues == ()
    assert [(p.episode, p.robot_kept, p.direction.name) for p in session.pushes] == [
        (0, True, "left"), (1, False, "outward"), (2, True, "right"), (3, False, "inside"),
    ]
    assert [record.reward for record in session.episodes] == [1.0, 0.8, 1.0, 0.8]
    assert (session.force_n, session.down_force_n) == (3.0, 1.0)


def test_replay_reproduces_a_session_push_by_push(logs: HumanLogs, raw: dict[int, dict]) -> None:
    adversary = ReplayAdversary(logs.sessions, 113)
    rng = np.random.default_rng(0)
    logged = [name for _, _, name in raw[113]["pushes"]]

    played = [adversary.choose(observation(k), rng) for k in range(len(logged) + 3)]

    assert adversary.name == "replay:113"
    assert played[: len(logged)] == [DIRECTION_BY_NAME[name] for name in logged]
    assert played[len(logged):] == [None, None, None]


def test_unknown_session_and_object_name_the_valid_ones(logs: HumanLogs) -> None:
    valid_ids = ", ".join(str(i) for i in range(101, 126))
    with pytest.raises(UnknownSessionError) as raised:
        ReplayAdversary(logs.sessions, 4)  # A pilot: it has rewards, but no config and no pushes.
    assert str(raised.value) == f"no study session 4 in the human logs; choose from {valid_ids}"
    with pytest.raises(UnknownObjectError) as raised:
        HumanModelAdversary(logs.sessions, "cube")
    assert str(raised.value) == (
        "no study session on object 'cube' in the human logs; "
        "choose from bottle, t-shape, half-nut, round-nut, stick"
    )
    with pytest.raises(HumanLogsError, match="phases must be a whole number >= 1, got 0"):
        HumanModelAdversary(logs.sessions, "stick", phases=0)


def test_human_model_samples_approach_the_empirical_distribution(
    logs: HumanLogs, raw: dict[int, dict]
) -> None:
    logged = Counter(name for s in raw.values() if s["object"] == "round-nut" for _, _, name in s["pushes"])
    empirical = {name: logged[name] / sum(logged.values()) for name in DIRECTION_NAMES}
    adversary = HumanModelAdversary(logs.sessions, "round-nut")
    rng = np.random.default_rng(20190219)
    samples = 4000

    drawn = Counter(adversary.choose(observation(k % 40), rng).name for k in range(samples))

    tolerance = frequency_tolerance(samples)
    assert adversary.name == "human-model:round-nut"
    assert adversary.distribution() == pytest.approx(empirical)
    for name in DIRECTION_NAMES:
        assert abs(drawn[name] / samples - empirical[name]) < tolerance, name
    # The check has teeth: a uniform sampler would miss the logged distribution by far more.
    assert max(abs(p - 1 / 6) for p in empirical.values()) > 3 * tolerance


def test_human_model_phases_split_each_session_and_follow_the_lift(
    logs: HumanLogs, raw: dict[int, dict]
) -> None:
    early, late = Counter(), Counter()
    for session in raw.values():
        if session["object"] == "t-shape":
            half = len(session["pushes"]) / 2
            for k, (_, _, name) in enumerate(session["pushes"]):
                (early if k < half else late)[name] += 1
    adversary = HumanModelAdversary(logs.sessions, "t-shape", phases=2, session_lifts=20)
    rng = np.random.default_rng(7)
    samples = 3000

    drawn_late = Counter(adversary.choose(observation(10 + k % 30), rng).name for k in range(samples))

    assert [adversary.phase_of(k) for k in (0, 9, 10, 19, 20, 500)] == [0, 0, 1, 1, 1, 1]
    early_share = {n: early[n] / sum(early.values()) for n in DIRECTION_NAMES}
    assert adversary.distribution(0) == pytest.approx(early_share)
    late_share = {n: late[n] / sum(late.values()) for n in DIRECTION_NAMES}
    assert adversary.distribution(1) == pytest.approx(late_share)
    for name in DIRECTION_NAMES:
        assert abs(drawn_late[name] / samples - late_share[name]) < frequency_tolerance(samples), name


def test_resolve_logs_dir_prefers_the_cli_then_the_environment(tmp_path: Path, monkeypatch) -> None:
    cli_dir, env_dir = tmp_path / "cli", tmp_path / "env"
    for folder in (cli_dir, env_dir):
        (folder / "logs" / "human").mkdir(parents=True)
    monkeypatch.setenv(LOGS_ENV_VAR, str(env_dir))
    assert resolve_logs_dir(str(cli_dir)) == cli_dir
    assert resolve_logs_dir(None) == env_dir
    monkeypatch.delenv(LOGS_ENV_VAR)
    with pytest.raises(LogsNotFoundError) as raised:
        resolve_logs_dir(None)
    assert str(raised.value) == (
        "no human logs folder given: the study 'Robot Learning via Human Adversarial Games' "
        "(Duan et al., IROS 2019) published its logs; point --human-logs or HAGBENCH_HUMAN_LOGS "
        "at the folder that holds their logs/ (logs/config, logs/human)"
    )
    with pytest.raises(LogsNotFoundError, match="looks like logs/ itself"):
        resolve_logs_dir(str(cli_dir / "logs"))


def run_cli(*args: str, env_logs: str | None = None) -> subprocess.CompletedProcess[str]:
    env = {key: value for key, value in os.environ.items() if key != LOGS_ENV_VAR}
    if env_logs is not None:
        env[LOGS_ENV_VAR] = env_logs
    return subprocess.run(
        [sys.executable, "-m", "benchmarks.human_logs", *args],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120, check=False,
    )


def test_cli_writes_the_json_and_one_plot_per_session(tmp_path: Path, raw: dict[int, dict], human_logs_dir) -> None:
    out = tmp_path / "out" / "human_logs.json"
    plots = tmp_path / "plots"

    result = run_inline("benchmarks.human_logs", str(human_logs_dir), "--json", str(out), "--plots", str(plots))

    assert result.returncode == 0, result.stderr
    assert "Per object" in result.stdout and "Read issues: none" in result.stdout
    summary = json.loads(out.read_text())
    assert list(out.parent.iterdir()) == [out]  # The temporary file was renamed, not left behind.
    assert set(summary["sessions"]) == {str(i) for i in range(101, 126)}
    for row in summary["sessions"].values():
        assert {"object", "alpha", "force", "pushes", "by_direction", "robot_held_rate"} <= set(row)
    assert set(summary["objects"]) == set(OBJECT_OF_XML.values())
    for row in [*summary["objects"].values(), summary["total"]]:
        assert {"sessions", "pushes", "by_direction"} <= set(row)
    assert summary["total"]["pushes"] == sum(len(s["pushes"]) for s in raw.values())
    assert summary["read_issues"] == []
    pngs = sorted(plots.glob("session_*.png"))
    assert [p.name for p in pngs] == [f"session_{i}.png" for i in range(101, 126)]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000 for p in pngs)


def test_cli_reads_the_folder_from_the_environment(tmp_path: Path, human_logs_dir) -> None:
    out = tmp_path / "summary.json"
    result = run_cli("--json", str(out), env_logs=str(human_logs_dir))
    assert result.returncode == 0, result.stderr
    assert json.loads(out.read_text())["total"]["sessions"] == 25


def test_cli_bad_input_is_one_line_and_exit_code_2(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.delenv(LOGS_ENV_VAR, raising=False)
    cases = [
        (["--human-logs", str(tmp_path / "missing")], "does not exist"),
        ([str(tmp_path)], "has no logs/ folder"),
        ([], "no human logs folder given"),
        (["--no-such-option"], "unrecognized arguments"),
    ]
    for args, expected in cases:
        code, stderr = run_here(capsys, "benchmarks.human_logs", *args)
        assert code == 2, args
        assert stderr.count("\n") == 1 and expected in stderr, stderr
        assert "Traceback" not in stderr
    # The command itself: exit status 2, one line, nothing on stdout.
    result = run_cli()
    assert result.returncode == 2 and result.stdout == "" and result.stderr.count("\n") == 1, result.stderr
