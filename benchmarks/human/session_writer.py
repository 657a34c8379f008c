"""Writes a keyboard session in the public logs' format, so the log reader and `replay:` accept it.

A session folder holds `logs/config/config_logN.txt`, `logs/human/human_error_logN.txt` and
`logs/human/human_reward_logN.txt`, laid out as the study's files are (docs/human-sessions.md), plus a
JSON sidecar `sessions/session_N.json` with what those formats have no room for: the engine, the
practice attempts, every episode's grasp, the answers to the end-of-session questions. Several
sessions can share one folder (each gets the next free N), and then `benchmarks.human.logs_cli`
summarises them together. Every line is flushed as its episode ends, so a session that stops
early leaves readable logs of what it did.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

# The logs' file-name patterns, shared with the reader so that both agree on what a session's files are.
from adversaries.human_logs.log_format import CONFIG_FILE, REWARD_FILE
from backends.protocol.pushes import NOTHING_INDEX, NOTHING_NAME, PUSH_DIRECTIONS, PushDirection
from objects.support.errors import HagbenchError
from objects.support.files import write_json

FIRST_SESSION_ID = 201
"""Ids of this project's sessions start here, clear of the study's 101..125 and its pilots."""

SIDECAR_DIR = "sessions"
AGREEMENT_SCALE = (1, 7)
"""The study's seven-point agreement scale: 1 strongly disagree .. 7 strongly agree."""

QUESTION_ITEMS: tuple[tuple[str, str], ...] = (
    ("robot_learned", "The robot learned during the session."),
    ("performance_improved", "The robot's performance improved during the session."),
)
"""The study's two subjective items, by the key they are saved under."""

_SIDECAR_FILE = re.compile(r"session_(\d+)\.json")


class SessionLogError(HagbenchError, OSError):
    """A session's logs cannot be written where asked."""


@dataclass(frozen=True)
class Questionnaire:
    """The answers given at a session's end.

    Attributes:
        robot_learned: Agreement 1..7 with "the robot learned during the session", None if skipped.
        performance_improved: Agreement 1..7 with "its performance improved", None if skipped.
        comment: The open comment ("" if none).
    """

    robot_learned: int | None = None
    performance_improved: int | None = None
    comment: str = ""

    def __post_init__(self) -> None:
        low, high = AGREEMENT_SCALE
        for key, _ in QUESTION_ITEMS:
            value = getattr(self, key)
            if value is not None and not (isinstance(value, int) and low <= value <= high):
                raise ValueError(f"{key} must be a whole number {low}..{high} or None, got {value!r}")

    @property
    def complete(self) -> bool:
        """Both items answered."""
        return all(getattr(self, key) is not None for key, _ in QUESTION_ITEMS)


@dataclass
class SessionInfo:
    """What a session's config log and sidecar say about its set-up.

    Attributes:
        object_name: The project's object name.
        model_file: The study's model file for it (config's object_xml), e.g. "bottle.xml".
        backend: The engine, one of backends.BACKEND_NAMES.
        alpha: The adversary weight of the robot's reward.
        force_n: The push magnitude of left, outward, right, inside and up.
        down_force_n: The (smaller) magnitude of down.
        patches: Grasp patches sampled per image (config's "num patches").
        episodes_per_batch: M, episodes between updates (config's "pro batch update").
        extra: Anything else for the sidecar (batches, practice count, seed, UI, ...).
    """

    object_name: str
    model_file: str
    backend: str
    alpha: float
    force_n: float
    down_force_n: float
    patches: int
    episodes_per_batch: int
    extra: dict[str, Any] = field(default_factory=dict)


def next_session_id(root: Path) -> int:
    """The first id >= FIRST_SESSION_ID that no config, reward log or sidecar under `root` uses."""
    used: set[int] = set()
    for folder, pattern in ((root / "logs" / "config", CONFIG_FILE), (root / "logs" / "human", REWARD_FILE),
                            (root / SIDECAR_DIR, _SIDECAR_FILE)):
        if folder.is_dir():
            used |= {int(m.group(1)) for m in map(pattern.fullmatch, os.listdir(folder)) if m}
    candidate = FIRST_SESSION_ID
    while candidate in used:
        candidate += 1
    return candidate


