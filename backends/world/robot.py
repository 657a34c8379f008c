"""The robot, described once from the URDF that example-robot-data ships, for every engine.

`baxter_right_arm()` reads Baxter's URDF, keeps the right arm from its mount to the electric
gripper, and merges every link hung on a fixed joint into its parent (summing masses and
inertias), so every engine gets exactly the same bodies: seven arm links, the wrist with hand
and gripper base, and two fingers with their tips. The engines get only the collision geometry;
it is all primitives (boxes and cylinders) in this URDF. The visual meshes (file, pose, scale) are
carried along to the same merged links, for recordings to show. `floating_gripper()` hangs the
same gripper and fingers on x, y, z and yaw joints. Each description writes itself out as a small URDF that both
engines load, and provides forward kinematics for the planner.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from backends.world.transforms import make_transform, rpy_to_matrix
from objects.support.errors import HagbenchError

# The finger travel and tip geometry below are read from the URDF at load time; these names say
# which of its links and joints make up the right arm and gripper.
ARM_JOINTS = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2")
ARM_ROOT = "right_arm_mount"
LEFT_FINGER_JOINT = "r_gripper_l_finger_joint"
RIGHT_FINGER_JOINT = "r_gripper_r_finger_joint"
GRIPPER_BASE = "right_gripper_base_link"
LEFT_FINGER_LINK = "r_gripper_l_finger"
RIGHT_FINGER_LINK = "r_gripper_r_finger"

# Inertias in this URDF range from 1e-8 to 1e-2 kg m^2 on parts of a few grams (the finger
# values are placeholders). Every merged body's inertia is clipped per axis to at least
# MIN_INERTIA, so neither solver sees a near-singular mass, and to at most mass * MAX_RADIUS^2,
# what a body of its mass could have if it all sat 10 cm from the axis.
MIN_INERTIA = 1e-5
TIP_SEGMENTS = 3
MAX_RADIUS_M = 0.10


class RobotModelError(HagbenchError, RuntimeError):
    """The robot's URDF is missing or is not the one this project expects."""


@dataclass(frozen=True)
class Collision:
    """A primitive collision shape in its link's frame.

    Attributes:
        kind: "box" or "cylinder".
        size: Box full extents (x, y, z), or cylinder (radius, length).
        transform: 4x4 pose of the shape in the link frame.
    """

    kind: str
    size: tuple[float, ...]
    transform: np.ndarray


@dataclass(frozen=True)
class Visual:
    """A visual mesh of the URDF in its (merged) link's frame: how the robot looks, for
    recordings; the engines see only the collision primitives.

    Attributes:
        mesh_path: The mesh file (COLLADA .DAE in Baxter's URDF), resolved from its package:// name.
        transform: 4x4 pose of the mesh in the link frame.
        scale: The URDF's per-axis scale of the mesh, or None where it gives none (as Baxter's do).
    """

    mesh_path: Path
    transform: np.ndarray
    scale: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Link:
    """A rigid body: mass, centre of mass, diagonal inertia about it (link axes), shapes, and the
    visual meshes of every URDF link merged into it."""

    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    collisions: tuple[Collision, ...] = ()
    visuals: tuple[Visual, ...] = ()


@dataclass(frozen=True)
class Joint:
    """A joint between two links, as in URDF (origin in the parent's frame, axis in the child's)."""

    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 0.0
    velocity: float = 0.0
    damping: float = 0.0


