"""Finds the study's human logs folder and reads it into adversaries.human_logs.sessions' data model.

The folder comes from the command line or the HAGBENCH_HUMAN_LOGS variable (resolve_logs_dir)
and must hold the study's `logs/` (format: adversaries.human_logs.log_format). read_human_logs reads every
session in it; each line it cannot use is skipped and named (file and line number) in the
result's issues, instead of guessed at.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

from adversaries.human_logs.log_format import (
    CONFIG_FILE,
    ERROR_FILE,
    FORCE_COLUMNS,
    FORCE_ROWS,
    LEGEND_LINE,
    OBJECT_BY_MODEL_FILE,
    REWARD_FILE,
    SETTING_LINE,
)
from adversaries.human_logs.sessions import (
    EpisodeRecord,
    HumanLogs,
    LoggedPush,
    LogsNotFoundError,
    ReadIssue,
    SessionLog,
)
from backends.protocol.pushes import DIRECTION_BY_INDEX, NOTHING_INDEX, NOTHING_NAME, PUSH_DIRECTIONS

LOGS_ENV_VAR = "HAGBENCH_HUMAN_LOGS"
"""The environment variable that names the logs folder when the command line does not."""

_PARALLEL_TOLERANCE = 1e-6


def resolve_logs_dir(cli_value: str | None) -> Path:
    """Find the folder that holds the study's `logs/`.

    Args:
        cli_value: The folder given on the command line, if any; it wins over the environment.

    Returns:
        The folder, which holds `logs/human/`.

    Raises:
        LogsNotFoundError: If neither the argument nor HAGBENCH_HUMAN_LOGS names one, or the one
            named does not exist or holds no `logs/human/`.
    """
    if cli_value:
        return check_logs_dir(Path(cli_value), source="the command line")
    env_value = os.environ.get(LOGS_ENV_VAR)
    if env_value:
        return check_logs_dir(Path(env_value), source=LOGS_ENV_VAR)
    raise LogsNotFoundError(
        "no human logs folder given: the study 'Robot Learning via Human Adversarial Games' "
        "(Duan et al., IROS 2019) published its logs; point --human-logs or "
        f"{LOGS_ENV_VAR} at the folder that holds their logs/ (logs/config, logs/human)"
    )


def check_logs_dir(root: Path, source: str | None = None) -> Path:
    """Check that `root` holds the study's `logs/human/`, and return it.

    Args:
        root: The folder to check.
        source: Where the folder came from, for the message ("the command line", a variable).

    Raises:
        LogsNotFoundError: If it does not; the message says which folder was expected.
    """
    origin = f" (from {source})" if source else ""
    if not root.is_dir():
        raise LogsNotFoundError(
            f"human logs folder {root}{origin} does not exist; give the folder that holds logs/"
        )
    logs = root / "logs"
    if not logs.is_dir():
        looks_like_logs = (root / "human").is_dir()
        hint = f" (it looks like logs/ itself: give its parent {root.parent})" if looks_like_logs else ""
        raise LogsNotFoundError(
            f"{root}{origin} has no logs/ folder{hint}; give the folder that holds logs/"
        )
    if not (logs / "human").is_dir():
        raise LogsNotFoundError(f"{logs}{origin} has no human/ folder of human_reward_logN.txt files")
    return root


def read_human_logs(root: Path) -> HumanLogs:
    """Read every session under `root/logs/`.

    A session needs a reward log. With a config it is a study session; without, a pilot (its
    object is unknown, so it gets none). A missing error log means no pushes. Lines that cannot
    be used are skipped and named in the result's `issues`.

    Args:
        root: The folder that holds `logs/`.

    Returns:
        The sessions, ordered by id, and the read issues.

    Raises:
        LogsNotFoundError: If `root` holds no `logs/human/`.
    """
    check_logs_dir(root)
    issues: list[ReadIssue] = []
    config_dir = root / "logs" / "config"
    human_dir = root / "logs" / "human"
    if not config_dir.is_dir():
        issues.append(ReadIssue(config_dir, None, "", "no config folder: every session reads as a pilot"))
    configs = _files_by_id(config_dir, CONFIG_FILE)
    errors = _files_by_id(human_dir, ERROR_FILE)
    rewards = _files_by_id(human_dir, REWARD_FILE)

    sessions: list[SessionLog] = []
    for session_id in sorted(configs.keys() | errors.keys() | rewards.keys()):
        if session_id not in rewards:
            for orphan in (configs.get(session_id), errors.get(session_id)):
                if orphan is not None:
                    why = f"no human_reward_log{session_id}.txt beside it, so no episodes: session skipped"
                    issues.append(ReadIssue(orphan, None, "", why))
            continue
        session = _read_session(session_id, configs.get(session_id), errors.get(session_id),
                                rewards[session_id], issues)
        if session is not None:
            sessions.append(session)
    return HumanLogs(root=root, sessions=tuple(sessions), issues=tuple(issues))


def _files_by_id(folder: Path, pattern: re.Pattern[str]) -> dict[int, Path]:
    if not folder.is_dir():
        return {}
    found: dict[int, Path] = {}
    for path in folder.iterdir():
        match = pattern.fullmatch(path.name)
        if match and path.is_file():
            found[int(match.group(1))] = path
    return found


def _read_lines(path: Path) -> list[tuple[int, str]]:
    """Non-blank lines with their 1-based numbers; blank lines are layout, not data."""
    # A stray non-UTF-8 byte becomes U+FFFD, so its line fails to parse and is reported.
    text = path.read_text(encoding="utf-8", errors="replace")
    return [(number, line.strip()) for number, line in enumerate(text.splitlines(), start=1) if line.strip()]


def _parse_number(token: str) -> float | None:
    try:
        value = float(token)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _parse_index(token: str) -> int | None:
    """An integer written as `3` or `3.0` (the logs use both); None for anything else."""
    value = _parse_number(token)
    if value is None or value != int(value):
        return None
    return int(value)


def _parse_flag(token: str) -> bool | None:
    """0/1 written as an int or a float; None for anything else."""
    value = _parse_number(token)
    return None if value not in (0.0, 1.0) else value == 1.0


@dataclass(frozen=True)
class _Config:
    model_file: str
    object_name: str
    alpha: float | None
    force_n: float | None
    down_force_n: float | None
    force_table: tuple[tuple[float, ...], ...] | None


def _read_session(
    session_id: int,
    config_path: Path | None,
    error_path: Path | None,
    reward_path: Path,
    issues: list[ReadIssue],
) -> SessionLog | None:
    config = _read_config(config_path, session_id, issues) if config_path is not None else None
    if config_path is not None and config is None:
        return None
    is_pilot = config is None
    episodes = _read_rewards(reward_path, allow_restarts=is_pilot, issues=issues)
    pushes: tuple[LoggedPush, ...] = ()
    if error_path is not None:
        pushes = _read_pushes(error_path, episodes, issues)
    elif not is_pilot:
        why = f"no human_error_log{session_id}.txt beside it: read as a session without pushes"
        issues.append(ReadIssue(reward_path, None, "", why))
    return SessionLog(
        session_id=session_id,
        object_name=None if config is None else config.object_name,
        model_file=None if config is None else config.model_file,
        alpha=None if config is None else config.alpha,
        force_n=None if config is None else config.force_n,
        down_force_n=None if config is None else config.down_force_n,
        force_table=None if config is None else config.force_table,
        pushes=pushes,
        episodes=episodes,
        is_pilot=is_pilot,
    )


def _read_config(path: Path, session_id: int, issues: list[ReadIssue]) -> _Config | None:
    """The settings the summary and adversaries need; None (with an issue) if the object is unusable."""
    settings: dict[str, tuple[int, str]] = {}
    force_rows: list[tuple[int, str, tuple[float, ...]]] = []
    force_header_line: int | None = None
    in_force_table = False
    text = path.read_text(encoding="utf-8", errors="replace")
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            # The force table ends at the first blank line after its rows.
            in_force_table = in_force_table and not force_rows
            continue
        if line == "Force config:":
            in_force_table, force_header_line = True, line_no
            continue
        if in_force_table:
            values = [_parse_number(token) for token in line.split()]
            if len(values) != FORCE_COLUMNS or None in values:
                why = f"a force-table row needs {FORCE_COLUMNS} numbers (fx fy fz tx ty tz)"
                issues.append(ReadIssue(path, line_no, line, why))
            else:
                force_rows.append((line_no, line, tuple(float(v) for v in values if v is not None)))
            continue
        legend = LEGEND_LINE.fullmatch(line)
        if legend:
            _check_legend(path, line_no, line, int(legend.group(1)), legend.group(2), issues)
            continue
        setting = SETTING_LINE.fullmatch(line)
        if setting is None:
            why = "not a 'key: value' setting, a force-table row or a legend line"
            issues.append(ReadIssue(path, line_no, line, why))
        elif setting.group(2):
            settings[setting.group(1).strip()] = (line_no, setting.group(2).strip())

    if "object_xml" not in settings:
        issues.append(ReadIssue(path, None, "", "no object_xml setting, so no object: session skipped"))
        return None
    object_line, model_file = settings["object_xml"]
    if model_file not in OBJECT_BY_MODEL_FILE:
        known = ", ".join(OBJECT_BY_MODEL_FILE)
        why = f"unknown object_xml {model_file!r} (known: {known}): session skipped"
        issues.append(ReadIssue(path, object_line, f"object_xml: {model_file}", why))
        return None
    if "log_name" in settings:
        name_line, log_name = settings["log_name"]
        if log_name != str(session_id):
            why = f"log_name {log_name!r} differs from the file's number {session_id}; read as {session_id}"
            issues.append(ReadIssue(path, name_line, f"log_name: {log_name}", why))
    alpha = _read_alpha(path, settings, issues)
    table = _check_force_table(path, force_header_line, force_rows, issues)
    force_n = down_force_n = None
    if table is not None:
        force_n, down_force_n = _push_magnitudes(path, force_rows, table, issues)
    return _Config(model_file, OBJECT_BY_MODEL_FILE[model_file], alpha, force_n, down_force_n, table)


def _check_legend(
    path: Path, line_no: int, line: str, index: int, name: str, issues: list[ReadIssue]
) -> None:
    if index != NOTHING_INDEX and index not in DIRECTION_BY_INDEX:
        issues.append(ReadIssue(path, line_no, line, f"legend names action {index}; actions run 0..6"))
        return
    expected = NOTHING_NAME if index == NOTHING_INDEX else DIRECTION_BY_INDEX[index].name
    if name != expected:
        why = f"legend names action {index} {name!r}; backends.protocol.pushes names it {expected!r}"
        issues.append(ReadIssue(path, line_no, line, why))


def _read_alpha(path: Path, settings: dict[str, tuple[int, str]], issues: list[ReadIssue]) -> float | None:
    if "alpha" not in settings:
        issues.append(ReadIssue(path, None, "", "no alpha setting: alpha unknown"))
        return None
    line_no, text = settings["alpha"]
    alpha = _parse_number(text)
    if alpha is None or not 0.0 <= alpha <= 1.0:
        why = "alpha must be a number in [0, 1]: alpha unknown"
        issues.append(ReadIssue(path, line_no, f"alpha: {text}", why))
        return None
    return alpha


def _check_force_table(
    path: Path,
    header_line: int | None,
    rows: list[tuple[int, str, tuple[float, ...]]],
    issues: list[ReadIssue],
) -> tuple[tuple[float, ...], ...] | None:
    """The table if each row pushes along the direction backends.protocol.pushes gives its index."""
    if len(rows) != FORCE_ROWS:
        why = f"force table has {len(rows)} usable rows; expected {FORCE_ROWS} (actions 0..6): force unknown"
        issues.append(ReadIssue(path, header_line, "", why))
        return None
    usable = True
    for index, (line_no, line, values) in enumerate(rows):
        force = values[:3]
        magnitude = math.hypot(*force)
        if index == NOTHING_INDEX:
            if magnitude != 0.0:
                issues.append(ReadIssue(path, line_no, line, "the row of action 0 (nothing) must be zero"))
                usable = False
            continue
        direction = DIRECTION_BY_INDEX[index]
        along = magnitude > 0.0 and all(
            abs(f / magnitude - u) <= _PARALLEL_TOLERANCE for f, u in zip(force, direction.unit, strict=True)
        )
        if not along:
            why = f"row of action {index} ({direction.name}) does not push along {direction.unit}"
            issues.append(ReadIssue(path, line_no, line, why))
            usable = False
    if not usable:
        return None
    return tuple(values for _, _, values in rows)


def _push_magnitudes(
    path: Path,
    rows: list[tuple[int, str, tuple[float, ...]]],
    table: tuple[tuple[float, ...], ...],
    issues: list[ReadIssue],
) -> tuple[float | None, float]:
    """The common magnitude of the non-down pushes, and the down push's own (smaller) one."""
    magnitudes = {d.index: math.hypot(*table[d.index][:3]) for d in PUSH_DIRECTIONS}
    down = next(d.index for d in PUSH_DIRECTIONS if d.name == "down")
    others = {index: value for index, value in magnitudes.items() if index != down}
    first = next(iter(others.values()))
    for index, value in others.items():
        if not math.isclose(value, first, rel_tol=1e-9):
            line_no, line, _ = rows[index]
            why = f"push magnitude {value:g} differs from {first:g} of the other rows: force unknown"
            issues.append(ReadIssue(path, line_no, line, why))
            return None, magnitudes[down]
    return first, magnitudes[down]


