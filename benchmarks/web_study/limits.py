"""The web study's limits on what a participant may send (benchmarks.web_study.server enforces them)."""

from __future__ import annotations

from dataclasses import dataclass

MAX_MESSAGE_BYTES = 4096
PID_CHARS = 128


@dataclass(frozen=True)
class Limits:
    """Rate limits. Each is a bucket: `burst` at once, refilled at `per_s` a second."""

    messages_per_s: float = 20.0
    message_burst: int = 40
    joins_per_s: float = 1.0 / 60.0
    join_burst: int = 5
    close_after_ignored: int = 200