@dataclass(frozen=True)
class RobotModel:
    """An engine-neutral robot: links, joints, which joints the planner drives, and the tool.

    Attributes:
        name: "baxter" or "gripper".
        links: Bodies, root first, each after its parent.
        joints: Moving joints only (fixed ones are merged away), in the same tree order.
        arm_joints: The joints the planner commands (7 for Baxter; x, y, z, yaw for the gripper).
        left_finger: The driven finger joint; right_finger follows it mirrored.
        right_finger: The mimic finger joint.
        finger_open: Finger joint value when fully open (the left finger's upper limit).
        tool_link: The link the tool frame hangs on.
        tool_offset: 4x4 pose of the tool frame in tool_link: between the fingertip centres, z
            along the fingers (pointing down in a top-down grasp), y along the closing axis.
        finger_links: Names of (left, right) finger links, tips included.
        tip_half_length: Half the fingertip's length along the fingers, metres.
        tip_gap_closed: Distance between the tips' inner faces when closed, metres.
    """

    name: str
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]
    arm_joints: tuple[str, ...]
    left_finger: str
    right_finger: str
    finger_open: float
    tool_link: str
    tool_offset: np.ndarray
    finger_links: tuple[str, str]
    tip_half_length: float
    tip_gap_closed: float

    @property
    def root(self) -> str:
        return self.links[0].name

    def joint(self, name: str) -> Joint:
        return next(j for j in self.joints if j.name == name)

    @property
    def arm_lower(self) -> np.ndarray:
        return np.array([self.joint(n).lower for n in self.arm_joints])

    @property
    def arm_upper(self) -> np.ndarray:
        return np.array([self.joint(n).upper for n in self.arm_joints])

    def finger_gap(self, opening: float) -> float:
        """Distance between the tips' inner faces at a left-finger joint value."""
        return self.tip_gap_closed + 2.0 * opening

    def tip_radius(self) -> float:
        """Half the fingertip's width across the pad (tool x): a cylinder tip's radius, a box tip's half x extent.

        The tips are the finger links' cylinders (kept as primitives); a finger with box tips only
        has its narrowest box taken.

        Raises:
            ValueError: If the finger links have no collision shapes.
        """
        shapes = [c for link in self.links if link.name in self.finger_links for c in link.collisions]
        cylinders = [c.size[0] for c in shapes if c.kind == "cylinder"]
        if cylinders:
            return float(max(cylinders))
        boxes = [c.size[0] / 2.0 for c in shapes if c.kind == "box"]
        if not boxes:
            raise ValueError(f"robot {self.name!r} has no finger collision shapes to measure its fingertips by")
        return float(min(boxes))

    def tip_axis_distance(self, opening: float) -> float:
        """Distance of each fingertip's axis from the grasp's centre, along the closing axis, at a
        left-finger joint value."""
        return self.finger_gap(opening) / 2.0 + self.tip_radius()

    def to_urdf(self, rgba: tuple[float, ...], finger_rgba: tuple[float, ...]) -> str:
        """This model as URDF text: primitives only, each shown as it collides, in flat colours."""
        robot = ET.Element("robot", name=self.name)
        for link in self.links:
            element = ET.SubElement(robot, "link", name=link.name)
            inertial = ET.SubElement(element, "inertial")
            ET.SubElement(inertial, "origin", xyz=_fmt(link.com), rpy="0 0 0")
            ET.SubElement(inertial, "mass", value=f"{link.mass:.9g}")
            ixx, iyy, izz = link.inertia
            ET.SubElement(
                inertial, "inertia", ixx=f"{ixx:.9g}", iyy=f"{iyy:.9g}", izz=f"{izz:.9g}",
                ixy="0", ixz="0", iyz="0",
            )
            colour = finger_rgba if link.name in self.finger_links else rgba
            for shape in link.collisions:
                for tag in ("visual", "collision"):
                    part = ET.SubElement(element, tag)
                    xyz, rpy = _transform_to_xyz_rpy(shape.transform)
                    ET.SubElement(part, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))
                    geometry = ET.SubElement(part, "geometry")
                    if shape.kind == "box":
                        ET.SubElement(geometry, "box", size=_fmt(shape.size))
                    else:
                        ET.SubElement(
                            geometry, "cylinder", radius=f"{shape.size[0]:.9g}", length=f"{shape.size[1]:.9g}"
                        )
                    if tag == "visual":
                        material = ET.SubElement(part, "material", name=f"{link.name}_{tag}")
                        ET.SubElement(material, "color", rgba=_fmt(colour))
        for joint in self.joints:
            element = ET.SubElement(robot, "joint", name=joint.name, type=joint.kind)
            xyz, rpy = _transform_to_xyz_rpy(joint.origin)
            ET.SubElement(element, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))
            ET.SubElement(element, "parent", link=joint.parent)
            ET.SubElement(element, "child", link=joint.child)
            ET.SubElement(element, "axis", xyz=_fmt(joint.axis))
            ET.SubElement(
                element, "limit", lower=f"{joint.lower:.9g}", upper=f"{joint.upper:.9g}",
                effort=f"{joint.effort:.9g}", velocity=f"{joint.velocity:.9g}",
            )
            ET.SubElement(element, "dynamics", damping=f"{joint.damping:.9g}", friction="0")
        # One element per line: PyBullet's URDF reader fails on very long lines.
        ET.indent(robot)
        return ET.tostring(robot, encoding="unicode")

    def forward(self, q_arm: np.ndarray, base: np.ndarray, opening: float = 0.0) -> dict[str, np.ndarray]:
        """World transforms of every link for arm joint values q_arm, the root at `base`."""
        values = dict(zip(self.arm_joints, q_arm, strict=True))
        values[self.left_finger] = opening
        values[self.right_finger] = -opening
        poses = {self.root: base}
        for joint in self.joints:
            motion = joint_motion(joint, values.get(joint.name, 0.0))
            poses[joint.child] = poses[joint.parent] @ joint.origin @ motion
        return poses

    def tool_pose(self, q_arm: np.ndarray, base: np.ndarray) -> np.ndarray:
        """World transform of the tool frame."""
        return self.forward(q_arm, base)[self.tool_link] @ self.tool_offset