def _episode_line(
    path: Path, line_no: int, line: str, columns: tuple[int, ...], shape: str, flag_name: str,
    issues: list[ReadIssue],
) -> tuple[int, bool, list[str]] | None:
    """A log line's episode (column 1), its 0/1 flag (column 2) and all its tokens.

    Both logs open their lines this way. A line with another column count than `columns`, or a
    bad episode or flag, is recorded in `issues` (saying it should read `shape`) and gives None.
    """
    tokens = line.split()
    if len(tokens) not in columns:
        issues.append(ReadIssue(path, line_no, line, f"expected '{shape}', got {len(tokens)} columns"))
        return None
    episode = _parse_index(tokens[0])
    if episode is None or episode < 0:
        issues.append(ReadIssue(path, line_no, line, f"episode {tokens[0]!r} is not a whole number >= 0"))
        return None
    flag = _parse_flag(tokens[1])
    if flag is None:
        issues.append(ReadIssue(path, line_no, line, f"{flag_name} {tokens[1]!r} is not 0 or 1"))
        return None
    return episode, flag, tokens


def _read_rewards(path: Path, allow_restarts: bool, issues: list[ReadIssue]) -> tuple[EpisodeRecord, ...]:
    """Reward-log lines `episode grasp_success [reward]`, in order.

    Episode numbers must rise from line to line (gaps are left by skipped lines, so they are
    allowed); pilot logs may also restart at 0, because several of them hold more than one run.
    """
    records: list[EpisodeRecord] = []
    for line_no, line in _read_lines(path):
        parsed = _episode_line(path, line_no, line, (2, 3), "episode grasp_success [reward]", "grasp success", issues)
        if parsed is None:
            continue
        episode, success, tokens = parsed
        reward = _parse_number(tokens[2]) if len(tokens) == 3 else None
        if len(tokens) == 3 and reward is None:
            issues.append(ReadIssue(path, line_no, line, f"reward {tokens[2]!r} is not a number"))
            continue
        if records and episode <= records[-1].episode and not (allow_restarts and episode == 0):
            restart = " or 0 (a new pilot run)" if allow_restarts else ""
            why = f"episode {episode} out of order; expected more than {records[-1].episode}{restart}"
            issues.append(ReadIssue(path, line_no, line, why))
            continue
        records.append(EpisodeRecord(episode, success, reward))
    return tuple(records)


