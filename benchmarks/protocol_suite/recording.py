"""recording.rrd: every episode of a run in the Rerun viewer, the engines side by side.

The recorder lives in the parent process and is fed the traced outputs of finished episodes
(`add`). It reads the engine-neutral scene (robot, table, object parts, camera) once and the
episodes' frames after that; it never talks to an engine.

Layout of the recording:
- `/<engine>/table`, `/<engine>/robot/<link>/{visual,collision}`, `/<engine>/camera` (a pinhole
  at the scene's camera pose): static, logged once per engine.
- `/<engine>/object` (pose) and `/<engine>/object/parts` (the CoACD parts, one Mesh3D, logged
  at the start of the object's first episode), `/<engine>/robot/<link>` (link poses),
  `/<engine>/contacts`, `/<engine>/push` (an arrow while a push acts): over time.
- `/<engine>/camera` (the top-down image), `/<engine>/camera/grasp` and `.../grasp_contacts`
  (the grasp drawn on it), `/<engine>/outcome` (text) and `/<engine>/outcome/*` (scalars),
  `/<engine>/scores` (a grasp network's scores): once per episode.
- `/metrics/<metric>/<engine>`: running rates as episodes finish; `/metrics/train/*`: the
  learning loop's per-batch figures on the `batch` timeline.
- `/disagreements/<mechanism>`: a text entry for each outcome two engines disagree on, with its
  mechanism (benchmarks/protocol_suite/mechanisms.py), logged once every engine's episode of the candidate is in,
  at the episode's place on every timeline: a grasp disagreement at the start of the close, a push
  disagreement at the start of that push's slot. Each mechanism's row in the time panel marks
  where its disagreements are; the disagreements view lists them, and a click on one jumps there.

Timelines. `episode` numbers a run's (object, candidate) pairs in run.json's order, so the same
candidate has the same `episode` and `candidate` in every engine. `sim_time` gives each episode
a window of episode_window_s(timing) seconds, one after another: the grasp at its simulated
time, then the six pushes, which all start from the same post-lift state, one after another in
slots of push_slot_s(timing); the timing is the protocol's, as run.json records it. Scrubbing
`sim_time` therefore plays every episode in turn, every engine
in step. `episode` and `candidate` show an episode's last frame.
"""

from __future__ import annotations

import math
import subprocess
import sys
import uuid
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import trimesh
from shapely.geometry import LineString

from backends.planning.candidates import footprint
from backends.protocol.grasp_and_push import Timing
from backends.protocol.pushes import DIRECTION_NAMES
from backends.world.robot import RobotModel
from backends.world.scene import FINGER_RGBA, ROBOT_RGBA, Scene, make_scene
from backends.world.transforms import matrix_to_quat
from benchmarks.plumbing.trace import Track, pack, push_slot_s
from benchmarks.protocol_suite.mechanisms import candidate_disagreements, engine_pairs
from benchmarks.protocol_suite.report import push_label
from benchmarks.protocol_suite.suite import ObjectSource, TaskOutput
from objects.support.errors import HagbenchError

# A resumed run records into this segment, merged into the run's recording
# (benchmarks.plumbing.records.RECORDING_FILE) when it closes.
SEGMENT_FILE = "recording.resume.rrd"
APPLICATION_ID = "hagbench"


def episode_window_s(timing: Timing) -> float:
    """Seconds of `sim_time` each episode owns: the grasp, the six push slots, and a margin."""
    return float(math.ceil(timing.grasp_s + len(DIRECTION_NAMES) * push_slot_s(timing)) + 1)


ARROW_M_PER_N = 0.04
JPEG_QUALITY = 85
CONTACT_RADIUS_M = 0.003
CONTACT_RGBA = (1.0, 0.85, 0.1, 1.0)
ARROW_RGBA = (0.95, 0.2, 0.15, 1.0)
SUCCESS_RGBA = (0.2, 0.85, 0.3, 1.0)
FAILURE_RGBA = (0.95, 0.25, 0.2, 1.0)
# Where the 3D views look from and at: the arm and the table from the front right.
WORKSPACE_EYE = (0.5, -0.6, 0.42)
WORKSPACE_TARGET = (-0.12, 0.02, 0.12)
# Tick length of the open-gripper bar's ends (the finger pads), as a fraction of the bar.
PAD_FRACTION = 0.35


class RecordingError(HagbenchError, OSError):
    """The recording cannot be written where the run asks for it."""


