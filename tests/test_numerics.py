"""A trained network does not depend on the CPU: a short pretraining and fine-tune give the same
weights (and the same camera picture) under every setting that emulates another CPU's code path
(benchmarks.perf.numerics.EMULATED_CPUS), and the same settings do change them when the project's
pins are off, so the check can fail."""

from __future__ import annotations

import pytest
import torch

from benchmarks.perf.numerics import EMULATED_CPUS, in_fresh_process, probe
from grasp_net.model import build_grasp_net
from grasp_net.train import RMSProp

FINGERPRINT = ("picture_sha256", "pretrained_sha256", "fine_tuned_sha256")


@pytest.fixture(scope="module")
def here(tmp_path_factory) -> dict:
    """The probe in this test's own process: the project's pins, this machine's own code paths."""
    return probe("mujoco", tmp_path_factory.mktemp("numerics"))


@pytest.mark.parametrize("emulated", sorted(EMULATED_CPUS))
def test_the_networks_and_pictures_are_bit_identical_under_another_cpus_code_path(here, emulated):
    other = in_fresh_process("--probe", True, EMULATED_CPUS[emulated])
    assert {k: other[k] for k in FINGERPRINT} == {k: here[k] for k in FINGERPRINT}
    assert other["numerics"]["torch_capability"] == "AVX2" and not other["numerics"]["mkldnn"]


def test_without_the_pins_another_cpus_code_path_gives_another_network():
    # oneDNN capped at SSE4.1, as on an older CPU: torch's default path trains another network.
    default = in_fresh_process("--probe", False)
    capped = in_fresh_process("--probe", False, EMULATED_CPUS["onednn-sse41"])
    assert default["picture_sha256"] == capped["picture_sha256"]
    assert default["pretrained_sha256"] != capped["pretrained_sha256"]


def test_the_written_out_rmsprop_steps_as_torch_s():
    ours, theirs = build_grasp_net(0), build_grasp_net(0)
    mine, reference = RMSProp(ours.parameters(), lr=3e-4), torch.optim.RMSprop(theirs.parameters(), lr=3e-4,
                                                                               foreach=False)
    patches = torch.rand((8, 3, 32, 32), generator=torch.Generator().manual_seed(0))
    for step in range(3):
        for model, optimizer in ((ours, mine), (theirs, reference)):
            torch.manual_seed(step)
            optimizer.zero_grad()
            model(patches).sum().backward()
            optimizer.step()
    assert all(torch.equal(a, b) for a, b in zip(ours.parameters(), theirs.parameters(), strict=True))
