"""Reader for the public logs of the study this project reproduces, and a summary of them.

The study "Robot Learning via Human Adversarial Games" (Duan, Wang, Pinto, Kuo, Nikolaidis,
IROS 2019) published one set of files per participant session under `logs/`:
`config/config_logN.txt` (settings and force table), `human/human_error_logN.txt` (one line per
push) and `human/human_reward_logN.txt` (one line per episode). The reader turns them into frozen
values, and names every line it cannot use (file and line number) instead of guessing.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from adversaries.pushes import (
    DIRECTION_BY_INDEX,
    DIRECTION_NAMES,
    NOTHING_INDEX,
    NOTHING_NAME,
    PUSH_DIRECTIONS,
    PushDirection,
)
from objects.catalog import STUDY_OBJECTS

LOGS_ENV_VAR = "HAGBENCH_HUMAN_LOGS"

# The logs name each object by its MuJoCo model file; objects/catalog.py holds the one table
# that maps those names to the project's objects (and why cube.xml is read as the T-shape).
OBJECT_BY_MODEL_FILE: dict[str, str] = {
    spec.study_model_file: spec.name for spec in STUDY_OBJECTS.values() if spec.study_model_file
}
OBJECT_NAMES: tuple[str, ...] = tuple(OBJECT_BY_MODEL_FILE.values())

# One force-table row per action index 0..6 (0 = nothing), each fx fy fz tx ty tz.
_FORCE_ROWS = 1 + len(PUSH_DIRECTIONS)
_FORCE_COLUMNS = 6
_PARALLEL_TOLERANCE = 1e-6

_CONFIG_FILE = re.compile(r"config_log(\d+)\.txt")
_ERROR_FILE = re.compile(r"human_error_log(\d+)\.txt")
_REWARD_FILE = re.compile(r"human_reward_log(\d+)\.txt")
_LEGEND_LINE = re.compile(r"(\d+):(\S+)")
_SETTING_LINE = re.compile(r"([^:]+):\s*(.*)")


class HumanLogsError(ValueError):
    """The human logs cannot be found or used as asked; the message says why and what would work."""


class LogsNotFoundError(HumanLogsError):
    """No usable logs folder was named, or the one named does not hold the study's logs."""


class UnknownSessionError(HumanLogsError):
    """A session id that is not among the logs' study sessions."""


class UnknownObjectError(HumanLogsError):
    """An object name that no study session in the logs used."""


@dataclass(frozen=True)
class ReadIssue:
    """Something in the logs the reader could not use, and skipped.

    Attributes:
        path: The file it is in.
        line_no: Its 1-based line number, or None when it concerns the file as a whole.
        text: The offending line as read (empty for a whole-file issue).
        why: What was wrong, and what was expected.
    """

    path: Path
    line_no: int | None
    text: str
    why: str

    def __str__(self) -> str:
        where = f"{self.path}:{self.line_no}" if self.line_no is not None else str(self.path)
        shown = f" [{self.text}]" if self.text else ""
        return f"{where}: {self.why}{shown}"


@dataclass(frozen=True)
class LoggedPush:
    """One push a participant made.

    Attributes:
        episode: 0-based episode index in the session.
        robot_kept: True if the robot still held the object after the push, False if the person
            snatched it.
        direction: The push direction, from adversaries.pushes.
    """

    episode: int
    robot_kept: bool
    direction: PushDirection


@dataclass(frozen=True)
class EpisodeRecord:
    """One line of a reward log.

    Attributes:
        episode: Episode index as logged (0-based; pilot logs restart at 0 for each run).
        grasp_success: True if the robot lifted the object.
        reward: The robot's reward (1, 1 - alpha or 0), or None in the two-column pilot logs.
    """

    episode: int
    grasp_success: bool
    reward: float | None


@dataclass(frozen=True)
class SessionLog:
    """One participant session (or one pilot reward log).

    Attributes:
        session_id: The number N in the file names.
        object_name: The project's name for the object (OBJECT_BY_MODEL_FILE), None for a pilot.
        model_file: The object's model file as the config names it, None for a pilot.
        alpha: The study's adversary weight for the session, None if unknown.
        force_n: The push magnitude of the left/outward/right/inside/up rows, None if unknown.
        down_force_n: The (smaller) magnitude of the down row, None if unknown.
        force_table: Rows fx fy fz tx ty tz indexed by action 0..6, None if unusable.
        pushes: The person's pushes, in episode order.
        episodes: The reward log's lines, in file order.
        is_pilot: True for a reward log with no config (the study's pilot sessions).
    """

    session_id: int
    object_name: str | None
    model_file: str | None
    alpha: float | None
    force_n: float | None
    down_force_n: float | None
    force_table: tuple[tuple[float, ...], ...] | None
    pushes: tuple[LoggedPush, ...]
    episodes: tuple[EpisodeRecord, ...]
    is_pilot: bool

    @property
    def lift_count(self) -> int:
        """How many episodes lifted the object."""
        return sum(record.grasp_success for record in self.episodes)

    @property
    def run_count(self) -> int:
        """How many runs the reward log holds: each restart of the episode numbering begins one."""
        previous: int | None = None
        runs = 0
        for record in self.episodes:
            if previous is None or record.episode <= previous:
                runs += 1
            previous = record.episode
        return runs

    @property
    def grasp_success_rate(self) -> float | None:
        """Fraction of episodes that lifted the object, None without episodes."""
        return self.lift_count / len(self.episodes) if self.episodes else None

    @property
    def robot_held_rate(self) -> float | None:
        """Fraction of pushes after which the robot still held the object, None without pushes."""
        return _held_rate(self.pushes)

    @property
    def by_direction(self) -> dict[str, int]:
        """Push counts per direction name, in the logs' index order (zeros included)."""
        return _direction_counts(self.pushes)