def joint_motion(joint: Joint, value: float) -> np.ndarray:
    """A joint's own transform at `value` (a prismatic joint's slide, any other's turn)."""
    if joint.kind == "prismatic":
        return make_transform(np.eye(3), joint.axis * value)
    x, y, z = joint.axis / np.linalg.norm(joint.axis)
    return revolute_motion(x, y, z, value)


def revolute_motion(x: float, y: float, z: float, angle: float) -> np.ndarray:
    """The rigid transform (4x4) of a turn by `angle` about the unit axis (x, y, z) through the
    origin (Rodrigues' formula, written out element by element)."""
    c, s = math.cos(angle), math.sin(angle)
    C = 1.0 - c
    return np.array([
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s, 0.0],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s, 0.0],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ])


def _fmt(values) -> str:
    # Round-off below a nanometre or nano-radian is written as 0 (and never as "-0").
    return " ".join(f"{(float(v) if abs(float(v)) > 1e-9 else 0.0) + 0.0:.9g}" for v in values)


def _transform_to_xyz_rpy(transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = transform[:3, :3]
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:
        roll, yaw = math.atan2(-r[1, 2], r[1, 1]), 0.0
    return transform[:3, 3].copy(), np.array([roll, pitch, yaw])


# ---------------------------------------------------------------------------------------------
# Reading Baxter's URDF


def baxter_urdf_path() -> Path:
    """The Baxter URDF installed by the example-robot-data wheel."""
    import sysconfig

    candidates = [
        Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data",
        Path(sysconfig.get_paths()["platlib"]) / "cmeel.prefix" / "share" / "example-robot-data",
    ]
    for root in candidates:
        path = root / "robots" / "baxter_description" / "urdf" / "baxter.urdf"
        if path.is_file():
            return path
    raise RobotModelError("Baxter's URDF was not found: install example-robot-data (pip install example-robot-data)")


@dataclass
class _RawLink:
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    collisions: list[Collision] = field(default_factory=list)
    visuals: list[Visual] = field(default_factory=list)


def _mesh_path(urdf: Path, filename: str) -> Path:
    """A URDF mesh name as a file: `package://.../<package>/rest` is `rest` in the package's
    folder (the URDF's folder's parent); any other name is taken relative to the URDF's folder."""
    package_root = urdf.parents[1]
    marker = f"{package_root.name}/"
    if filename.startswith("package://") and marker in filename:
        return package_root / filename.split(marker, 1)[1]
    return urdf.parent / filename


def _origin(element: ET.Element | None) -> np.ndarray:
    if element is None:
        return np.eye(4)
    xyz = np.array([float(v) for v in element.get("xyz", "0 0 0").split()])
    rpy = [float(v) for v in element.get("rpy", "0 0 0").split()]
    return make_transform(rpy_to_matrix(*rpy), xyz)


def _read_urdf(path: Path) -> tuple[dict[str, _RawLink], list[tuple[Joint, ET.Element]]]:
    root = ET.parse(path).getroot()
    links: dict[str, _RawLink] = {}
    for element in root.findall("link"):
        raw = _RawLink()
        inertial = element.find("inertial")
        if inertial is not None:
            frame = _origin(inertial.find("origin"))
            raw.mass = float(inertial.find("mass").get("value"))
            values = inertial.find("inertia").attrib
            local = np.array([
                [float(values["ixx"]), float(values["ixy"]), float(values["ixz"])],
                [float(values["ixy"]), float(values["iyy"]), float(values["iyz"])],
                [float(values["ixz"]), float(values["iyz"]), float(values["izz"])],
            ])
            raw.com = frame[:3, 3]
            raw.inertia = frame[:3, :3] @ local @ frame[:3, :3].T
        for collision in element.findall("collision"):
            geometry = collision.find("geometry")
            frame = _origin(collision.find("origin"))
            box = geometry.find("box")
            cylinder = geometry.find("cylinder")
            if box is not None:
                size = tuple(float(v) for v in box.get("size").split())
                raw.collisions.append(Collision("box", size, frame))
            elif cylinder is not None:
                raw.collisions.append(
                    Collision("cylinder", (float(cylinder.get("radius")), float(cylinder.get("length"))), frame)
                )
        for visual in element.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is not None:
                scale = mesh.get("scale")
                raw.visuals.append(Visual(
                    _mesh_path(path, mesh.get("filename")), _origin(visual.find("origin")),
                    None if scale is None else tuple(float(v) for v in scale.split()),
                ))
        links[element.get("name")] = raw
    joints = []
    for element in root.findall("joint"):
        limit = element.find("limit")
        dynamics = element.find("dynamics")
        axis = element.find("axis")
        joints.append((
            Joint(
                name=element.get("name"),
                kind=element.get("type"),
                parent=element.find("parent").get("link"),
                child=element.find("child").get("link"),
                origin=_origin(element.find("origin")),
                axis=np.array([float(v) for v in (axis.get("xyz") if axis is not None else "1 0 0").split()]),
                lower=float(limit.get("lower", 0)) if limit is not None else 0.0,
                upper=float(limit.get("upper", 0)) if limit is not None else 0.0,
                effort=float(limit.get("effort", 0)) if limit is not None else 0.0,
                velocity=float(limit.get("velocity", 0)) if limit is not None else 0.0,
                damping=float(dynamics.get("damping", 0)) if dynamics is not None else 0.0,
            ),
            element,
        ))
    return links, joints


def _merge_into(target: _RawLink, source: _RawLink, transform: np.ndarray) -> None:
    """Add `source`, posed at `transform` in target's frame, to `target` (mass, inertia, shapes)."""
    rotation, offset = transform[:3, :3], transform[:3, 3]
    source_com = rotation @ source.com + offset
    total = target.mass + source.mass
    com = (target.mass * target.com + source.mass * source_com) / total if total > 0 else target.com

    def shifted(inertia: np.ndarray, mass: float, at: np.ndarray) -> np.ndarray:
        d = at - com
        return inertia + mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))

    target.inertia = shifted(target.inertia, target.mass, target.com) + shifted(
        rotation @ source.inertia @ rotation.T, source.mass, source_com
    )
    target.mass, target.com = total, com
    target.collisions.extend(
        Collision(c.kind, c.size, transform @ c.transform) for c in source.collisions
    )
    target.visuals.extend(replace(v, transform=transform @ v.transform) for v in source.visuals)