@dataclass
class _EngineTally:
    """Running counts behind one engine's /metrics."""

    episodes: int = 0
    grasps: int = 0
    pushes: int = 0
    held: int = 0

    def count(self, record: dict) -> None:
        self.episodes += 1
        if record.get("lifted"):
            self.grasps += 1
            pushes = record.get("pushes", {}).values()
            self.pushes += len(pushes)
            self.held += sum(bool(p["held"]) for p in pushes)


@dataclass
class _ObjectView:
    """What the recorder needs of one object: its scene, its silhouette, its first episode."""

    scene: Scene
    silhouette: object
    first_episode: int
    parts_mesh: rr.Mesh3D = field(repr=False)


class Recorder:
    """Writes a run's recording.rrd from finished episodes.

    A new run writes `path` from scratch. When `path` already exists (a resumed run), the new
    episodes go to a segment file beside it, with the same recording id, and `close()` merges the
    segment into `path` with `rerun rrd merge`; the viewer then shows one recording holding both
    sessions. A segment left by a killed session is merged when the next one opens.

    Args:
        path: Where the recording goes (normally <run dir>/recording.rrd).
        run: The run's run.json contents (backends, robot, objects, candidate sets).
        finished: Records of episodes already in the run's log, counted into the running metrics.

    Raises:
        RecordingError: If the file cannot be created.
    """

    def __init__(self, path: Path, run: dict, finished: Iterable[dict] = ()):
        self.path = Path(path)
        self.backends: tuple[str, ...] = tuple(run["backends"])
        self.robot_name: str = run["robot"]
        self.timing = Timing.from_json(run.get("timing"))
        self.episode_window_s = episode_window_s(self.timing)
        self._episode_of: dict[tuple[str, int], int] = {}
        for name, candidates in run["candidate_sets"].items():
            for c in candidates:
                self._episode_of[(name, c["index"])] = len(self._episode_of)
        self._tallies = {b: _EngineTally() for b in self.backends}
        # Each candidate's records until every engine's is in (a resumed run's earlier ones too).
        self._unpaired: dict[tuple[str, int], dict[str, dict]] = {}
        for record in finished:
            if record["backend"] in self._tallies:
                self._tallies[record["backend"]].count(record)
                self._unpaired.setdefault((record["object"], record["candidate"]), {})[record["backend"]] = record
        sources = [ObjectSource(**s) for s in run["object_sources"]]
        self._objects = self._object_views(sources)
        segment = self.path.with_name(SEGMENT_FILE)
        if segment.exists():
            _merge_into(self.path, segment)
        self._target = segment if self.path.exists() else self.path
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            for file in dict.fromkeys((self.path, self._target)):
                file.open("ab").close()
        except OSError as exc:
            raise RecordingError(f"cannot write the recording {self.path}: {exc.strerror or exc}") from None
        # One id per run, kept in run.json: every session of a resumed run lands in one recording,
        # and two runs opened together stay two. A run.json from before recordings has none.
        recording_id = run.get("recording_id") or str(uuid.uuid5(uuid.NAMESPACE_URL, self.path.resolve().as_uri()))
        self._stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        first = next(iter(self._objects.values())).scene
        visuals = visual_meshes(first.robot)
        self._stream.save(self._target, default_blueprint=default_blueprint(self.backends, show_collision=not visuals))
        self._closed = False
        self._log_static(first, visuals)

    # -- public ------------------------------------------------------------------------------

    def add(self, output: TaskOutput) -> None:
        """Record one finished episode: frames, image, grasp, pushes, outcome, running metrics, and, once
        every engine's episode of its candidate is in, the disagreements between them."""
        record = output.record
        backend, name, index = record["backend"], record["object"], record["candidate"]
        episode = self._episode_of[(name, index)]
        view = self._objects[name]
        self._log_frames(backend, episode, index, view.scene, output.frames)
        self._set_time(episode, index, 0.0)
        if output.image is not None:
            self._log_image(backend, output.image, view, record)
        self._log_outcome(backend, record, episode)
        tally = self._tallies[backend]
        tally.count(record)
        self._stream.log(f"/metrics/grasp_success/{backend}", rr.Scalars(tally.grasps / tally.episodes))
        if tally.pushes:
            self._stream.log(f"/metrics/held_after_push/{backend}", rr.Scalars(tally.held / tally.pushes))
        self._mark_disagreements(record, episode)

    def log_scores(self, backend: str, object_name: str, candidate: int, scores: np.ndarray) -> None:
        """Record the grasp network's scores behind an episode's grasp choice.

        Args:
            backend: The engine the episode ran in.
            object_name: The object, as in run.json.
            candidate: The candidate index the network chose.
            scores: One row per sampled patch, one column per angle bin (128 x 18).

        Raises:
            ValueError: If `scores` is not 128 x 18.
        """
        # Imported here: grasp_net pulls in torch, which a plain benchmark run does not need.
        from grasp_net.patches import N_ANGLE_BINS, N_PATCHES

        scores = np.asarray(scores, dtype=np.float32)
        if scores.shape != (N_PATCHES, N_ANGLE_BINS):
            raise ValueError(f"scores must be {N_PATCHES} x {N_ANGLE_BINS} (patches x angle bins), got {scores.shape}")
        self._set_time(self._episode_of[(object_name, candidate)], candidate, 0.0)
        self._stream.log(f"/{backend}/scores", rr.Tensor(scores, dim_names=("patch", "angle_bin")))

    def log_batch(self, batch: int, loss: float, success_rate: float) -> None:
        """Record one training batch's loss and grasp success rate under /metrics/train."""
        self._stream.set_time("batch", sequence=batch)
        self._stream.log("/metrics/train/loss", rr.Scalars(float(loss)))
        self._stream.log("/metrics/train/success_rate", rr.Scalars(float(success_rate)))

    def close(self) -> None:
        """Finish the file (and merge a resumed session's segment into the recording)."""
        if self._closed:
            return
        self._closed = True
        self._stream.flush()
        self._stream.disconnect()
        if self._target != self.path:
            _merge_into(self.path, self._target)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- static scene ------------------------------------------------------------------------

    def _object_views(self, sources: list[ObjectSource]) -> dict[str, _ObjectView]:
        first = {}
        for (name, _), episode in self._episode_of.items():
            first.setdefault(name, episode)
        views = {}
        for source in sources:
            if source.name in first:
                scene = make_scene(self.robot_name, source.load())
                views[source.name] = _ObjectView(scene, footprint(scene), first[source.name], parts_mesh(scene))
        return views

    def _log_static(self, scene: Scene, visuals: dict[str, trimesh.Trimesh]) -> None:
        camera = scene.camera
        for backend in self.backends:
            log = self._stream.log
            log_static_scene(self._stream, f"/{backend}", scene, visuals)
            # Each object's parts from its first episode on: a run's objects come one after another.
            for view in self._objects.values():
                self._set_time(view.first_episode, 0, 0.0)
                log(f"/{backend}/object/parts", view.parts_mesh)
            # Pinhole convention: x right (world +x), y down (world -y), z forward (world -z).
            log(f"/{backend}/camera", rr.Transform3D(translation=camera.eye, quaternion=[1.0, 0.0, 0.0, 0.0]),
                static=True)
            log(f"/{backend}/camera", rr.Pinhole(focal_length=camera.focal_px, width=camera.size_px,
                                                 height=camera.size_px, image_plane_distance=0.08), static=True)

    # -- per episode -------------------------------------------------------------------------

    def _set_time(self, episode: int, candidate: int, t_s: float) -> None:
        self._stream.set_time("episode", sequence=episode)
        self._stream.set_time("candidate", sequence=candidate)
        self._stream.set_time("sim_time", duration=episode * self.episode_window_s + t_s)

    def _log_frames(self, backend: str, episode: int, candidate: int, scene: Scene, track: Track | None) -> None:
        """Link and object poses, contacts and push arrows, from the parked start to the last push
        (an episode whose plan failed has no frames of its own: only the parked start)."""
        if track is None:
            track = pack([], [link.name for link in scene.robot.links], self.timing)
        send_track(self._stream, f"/{backend}", scene, track, episode * self.episode_window_s,
                   {"episode": episode, "candidate": candidate})

    def _mark_disagreements(self, record: dict, episode: int) -> None:
        """Once every engine's episode of this candidate is in, mark each disagreement between two of
        them, with its mechanism, under /disagreements at its place on the timelines."""
        key = (record["object"], record["candidate"])
        have = self._unpaired.setdefault(key, {})
        have[record["backend"]] = record
        if len(have) < len(self.backends):
            return
        del self._unpaired[key]
        timing = self.timing
        for first, second in engine_pairs(self.backends):
            for disagreement in candidate_disagreements(have[first], have[second]):
                if disagreement.push is None:
                    t_s = timing.settle_s + timing.descend_s
                else:
                    t_s = timing.grasp_s + DIRECTION_NAMES.index(disagreement.push) * push_slot_s(timing)
                self._set_time(episode, record["candidate"], t_s)
                self._stream.log(f"/disagreements/{disagreement.mechanism}",
                                 rr.TextLog(disagreement.sentence(), level=rr.TextLogLevel.WARN))

    def _log_image(self, backend: str, image: np.ndarray, view: _ObjectView, record: dict) -> None:
        log = self._stream.log
        log(f"/{backend}/camera", rr.Image(image).compress(jpeg_quality=JPEG_QUALITY))
        bar, contacts = grasp_overlay(view.scene, view.silhouette, record["grasp"])
        colour = SUCCESS_RGBA if record.get("lifted") else FAILURE_RGBA
        log(f"/{backend}/camera/grasp", rr.LineStrips2D(bar, colors=[colour], radii=[1.2]))
        log(f"/{backend}/camera/grasp_contacts", rr.Points2D(contacts, colors=[CONTACT_RGBA], radii=[3.0]))

    def _log_outcome(self, backend: str, record: dict, episode: int) -> None:
        log = self._stream.log
        pushes = record.get("pushes", {})
        log(f"/{backend}/outcome", rr.TextDocument(outcome_markdown(record, episode), media_type="text/markdown"))
        log(f"/{backend}/outcome/grasp_success", rr.Scalars(float(bool(record.get("lifted")))))
        log(f"/{backend}/outcome/pushes_held", rr.Scalars(float(sum(bool(p["held"]) for p in pushes.values()))))


