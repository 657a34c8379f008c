"""What a greedy grasp and its six pushes did, kept so that the same episode is simulated once.

A validation or test episode pushed in every direction is a pure function of what goes into it:
the engine and its settings, the scene, the protocol's timing, the object's resting pose, the
grasp and the push magnitudes. The engines are deterministic (tests/test_determinism.py: an
outcome does not depend on what ran before in the process or on the worker), and the six pushes
start from the saved post-lift state. So an episode met again, exactly, has the outcome it had
the first time.

A study meets many episodes again: every condition of one seed tests on the same episodes
(common random numbers), the validation repeats its episodes at every checkpoint, and networks
that were fine-tuned differently still often choose the same patch and angle. In the paper preset
three in four validation and test episodes repeat one already simulated, so the study keeps
their outcomes in its own folder (`<out>/outcomes/`) and every worker process looks there first.

Training meets its episodes again too: before the conditions' networks have diverged, every
condition of a seed chooses the same grasps on the same world states. A training round needs
less than a test episode, only the grasp's outcome, the object's pose after the lift (what the
adversary sees) and the one push the adversary chose, so its entry may hold only some of the
pushes. A round whose push is not there yet is simulated (its grasp again, then the push) and
adds it. A test episode is served only by an entry with all six pushes.

The store never changes a result, only how often it is computed: the key holds every input
exactly (floats by their bits, the lift pose kept by its bits too), and a missing or unreadable
entry is simulated again. Two processes that miss the same key at once both simulate it and
write the same value, each atomically (one may then lack the other's added push: it is
simulated again when next needed).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import Protocol
from backends.protocol.pushes import PUSH_DIRECTIONS
from objects.catalog import PushMagnitudes
from objects.support.digest import source_digest
from objects.support.files import write_json

OUTCOMES_FOLDER = "outcomes"
"""The store's folder inside a study's (or a training run's) output folder."""


@dataclass(frozen=True)
class StoredOutcome:
    """A grasp's outcome and, if it lifted, the (held, reason) of each push direction simulated
    so far (all six for an episode of the test protocol).

    Attributes:
        lifted, reason, error: The grasp's outcome (EpisodeResult.success, .reason; the engine's
            error for a sim_unstable grasp).
        pushes: (held, reason) by push direction name.
        lifted_pose: The object's position and quaternion right after a lift, exactly; None for
            a failed grasp and in entries from before the training rounds were kept.
    """

    lifted: bool
    reason: str
    error: str
    pushes: dict[str, tuple[bool, str]]
    lifted_pose: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    @property
    def complete(self) -> bool:
        """Whether it holds everything a test episode needs: every push of a lifted grasp."""
        return not self.lifted or set(self.pushes) == {d.name for d in PUSH_DIRECTIONS}

    @property
    def serves_grasp(self) -> bool:
        """Whether it holds everything a training round needs before its push: the outcome and,
        after a lift, the pose the adversary sees."""
        return not self.lifted or self.lifted_pose is not None

    def with_pushes(self, pushes: dict[str, tuple[bool, str]]) -> StoredOutcome:
        """The same entry with `pushes` added."""
        return replace(self, pushes={**self.pushes, **pushes})

    def to_json(self) -> dict:
        fields = {"lifted": self.lifted, "reason": self.reason, "error": self.error,
                  "pushes": {name: [held, why] for name, (held, why) in self.pushes.items()}}
        if self.lifted_pose is not None:
            fields["lifted_pose"] = [[_exact(v) for v in part] for part in self.lifted_pose]
        return fields

    @classmethod
    def from_json(cls, fields: dict) -> StoredOutcome:
        pushes = {name: (bool(held), str(why)) for name, (held, why) in fields["pushes"].items()}
        if not set(pushes) <= {d.name for d in PUSH_DIRECTIONS}:
            raise ValueError("an entry names an unknown push direction")
        pose = fields.get("lifted_pose")
        if pose is not None:
            position, quaternion = (tuple(float.fromhex(v) for v in part) for part in pose)
            if (len(position), len(quaternion)) != (3, 4):
                raise ValueError("an entry's lift pose is not a position and a quaternion")
            pose = (position, quaternion)
        return cls(bool(fields["lifted"]), str(fields["reason"]), str(fields["error"]), pushes, pose)


def _exact(value: float) -> str:
    """A float by its bits: two inputs share a key only if they are the same number."""
    return float(value).hex()


def protocol_fingerprint(protocol: Protocol) -> str:
    """Everything about a protocol that an episode's outcome depends on, besides the episode."""
    backend, scene = protocol.backend, protocol.backend.scene
    obj = scene.obj
    fields = {
        "backend": backend.name, "settings": repr(backend.settings), "source": source_digest(["backends"]),
        "robot": scene.robot.name, "base": [_exact(v) for v in np.asarray(scene.base).ravel()],
        "park_q": [_exact(v) for v in scene.park_q], "gripper_force_n": _exact(scene.gripper_force_n),
        "servo_s": _exact(scene.arm_servo_time_constant_s), "table": repr(scene.table),
        "object": obj.name, "parts": obj.parts_digest(), "mass_kg": _exact(obj.mass_kg),
        "inertia": [_exact(v) for v in obj.inertia_diag], "friction": _exact(obj.friction),
        "body_from_mesh": [_exact(v) for v in np.asarray(obj.body_from_mesh).ravel()],
        "timing": {name: _exact(v) for name, v in protocol.timing.to_json().items()},
        "abort_on_landing": protocol.abort_on_landing,
    }
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()


class OutcomeStore:
    """Outcomes of fully pushed episodes, one small JSON file each under `folder`."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self._fingerprints: dict[int, tuple[Protocol, str]] = {}

    def _fingerprint(self, protocol: Protocol) -> str:
        known = self._fingerprints.get(id(protocol))
        if known is None or known[0] is not protocol:
            known = (protocol, protocol_fingerprint(protocol))
            self._fingerprints[id(protocol)] = known
        return known[1]

    def key(self, protocol: Protocol, position: np.ndarray, quaternion: np.ndarray, grasp: Grasp,
            magnitudes: PushMagnitudes) -> str:
        """The episode's key: the protocol's fingerprint, the object's resting pose, the grasp and
        the push magnitudes, every float exactly."""
        fields = {
            "protocol": self._fingerprint(protocol),
            "position": [_exact(v) for v in position], "quaternion": [_exact(v) for v in quaternion],
            "grasp": [_exact(grasp.x), _exact(grasp.y), _exact(grasp.theta), _exact(grasp.z)],
            "magnitudes": [_exact(magnitudes.of(d)) for d in PUSH_DIRECTIONS],
        }
        return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()

    def _path(self, key: str) -> Path:
        return self.folder / key[:2] / f"{key}.json"

    def get(self, key: str) -> StoredOutcome | None:
        """The stored outcome, or None if there is none (or it cannot be read: it is simulated again)."""
        try:
            return StoredOutcome.from_json(json.loads(self._path(key).read_text()))
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def put(self, key: str, outcome: StoredOutcome) -> None:
        """Keep an outcome, atomically."""
        write_json(self._path(key), outcome.to_json())
