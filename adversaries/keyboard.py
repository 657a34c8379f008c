"""A person as the adversary: the keys of the six pushes, and the adversary that waits for one.

The keys are the digits of each direction's index in the study's logs (1 left, 2 outward,
3 right, 4 inside, 5 up, 6 down). After a lift the person has `response_s` seconds; the first
direction key pressed then is the push, and no key is no push. Where the keys come from (a
window, a terminal, a script) is a `KeySource`; the session application provides one.
"""

from __future__ import annotations

import math
import queue
import time
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from adversaries.base import Adversary, PostLiftObservation
from backends.protocol.pushes import PUSH_DIRECTIONS, PushDirection

KEY_DIRECTIONS: dict[str, PushDirection] = {str(d.index): d for d in PUSH_DIRECTIONS}
"""The keys: the digit of each direction's index in the study's logs."""

KEY_HELP = "  ".join(f"[{key}] {d.name}" for key, d in KEY_DIRECTIONS.items()) + "   [q] quit"

QUIT_KEYS = ("q", "Q")
"""Ends the session as closing the window does (GLFW reports letters in upper case)."""


class KeyEvents:
    """Characters pressed in a window or terminal, handed from the UI's thread to the session's.

    A UI calls `press` from its key callback; the session takes them with `get`. Keys pressed
    before a response window opens are dropped when it opens (`drain`), so a stray key pressed
    while the robot was still grasping does not count as a push.
    """

    def __init__(self) -> None:
        self._queue: queue.Queue[str] = queue.Queue()

    def press(self, char: str) -> None:
        self._queue.put(char)

    def drain(self) -> None:
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                return

    def get(self, timeout_s: float) -> str | None:
        """The next pressed character, or None if none came within timeout_s."""
        try:
            return self._queue.get(timeout=max(0.0, timeout_s))
        except queue.Empty:
            return None


class KeySource(ABC):
    """Where a person's keys come from: a window, a terminal, or a script of presses.

    Attributes:
        keys: The characters pressed, in order.
    """

    keys: KeyEvents

    @property
    @abstractmethod
    def is_open(self) -> bool:
        """False once the person can no longer press anything (the window closed, or q)."""

    def poll(self) -> None:
        """Handle the source's pending events (sources that get callbacks need nothing)."""

    def window_opened(self) -> None:
        """A response window has just opened (and earlier keys were dropped)."""

    def restart_clock(self) -> None:
        """The response window is over: whatever paces the session starts afresh."""


class KeyboardAdversary(Adversary):
    """The person: after a lift, the first direction key pressed within `response_s` is the push.

    Keys other than 1..6 are ignored; a key pressed before the window opened does not count; no
    key within the time, or the window closing, means no push.
    """

    name = "human"

    def __init__(self, view: KeySource, response_s: float, prompt: Callable[[float], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """
        Args:
            view: Where the keys come from.
            response_s: Seconds the person has to choose.
            prompt: Called with the seconds left while waiting (to show a countdown).
            clock: Monotonic seconds; replaceable in tests.
        """
        if not (math.isfinite(response_s) and response_s > 0):
            raise ValueError(f"response time must be a positive number of seconds, got {response_s!r}")
        self.view = view
        self.response_s = response_s
        self.prompt = prompt
        self.clock = clock
        self.waited_s = 0.0

    def choose(self, observation: PostLiftObservation, rng: np.random.Generator) -> PushDirection | None:
        del observation, rng  # the person decides
        view = self.view
        view.poll()
        view.keys.drain()
        view.window_opened()
        start = self.clock()
        deadline = start + self.response_s
        shown = None
        try:
            while view.is_open:
                left = deadline - self.clock()
                if left <= 0:
                    return None
                if self.prompt is not None and math.ceil(left) != shown:
                    shown = math.ceil(left)
                    self.prompt(left)
                view.poll()
                key = view.keys.get(min(0.05, left))
                if key is not None and key in KEY_DIRECTIONS:
                    return KEY_DIRECTIONS[key]
            return None
        finally:
            self.waited_s = self.clock() - start
            view.restart_clock()
