"""Saving and loading networks: weights in safetensors, provenance in a JSON sidecar.

`model.safetensors` is read together with `model.json`, which says what the weights are (object,
condition, engine, seed, episodes seen), how to build the network that holds them, which package
version wrote them, and the SHA-256 of the weights file, so that a truncated, corrupted or swapped
weights file is refused instead of silently loaded.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_tensors
from safetensors.torch import save as save_tensors

from grasp_net.model import ARCHITECTURE, GraspNet, NetConfig
from grasp_net.patches import GraspNetError
from objects.support.files import write_bytes_atomic

FORMAT = "hagbench-grasp-net-checkpoint/1"
"""Sidecar format tag; bump it when the sidecar's fields change meaning."""

_INFO_FIELDS = ("object", "condition", "engine", "seed", "episodes_seen")


class CheckpointError(GraspNetError):
    """A checkpoint that is missing, corrupt, or not the network asked for."""


@dataclass(frozen=True)
class CheckpointInfo:
    """Where a set of weights came from.

    Attributes:
        object_name: The object trained on, e.g. "bottle" (or "multi" for the multi-object run).
        condition: Training condition, e.g. "pretrained", "self", "simulated", "human".
        engine: Physics engine of the training episodes (a name of backends.BACKEND_NAMES).
        seed: Seed of the training session.
        episodes_seen: Training episodes the weights have learnt from.
    """

    object_name: str
    condition: str
    engine: str
    seed: int
    episodes_seen: int


@dataclass(frozen=True)
class LoadedCheckpoint:
    """A network read back from disk, with its provenance.

    Attributes:
        model: The network, in eval mode.
        info: Where its weights came from.
        config: Its layer sizes.
        package_version: Version of hagbench that wrote the checkpoint.
    """

    model: GraspNet
    info: CheckpointInfo
    config: NetConfig
    package_version: str


def package_version() -> str:
    """The installed hagbench version, or "0+unknown" when running from an uninstalled tree."""
    try:
        return metadata.version("hagbench")
    except metadata.PackageNotFoundError:
        return "0+unknown"


def sidecar_path(weights_path: Path | str) -> Path:
    """The JSON sidecar of a weights file: same stem, `.json`."""
    return Path(weights_path).with_suffix(".json")


def save_checkpoint(path: Path | str, model: GraspNet, info: CheckpointInfo) -> Path:
    """Write `model`'s weights to `path` and its sidecar next to it.

    Args:
        path: Weights file, conventionally ending in `.safetensors`; parent folders are created.
        model: The network to save.
        info: Its provenance.

    Returns:
        The sidecar's path.

    Raises:
        CheckpointError: If `path` ends in `.json` (the weights would overwrite their sidecar).
    """
    weights_path = Path(path)
    sidecar = sidecar_path(weights_path)
    if sidecar == weights_path:
        raise CheckpointError(
            f"{weights_path}: a weights file cannot end in .json, that name is its sidecar's"
        )
    weights_path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {name: tensor.detach().cpu().contiguous() for name, tensor in model.state_dict().items()}
    data = save_tensors(tensors)
    fields = {
        "format": FORMAT,
        "object": info.object_name,
        "condition": info.condition,
        "engine": info.engine,
        "seed": info.seed,
        "episodes_seen": info.episodes_seen,
        "architecture": ARCHITECTURE,
        "config": model.config.to_dict(),
        "input_size_px": model.config.input_size_px,
        "package_version": package_version(),
        "weights_sha256": hashlib.sha256(data).hexdigest(),
    }
    write_bytes_atomic(weights_path, data)
    write_bytes_atomic(sidecar, (json.dumps(fields, indent=2) + "\n").encode())
    return sidecar