def _finalise(name: str, raw: _RawLink) -> Link:
    # Joint frames stay where the URDF puts them, so the inertia is kept diagonal in the link's
    # axes (its off-diagonal terms here are tiny) and floored, the same for every engine.
    mass = max(raw.mass, 1e-3)
    inertia = np.clip(np.diag(raw.inertia), MIN_INERTIA, max(MIN_INERTIA, mass * MAX_RADIUS_M**2))
    return Link(name, mass, raw.com.copy(), inertia, tuple(raw.collisions), tuple(raw.visuals))


def _reduce_tree(
    links: dict[str, _RawLink], joints: list[Joint], root: str, keep_collisions_of: set[str] | None = None
) -> tuple[list[Link], list[Joint], dict[str, tuple[str, np.ndarray]]]:
    """Walk the tree from `root`, merging fixed-joint children into their moving ancestor.

    Returns the kept links, the moving joints (re-parented to kept links), and for every link
    name reached, the kept link it merged into and its transform there.
    """
    children: dict[str, list[Joint]] = {}
    for joint in joints:
        children.setdefault(joint.parent, []).append(joint)
    kept: dict[str, _RawLink] = {root: _RawLink()}
    home: dict[str, tuple[str, np.ndarray]] = {root: (root, np.eye(4))}
    _merge_into(kept[root], _copy_raw(links[root], keep_collisions_of, root), np.eye(4))
    moving: list[Joint] = []
    stack = [root]
    order = [root]
    while stack:
        name = stack.pop(0)
        owner, to_owner = home[name]
        for joint in children.get(name, []):
            child = joint.child
            if joint.kind == "fixed":
                transform = to_owner @ joint.origin
                home[child] = (owner, transform)
                _merge_into(kept[owner], _copy_raw(links[child], keep_collisions_of, child), transform)
            else:
                home[child] = (child, np.eye(4))
                kept[child] = _RawLink()
                _merge_into(kept[child], _copy_raw(links[child], keep_collisions_of, child), np.eye(4))
                moving.append(replace(joint, parent=owner, origin=to_owner @ joint.origin))
                order.append(child)
            stack.append(child)
    return [_finalise(n, kept[n]) for n in order], moving, home


