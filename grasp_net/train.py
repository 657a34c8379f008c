"""Training of the grasp (and adversary) network on recorded episodes (Algorithm 1 of the study).

Each record holds the executed patch, the output that was executed (the angle bin for the grasp
net, the push for the adversary net) and its target. Only that output receives a gradient: the
outcome says nothing about the angles that were not tried. Loss: binary cross-entropy on the
logit; optimiser: RMSProp (study).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from grasp_net.patches import GraspNetError, PatchSet
from grasp_net.policy import GraspChoice

LEARNING_RATE = 1e-3
"""RMSProp step size. On the synthetic oriented-bar task of tests/test_grasp_net.py it took held-out
arg-max accuracy above 90% within 6 epochs on each of 4 seeds; 1e-4 learnt about half as fast
(held-out loss 0.33 against 0.18 after 6 epochs on the same seed)."""


class TrainingError(GraspNetError, ValueError):
    """Records that cannot be trained on."""


@dataclass(frozen=True)
class TrainingRecord:
    """One executed (patch, output) pair and the target it earned.

    Attributes:
        patch: (3, S, S) float32 patch, values in [0, 1], as fed to the network.
        output_index: The executed output: the angle bin (0..17) for the grasp net, the push's
            position in PUSH_DIRECTIONS for the adversary net.
        target: Training target in [0, 1]: 0, 1 or 1 - alpha for the grasp net.
    """

    patch: torch.Tensor
    output_index: int
    target: float


def grasp_target(lifted: bool, snatched: bool, alpha: float) -> float:
    """The robot's training target r = R_R - alpha * R_H.

    Args:
        lifted: The grasp lifted the object.
        snatched: The adversary's push then made it drop (False when there was no push).
        alpha: The object's adversary weight, in [0, 1].

    Returns:
        0 for a failed grasp, 1 for a grasp that held, 1 - alpha for one the adversary broke.

    Raises:
        TrainingError: If `alpha` is outside [0, 1] or a drop is claimed without a lift.
    """
    if not 0.0 <= alpha <= 1.0:
        raise TrainingError(f"alpha must lie in [0, 1], got {alpha}")
    if snatched and not lifted:
        raise TrainingError("an object that was not lifted cannot be snatched")
    if not lifted:
        return 0.0
    return 1.0 - alpha if snatched else 1.0


def grasp_record(candidates: PatchSet, choice: GraspChoice, target: float) -> TrainingRecord:
    """The record of an executed grasp: its patch (copied), angle bin and target.

    Args:
        candidates: The decision's candidates.
        choice: The grasp chosen from them.
        target: Its target, see `grasp_target`.

    Returns:
        A record whose patch is a copy, so the decision's whole batch of patches can be freed.
    """
    patch = candidates.patches[choice.patch_index].clone(memory_format=torch.contiguous_format)
    return TrainingRecord(patch, choice.angle_bin, target)


class RMSProp:
    """RMSProp (the study's optimiser) with torch.optim.RMSprop's defaults and arithmetic: for each
    parameter, v <- 0.99 v + 0.01 g^2, then p <- p - lr g / (sqrt(v) + 1e-8).

    Written out because constructing any torch.optim optimiser imports torch._dynamo, 1.2 s in
    every process that trains (each pretraining and study worker, each command); the steps give
    torch's single-tensor RMSprop's bits (tests/test_grasp_net.py).
    """

    ALPHA = 0.99
    EPS = 1e-8

    def __init__(self, parameters, lr: float) -> None:
        self.parameters = [p for p in parameters if p.requires_grad]
        self.lr = lr
        self.square_averages = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.parameters]

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Drop (or zero) every parameter's gradient."""
        for parameter in self.parameters:
            if set_to_none:
                parameter.grad = None
            elif parameter.grad is not None:
                parameter.grad.zero_()

    @torch.no_grad()
    def step(self) -> None:
        """One step on the gradients the last backward pass left."""
        for parameter, square_average in zip(self.parameters, self.square_averages, strict=True):
            if parameter.grad is None:
                continue
            grad = parameter.grad
            square_average.mul_(self.ALPHA).addcmul_(grad, grad, value=1.0 - self.ALPHA)
            parameter.addcdiv_(grad, square_average.sqrt().add_(self.EPS), value=-self.lr)


def make_optimizer(model: nn.Module, learning_rate: float = LEARNING_RATE) -> RMSProp:
    """RMSProp over all of the model's parameters (study)."""
    return RMSProp(model.parameters(), lr=learning_rate)


def _stack(
    records: Sequence[TrainingRecord], n_outputs: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    if not records:
        raise TrainingError("no records to train on")
    shape = records[0].patch.shape
    for number, record in enumerate(records):
        if record.patch.shape != shape:
            raise TrainingError(
                f"record {number} has patch shape {tuple(record.patch.shape)}, record 0 {tuple(shape)}"
            )
        if not 0 <= record.output_index < n_outputs:
            raise TrainingError(
                f"record {number} has output index {record.output_index}, valid range 0..{n_outputs - 1}"
            )
        if not (math.isfinite(record.target) and 0.0 <= record.target <= 1.0):
            raise TrainingError(f"record {number} has target {record.target}, targets lie in [0, 1]")
    patches = torch.stack([record.patch for record in records]).float()
    outputs = torch.tensor([record.output_index for record in records], dtype=torch.int64)
    targets = torch.tensor([record.target for record in records], dtype=torch.float32)
    return patches, outputs, targets


def _executed_logits(model: nn.Module, patches: torch.Tensor, outputs: torch.Tensor) -> torch.Tensor:
    return model(patches).gather(1, outputs[:, None]).squeeze(1)


def mean_loss(model: nn.Module, records: Sequence[TrainingRecord], n_outputs: int) -> float:
    """Mean BCE of the executed outputs over `records`, in eval mode (no dropout), no gradients.

    Args:
        model: The network.
        records: The records to score.
        n_outputs: The network's number of outputs, to validate the records.

    Returns:
        The mean loss.

    Raises:
        TrainingError: If `records` is empty or malformed.
    """
    patches, outputs, targets = _stack(records, n_outputs)
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            loss = F.binary_cross_entropy_with_logits(_executed_logits(model, patches, outputs), targets)
    finally:
        model.train(was_training)
    return float(loss)


def update(
    model: nn.Module,
    optimizer: RMSProp | torch.optim.Optimizer,
    records: Sequence[TrainingRecord],
    n_outputs: int,
    seed: int,
    epochs: int = 10,
    batch_size: int = 32,
) -> float:
    """Train on the records of the batches seen so far; call after each batch of M episodes.

    Each epoch visits every record once in a shuffled order, in minibatches.

    Args:
        model: The network, trained in place.
        optimizer: Its optimiser (see `make_optimizer`); its state carries across calls.
        records: What was recorded; the caller chooses whether that is the last batch or all so far.
        n_outputs: The network's number of outputs, to validate the records.
        seed: Seeds the shuffling and the dropout masks; pass a different one per call
            (e.g. the session seed plus the batch index).
        epochs: Passes over the records.
        batch_size: Records per gradient step.

    Returns:
        Mean training loss over the last epoch (with dropout active).

    Raises:
        TrainingError: If `records` is empty or malformed, or `epochs` / `batch_size` < 1.
    """
    if epochs < 1 or batch_size < 1:
        raise TrainingError(f"epochs and batch_size must be >= 1, got {epochs} and {batch_size}")
    patches, outputs, targets = _stack(records, n_outputs)
    shuffle = torch.Generator().manual_seed(seed)
    was_training = model.training
    model.train()
    try:
        # Dropout draws from torch's global generator; fork it so the masks follow `seed` and the
        # caller's global random state is left as it was.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            for _ in range(epochs):
                order = torch.randperm(len(records), generator=shuffle)
                epoch_loss = 0.0
                for start in range(0, len(records), batch_size):
                    batch = order[start : start + batch_size]
                    logits = _executed_logits(model, patches[batch], outputs[batch])
                    loss = F.binary_cross_entropy_with_logits(logits, targets[batch])
                    optimizer.zero_grad(set_to_none=True)
                    loss.backward()
                    optimizer.step()
                    epoch_loss += loss.item() * len(batch)
    finally:
        model.train(was_training)
    return epoch_loss / len(records)
