"""An episode's traced frames, thinned and packed into arrays in the worker that ran it.

Recordings need the robot's and the object's poses over an episode, but shipping
protocol.Frame objects (each a dict of small arrays) from a worker to the parent costs more
than the recording itself; `pack` turns them into a few arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from backends.protocol.grasp_and_push import Frame, Timing
from backends.protocol.pushes import DIRECTION_NAMES

JUDGED_PAUSE_S = 0.2
"""A push's slot on the display clock holds the push, its settling, and this pause on the judged state."""


def push_slot_s(timing: Timing) -> float:
    """Seconds of display clock each push gets under the protocol's `timing`."""
    return timing.push_s + timing.push_settle_s + JUDGED_PAUSE_S


@dataclass(frozen=True)
class Track:
    """An episode's frames as arrays, one row per frame, on the episode's display clock.

    Attributes:
        times_s: Seconds from the episode's start: the grasp as simulated, then each push in its
            own push_slot_s(timing) slot (they all start from the same post-lift state).
        push_slots: Index of the push direction in DIRECTION_NAMES, or -1 during the grasp.
        link_positions: (frames, links, 3) world positions of the robot links.
        link_quaternions: (frames, links, 4) their orientations, w x y z.
        object_positions: (frames, 3).
        object_quaternions: (frames, 4), w x y z.
        forces_n: (frames, 3) the push force acting.
        contact_counts: Contact points per frame.
        contact_points: (all contacts, 3), frame after frame.
    """

    times_s: np.ndarray
    push_slots: np.ndarray
    link_positions: np.ndarray
    link_quaternions: np.ndarray
    object_positions: np.ndarray
    object_quaternions: np.ndarray
    forces_n: np.ndarray
    contact_counts: np.ndarray
    contact_points: np.ndarray

    @classmethod
    def of(cls, frames: list[Frame], link_names: list[str], timing: Timing) -> Track:
        slots = np.array([-1 if f.segment == "grasp" else DIRECTION_NAMES.index(f.segment.split(":", 1)[1])
                          for f in frames], dtype=int)
        t_s = np.array([f.t_s for f in frames], dtype=float)
        links = len(link_names)
        poses = [[f.links[name] for name in link_names] for f in frames]
        return cls(
            # A push's frames count from the end of the grasp, so its slot just shifts them.
            times_s=t_s + np.maximum(slots, 0) * push_slot_s(timing),
            push_slots=slots,
            link_positions=np.array([[p for p, _ in row] for row in poses], dtype=float).reshape(-1, links, 3),
            link_quaternions=np.array([[q for _, q in row] for row in poses], dtype=float).reshape(-1, links, 4),
            object_positions=np.array([f.object_position for f in frames], dtype=float).reshape(-1, 3),
            object_quaternions=np.array([f.object_quaternion for f in frames], dtype=float).reshape(-1, 4),
            forces_n=np.array([f.force_n for f in frames], dtype=float).reshape(-1, 3),
            contact_counts=np.array([len(f.contact_points) for f in frames], dtype=int),
            contact_points=np.array([p for f in frames for p in f.contact_points], dtype=float).reshape(-1, 3),
        )




def pack(frames: list[Frame], link_names: list[str], timing: Timing) -> Track:
    """An episode's frames (the protocol keeps one per TRACE_STRIDE control steps) as one Track,
    placed on the display clock by the `timing` the protocol ran with."""
    return Track.of(frames, link_names, timing)