# -- pure helpers ------------------------------------------------------------------------------


def log_static_scene(stream: rr.RecordingStream, root: str, scene: Scene, visuals: dict[str, trimesh.Trimesh]) -> None:
    """What stays put under one engine's root: the view's axes, the table, the robot's shapes (and
    visual meshes), and the styles of the contacts and the push arrow."""
    robot = scene.robot
    log = stream.log
    log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    half = scene.table.half_extents
    log(f"{root}/table", rr.Boxes3D(half_sizes=[half], centers=[(0.0, 0.0, -half[2])],
                                    colors=[scene.table.rgba], fill_mode="solid"), static=True)
    for link in robot.links:
        rgba = FINGER_RGBA if link.name in robot.finger_links else ROBOT_RGBA
        for archetype in collision_archetypes(link.collisions, rgba):
            log(f"{root}/robot/{link.name}/collision", archetype, static=True)
        if link.name in visuals:
            mesh = visuals[link.name]
            log(f"{root}/robot/{link.name}/visual", rr.Mesh3D(
                vertex_positions=mesh.vertices, triangle_indices=mesh.faces,
                vertex_normals=mesh.vertex_normals, albedo_factor=rgba), static=True)
    log(f"{root}/contacts", rr.Points3D.from_fields(radii=CONTACT_RADIUS_M, colors=CONTACT_RGBA), static=True)
    log(f"{root}/push", rr.Arrows3D.from_fields(colors=ARROW_RGBA, radii=0.004), static=True)


