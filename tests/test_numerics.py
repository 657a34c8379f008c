"""A trained network does not depend on the CPU: a short pretraining and fine-tune give the same
weights (and the same camera picture) under every setting that emulates another CPU's code path
(benchmarks.perf.numerics.EMULATED_CPUS), and the same settings do change them when the project's
pins are off, so the check can fail."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch

from benchmarks.perf.fingerprint import REFERENCE, code_key
from benchmarks.perf.numerics import EMULATED_CPUS, in_fresh_process, probe
from grasp_net.model import build_grasp_net
from grasp_net.train import RMSProp
from objects.support.numerics import NUMPY_PINNED_DISPATCH, PINNED_ENVIRONMENT, UNPINNED_VARIABLE, cpu_description
from tests.conftest import REPO_ROOT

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
    assert set(other["numerics"]["numpy_dispatch"]) <= NUMPY_PINNED_DISPATCH
    assert set(here["numerics"]["numpy_dispatch"]) <= NUMPY_PINNED_DISPATCH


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


NUMPY_PROBE = (
    "import json\n"
    # A project package first, as a command imports one.
    "from benchmarks.perf.fingerprint import numpy_blas, numpy_loops\n"
    "from objects.support.numerics import numpy_dispatch\n"
    "import os\n"
    "print(json.dumps({'dispatch': numpy_dispatch(), 'sha256': numpy_loops(), 'blas': numpy_blas(),\n"
    "                  'variable': os.environ.get('NPY_DISABLE_CPU_FEATURES'),\n"
    "                  'openblas': os.environ.get('OPENBLAS_CORETYPE')}))\n"
)


def _numpy_probe(pinned: bool) -> dict:
    env = {key: value for key, value in os.environ.items()
           if key not in (UNPINNED_VARIABLE, "NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE")}
    if not pinned:
        env[UNPINNED_VARIABLE] = "1"
    done = subprocess.run([sys.executable, "-c", NUMPY_PROBE], cwd=REPO_ROOT, env=env, capture_output=True, text=True,
                          timeout=120, check=True)
    return json.loads(done.stdout)


def test_numpy_takes_its_avx2_loops_in_a_process_that_imports_the_project_first():
    probe = _numpy_probe(pinned=True)
    assert set(probe["dispatch"]) <= NUMPY_PINNED_DISPATCH
    # The pin itself, on any CPU (where numpy has no AVX-512 loops, the dispatch alone shows nothing).
    assert probe["variable"] == PINNED_ENVIRONMENT["NPY_DISABLE_CPU_FEATURES"]
    assert probe["openblas"] == PINNED_ENVIRONMENT["OPENBLAS_CORETYPE"]  # numpy's BLAS and LAPACK kernels too


@pytest.mark.skipif("avx512f" not in cpu_description()["flags"], reason="shown only on a CPU with AVX-512")
def test_on_an_avx512_cpu_numpy_unpinned_computes_other_bits():
    # numpy's own AVX-512 loops for float64 exp, log, arctan2 and arccos round differently from its
    # AVX2 loops: without the pin, this CPU's numbers would not be an AVX2 CPU's.
    pinned, unpinned = _numpy_probe(pinned=True), _numpy_probe(pinned=False)
    assert not set(unpinned["dispatch"]) <= NUMPY_PINNED_DISPATCH
    assert pinned["sha256"] != unpinned["sha256"]
    # And OpenBLAS's own AVX-512 (SkylakeX) kernels, which it takes here unpinned, solve the planner's
    # kind of system to other last bits than the Haswell kernels of every AVX2 CPU.
    assert pinned["blas"] != unpinned["blas"]


def test_this_machine_computes_the_fingerprint_another_machine_committed():
    # tests/numerics_fingerprint.json was written on some machine; CI runs on others. Where the
    # code and the library versions are the ones it was written with, every sha256 must match.
    reference = json.loads(REFERENCE.read_text())
    key = code_key()
    if {name: reference.get(name) for name in key} != key:
        pytest.fail("tests/numerics_fingerprint.json is for other code or library versions: write it again with "
                    "`python -m benchmarks.perf.fingerprint --write` and commit it", pytrace=False)
    done = subprocess.run([sys.executable, "-m", "benchmarks.perf.fingerprint"], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=300, check=True)
    here = json.loads(done.stdout[done.stdout.index("{"):])
    differ = sorted(name for name, value in reference["fingerprint"].items() if here["fingerprint"].get(name) != value)
    assert not differ, (f"{differ} differ from the fingerprint written on {reference['written_on']}, by the same code "
                        f"and library versions: this CPU ({here['written_on']}) takes another numerical path there "
                        "(docs/determinism.md)")