@dataclass(frozen=True)
class HumanLogs:
    """Everything read from one logs folder.

    Attributes:
        root: The folder that holds `logs/`.
        sessions: Every session read, study and pilot, by id.
        issues: Every line or file the reader skipped, with why.
    """

    root: Path
    sessions: tuple[SessionLog, ...]
    issues: tuple[ReadIssue, ...]

    @property
    def study_sessions(self) -> tuple[SessionLog, ...]:
        """Sessions with a config (and so an object)."""
        return tuple(session for session in self.sessions if not session.is_pilot)

    @property
    def pilots(self) -> tuple[SessionLog, ...]:
        """Reward logs without a config."""
        return tuple(session for session in self.sessions if session.is_pilot)

    def session(self, session_id: int) -> SessionLog:
        """The study session with this id.

        Raises:
            UnknownSessionError: If no study session has this id.
        """
        return find_session(self.sessions, session_id)

    def sessions_of(self, object_name: str) -> tuple[SessionLog, ...]:
        """The study sessions on one object.

        Raises:
            UnknownObjectError: If no study session used this object.
        """
        return find_object_sessions(self.sessions, object_name)


def find_session(sessions: Iterable[SessionLog], session_id: int) -> SessionLog:
    """Pick the study session with this id out of `sessions`.

    Raises:
        UnknownSessionError: If none has it; the message lists the ids that exist.
    """
    by_id = {session.session_id: session for session in sessions if not session.is_pilot}
    if session_id not in by_id:
        valid = ", ".join(str(key) for key in sorted(by_id)) or "none"
        raise UnknownSessionError(f"no study session {session_id!r} in the human logs; choose from {valid}")
    return by_id[session_id]


def find_object_sessions(sessions: Iterable[SessionLog], object_name: str) -> tuple[SessionLog, ...]:
    """Pick the study sessions on `object_name` out of `sessions`.

    Raises:
        UnknownObjectError: If none used it; the message lists the objects that have sessions.
    """
    study = [session for session in sessions if not session.is_pilot]
    chosen = tuple(session for session in study if session.object_name == object_name)
    if not chosen:
        present = {session.object_name for session in study}
        valid = ", ".join(name for name in OBJECT_NAMES if name in present) or "none"
        raise UnknownObjectError(
            f"no study session on object {object_name!r} in the human logs; choose from {valid}"
        )
    return chosen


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
    configs = _files_by_id(config_dir, _CONFIG_FILE)
    errors = _files_by_id(human_dir, _ERROR_FILE)
    rewards = _files_by_id(human_dir, _REWARD_FILE)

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


def summarize(logs: HumanLogs) -> dict[str, Any]:
    """Counts per study session, per object and in total, the pilots, and the read issues.

    Returns:
        A JSON-ready dict with keys "logs_dir", "sessions" (by id: object, model_file, alpha,
        force, down_force, episodes, lifts, pushes, by_direction, robot_held_rate), "objects"
        (by name: sessions, session_ids, pushes, by_direction, robot_held_rate), "total"
        (sessions, pushes, by_direction, robot_held_rate), "pilots" (by id: episodes, runs,
        grasp_success_rate, has_rewards) and "read_issues" (file, line, text, why).
    """
    study = logs.study_sessions
    sessions = {
        str(session.session_id): {
            "object": session.object_name,
            "model_file": session.model_file,
            "alpha": session.alpha,
            "force": session.force_n,
            "down_force": session.down_force_n,
            "episodes": len(session.episodes),
            "lifts": session.lift_count,
            "pushes": len(session.pushes),
            "by_direction": session.by_direction,
            "robot_held_rate": session.robot_held_rate,
        }
        for session in study
    }
    objects: dict[str, dict[str, object]] = {}
    for name in OBJECT_NAMES:
        on_object = [session for session in study if session.object_name == name]
        if on_object:
            objects[name] = _pooled(on_object) | {"session_ids": [s.session_id for s in on_object]}
    pilots = {
        str(session.session_id): {
            "episodes": len(session.episodes),
            "runs": session.run_count,
            "grasp_success_rate": session.grasp_success_rate,
            "has_rewards": all(record.reward is not None for record in session.episodes),
        }
        for session in logs.pilots
    }
    read_issues = [
        {"file": str(issue.path), "line": issue.line_no, "text": issue.text, "why": issue.why}
        for issue in logs.issues
    ]
    return {
        "logs_dir": str(logs.root),
        "sessions": sessions,
        "objects": objects,
        "total": _pooled(study),
        "pilots": pilots,
        "read_issues": read_issues,
    }