def send_track(stream: rr.RecordingStream, root: str, scene: Scene, track: Track, start_s: float,
               sequences: dict[str, int]) -> None:
    """One episode's frames under one engine's root: link and object poses, contacts and push arrows.

    The first row is the scene as the camera saw it (arm parked, object at rest), from the robot
    model's kinematics; the frames follow on `sim_time` from start_s, each row also at the given
    sequence timelines' values (the episode and candidate of a run, the trial of a check).
    """
    robot = scene.robot
    names = [link.name for link in robot.links]
    times = np.concatenate([[0.0], track.times_s]) + start_s
    n = len(times)

    def indexes(rows: slice | np.ndarray = slice(None)) -> list[rr.TimeColumn]:
        return [*(rr.TimeColumn(name, sequence=np.full(n, value)[rows]) for name, value in sequences.items()),
                rr.TimeColumn("sim_time", duration=times[rows])]

    every_row = indexes()

    def send_poses(path: str, start_position, start_quaternion, positions, quaternions) -> None:
        translation = np.vstack([start_position, positions])
        xyzw = np.vstack([start_quaternion, quaternions])[:, [1, 2, 3, 0]]
        stream.send_columns(path, every_row, rr.Transform3D.columns(translation=translation, quaternion=xyzw))

    parked = robot.forward(scene.park_q, scene.base, robot.finger_open)
    for j, name in enumerate(names):
        send_poses(f"{root}/robot/{name}", parked[name][:3, 3], matrix_to_quat(parked[name][:3, :3]),
                   track.link_positions[:, j], track.link_quaternions[:, j])
    send_poses(f"{root}/object", scene.object_position, scene.object_quaternion,
               track.object_positions, track.object_quaternions)
    stream.send_columns(f"{root}/contacts", every_row, rr.Points3D.columns(
        positions=track.contact_points).partition(np.concatenate([[0], track.contact_counts])))

    # An arrow ending at the object while a push acts; an empty row clears it.
    pushing = np.flatnonzero(track.push_slots >= 0)
    acting = pushing[np.any(track.forces_n[pushing] != 0.0, axis=1)]
    vectors = track.forces_n[acting] * ARROW_M_PER_N
    labels = [f"{DIRECTION_NAMES[track.push_slots[i]]} {np.linalg.norm(track.forces_n[i]):.1f} N" for i in acting]
    stream.send_columns(f"{root}/push", indexes(np.concatenate([[0], pushing + 1])), rr.Arrows3D.columns(
        vectors=vectors, origins=track.object_positions[acting] - vectors, labels=labels,
    ).partition(np.concatenate([[0], np.isin(pushing, acting).astype(int)])))


