"""Why two engines disagree: each disagreement classified by a mechanism, from the engines' own motion.

A disagreement is a candidate whose grasp lifted the object in one engine and not in the other,
or a (candidate, push) pair, of a candidate lifted in both, that one engine held and the other did
not. The engine whose outcome failed is the *failed* one, the other the *held* one. The rules read
only the episode records (their "diagnostics", backends/protocol/diagnostics.py, and their reasons); they
name no engine, so they hold for every pair of engines in BACKEND_NAMES. They were fixed before
any run was classified, with the thresholds of backends.protocol.diagnostics.MotionLimits (derived from the
gripper: 20 degrees, the fingertip's 8 mm radius, half its 37 mm length, the protocol's 30 mm
release distance).

A grasp's *motion* is the first of these to pass its threshold, in the failed or held engine's
grasp, timed at the control rate (a tie in one control interval goes to the first named):
- pivot: the object turned about the closing axis (tool y) by 20 degrees or more, during the lift
  or hold, from where the close left it;
- squeeze_out: the object's held point (the point between the pads when the close began) moved
  across the pads (tool x) by the fingertip's radius or more, during the close, lift or hold;
- creep: the held point slid down the pads (along the fingers, tool +z) by half the fingertip's
  length or more, during the lift or hold, from where the close left it.

A grasp disagreement is:
1. finger_landing, if the failed engine aborted the grasp with finger_landed;
2. unclassified, if it failed for a reason other than not_lifted or one_finger (an engine error,
   a dead worker: no motion of the object explains those);
3. otherwise the failed engine's grasp motion, or if it had none the held engine's (the
   motion in which the engines differ), or unclassified if neither had one.

A push disagreement is:
1. unclassified, if the failed engine's push ended in sim_unstable or has no diagnostics;
2. the failed engine's grasp motion, or if it had none the held engine's, if the two engines'
   grasp motions differ: the push acted on two different grasps;
3. twist_out, if in the failed engine the object turned (any axis, relative to the tool, from the
   push's start) by 20 degrees or more no later than it left the hand (its held point 30 mm or
   more from where it was);
4. slide_out, if it left the hand without turning that far first;
5. unclassified otherwise (dropped with neither, e.g. left on one finger).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass

from backends.protocol.diagnostics import GRASP_MOTIONS
from backends.protocol.pushes import DIRECTION_NAMES

MECHANISMS: tuple[str, ...] = (*GRASP_MOTIONS, "finger_landing", "twist_out", "slide_out", "unclassified")

# What each mechanism means, for results.md and the recording.
MECHANISM_NOTES = {
    "pivot": "the object pivoted about the closing axis (20 degrees or more) during the lift or hold",
    "squeeze_out": "the close or the lift pushed the object across the pads (by the fingertip's radius or more)",
    "creep": "the object slid down the pads (by half the fingertip's length or more) during the lift or hold",
    "finger_landing": "one engine aborted the grasp because a finger came down on top of the object",
    "twist_out": "under the push the object turned out of the pads (20 degrees or more before it left the hand)",
    "slide_out": "under the push the object slid out of the hand without turning that far",
    "unclassified": "none of the above (an engine error, or no motion past a threshold)",
}

# A grasp that failed for one of these reasons lost the object after closing on it.
LIFT_FAILURES = ("not_lifted", "one_finger")
LANDED = "finger_landed"


@dataclass(frozen=True)
class Disagreement:
    """One outcome that two engines disagree on, and its mechanism.

    Attributes:
        object: The object's name.
        candidate: The candidate's index (or its pooled key).
        push: The push direction, or None for the grasp.
        failed_in: The engine whose outcome failed (grasp not lifted, push not held).
        held_in: The engine whose grasp lifted, or whose push held.
        mechanism: One of MECHANISMS.
    """

    object: str
    candidate: int | str
    push: str | None
    failed_in: str
    held_in: str
    mechanism: str

    def to_json(self) -> dict:
        return {"candidate": self.candidate, "push": self.push, "failed_in": self.failed_in,
                "held_in": self.held_in, "mechanism": self.mechanism}

    def sentence(self) -> str:
        """One line for a person: what differed, where, and why."""
        what = "grasp" if self.push is None else f"{self.push} push"
        verbs = ("did not lift", "lifted") if self.push is None else ("dropped", "held")
        return (f"{self.object} candidate {self.candidate}, {what}: {self.failed_in} {verbs[0]}, {self.held_in} "
                f"{verbs[1]}: {self.mechanism} ({MECHANISM_NOTES[self.mechanism]})")


def grasp_motion(record: dict) -> str | None:
    """The first of GRASP_MOTIONS to pass its threshold in the record's grasp, or None (none did, or no diagnostics)."""
    diagnostics = (record.get("diagnostics") or {}).get("grasp")
    if not diagnostics:
        return None
    times = diagnostics["first_exceeded_s"]
    crossed = [(times[m], GRASP_MOTIONS.index(m), m) for m in GRASP_MOTIONS if times.get(m) is not None]
    return min(crossed)[2] if crossed else None