def claim_session_id(root: Path) -> int:
    """The next free id (next_session_id), claimed: its config file is created exclusively
    (O_CREAT | O_EXCL), so two writers that start at the same moment, in one process or two, get
    two ids. The file is empty until the session's writer fills it.

    Raises:
        OSError: If the folder cannot be made or written.
    """
    folder = Path(root) / "logs" / "config"
    folder.mkdir(parents=True, exist_ok=True)
    while True:
        candidate = next_session_id(Path(root))
        try:
            os.close(os.open(folder / f"config_log{candidate}.txt", os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
        except FileExistsError:
            continue  # taken since it was read: the next call sees it
        return candidate


def config_text(session_id: int, info: SessionInfo, begin: dt.datetime) -> str:
    """The config log, laid out as the study's config_logN.txt files are."""
    rows = [(0.0, 0.0, 0.0)] + [
        tuple(u * (info.down_force_n if d.name == "down" else info.force_n) for u in d.unit) for d in PUSH_DIRECTIONS
    ]
    force_lines = [" ".join(f"{v:.1f}" if v == round(v, 1) else f"{v:g}" for v in (*row, 0.0, 0.0, 0.0))
                   for row in rows]
    legend = [f"{NOTHING_INDEX}:{NOTHING_NAME}"] + [f"{d.index}:{d.name}" for d in PUSH_DIRECTIONS]
    return "\n".join([
        f"Begin time: {begin.strftime('%Y-%m-%d %H:%M:%S')}", "", "",
        "Config params: ",
        "use_render: True",
        f"log_name: {session_id}",
        f"object_xml: {info.model_file}",
        "random_perturb: False",
        "train_pro: True",
        "adv_init: False",
        "is_human: True",
        "", "", "",
        "Other params: ",
        f"alpha: {info.alpha:g}",
        f"num patches: {info.patches}",
        f"adv batch update: {info.episodes_per_batch}",
        f"pro batch update: {info.episodes_per_batch}",
        "random init: False",
        "", "", "",
        "Force config: ",
        *force_lines,
        "",
        *legend,
        "",
    ])


def reward_value(lifted: bool, snatched: bool, alpha: float) -> float:
    """The robot's reward as the reward log writes it: 1, 1 - alpha, or 0."""
    if not lifted:
        return 0.0
    return 1.0 - alpha if snatched else 1.0


class SessionWriter:
    """Appends one session's episodes to its logs and keeps its sidecar current.

    Args:
        root: The folder that holds (or will hold) `logs/` and `sessions/`.
        info: The session's set-up.
        session_id: The N of the file names (one claim_session_id gave); None claims the next.

    Raises:
        SessionLogError: If the files cannot be created there.
    """

    def __init__(self, root: Path, info: SessionInfo, session_id: int | None = None):
        self.root = Path(root)
        self.info = info
        self.begin = dt.datetime.now(dt.timezone.utc).replace(microsecond=0)
        try:
            for folder in ("logs/config", "logs/human", SIDECAR_DIR):
                (self.root / folder).mkdir(parents=True, exist_ok=True)
            self.session_id = claim_session_id(self.root) if session_id is None else session_id
            self.config_path = self.root / "logs" / "config" / f"config_log{self.session_id}.txt"
            self.error_path = self.root / "logs" / "human" / f"human_error_log{self.session_id}.txt"
            self.reward_path = self.root / "logs" / "human" / f"human_reward_log{self.session_id}.txt"
            self.sidecar_path = self.root / SIDECAR_DIR / f"session_{self.session_id}.json"
            self.config_path.write_text(config_text(self.session_id, info, self.begin))
            self.error_path.write_text("")
            self.reward_path.write_text("")
        except OSError as exc:
            raise SessionLogError(f"cannot write the session logs under {self.root}: {exc.strerror or exc}") from None
        self.practice: list[dict] = []
        self.episodes: list[dict] = []
        self.questionnaire: Questionnaire | None = None
        self.ended_by = "running"
        self.write_sidecar()

    @property
    def recording_path(self) -> Path:
        """Where the session's Rerun recording goes: beside its sidecar."""
        return self.root / SIDECAR_DIR / f"session_{self.session_id}.rrd"

    def add_practice(self, record: dict) -> None:
        """A practice attempt: kept in the sidecar only, as the study's logs hold no practice."""
        self.practice.append(record)
        self.write_sidecar()

    def add_episode(self, episode: int, lifted: bool, push: PushDirection | None, held: bool | None,
                    record: dict | None = None) -> float:
        """Log one learning episode: a reward line, an error line if it was pushed, the sidecar.

        Args:
            episode: 0-based episode index of the session (practice not counted).
            lifted: The grasp lifted the object.
            push: The person's push, None for none.
            held: After the push, whether the robot still held the object (None without a push).
            record: More about the episode for the sidecar (grasp, reasons, timings).

        Returns:
            The reward written.
        """
        if push is not None and (not lifted or held is None):
            raise ValueError("a push needs a lift and an outcome")
        snatched = push is not None and held is False
        reward = reward_value(lifted, snatched, self.info.alpha)
        with self.reward_path.open("a") as handle:
            handle.write(f"{episode} {int(lifted)} {reward:g}\n")
        if push is not None:
            with self.error_path.open("a") as handle:
                handle.write(f"{episode} {int(bool(held))} {push.index} {push.name}\n")
        self.episodes.append({"episode": episode, "lifted": lifted, "push": None if push is None else push.name,
                              "held": held, "reward": reward, **(record or {})})
        self.write_sidecar()
        return reward

    def finish(self, ended_by: str, questionnaire: Questionnaire | None) -> None:
        """Close the session: how it ended ("finished", "window_closed", "quit_key", "interrupted",
        "disconnected": a web participant's connection was lost), the answers."""
        self.ended_by = ended_by
        self.questionnaire = questionnaire
        self.write_sidecar()

    def sidecar(self) -> dict:
        """The sidecar's contents."""
        return {
            "session_id": self.session_id,
            "object": self.info.object_name,
            "model_file": self.info.model_file,
            "backend": self.info.backend,
            "alpha": self.info.alpha,
            "force_n": self.info.force_n,
            "down_force_n": self.info.down_force_n,
            "settings": {"patches": self.info.patches, "episodes_per_batch": self.info.episodes_per_batch,
                         **self.info.extra},
            "begin_utc": self.begin.isoformat(),
            "updated_utc": dt.datetime.now(dt.timezone.utc).replace(microsecond=0).isoformat(),
            "ended_by": self.ended_by,
            "logs": {"config": str(self.config_path.relative_to(self.root)),
                     "error": str(self.error_path.relative_to(self.root)),
                     "reward": str(self.reward_path.relative_to(self.root))},
            "practice": self.practice,
            "episodes": self.episodes,
            "questionnaire": None if self.questionnaire is None else asdict(self.questionnaire),
        }

    def write_sidecar(self) -> None:
        """Rewrite the sidecar atomically (a reader never sees half a file)."""
        try:
            write_json(self.sidecar_path, self.sidecar())
        except OSError as exc:
            raise SessionLogError(f"cannot write {self.sidecar_path}: {exc.strerror or exc}") from None


def read_questionnaires(root: Path) -> dict[int, Questionnaire]:
    """The answers saved in the sidecars under `root/sessions/`, by session id.

    Sidecars without answers (a session closed before its end) are left out; a sidecar that is not
    JSON or holds answers off the scale is left out too (the summary is about usable answers).
    """
    folder = Path(root) / SIDECAR_DIR
    answers: dict[int, Questionnaire] = {}
    if not folder.is_dir():
        return answers
    for path in sorted(folder.iterdir()):
        match = _SIDECAR_FILE.fullmatch(path.name)
        if not match:
            continue
        try:
            saved = json.loads(path.read_text(encoding="utf-8")).get("questionnaire")
            if isinstance(saved, dict):
                answers[int(match.group(1))] = Questionnaire(**saved)
        except (ValueError, TypeError, AttributeError):
            continue
    return answers


def summarize_questionnaires(answers: dict[int, Questionnaire]) -> dict[str, Any]:
    """Per item the mean, the count and the answers; their internal consistency (Cronbach's alpha).

    Cronbach's alpha comes from pingouin (pingouin.cronbach_alpha) over the sessions that answered
    both items; it needs at least two such sessions and some spread, else it is None.

    Returns:
        A JSON-ready dict: "sessions" (ids with answers), "items" (per key: text, n, mean,
        answers), "cronbach_alpha" (value, ci95, n_sessions, or None), "comments" (by id).
    """
    items = {}
    for key, text in QUESTION_ITEMS:
        values = [getattr(q, key) for q in answers.values() if getattr(q, key) is not None]
        items[key] = {"text": text, "n": len(values), "mean": sum(values) / len(values) if values else None,
                      "answers": values}
    complete = {sid: q for sid, q in answers.items() if q.complete}
    return {
        "sessions": sorted(answers),
        "scale": list(AGREEMENT_SCALE),
        "items": items,
        "cronbach_alpha": cronbach_alpha([[getattr(q, key) for key, _ in QUESTION_ITEMS] for q in complete.values()]),
        "comments": {str(sid): q.comment for sid, q in answers.items() if q.comment},
    }


def cronbach_alpha(rows: list[list[int]]) -> dict[str, Any] | None:
    """Cronbach's alpha of the items (columns) over the sessions (rows), via pingouin.

    Returns:
        {"value", "ci95", "n_sessions"}, or None with fewer than two sessions or when every item
        has zero variance (alpha is then undefined).
    """
    if len(rows) < 2:
        return None
    import math

    import pandas as pd
    import pingouin

    frame = pd.DataFrame(rows, columns=[key for key, _ in QUESTION_ITEMS], dtype=float)
    if (frame.var(ddof=1) == 0).all() or frame.sum(axis=1).var(ddof=1) == 0:
        return None
    value, interval = pingouin.cronbach_alpha(data=frame)
    if not math.isfinite(value):
        return None
    return {"value": round(float(value), 4), "ci95": [round(float(v), 4) for v in interval], "n_sessions": len(rows)}