def default_blueprint(
    backends: tuple[str, ...], show_collision: bool = False, time_panel: rrb.TimePanel | None = None
) -> rrb.Blueprint:
    """The engines' 3D views side by side; below them their camera images, the metrics, outcomes and disagreements.

    Args:
        backends: The engines, left to right.
        show_collision: Show the robot's collision primitives (when its meshes are missing).
        time_panel: The time panel's state (default: collapsed, on the `sim_time` timeline).
    """
    # Both views look at the workspace from the same eye, so that the engines line up.
    eye = rrb.EyeControls3D(position=WORKSPACE_EYE, look_target=WORKSPACE_TARGET, eye_up=(0.0, 0.0, 1.0))
    views_3d = [
        rrb.Spatial3DView(origin=f"/{b}", name=b, eye_controls=eye,
                          contents=["+ $origin/**", "- $origin/camera/**",
                                    *([] if show_collision else ["- $origin/robot/**/collision"])])
        for b in backends
    ]
    cameras = [rrb.Spatial2DView(origin=f"/{b}/camera", name=f"{b} camera") for b in backends]
    outcomes = [rrb.TextDocumentView(origin=f"/{b}/outcome", name=f"{b} outcome") for b in backends]
    disagreements = rrb.TextLogView(origin="/disagreements", name="disagreements")
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(*views_3d),
            rrb.Horizontal(*cameras, rrb.TimeSeriesView(origin="/metrics", name="running metrics"),
                           rrb.Vertical(*outcomes, disagreements), column_shares=[1] * len(cameras) + [1.5, 1.2]),
            row_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        time_panel or rrb.TimePanel(state="collapsed", timeline="sim_time"),
    )


def grasp_overlay(scene: Scene, silhouette, grasp: dict) -> tuple[list[np.ndarray], np.ndarray]:
    """The grasp drawn on the camera image, in pixels, as in the study's figures.

    Returns:
        The open-gripper bar (the closing axis across the open fingers, with a tick at each pad)
        as line strips, and the two points where the closing fingers first meet the object's
        silhouette (none when the bar misses it).
    """
    robot, camera = scene.robot, scene.camera
    top_z = float(scene.obj.footprint_extents[2])
    centre = np.array([grasp["x"], grasp["y"]])
    closing = np.array([math.cos(grasp["theta"]), math.sin(grasp["theta"])])
    across = np.array([-closing[1], closing[0]])
    half_open = robot.finger_gap(robot.finger_open) / 2.0
    ends = [centre - half_open * closing, centre + half_open * closing]
    pad = PAD_FRACTION * half_open
    world_strips = [ends] + [[end - pad * across, end + pad * across] for end in ends]

    def pixels(points) -> np.ndarray:
        return np.array([camera.table_to_pixel(float(x), float(y), top_z) for x, y in points])

    touched = LineString(ends).intersection(silhouette)
    if touched.is_empty:
        return [pixels(s) for s in world_strips], np.zeros((0, 2))
    along = [np.dot(np.asarray(p) - centre, closing) for g in getattr(touched, "geoms", [touched])
             for p in g.coords]
    contacts = [centre + min(along) * closing, centre + max(along) * closing]
    return [pixels(s) for s in world_strips], pixels(contacts)


