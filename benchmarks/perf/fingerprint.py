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

The engines are driven through their own libraries on a fixed scene of this module's, not
through the project's backends, so that the fingerprint depends on as little of the project's
code as possible (its digest covers grasp_net/, the pins and this file) and stays comparable
from one machine to the next for as long as that code is unchanged.

tests/numerics_fingerprint.json holds the fingerprint with the digest of the code that computes
it (grasp_net/, the pins, this file) and the library versions. tests/test_numerics.py computes it
on the machine it runs on and requires the same sha256s wherever that digest and those versions
are unchanged: every CI machine checks the reference that another machine wrote. Where the code
or a version changed, the test fails and asks for the file to be written again (`--write`), as a
deliberate step, like the regression baseline.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import sys
from pathlib import Path

from benchmarks.plumbing.cli import OneLineParser, run_main
from objects.support.digest import source_digest
from objects.support.files import write_json

PROG = "python -m benchmarks.perf.fingerprint"
REFERENCE = Path(__file__).resolve().parents[2] / "tests" / "numerics_fingerprint.json"
"""The committed fingerprint (written by `--write`)."""
SOURCE = ("grasp_net", "objects/support/numerics.py", "benchmarks/perf/fingerprint.py")
"""The code the fingerprint depends on."""

BOX_MJCF = """
<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <light pos="0 0 1" dir="0 0 -1"/>
    <geom type="plane" size="1 1 0.1" friction="0.8 0.005 0.0001"/>
    <body pos="0 0 0.03" euler="0 0 17">
      <freejoint/>
      <geom type="box" size="0.03 0.02 0.025" mass="0.1" rgba="0.8 0.3 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
"""


def _sha(*arrays) -> str:
    digest = hashlib.sha256()
    for array in arrays:
        digest.update(array.tobytes())
    return digest.hexdigest()


def _network() -> dict[str, str]:
    import numpy as np  # noqa: PLC0415 - the imports run after the caller's environment
    import torch  # noqa: PLC0415

    from grasp_net.model import build_grasp_net, score_patches  # noqa: PLC0415
    from grasp_net.patches import N_PATCHES, NET_INPUT_PX  # noqa: PLC0415
    from grasp_net.train import TrainingRecord, make_optimizer, update  # noqa: PLC0415

    rng = np.random.default_rng(20261224)
    patches = torch.from_numpy(rng.random((N_PATCHES, 3, NET_INPUT_PX, NET_INPUT_PX)).astype(np.float32))
    model = build_grasp_net(0)
    initial = _sha(*(p.detach().numpy() for p in model.parameters()))
    records = [TrainingRecord(patches[i], i % 18, float(i % 3 == 0)) for i in range(64)]
    update(model, make_optimizer(model), records, 18, seed=0, epochs=5)  # ten steps of 32
    return {"initial_weights": initial, "trained_weights": _sha(*(p.detach().numpy() for p in model.parameters())),
            "scores": _sha(np.asarray(score_patches(model, patches)))}


def numpy_loops() -> str:
    """The sha256 of numpy's float64 exp, log, power, arctan2, arccos and sin of a fixed array: the
    loops numpy dispatches per CPU (objects.support.numerics)."""
    import numpy as np  # noqa: PLC0415

    x = np.random.default_rng(20261224).uniform(-10.0, 10.0, 100_000)
    return _sha(np.exp(x), np.log(np.abs(x) + 0.1), np.power(np.abs(x), 1.7), np.arctan2(x, x[::-1]),
                np.arccos(x / 10.0), np.sin(x))


def _mujoco() -> dict[str, str]:
    import mujoco  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    model = mujoco.MjModel.from_xml_string(BOX_MJCF)
    data = mujoco.MjData(model)
    data.qvel[:] = [0.4, 0.1, 0.0, 0.0, 0.0, 3.0]
    states = []
    for _ in range(500):
        mujoco.mj_step(model, data)
        states.append(np.concatenate([data.qpos, data.qvel]))
    renderer = mujoco.Renderer(model, 64, 64)
    try:
        renderer.update_scene(data)
        picture = renderer.render()
    finally:
        renderer.close()
    return {"mujoco_steps": _sha(np.asarray(states)), "mujoco_picture": _sha(picture)}