def _read_sidecar(weights_path: Path) -> dict:
    sidecar = sidecar_path(weights_path)
    if not sidecar.is_file():
        raise CheckpointError(f"{weights_path}: its sidecar {sidecar} is missing")
    try:
        fields = json.loads(sidecar.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(f"{sidecar}: not valid JSON ({error})") from None
    if not isinstance(fields, dict):
        raise CheckpointError(f"{sidecar}: expected a JSON object, got {type(fields).__name__}")
    if fields.get("format") != FORMAT:
        raise CheckpointError(f"{sidecar}: format is {fields.get('format')!r}, expected {FORMAT!r}")
    required = (*_INFO_FIELDS, "architecture", "config", "package_version", "weights_sha256")
    missing = [name for name in required if name not in fields]
    if missing:
        raise CheckpointError(f"{sidecar}: missing fields {', '.join(missing)}")
    return fields


def weights_digest(path: Path | str) -> str:
    """The sha256 of a saved network's weights file, as its sidecar records it: the network's
    fingerprint, to compare with a network trained elsewhere.

    Raises:
        CheckpointError: If the sidecar is missing or unreadable.
    """
    return _read_sidecar(Path(path))["weights_sha256"]


def load_checkpoint(path: Path | str, expected_config: NetConfig | None = None) -> LoadedCheckpoint:
    """Read a network saved by `save_checkpoint`, checking it against its sidecar.

    Args:
        path: The weights file.
        expected_config: If given, the layer sizes the caller needs; a checkpoint of another
            architecture is refused.

    Returns:
        The network (in eval mode) and its provenance.

    Raises:
        CheckpointError: If either file is missing or unreadable, the weights do not match the
            sidecar's hash, the architecture differs from ARCHITECTURE or `expected_config`, or
            the tensors' names or shapes do not fit the architecture.
    """
    weights_path = Path(path)
    if not weights_path.is_file():
        raise CheckpointError(f"{weights_path}: no such checkpoint file")
    fields = _read_sidecar(weights_path)
    sidecar = sidecar_path(weights_path)
    if fields["architecture"] != ARCHITECTURE:
        raise CheckpointError(
            f"{weights_path}: architecture {fields['architecture']!r}, this code builds {ARCHITECTURE!r}"
        )
    try:
        config = NetConfig.from_dict(fields["config"])
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"{sidecar}: unreadable architecture config ({error})") from None
    if expected_config is not None and config != expected_config:
        raise CheckpointError(
            f"{weights_path}: architecture mismatch: the checkpoint is {config}, expected {expected_config}"
        )
    data = weights_path.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    if digest != fields["weights_sha256"]:
        raise CheckpointError(
            f"{weights_path}: contents do not match the sha256 in {sidecar.name} "
            f"(file is truncated, corrupted or not the one the sidecar describes)"
        )
    try:
        tensors = load_tensors(data)
    except SafetensorError as error:
        raise CheckpointError(f"{weights_path}: not a valid safetensors file ({error})") from None
    # The seed is irrelevant: every parameter is overwritten below.
    model = GraspNet(config, seed=0)
    expected_shapes = {name: tuple(tensor.shape) for name, tensor in model.state_dict().items()}
    missing = sorted(set(expected_shapes) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected_shapes))
    if missing or unexpected:
        raise CheckpointError(
            f"{weights_path}: tensors do not fit architecture {ARCHITECTURE}: "
            f"missing {missing or 'none'}, unexpected {unexpected or 'none'}"
        )
    for name, shape in expected_shapes.items():
        if tuple(tensors[name].shape) != shape or tensors[name].dtype != torch.float32:
            raise CheckpointError(
                f"{weights_path}: tensor {name} is {tuple(tensors[name].shape)} {tensors[name].dtype}, "
                f"the architecture needs {shape} torch.float32"
            )
    model.load_state_dict(tensors)
    model.eval()
    try:
        info = CheckpointInfo(
            object_name=str(fields["object"]),
            condition=str(fields["condition"]),
            engine=str(fields["engine"]),
            seed=int(fields["seed"]),
            episodes_seen=int(fields["episodes_seen"]),
        )
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"{sidecar}: malformed provenance field ({error})") from None
    return LoadedCheckpoint(model, info, config, str(fields["package_version"]))