def classify_grasp(failed: dict, held: dict) -> str:
    """The mechanism of a grasp disagreement: `failed` did not lift the object, `held` did."""
    if failed["reason"] == LANDED:
        return "finger_landing"
    if failed["reason"] not in LIFT_FAILURES:
        return "unclassified"
    return grasp_motion(failed) or grasp_motion(held) or "unclassified"


def classify_push(failed: dict, held: dict, direction: str) -> str:
    """The mechanism of a push disagreement: both lifted; `failed` did not hold the push, `held` did."""
    push = (failed.get("diagnostics") or {}).get("pushes", {}).get(direction)
    if failed["pushes"][direction]["reason"] == "sim_unstable" or not push:
        return "unclassified"
    failed_motion, held_motion = grasp_motion(failed), grasp_motion(held)
    if failed_motion != held_motion:
        return failed_motion or held_motion
    turned, left = push["turned_s"], push["left_hand_s"]
    if turned is not None and (left is None or turned <= left):
        return "twist_out"
    if left is not None:
        return "slide_out"
    return "unclassified"


def candidate_disagreements(a: dict, b: dict) -> list[Disagreement]:
    """Every outcome on which two engines' records of one candidate disagree, each with its mechanism."""
    where = (a["object"], a["candidate"])
    if a["lifted"] != b["lifted"]:
        failed, held = (b, a) if a["lifted"] else (a, b)
        return [Disagreement(*where, None, failed["backend"], held["backend"], classify_grasp(failed, held))]
    if not a["lifted"]:
        return []
    found = []
    for direction in DIRECTION_NAMES:
        held_a, held_b = (bool(r["pushes"].get(direction, {}).get("held")) for r in (a, b))
        if held_a != held_b:
            failed, held = (b, a) if held_a else (a, b)
            found.append(Disagreement(*where, direction, failed["backend"], held["backend"],
                                      classify_push(failed, held, direction)))
    return found


def paired_disagreements(pairs: Iterable[tuple[dict, dict]]) -> list[Disagreement]:
    """The disagreements of paired records (one pair per candidate, the same two engines throughout)."""
    return [d for a, b in pairs for d in candidate_disagreements(a, b)]


def engine_pairs(backends: Iterable[str]) -> list[tuple[str, str]]:
    """Every pair of engines, in the order given: the rules apply to each alike."""
    return list(itertools.combinations(backends, 2))


def count_mechanisms(disagreements: Iterable[Disagreement]) -> dict[str, int]:
    """How many disagreements each mechanism explains, every mechanism listed (0 where none)."""
    counts = dict.fromkeys(MECHANISMS, 0)
    for d in disagreements:
        counts[d.mechanism] += 1
    return counts