def outcome_markdown(record: dict, episode: int) -> str:
    """One episode's outcome as the text panel shows it."""
    grasp = "lifted" if record.get("lifted") else f"failed ({record.get('reason', '')})"
    lines = [f"**{record['object']}**, candidate {record['candidate']} (episode {episode}, "
             f"angle bin {record.get('angle_bin')}), {record['backend']}", "", f"grasp: **{grasp}**"]
    pushes = record.get("pushes", {})
    if pushes:
        lines += ["", "| push | force | outcome |", "|---|---|---|"]
        for name in DIRECTION_NAMES:
            if name in pushes:
                push = pushes[name]
                lines.append(f"| {name} | {push['force_n']:.1f} N | {push_label(push)} |")
    return "\n".join(lines)


def parts_mesh(scene: Scene) -> rr.Mesh3D:
    """The object's convex parts as one mesh, each part a shade of the object's colour."""
    base = np.array(scene.obj.rgba[:3])
    vertices, faces, colours = [], [], []
    offset = 0
    for i, part in enumerate(scene.obj.parts):
        shade = 0.75 + 0.25 * (i % 3) / 2.0
        vertices.append(np.asarray(part.vertices))
        faces.append(np.asarray(part.faces) + offset)
        colours.append(np.tile(np.append(np.clip(base * shade, 0, 1), 1.0), (len(part.vertices), 1)))
        offset += len(part.vertices)
    mesh = trimesh.Trimesh(np.vstack(vertices), np.vstack(faces), process=False)
    return rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.faces,
                     vertex_normals=mesh.vertex_normals, vertex_colors=np.vstack(colours))


def collision_archetypes(collisions, rgba) -> list:
    boxes = [c for c in collisions if c.kind == "box"]
    cylinders = [c for c in collisions if c.kind == "cylinder"]
    archetypes = []
    if boxes:
        archetypes.append(rr.Boxes3D(
            half_sizes=[np.array(c.size) / 2.0 for c in boxes], centers=[c.transform[:3, 3] for c in boxes],
            quaternions=[_xyzw(c.transform) for c in boxes], colors=[rgba], fill_mode="solid"))
    if cylinders:
        archetypes.append(rr.Cylinders3D(
            radii=[c.size[0] for c in cylinders], lengths=[c.size[1] for c in cylinders],
            centers=[c.transform[:3, 3] for c in cylinders], quaternions=[_xyzw(c.transform) for c in cylinders],
            colors=[rgba], fill_mode="solid"))
    return archetypes


def _xyzw(transform: np.ndarray) -> np.ndarray:
    return matrix_to_quat(transform[:3, :3])[[1, 2, 3, 0]]


def visual_meshes(robot: RobotModel) -> dict[str, trimesh.Trimesh]:
    """Baxter's visual meshes, each in the frame of the robot link it was merged into (the robot
    model's Link.visuals, read with its URDF). Returns {} where the meshes cannot be read (no
    pycollada, or no mesh files); the recording then shows the collision primitives.
    """
    pieces: dict[str, list[trimesh.Trimesh]] = {}
    try:
        for link in robot.links:
            for visual in link.visuals:
                mesh = trimesh.load(visual.mesh_path, force="mesh")
                if visual.scale is not None:
                    mesh.apply_scale(visual.scale)
                mesh.apply_transform(visual.transform)
                pieces.setdefault(link.name, []).append(mesh)
    except (ImportError, OSError, ValueError, IndexError):
        return {}
    return {name: trimesh.util.concatenate(meshes) for name, meshes in pieces.items()}


def _merge_into(path: Path, segment: Path) -> None:
    """Append a resumed session's segment to the recording (or make it the recording)."""
    if not path.exists():
        segment.replace(path)
        return
    merged = path.with_name(f".{path.name}.merging")
    done = subprocess.run([sys.executable, "-m", "rerun", "rrd", "merge", str(path), str(segment), "-o", str(merged)],
                          capture_output=True, text=True)
    if done.returncode != 0 or not merged.exists():
        merged.unlink(missing_ok=True)
        kept = segment.with_name(f"recording-{uuid.uuid4().hex[:8]}.rrd")
        segment.replace(kept)
        print(f"warning: could not merge the resumed session into {path}; it is in {kept} "
              f"(open both: rerun {path} {kept})", file=sys.stderr)
        return
    merged.replace(path)
    segment.unlink()
