"""Adversaries driven by the study's human logs: replay one participant, or push like all of them.

Both read the sessions adversaries.human_logs.sessions returns. Positions in a session are counted in
lifts (PostLiftObservation.lift_index), the only clock an adversary sees: it is asked to act
after each successful lift and never in between. In every public study session each lift got
exactly one push, so the person's k-th push was made at the robot's k-th lift.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from adversaries.base import Adversary, PostLiftObservation
from adversaries.human_logs.sessions import (
    HumanLogsError,
    SessionLog,
    find_object_sessions,
    find_session,
)
from backends.protocol.pushes import DIRECTION_NAMES, PUSH_DIRECTIONS, PushDirection

# Each direction's column in the count and probability arrays: its place in PUSH_DIRECTIONS.
_COLUMN: dict[PushDirection, int] = {direction: column for column, direction in enumerate(PUSH_DIRECTIONS)}


class ReplayAdversary(Adversary):
    """Plays back one participant's pushes, in order, one per successful lift.

    The k-th lift of the robot's session (observation.lift_index == k, 0-based) gets the
    person's k-th push; from the lift after their last push on, it pushes nothing. No internal
    counter is kept, so the choice depends on the observation alone and a repeated or skipped
    call cannot shift the sequence.
    """

    def __init__(self, sessions: Iterable[SessionLog], session_id: int) -> None:
        """Pick the session to replay.

        Args:
            sessions: The reader's sessions (HumanLogs.sessions).
            session_id: The study session to replay, e.g. 101.

        Raises:
            UnknownSessionError: If `sessions` has no study session with that id; the message
                lists the ids it has.
        """
        self.session = find_session(sessions, session_id)
        self.name = f"replay:{self.session.session_id}"
        self.pushes: tuple[PushDirection, ...] = tuple(push.direction for push in self.session.pushes)

    def choose(self, observation: PostLiftObservation, rng: np.random.Generator) -> PushDirection | None:
        """The person's push for this lift, or None once their pushes are used up.

        Raises:
            ValueError: If observation.lift_index is negative (a caller's bug).
        """
        del rng  # The person already chose; nothing is left to chance.
        lift_index = observation.lift_index
        if lift_index < 0:
            raise ValueError(f"lift_index must be >= 0, got {lift_index}")
        return self.pushes[lift_index] if lift_index < len(self.pushes) else None


class HumanModelAdversary(Adversary):
    """Samples pushes from the directions all participants chose on one object.

    With `phases` = 1 the distribution is every logged push on the object, pooled over its
    sessions. With `phases` = P > 1 each logged session's lifts are split into P equal parts
    (the push made at its k-th of L lifts falls in phase floor(P * k / L)), each phase gets its
    own distribution, and the robot's lift with lift_index k in a session expected to have
    `session_lifts` lifts draws from phase min(P - 1, floor(P * k / session_lifts)). Lifts, not
    episodes, are the clock because the observation carries the lift index and no episode
    index; in the logs the two differ only by the failed grasps in between.
    """

    def __init__(
        self,
        sessions: Iterable[SessionLog],
        object_name: str,
        phases: int = 1,
        session_lifts: int | None = None,
    ) -> None:
        """Count the object's logged pushes per phase and direction.

        Args:
            sessions: The reader's sessions (HumanLogs.sessions).
            object_name: The project's object name, e.g. "bottle".
            phases: How many equal parts of a session get their own distribution (>= 1).
            session_lifts: How many lifts the robot's session is expected to have; only used
                when phases > 1. None takes the mean over the object's logged sessions, rounded.

        Raises:
            UnknownObjectError: If no study session used `object_name`; the message lists those
                that did.
            HumanLogsError: If phases or session_lifts is below 1, or a phase has no logged push.
        """
        if phases < 1:
            raise HumanLogsError(f"phases must be a whole number >= 1, got {phases}")
        logged = find_object_sessions(sessions, object_name)
        with_pushes = [session for session in logged if session.pushes]
        if session_lifts is None:
            mean_lifts = sum(len(s.pushes) for s in logged) / len(logged)
            session_lifts = max(1, round(mean_lifts))
        if session_lifts < 1:
            raise HumanLogsError(f"session_lifts must be a whole number >= 1, got {session_lifts}")

        counts = np.zeros((phases, len(PUSH_DIRECTIONS)), dtype=int)
        for session in with_pushes:
            lifts = len(session.pushes)
            for k, push in enumerate(session.pushes):
                counts[phases * k // lifts, _COLUMN[push.direction]] += 1
        for phase, row in enumerate(counts):
            if row.sum() == 0:
                raise HumanLogsError(
                    f"object {object_name!r} has no logged push in phase {phase + 1} of {phases}; "
                    "use fewer phases"
                )

        self.name = f"human-model:{object_name}"
        self.object_name = object_name
        self.phases = phases
        self.session_lifts = session_lifts
        self.counts = counts
        self._probabilities = counts / counts.sum(axis=1, keepdims=True)

    def phase_of(self, lift_index: int) -> int:
        """The phase (0-based) whose distribution the lift with this index draws from."""
        return min(self.phases - 1, self.phases * lift_index // self.session_lifts)

    def distribution(self, phase: int = 0) -> dict[str, float]:
        """The empirical probability of each direction name in one phase."""
        return dict(zip(DIRECTION_NAMES, (float(p) for p in self._probabilities[phase]), strict=True))

    def choose(self, observation: PostLiftObservation, rng: np.random.Generator) -> PushDirection:
        """A direction drawn from the phase of this lift.

        Raises:
            ValueError: If observation.lift_index is negative (a caller's bug).
        """
        if observation.lift_index < 0:
            raise ValueError(f"lift_index must be >= 0, got {observation.lift_index}")
        probabilities = self._probabilities[self.phase_of(observation.lift_index)]
        return PUSH_DIRECTIONS[int(rng.choice(len(PUSH_DIRECTIONS), p=probabilities))]
