"""`python -m benchmarks.perf.fingerprint`: the pinned numerical path's fingerprint, to compare
across machines.

The emulated-CPU checks (benchmarks.perf.numerics) run on one machine. This is the check between
machines: a few sha256s of what the libraries that choose their code per CPU compute on the
project's pinned path, from fixed inputs (numpy's PCG64 draws, fixed models):

- the grasp network's initial weights, ten RMSProp steps on fixed patches, and its scores of them
  (torch: ATen's dispatch, MKL);
- numpy's float64 exp, log, power, arctan2, arccos and sin of a fixed array (numpy's own loops);
- a fixed MuJoCo scene: 500 steps of a box sliding and turning on a plane, and a picture of it
  (MuJoCo's code, Mesa's llvmpipe);
- the same box in PyBullet: 500 steps, and a picture from its TinyRenderer;
- the same box in PhysX (SAPIEN 3, TGS at the project's iterations), 500 steps, where the
  `physx` extra is installed.

The engines are driven through their own libraries on fixed scenes
(backends/engines/fingerprint_scenes.py), not
through the project's backends, so that the fingerprint depends on as little of the project's
code as possible (its digest covers grasp_net/, the pins, those scenes and this file) and stays comparable
from one machine to the next for as long as that code is unchanged.

tests/numerics_fingerprint.json holds the fingerprint with the digest of the code that computes
it (SOURCE) and the library versions. tests/test_numerics.py computes it
on the machine it runs on and requires the same sha256s wherever that digest and those versions
are unchanged: every CI machine checks the reference that another machine wrote. Where the code
or a version changed, the test fails and asks for the file to be written again (`--write`), as a
deliberate step, like the regression baseline.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from backends import BACKEND_NAMES
from backends.engines.fingerprint_scenes import PROBES
from benchmarks.plumbing.cli import OneLineParser, run_main
from objects.support.digest import arrays_sha256, source_digest
from objects.support.files import write_json

PROG = "python -m benchmarks.perf.fingerprint"
REFERENCE = Path(__file__).resolve().parents[2] / "tests" / "numerics_fingerprint.json"
"""The committed fingerprint (written by `--write`)."""
SOURCE = ("grasp_net", "objects/support/numerics.py", "objects/support/digest.py",
          "backends/engines/fingerprint_scenes.py", "benchmarks/perf/fingerprint.py")
"""The code the fingerprint depends on."""



def _network() -> dict[str, str]:
    import numpy as np  # noqa: PLC0415 - the imports run after the caller's environment
    import torch  # noqa: PLC0415

    from grasp_net.model import build_grasp_net, score_patches  # noqa: PLC0415
    from grasp_net.patches import N_PATCHES, NET_INPUT_PX  # noqa: PLC0415
    from grasp_net.train import TrainingRecord, make_optimizer, update  # noqa: PLC0415

    rng = np.random.default_rng(20261224)
    patches = torch.from_numpy(rng.random((N_PATCHES, 3, NET_INPUT_PX, NET_INPUT_PX)).astype(np.float32))
    model = build_grasp_net(0)
    initial = arrays_sha256(*(p.detach().numpy() for p in model.parameters()))
    records = [TrainingRecord(patches[i], i % 18, float(i % 3 == 0)) for i in range(64)]
    update(model, make_optimizer(model), records, 18, seed=0, epochs=5)  # ten steps of 32
    trained = arrays_sha256(*(p.detach().numpy() for p in model.parameters()))
    return {"initial_weights": initial, "trained_weights": trained,
            "scores": arrays_sha256(np.asarray(score_patches(model, patches)))}


def numpy_loops() -> str:
    """The sha256 of numpy's float64 exp, log, power, arctan2, arccos and sin of a fixed array: the
    loops numpy dispatches per CPU (objects.support.numerics)."""
    import numpy as np  # noqa: PLC0415

    x = np.random.default_rng(20261224).uniform(-10.0, 10.0, 100_000)
    return arrays_sha256(np.exp(x), np.log(np.abs(x) + 0.1), np.power(np.abs(x), 1.7), np.arctan2(x, x[::-1]),
                np.arccos(x / 10.0), np.sin(x))


def numpy_blas() -> str:
    """The sha256 of numpy's BLAS and LAPACK (OpenBLAS, whose kernels are chosen per CPU) on fixed
    inputs: the planner's kind of 6 x 6 damped solve and a 40 x 40 product and solve."""
    import numpy as np  # noqa: PLC0415

    rng = np.random.default_rng(20261224)
    jacobian, error, square = rng.normal(size=(6, 7)), rng.normal(size=6), rng.normal(size=(40, 40))
    damped = jacobian @ jacobian.T + 1e-4 * np.eye(6)
    return arrays_sha256(damped, jacobian.T @ np.linalg.solve(damped, error), square @ square,
                         np.linalg.solve(square, square[0]))


def code_key() -> dict:
    """What the fingerprint depends on besides the CPU: the source digest and the library versions."""
    from importlib.metadata import version  # noqa: PLC0415

    import mujoco  # noqa: PLC0415
    import numpy  # noqa: PLC0415
    import torch  # noqa: PLC0415

    versions = {"torch": torch.__version__, "numpy": numpy.__version__, "mujoco": mujoco.__version__,
                "pybullet": version("pybullet")}
    if "physx" in BACKEND_NAMES:
        versions["sapien"] = version("sapien")
    return {"source_digest": source_digest(SOURCE), "versions": versions}


def fingerprint() -> dict[str, str]:
    """The sha256s of everything listed in the module's docstring, computed in this process."""
    engines = {key: value for name in BACKEND_NAMES for key, value in PROBES[name]().items()}
    return {**_network(), "numpy": numpy_loops(), "numpy_blas": numpy_blas(), **engines}


def _main(argv: list[str]) -> int:
    from grasp_net.numerics import numerics_record  # noqa: PLC0415 - pins torch before any of it runs

    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0].split(": ", 1)[1])
    parser.add_argument("--write", action="store_true",
                        help=f"write it to {REFERENCE.relative_to(REFERENCE.parents[1])}")
    args = parser.parse_args(argv)
    cpu = numerics_record()["cpu"]
    record = {**code_key(), "fingerprint": fingerprint(),
              "written_on": {"cpu": cpu["model"], "avx512f": "avx512f" in cpu["flags"]}}
    if args.write:
        write_json(REFERENCE, record)
    print(json.dumps(record, indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
