"""Which disagreements between engines an analytic check explains (docs/analytic-checks.md).

An engine's *limitation* is a check it fails, on the side it fails on (trials.broken_side):
holding too much (a trial at or above ABOVE of the threshold not lost, or a walk that stayed) or
losing too early (a trial at or below BELOW not held). A disagreement is *explained* by a
limitation if its mechanism (benchmarks.protocol_suite.mechanisms) is one the failed check judges
(CHECK_MECHANISMS, by the load the check applies) and the engine stands on the side it fails on:
the engine that held, for holding too much; the engine that failed, for losing too early. The
rule was written before it was first applied to agreement runs, and names no engine.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from benchmarks.analytic_checks.trials import CHECKS, HOLDS_TOO_MUCH, Trial, broken_side
from benchmarks.protocol_suite.mechanisms import MECHANISMS, Disagreement

CHECK_MECHANISMS: dict[str, tuple[str, ...]] = {
    "slip": ("creep", "slide_out"),  # a force along the pads
    "squeeze_out": ("squeeze_out",),  # a push across the pads, on the table
    "lifted_squeeze": ("squeeze_out",),  # the same, lifted
    "walk": ("squeeze_out",),  # the first finger rolls the object across the pads
    "twist_out": ("twist_out", "pivot"),  # a torque about the closing axis: a push's, or the weight's
    "pivot": ("pivot", "twist_out"),  # the same torque, the weight's, over a short object's shorter contact
    "landing": ("finger_landing",),  # a finger's descent onto a top edge
}
"""The mechanisms each check judges."""

assert set(CHECK_MECHANISMS) == set(CHECKS)
assert all(m in MECHANISMS for judged in CHECK_MECHANISMS.values() for m in judged)


@dataclass(frozen=True, order=True)
class Limitation:
    """A check an engine fails, and the side it fails on (trials.HOLDS_TOO_MUCH or LOSES_TOO_EARLY)."""

    engine: str
    check: str
    side: str

    def explains(self, disagreement: Disagreement) -> bool:
        """Whether this limitation explains the disagreement (the module's rule)."""
        if disagreement.mechanism not in CHECK_MECHANISMS[self.check]:
            return False
        stands = disagreement.held_in if self.side == HOLDS_TOO_MUCH else disagreement.failed_in
        return stands == self.engine

    def words(self) -> str:
        return f"{self.engine} {self.check.replace('_', '-')}: {self.side.replace('_', ' ')}"


def limitations(trials: Iterable[Trial]) -> tuple[Limitation, ...]:
    """Every (engine, check, side) on which some trial broke its check's rule, sorted."""
    found = {Limitation(t.engine, t.check, side) for t in trials if (side := broken_side(t)) is not None}
    return tuple(sorted(found))


def explaining(disagreement: Disagreement, known: Iterable[Limitation]) -> tuple[Limitation, ...]:
    """The limitations (of the disagreement's two engines) that explain it; empty if none does."""
    return tuple(limit for limit in known if limit.explains(disagreement))