def _copy_raw(raw: _RawLink, keep: set[str] | None, name: str) -> _RawLink:
    collisions = list(raw.collisions) if keep is None or name in keep else []
    return _RawLink(raw.mass, raw.com.copy(), raw.inertia.copy(), collisions, list(raw.visuals))


def _subtree(joints: list[Joint], root: str) -> list[Joint]:
    names = {root}
    selected = []
    changed = True
    while changed:
        changed = False
        for joint in joints:
            if joint.parent in names and joint.child not in names:
                names.add(joint.child)
                selected.append(joint)
                changed = True
    return selected


def _segment_fingertips(links: dict[str, _RawLink], joints: list[Joint]) -> None:
    """Replace each fingertip cylinder by TIP_SEGMENTS stacked ones: the same shape, but a
    convex-contact engine then keeps a point per segment along the tip's line contact.

    PyBullet keeps one contact point per convex pair; with one cylinder per tip a grasped object
    pivots freely about the closing axis there, where MuJoCo keeps several points along the line
    and resists that turn as a real pad does.
    """
    for joint in joints:
        if joint.kind == "fixed" and joint.parent in (LEFT_FINGER_LINK, RIGHT_FINGER_LINK):
            tip = links[joint.child]
            tip.collisions = [
                piece
                for c in tip.collisions
                for piece in (_split_tip(c, TIP_SEGMENTS) if c.kind == "cylinder" else [c])
            ]


def _split_tip(collision: Collision, segments: int) -> list[Collision]:
    """The same cylinder as `segments` stacked shorter ones along its axis."""
    radius, length = collision.size
    pieces = []
    for i in range(segments):
        offset = make_transform(np.eye(3), np.array([0.0, 0.0, (i + 0.5) * length / segments - length / 2.0]))
        pieces.append(Collision("cylinder", (radius, length / segments), collision.transform @ offset))
    return pieces


def _gripper_facts(links: dict[str, _RawLink], joints: list[Joint]) -> tuple[np.ndarray, float, float, float]:
    """Tool offset in the gripper base, tip half-length, closed tip gap, finger travel."""
    by_name = {j.name: j for j in joints}
    finger = by_name[LEFT_FINGER_JOINT]
    tip_joint = next(j for j in joints if j.parent == LEFT_FINGER_LINK)
    tip = links[tip_joint.child].collisions[0]
    tip_in_base = finger.origin @ tip_joint.origin @ tip.transform
    if tip.kind == "cylinder":
        radius, length = tip.size
    else:
        radius, length = tip.size[1] / 2.0, tip.size[2]
    tool = np.eye(4)
    tool[2, 3] = tip_in_base[2, 3]
    inner_face_y = abs(tip_in_base[1, 3]) - radius
    return tool, length / 2.0, 2.0 * inner_face_y, finger.upper


@lru_cache(maxsize=1)
def baxter_right_arm() -> RobotModel:
    """Baxter's right arm and electric gripper, reduced from example-robot-data's URDF."""
    links, joint_elements = _read_urdf(baxter_urdf_path())
    joints = [j for j, _ in joint_elements]
    try:
        tool_in_base, tip_half, gap_closed, travel = _gripper_facts(links, joints)
        _segment_fingertips(links, joints)
        selected = _subtree(joints, ARM_ROOT)
        kept, moving, home = _reduce_tree(links, selected, ARM_ROOT)
    except (KeyError, StopIteration, IndexError) as exc:
        raise RobotModelError(f"Baxter's URDF lacks the right arm or gripper part {exc}") from None
    return _with_gripper(
        "baxter", kept, moving, ARM_JOINTS, home, (tool_in_base, tip_half, gap_closed, travel)
    )


