"""One numerical path on every x86-64 CPU with AVX2: the settings that keep a network and a camera
image the same from one machine to the next.

A CPU's instruction set reaches the study's numbers through three libraries, each of which picks
its code at run time for the CPU it finds:

- ATen (torch's own CPU kernels) dispatches to a default, an AVX2 or an AVX-512 build of each
  kernel (`ATEN_CPU_CAPABILITY` pins it);
- MKL (torch's matrix products) picks a code path per CPU (`MKL_CBWR=AVX2,STRICT` pins its AVX2
  branch: MKL's conditional numerical reproducibility documents it as the same results on every
  CPU that has AVX2, and STRICT as bitwise matrix products whatever the alignment and threads. The
  SSE2 branch, `COMPATIBLE`, would also cover CPUs without AVX2, which ATen's pin leaves out
  anyway, at twice the cost of a training step and 2.4 times that of a decision);
- Mesa's llvmpipe (MuJoCo's camera images through EGL) compiles its rasterizer for the CPU
  (`LP_NATIVE_VECTOR_WIDTH` and `GALLIUM_OVERRIDE_CPU_CAPS` hold it to 256-bit AVX vectors);
- numpy dispatches its own loops per CPU: on a CPU with AVX-512 its float64 exp, log, power,
  arctan2, arccos, arcsin, arctan, tan, expm1, log1p and cbrt take AVX-512 code whose last bits
  differ from the AVX2 code's (`NPY_DISABLE_CPU_FEATURES` turns numpy 2's targets above AVX2 off).
  numpy reads it when it is first imported, so the project's packages pin it as they are imported
  (each package's `__init__` imports `objects` first); a process that imported numpy before any of
  them keeps numpy's own choice, and its record (`numpy_dispatch`) says which.

- OpenBLAS (numpy's BLAS and LAPACK, which the planner's damped least-squares solves run on)
  picks its kernels per CPU: on an AVX-512 CPU its SkylakeX kernels give a 6 x 6 solve other last
  bits than the Haswell kernels every AVX2 CPU gets (measured on an AMD EPYC of family 26), so a
  plan, and every trajectory after it, would differ between the two. `OPENBLAS_CORETYPE=Haswell`
  holds every AVX2 CPU to the Haswell kernels; OpenBLAS reads it when numpy first loads it, so it
  is pinned as numpy's own variable is.

oneDNN and NNPACK, torch's other convolution paths, are turned off, and torch runs one thread
(grasp_net.numerics applies those, at import).

`pin_environment` sets the variables. Each library reads its variable once, at its first use, so
they are set when the project's packages are imported (grasp_net, and the MuJoCo engine before
its first renderer), not by the user; they override a user's own values, since another value is
another numerical path. What was measured: docs/determinism.md.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

PINNED_ENVIRONMENT: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "AVX2,STRICT",
    "LP_NATIVE_VECTOR_WIDTH": "256",
    "GALLIUM_OVERRIDE_CPU_CAPS": "avx",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
}
"""What each library reads to choose its code path, and the value that holds every AVX2 CPU to one."""

UNPINNED_VARIABLE = "HAGBENCH_UNPINNED_NUMERICS"
"""Set to 1, the project leaves torch, MKL and llvmpipe at their defaults: only to measure what
the pinned path costs (benchmarks.perf) and to show that the pins matter (tests); results from
such a run are not portable, and results.json says so."""


def numerics_pinned() -> bool:
    """False when UNPINNED_VARIABLE asks for the libraries' defaults."""
    return os.environ.get(UNPINNED_VARIABLE, "") != "1"


def pin_environment() -> None:
    """Set PINNED_ENVIRONMENT in this process (and so in every process it starts)."""
    if numerics_pinned():
        os.environ.update(PINNED_ENVIRONMENT)


NUMPY_PINNED_DISPATCH = frozenset({"X86_V3"})
"""The numpy dispatch targets (numpy 2's names) the pinned path may use: AVX2's, nothing above it."""


def numpy_dispatch() -> list[str]:
    """The dispatch targets numpy's loops use in this process (those of its build this CPU has and
    NPY_DISABLE_CPU_FEATURES left on), e.g. ["X86_V3"]; [] where numpy does not say."""
    import numpy  # noqa: F401, PLC0415 - only asked once numpy is in use
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__  # noqa: PLC0415
    except ImportError:  # another numpy layout: nothing to report
        return []
    return [target for target in __cpu_dispatch__ if __cpu_features__.get(target)]


def cpu_description() -> dict:
    """This machine's CPU model and instruction-set flags (Linux's /proc/cpuinfo; elsewhere the
    platform's own name and no flags), for the record of a trained network."""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())  # the first processor's entry
    except OSError:
        pass
    return {"model": fields.get("model name") or platform.processor() or platform.machine(),
            "machine": platform.machine(), "flags": sorted(fields.get("flags", "").split())}