def _pybullet() -> dict[str, str]:
    import numpy as np  # noqa: PLC0415
    import pybullet  # noqa: PLC0415

    client = pybullet.connect(pybullet.DIRECT)
    try:
        pybullet.setGravity(0, 0, -9.81, physicsClientId=client)
        plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=client)
        pybullet.createMultiBody(0, plane, physicsClientId=client)
        box = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[0.03, 0.02, 0.025], physicsClientId=client)
        body = pybullet.createMultiBody(0.1, box, basePosition=[0, 0, 0.026],
                                        baseOrientation=pybullet.getQuaternionFromEuler([0, 0, 0.3]),
                                        physicsClientId=client)
        pybullet.resetBaseVelocity(body, [0.4, 0.1, 0.0], [0.0, 0.0, 3.0], physicsClientId=client)
        states = []
        for _ in range(500):
            pybullet.stepSimulation(physicsClientId=client)
            position, orientation = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)
            states.append([*position, *orientation])
        view = pybullet.computeViewMatrix([0.3, -0.3, 0.3], [0, 0, 0], [0, 0, 1])
        projection = pybullet.computeProjectionMatrixFOV(50, 1.0, 0.01, 2.0)
        picture = pybullet.getCameraImage(64, 64, view, projection, renderer=pybullet.ER_TINY_RENDERER,
                                          physicsClientId=client)[2]
    finally:
        pybullet.disconnect(client)
    return {"pybullet_steps": _sha(np.asarray(states)), "pybullet_picture": _sha(np.asarray(picture, dtype=np.uint8))}


def _physx() -> dict[str, str]:
    import numpy as np  # noqa: PLC0415
    import sapien  # noqa: PLC0415
    from sapien import physx  # noqa: PLC0415

    physx.set_scene_config(gravity=np.array([0.0, 0.0, -9.81], dtype=np.float32), enable_tgs=True,
                           enable_enhanced_determinism=True, cpu_workers=0)
    physx.set_body_config(solver_position_iterations=32, solver_velocity_iterations=4, sleep_threshold=0.0)
    system = physx.PhysxCpuSystem()
    system.timestep = 0.002
    scene = sapien.Scene([system])
    material = physx.PhysxMaterial(0.8, 0.8, 0.0)
    ground, body = physx.PhysxRigidStaticComponent(), physx.PhysxRigidDynamicComponent()
    ground.attach(physx.PhysxCollisionShapeBox(half_size=np.array([1.0, 1.0, 0.05], dtype=np.float32),
                                               material=material))
    body.attach(physx.PhysxCollisionShapeBox(half_size=np.array([0.03, 0.02, 0.025], dtype=np.float32),
                                             material=material))
    for component, pose in ((ground, sapien.Pose([0.0, 0.0, -0.05])),
                            (body, sapien.Pose([0.0, 0.0, 0.026], [np.cos(0.15), 0.0, 0.0, np.sin(0.15)]))):
        entity = sapien.Entity()
        entity.add_component(component)
        entity.set_pose(pose)
        scene.add_entity(entity)
    body.set_linear_velocity([0.4, 0.1, 0.0])
    body.set_angular_velocity([0.0, 0.0, 3.0])
    states = []
    for _ in range(500):
        scene.step()
        pose = body.entity_pose
        states.append(np.concatenate([pose.p, pose.q, body.linear_velocity, body.angular_velocity]))
    return {"physx_steps": _sha(np.asarray(states))}


def _physx_installed() -> bool:
    return importlib.util.find_spec("sapien") is not None


def code_key() -> dict:
    """What the fingerprint depends on besides the CPU: the source digest and the library versions."""
    from importlib.metadata import version  # noqa: PLC0415

    import mujoco  # noqa: PLC0415
    import numpy  # noqa: PLC0415
    import torch  # noqa: PLC0415

    versions = {"torch": torch.__version__, "numpy": numpy.__version__, "mujoco": mujoco.__version__,
                "pybullet": version("pybullet")}
    if _physx_installed():
        versions["sapien"] = version("sapien")
    return {"source_digest": source_digest(SOURCE), "versions": versions}


def fingerprint() -> dict[str, str]:
    """The sha256s of everything listed in the module's docstring, computed in this process."""
    physx = _physx() if _physx_installed() else {}
    return {**_network(), "numpy": numpy_loops(), **_mujoco(), **_pybullet(), **physx}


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