def _with_gripper(
    name: str,
    links: list[Link],
    joints: list[Joint],
    arm_joints: tuple[str, ...],
    home: dict[str, tuple[str, np.ndarray]],
    facts: tuple[np.ndarray, float, float, float],
) -> RobotModel:
    """A robot model carrying Baxter's electric gripper, its tool frame and finger facts."""
    tool_in_base, tip_half, gap_closed, travel = facts
    owner, base_in_owner = home[GRIPPER_BASE]
    return RobotModel(
        name=name,
        links=tuple(links),
        joints=tuple(joints),
        arm_joints=arm_joints,
        left_finger=LEFT_FINGER_JOINT,
        right_finger=RIGHT_FINGER_JOINT,
        finger_open=travel,
        tool_link=owner,
        tool_offset=base_in_owner @ tool_in_base,
        finger_links=(LEFT_FINGER_LINK, RIGHT_FINGER_LINK),
        tip_half_length=tip_half,
        tip_gap_closed=gap_closed,
    )


@lru_cache(maxsize=1)
def floating_gripper() -> RobotModel:
    """The same electric gripper and fingers on x, y, z and yaw joints, with no arm.

    The palm carries the gripper base and the hand link's mass and shape, so a grasp sees the
    same fingers, travel and finger-coupling as on the arm.
    """
    links, joint_elements = _read_urdf(baxter_urdf_path())
    joints = [j for j, _ in joint_elements]
    hand_joint = next(j for j in joints if j.child == GRIPPER_BASE)
    selected = [hand_joint, *_subtree(joints, GRIPPER_BASE)]
    facts = _gripper_facts(links, joints)
    _segment_fingertips(links, joints)
    kept, moving, home = _reduce_tree(links, selected, hand_joint.parent)
    palm_name = kept[0].name
    # The palm hangs from a world mount so that a tool frame at rest points its fingers down.
    flip = make_transform(rpy_to_matrix(math.pi, 0.0, 0.0), np.zeros(3))
    carriage = [
        Link("gripper_mount", 1e-3, np.zeros(3), np.full(3, MIN_INERTIA)),
        Link("carriage_x", 0.5, np.zeros(3), np.full(3, 1e-3)),
        Link("carriage_y", 0.5, np.zeros(3), np.full(3, 1e-3)),
        Link("carriage_z", 0.5, np.zeros(3), np.full(3, 1e-3)),
    ]
    slides = [
        Joint("slide_x", "prismatic", "gripper_mount", "carriage_x", np.eye(4), np.array([1.0, 0, 0]),
              -1.0, 1.0, 200.0, 1.0),
        Joint("slide_y", "prismatic", "carriage_x", "carriage_y", np.eye(4), np.array([0, 1.0, 0]),
              -1.0, 1.0, 200.0, 1.0),
        Joint("slide_z", "prismatic", "carriage_y", "carriage_z", np.eye(4), np.array([0, 0, 1.0]),
              -1.0, 1.0, 200.0, 1.0),
        Joint("yaw", "revolute", "carriage_z", palm_name, flip, np.array([0, 0, -1.0]),
              -2 * math.pi, 2 * math.pi, 50.0, 4.0),
    ]
    return _with_gripper(
        "gripper", carriage + kept, slides + moving, ("slide_x", "slide_y", "slide_z", "yaw"), home, facts
    )


ROBOTS = {"baxter": baxter_right_arm, "gripper": floating_gripper}
ROBOT_NAMES: tuple[str, ...] = tuple(ROBOTS)
"""Every robot, in the order the benchmarks report them."""


class UnknownRobotError(HagbenchError, ValueError):
    """A robot name that is not one of ROBOTS; the message names the valid ones."""


def check_robot(name: str) -> str:
    """`name` if it is a robot's command-line name, checked without building the robot, so that
    a command can refuse it before it writes anything.

    Raises:
        UnknownRobotError: If the name is unknown, naming the valid ones.
    """
    if name not in ROBOTS:
        raise UnknownRobotError(f"unknown robot {name!r}; choose from {', '.join(ROBOTS)}")
    return name


def get_robot(name: str) -> RobotModel:
    """Look up a robot by its command-line name.

    Raises:
        UnknownRobotError: If the name is unknown, naming the valid ones.
    """
    return ROBOTS[check_robot(name)]()
