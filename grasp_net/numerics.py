"""The grasp networks' fixed numerical path: the same weights from the same inputs on every x86-64
CPU with AVX2 (objects.support.numerics says why each setting is there).

`pin_torch` runs when grasp_net is imported: it sets the libraries' environment, turns oneDNN
and NNPACK off and runs one thread. (torch's deterministic-algorithms switch is not set: it
concerns GPU kernels, the CPU ops the networks use are deterministic on one thread, and setting it
imports torch._dynamo, 2 s in every process; the bit-identity tests are the check.) `numerics_record` is what a
trained network's record says of the path it ran on, and `weights_sha256` its fingerprint.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from objects.support.numerics import (
    PINNED_ENVIRONMENT,
    cpu_description,
    numerics_pinned,
    numpy_dispatch,
    pin_environment,
)


class NumericsError(RuntimeError):
    """torch already chose another kernel build before the project could pin it."""


def pin_torch() -> None:
    """Hold torch to the fixed path in this process (nothing, when numerics_pinned() is False).

    Raises:
        NumericsError: If torch's kernel dispatch was settled before the pin (torch ran a kernel
            before grasp_net was imported) on something other than the pinned capability.
    """
    if not numerics_pinned():
        return
    pin_environment()
    torch.backends.mkldnn.enabled = False
    torch.backends.nnpack.set_flags(False)
    torch.set_num_threads(1)
    capability = torch.backends.cpu.get_cpu_capability()
    if capability not in ("AVX2", "DEFAULT"):
        raise NumericsError(f"torch's kernels were already dispatched to {capability} before grasp_net was "
                            "imported; import grasp_net (or any hagbench package) before running torch code")


def numerics_record() -> dict:
    """The numerical path of this process, the CPU and the library versions, for results.json."""
    import mujoco  # noqa: PLC0415 - only the record needs the versions of the engines' libraries

    return {
        "pinned": numerics_pinned(),
        "environment": {name: os.environ.get(name) for name in PINNED_ENVIRONMENT},
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
        "mkldnn": torch.backends.mkldnn.enabled,
        "threads": torch.get_num_threads(),
        # numpy's loops: ["X86_V3"] on the pinned path; a target above it (X86_V4, AVX512_*) where
        # numpy was imported before the project could pin it, or the pins are off.
        "numpy_dispatch": numpy_dispatch(),
        "cpu": cpu_description(),
        "versions": {"torch": torch.__version__, "numpy": np.__version__, "mujoco": mujoco.__version__},
    }


def uniform_init_(tensor: torch.Tensor, bound: float, rng: np.random.Generator) -> None:
    """Fill `tensor` with U(-bound, bound) from numpy's PCG64 (the same bits on every platform:
    integer arithmetic, one float64 multiply-add, one rounding to float32)."""
    values = (2.0 * rng.random(tuple(tensor.shape)) - 1.0) * bound
    with torch.no_grad():
        tensor.copy_(torch.from_numpy(values.astype(np.float32)))
