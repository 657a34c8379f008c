"""The data model of the study's human logs: sessions, pushes, episodes, read issues, errors.

The study "Robot Learning via Human Adversarial Games" (Duan, Wang, Pinto, Kuo, Nikolaidis,
IROS 2019) published one set of files per participant session (their format: adversaries.human_logs.log_format).
adversaries.human_logs.log_reader turns them into the frozen values defined here, and names every line it
cannot use (file and line number) instead of guessing; adversaries.human_logs.log_summary counts them.
The errors below are what the reader and the lookups raise for a user's mistake.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from adversaries.human_logs.log_format import OBJECT_NAMES
from backends.protocol.pushes import DIRECTION_NAMES, PushDirection
from objects.support.errors import HagbenchError


class HumanLogsError(HagbenchError, ValueError):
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
        direction: The push direction, from backends.protocol.pushes.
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
        return held_rate(self.pushes)

    @property
    def by_direction(self) -> dict[str, int]:
        """Push counts per direction name, in the logs' index order (zeros included)."""
        return direction_counts(self.pushes)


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


def direction_counts(pushes: Iterable[LoggedPush]) -> dict[str, int]:
    """Push counts per direction name, in the logs' index order (zeros included)."""
    counts = dict.fromkeys(DIRECTION_NAMES, 0)
    for push in pushes:
        counts[push.direction.name] += 1
    return counts


def held_rate(pushes: tuple[LoggedPush, ...] | list[LoggedPush]) -> float | None:
    """Fraction of `pushes` after which the robot still held the object, None without pushes."""
    return sum(push.robot_kept for push in pushes) / len(pushes) if pushes else None