def _read_pushes(
    path: Path, episodes: tuple[EpisodeRecord, ...], issues: list[ReadIssue]
) -> tuple[LoggedPush, ...]:
    """Error-log lines `episode robot_kept action_index action_name`, checked against the rewards.

    A push can only follow a lift, so a push on an episode the reward log lacks or records as a
    failed grasp is skipped; so is a second push on one episode.
    """
    # A pilot log that restarts its numbering has one line per run under an index; a push is
    # checked against the last of them (no public pilot has an error log, so this is moot there).
    lifted = {record.episode: record.grasp_success for record in episodes}
    pushes: list[LoggedPush] = []
    for line_no, line in _read_lines(path):
        parsed = _episode_line(path, line_no, line, (4,), "episode robot_kept action_index action_name", "outcome",
                               issues)
        if parsed is None:
            continue
        episode, kept, tokens = parsed
        action = _parse_index(tokens[2])
        if action not in DIRECTION_BY_INDEX:
            why = f"action {tokens[2]!r} is not a push index 1..6"
            if action == NOTHING_INDEX:
                why += " (0 is nothing, which is no push)"
            issues.append(ReadIssue(path, line_no, line, why))
            continue
        direction = DIRECTION_BY_INDEX[action]
        if tokens[3] != direction.name:
            why = f"action {action} is {direction.name!r} in backends.protocol.pushes; the line says {tokens[3]!r}"
            issues.append(ReadIssue(path, line_no, line, why))
            continue
        if pushes and episode <= pushes[-1].episode:
            why = f"episode {episode} does not follow the previous push's episode {pushes[-1].episode}"
            issues.append(ReadIssue(path, line_no, line, why))
            continue
        if not lifted.get(episode, False):
            state = "has no line" if episode not in lifted else "records a failed grasp"
            why = f"push on episode {episode}, which the reward log {state}; a push needs a lift"
            issues.append(ReadIssue(path, line_no, line, why))
            continue
        pushes.append(LoggedPush(episode, kept, direction))
    return tuple(pushes)
