"""Fixed scenes driven through each engine's own library, for the numerical fingerprint
(benchmarks.perf.fingerprint): a box sliding and turning on a plane, a few hundred steps, and a
picture where the engine draws one.

They use the engines' libraries directly, not the project's backends, so that the fingerprint
depends on this file and not on the backends' models, which change far more often: the
fingerprint's reference then stays comparable from one machine to the next.
"""

from __future__ import annotations

from objects.support.digest import arrays_sha256

BOX_HALF_EXTENTS = (0.03, 0.02, 0.025)
BOX_VELOCITY = (0.4, 0.1, 0.0)
"""The box's initial linear velocity, m/s."""
BOX_SPIN = 3.0
"""Its initial turn about the vertical, rad/s."""
BOX_STEPS = 500

BOX_MJCF = """
<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <light pos="0 0 1" dir="0 0 -1"/>
    <geom type="plane" size="1 1 0.1" friction="0.8 0.005 0.0001"/>
    <body pos="0 0 0.03" euler="0 0 17">
      <freejoint/>
      <geom type="box" size="{} {} {}" mass="0.1" rgba="0.8 0.3 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
""".format(*BOX_HALF_EXTENTS)


def mujoco_box() -> dict[str, str]:
    import mujoco  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    model = mujoco.MjModel.from_xml_string(BOX_MJCF)
    data = mujoco.MjData(model)
    data.qvel[:] = [*BOX_VELOCITY, 0.0, 0.0, BOX_SPIN]
    states = []
    for _ in range(BOX_STEPS):
        mujoco.mj_step(model, data)
        states.append(np.concatenate([data.qpos, data.qvel]))
    renderer = mujoco.Renderer(model, 64, 64)
    try:
        renderer.update_scene(data)
        picture = renderer.render()
    finally:
        renderer.close()
    return {"mujoco_steps": arrays_sha256(np.asarray(states)), "mujoco_picture": arrays_sha256(picture)}


def pybullet_box() -> dict[str, str]:
    import numpy as np  # noqa: PLC0415
    import pybullet  # noqa: PLC0415

    client = pybullet.connect(pybullet.DIRECT)
    try:
        pybullet.setGravity(0, 0, -9.81, physicsClientId=client)
        plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=client)
        pybullet.createMultiBody(0, plane, physicsClientId=client)
        box = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=BOX_HALF_EXTENTS, physicsClientId=client)
        body = pybullet.createMultiBody(0.1, box, basePosition=[0, 0, 0.026],
                                        baseOrientation=pybullet.getQuaternionFromEuler([0, 0, 0.3]),
                                        physicsClientId=client)
        pybullet.resetBaseVelocity(body, BOX_VELOCITY, [0.0, 0.0, BOX_SPIN], physicsClientId=client)
        states = []
        for _ in range(BOX_STEPS):
            pybullet.stepSimulation(physicsClientId=client)
            position, orientation = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)
            states.append([*position, *orientation])
        view = pybullet.computeViewMatrix([0.3, -0.3, 0.3], [0, 0, 0], [0, 0, 1])
        projection = pybullet.computeProjectionMatrixFOV(50, 1.0, 0.01, 2.0)
        picture = pybullet.getCameraImage(64, 64, view, projection, renderer=pybullet.ER_TINY_RENDERER,
                                          physicsClientId=client)[2]
    finally:
        pybullet.disconnect(client)
    return {"pybullet_steps": arrays_sha256(np.asarray(states)),
            "pybullet_picture": arrays_sha256(np.asarray(picture, dtype=np.uint8))}


def physx_box() -> dict[str, str]:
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
    body.attach(physx.PhysxCollisionShapeBox(half_size=np.array(BOX_HALF_EXTENTS, dtype=np.float32),
                                             material=material))
    for component, pose in ((ground, sapien.Pose([0.0, 0.0, -0.05])),
                            (body, sapien.Pose([0.0, 0.0, 0.026], [np.cos(0.15), 0.0, 0.0, np.sin(0.15)]))):
        entity = sapien.Entity()
        entity.add_component(component)
        entity.set_pose(pose)
        scene.add_entity(entity)
    body.set_linear_velocity(BOX_VELOCITY)
    body.set_angular_velocity([0.0, 0.0, BOX_SPIN])
    states = []
    for _ in range(BOX_STEPS):
        scene.step()
        pose = body.entity_pose
        states.append(np.concatenate([pose.p, pose.q, body.linear_velocity, body.angular_velocity]))
    return {"physx_steps": arrays_sha256(np.asarray(states))}


PROBES = {"mujoco": mujoco_box, "pybullet": pybullet_box, "physx": physx_box}
"""Each engine's scene, by backend name."""
