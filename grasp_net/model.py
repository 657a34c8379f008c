"""The grasp network: an AlexNet-style ConvNet (Pinto & Gupta 2016) from a patch to one logit per
angle bin, and the same network with one logit per push direction for the learned adversary.

The layout follows AlexNet (a strided large-kernel first convolution, five convolutions with
three max-pools, three fully connected layers with dropout), shrunk so that scoring the 128
patches of one decision fits in 50 ms on one CPU core; `time_decision` measures that.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from grasp_net.numerics import uniform_init_
from grasp_net.patches import (
    N_ANGLE_BINS,
    N_PATCHES,
    NET_INPUT_PX,
    PATCH_SIZE_PX,
    crop_patches,
    sample_patch_centres,
)

ARCHITECTURE = "alexnet-style-v1"
"""Name of the layer layout built by `GraspNet`; bump it when the layout changes so that old
checkpoints are refused rather than misread."""


@dataclass(frozen=True)
class NetConfig:
    """The sizes of a `GraspNet`; together with ARCHITECTURE they fix its parameter shapes.

    Attributes:
        input_size_px: Side of the square input patch, pixels; divisible by 16.
        conv_channels: Output channels of the five convolutions.
        fc_width: Width of the two hidden fully connected layers.
        n_outputs: Number of logits: 18 angle bins for the grasp net, 6 pushes for the adversary.
        dropout: Dropout probability before each hidden fully connected layer, as in AlexNet.
    """

    input_size_px: int = NET_INPUT_PX
    conv_channels: tuple[int, int, int, int, int] = (24, 48, 64, 64, 48)
    fc_width: int = 256
    n_outputs: int = N_ANGLE_BINS
    dropout: float = 0.5

    def to_dict(self) -> dict:
        """A JSON-ready description, the inverse of `from_dict`."""
        fields = asdict(self)
        fields["conv_channels"] = list(self.conv_channels)
        return fields

    @classmethod
    def from_dict(cls, fields: dict) -> NetConfig:
        """Rebuild a config from `to_dict` output.

        Args:
            fields: The decoded JSON object.

        Returns:
            The config.

        Raises:
            TypeError, ValueError: If `fields` does not describe a config.
        """
        expected = {"input_size_px", "conv_channels", "fc_width", "n_outputs", "dropout"}
        if set(fields) != expected:
            raise ValueError(f"architecture fields {sorted(fields)} differ from {sorted(expected)}")
        channels = [int(c) for c in fields["conv_channels"]]
        if len(channels) != 5:
            raise ValueError(f"conv_channels needs 5 entries, got {len(channels)}")
        c1, c2, c3, c4, c5 = channels
        return cls(
            input_size_px=int(fields["input_size_px"]),
            conv_channels=(c1, c2, c3, c4, c5),
            fc_width=int(fields["fc_width"]),
            n_outputs=int(fields["n_outputs"]),
            dropout=float(fields["dropout"]),
        )


GRASP_CONFIG = NetConfig()
"""The grasp network: 32x32 patches to 18 angle-bin logits."""

class GraspNet(nn.Module):
    """Patch -> logits. Apply a sigmoid for success probabilities; train with BCEWithLogits.

    Input: (N, 3, S, S) float32 in [0, 1], S = config.input_size_px. Output: (N, n_outputs).
    """

    def __init__(self, config: NetConfig, seed: int) -> None:
        """Build the layers and initialise them from `seed`.

        Args:
            config: Layer sizes.
            seed: Seed of the weight initialisation.

        Raises:
            ValueError: If the input size is not a positive multiple of 16.
        """
        super().__init__()
        if config.input_size_px <= 0 or config.input_size_px % 16:
            raise ValueError(f"input_size_px must be a positive multiple of 16, got {config.input_size_px}")
        self.config = config
        c1, c2, c3, c4, c5 = config.conv_channels
        self.features = nn.Sequential(
            # AlexNet's strided first layer: resolution drops early, where convolutions are dearest.
            nn.Conv2d(3, c1, kernel_size=5, stride=2, padding=2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
            nn.Conv2d(c1, c2, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
            nn.Conv2d(c2, c3, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(c3, c4, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(c4, c5, kernel_size=3, padding=1),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
        )
        side = config.input_size_px // 16
        self.classifier = nn.Sequential(
            nn.Flatten(),
            nn.Dropout(config.dropout),
            nn.Linear(c5 * side * side, config.fc_width),
            nn.ReLU(inplace=True),
            nn.Dropout(config.dropout),
            nn.Linear(config.fc_width, config.fc_width),
            nn.ReLU(inplace=True),
            nn.Linear(config.fc_width, config.n_outputs),
        )
        # He initialisation (the variance of kaiming_normal_ for ReLU, as a uniform draw), from
        # numpy's PCG64 rather than torch's generator, whose normal_ kernel depends on the CPU's
        # instruction set.
        rng = np.random.default_rng(seed)
        last = self.classifier[-1]
        for module in self.modules():
            if isinstance(module, (nn.Conv2d, nn.Linear)):
                fan_in = module.weight[0].numel()
                # The last layer starts small (sd 0.01) so that every output begins near
                # probability 0.5, rather than confidently wrong on some bins.
                sd = 0.01 if module is last else math.sqrt(2.0 / fan_in)
                uniform_init_(module.weight, math.sqrt(3.0) * sd, rng)
                nn.init.zeros_(module.bias)
        # oneDNN's convolutions run markedly faster on CPU with channels-last tensors.
        self.to(memory_format=torch.channels_last)

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        """Logits for a batch of patches.

        Args:
            patches: (N, 3, S, S) float32, values in [0, 1].

        Returns:
            (N, n_outputs) logits.
        """
        centred = (patches - 0.5).contiguous(memory_format=torch.channels_last)
        return self.classifier(self.features(centred))


def build_grasp_net(seed: int, config: NetConfig = GRASP_CONFIG) -> GraspNet:
    """The grasp network: one logit per angle bin.

    Args:
        seed: Seed of the weight initialisation.
        config: Layer sizes; n_outputs must be 18.

    Returns:
        A freshly initialised network in training mode.

    Raises:
        ValueError: If `config.n_outputs` is not the number of angle bins.
    """
    if config.n_outputs != N_ANGLE_BINS:
        raise ValueError(f"a grasp net has {N_ANGLE_BINS} outputs, config asks for {config.n_outputs}")
    return GraspNet(config, seed)


def score_patches(model: nn.Module, patches: torch.Tensor) -> np.ndarray:
    """Success probabilities of every (patch, output) pair, in one batched forward pass.

    The model is scored in eval mode (no dropout) and handed back in the mode it came in.

    Args:
        model: A `GraspNet`.
        patches: (N, 3, S, S) float32 patches.

    Returns:
        (N, n_outputs) float32 array of sigmoid probabilities.
    """
    was_training = model.training
    model.eval()
    try:
        with torch.inference_mode():
            probabilities = torch.sigmoid(model(patches))
    finally:
        model.train(was_training)
    return probabilities.numpy()


def time_decision_runs(
    n_patches: int = N_PATCHES, threads: int = 1, repeats: int = 10, warmup: int = 3, seed: int = 0,
    clock=time.perf_counter,
) -> list[float]:
    """Wall time (or, with clock=time.process_time, this process's CPU time) of whole grasp
    decisions: sample centres, crop and resize, score, arg-max.

    The scene is a synthetic 224x224 image with a disc-shaped object; torch's thread count is set
    for the measurement and restored afterwards.

    Args:
        n_patches: Candidates per decision.
        threads: torch intra-op threads during the measurement.
        repeats: Timed decisions.
        warmup: Untimed decisions first (allocator and oneDNN kernel selection).
        seed: Seed of the network, the scene and the centres.
        clock: What is read before and after each decision (seconds).

    Returns:
        The `repeats` decision times in milliseconds, in the order measured.
    """
    rng = np.random.default_rng(seed)
    image = np.full((224, 224, 3), 200, dtype=np.uint8)
    rows, cols = np.mgrid[:224, :224]
    mask = (rows - 112) ** 2 + (cols - 112) ** 2 < 30**2
    image[mask] = (40, 90, 160)
    model = build_grasp_net(seed)
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        times_ms = []
        for attempt in range(warmup + repeats):
            start = clock()
            centres = sample_patch_centres(mask, mask.shape, rng, n_patches)
            scores = score_patches(model, crop_patches(image, centres, PATCH_SIZE_PX, NET_INPUT_PX))
            np.unravel_index(np.argmax(scores), scores.shape)
            if attempt >= warmup:
                times_ms.append((clock() - start) * 1e3)
    finally:
        torch.set_num_threads(previous_threads)
    return times_ms


DECISION_BUDGET_MS = 50.0
"""The most one grasp decision (128 patches, one CPU thread) may take: issue 5's 50 ms. The fixed
numerical path every machine shares (grasp_net.numerics: oneDNN and NNPACK off, MKL's AVX2 branch)
takes 19-29 ms on the project's 2-core VM (20 decisions, their mean or median); MKL's SSE2 branch, pinned before, took
45-55 ms, and the budget was 80 ms while it was. The test reads it against the fastest of ten
decisions' CPU time, since under the test suite's load the wall median can be far above it."""


def decision_timing(n_patches: int = N_PATCHES, threads: int = 1, repeats: int = 10) -> dict:
    """The grasp decision's timing for benchmarks.perf.engines: median and worst of `repeats` decisions.

    Args:
        n_patches: Candidates per decision.
        threads: torch intra-op threads during the measurement.
        repeats: Timed decisions, after 3 untimed ones.

    Returns:
        {n_patches, threads, repeats, median_ms, max_ms, budget_ms, within_budget}; the budget is
        met when the median is at most DECISION_BUDGET_MS.
    """
    times_ms = time_decision_runs(n_patches, threads, repeats)
    median_ms = statistics.median(times_ms)
    return {
        "n_patches": n_patches,
        "threads": threads,
        "repeats": repeats,
        "median_ms": round(median_ms, 3),
        "max_ms": round(max(times_ms), 3),
        "budget_ms": DECISION_BUDGET_MS,
        "within_budget": median_ms <= DECISION_BUDGET_MS,
    }


def time_decision(n_patches: int = N_PATCHES, threads: int = 1) -> float:
    """Median wall time of one grasp decision over 10 runs after 3 warm-up runs.

    Args:
        n_patches: Candidates per decision.
        threads: torch intra-op threads during the measurement.

    Returns:
        Milliseconds per decision (median).
    """
    return statistics.median(time_decision_runs(n_patches, threads))