def _pooled(sessions: list[SessionLog] | tuple[SessionLog, ...]) -> dict[str, object]:
    pushes = [push for session in sessions for push in session.pushes]
    return {
        "sessions": len(sessions),
        "pushes": len(pushes),
        "by_direction": _direction_counts(pushes),
        "robot_held_rate": _held_rate(pushes),
    }


def _direction_counts(pushes: Iterable[LoggedPush]) -> dict[str, int]:
    counts = dict.fromkeys(DIRECTION_NAMES, 0)
    for push in pushes:
        counts[push.direction.name] += 1
    return counts


def _held_rate(pushes: tuple[LoggedPush, ...] | list[LoggedPush]) -> float | None:
    return sum(push.robot_kept for push in pushes) / len(pushes) if pushes else None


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
            if len(values) != _FORCE_COLUMNS or None in values:
                why = f"a force-table row needs {_FORCE_COLUMNS} numbers (fx fy fz tx ty tz)"
                issues.append(ReadIssue(path, line_no, line, why))
            else:
                force_rows.append((line_no, line, tuple(float(v) for v in values if v is not None)))
            continue
        legend = _LEGEND_LINE.fullmatch(line)
        if legend:
            _check_legend(path, line_no, line, int(legend.group(1)), legend.group(2), issues)
            continue
        setting = _SETTING_LINE.fullmatch(line)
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
        why = f"legend names action {index} {name!r}; adversaries.pushes names it {expected!r}"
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
    """The table if each row pushes along the direction adversaries.pushes gives its index."""
    if len(rows) != _FORCE_ROWS:
        why = f"force table has {len(rows)} usable rows; expected {_FORCE_ROWS} (actions 0..6): force unknown"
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


def _read_rewards(path: Path, allow_restarts: bool, issues: list[ReadIssue]) -> tuple[EpisodeRecord, ...]:
    """Reward-log lines `episode grasp_success [reward]`, in order.

    Episode numbers must rise from line to line (gaps are left by skipped lines, so they are
    allowed); pilot logs may also restart at 0, because several of them hold more than one run.
    """
    records: list[EpisodeRecord] = []
    for line_no, line in _read_lines(path):
        tokens = line.split()
        if len(tokens) not in (2, 3):
            why = f"expected 'episode grasp_success [reward]', got {len(tokens)} columns"
            issues.append(ReadIssue(path, line_no, line, why))
            continue
        episode = _parse_index(tokens[0])
        success = _parse_flag(tokens[1])
        reward = _parse_number(tokens[2]) if len(tokens) == 3 else None
        if episode is None or episode < 0:
            issues.append(ReadIssue(path, line_no, line, f"episode {tokens[0]!r} is not a whole number >= 0"))
            continue
        if success is None:
            issues.append(ReadIssue(path, line_no, line, f"grasp success {tokens[1]!r} is not 0 or 1"))
            continue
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
        tokens = line.split()
        if len(tokens) != 4:
            why = f"expected 'episode robot_kept action_index action_name', got {len(tokens)} columns"
            issues.append(ReadIssue(path, line_no, line, why))
            continue
        episode = _parse_index(tokens[0])
        kept = _parse_flag(tokens[1])
        action = _parse_index(tokens[2])
        if episode is None or episode < 0:
            issues.append(ReadIssue(path, line_no, line, f"episode {tokens[0]!r} is not a whole number >= 0"))
            continue
        if kept is None:
            issues.append(ReadIssue(path, line_no, line, f"outcome {tokens[1]!r} is not 0 or 1"))
            continue
        if action not in DIRECTION_BY_INDEX:
            why = f"action {tokens[2]!r} is not a push index 1..6"
            if action == NOTHING_INDEX:
                why += " (0 is nothing, which is no push)"
            issues.append(ReadIssue(path, line_no, line, why))
            continue
        direction = DIRECTION_BY_INDEX[action]
        if tokens[3] != direction.name:
            why = f"action {action} is {direction.name!r} in adversaries.pushes; the line says {tokens[3]!r}"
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
