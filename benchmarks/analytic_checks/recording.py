"""recording.rrd of the analytic checks: every engine side by side, one trial after another.

Layout: `/<engine>/...` as in a protocol run's recording (table, robot, object, contacts, push
arrow; benchmarks/protocol_suite/recording.py draws them), the object's parts logged at the start
of each trial (the checks use a box and a cylinder), and `/<engine>/outcome` saying which check,
friction and fraction of the threshold the trial ran, and what the object did. Timelines: `trial`
numbers the trials, the same in every engine; `sim_time` gives each trial a window of its own,
so scrubbing plays every trial in turn, the engines in step.
"""

from __future__ import annotations

import uuid
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from backends.protocol.grasp_and_push import EpisodeResult, Timing
from backends.world.scene import Scene
from benchmarks.analytic_checks.trials import UNITS, Trial
from benchmarks.plumbing.trace import pack
from benchmarks.protocol_suite.recording import (
    APPLICATION_ID,
    episode_window_s,
    log_static_scene,
    parts_mesh,
    send_track,
    visual_meshes,
)

# The checks happen at the world origin, between the floating gripper's pads: look at them closely.
EYE, TARGET = (0.28, -0.32, 0.3), (0.0, 0.0, 0.12)


class ChecksRecorder:
    """Writes the checks' recording from finished trials (`add`)."""

    def __init__(self, path: Path, engines: tuple[str, ...], scene: Scene):
        self.path = Path(path)
        self.window_s = episode_window_s(Timing())
        self._stream = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))
        visuals = visual_meshes(scene.robot)
        self._stream.save(self.path, default_blueprint=blueprint(engines, show_collision=not visuals))
        for engine in engines:
            log_static_scene(self._stream, f"/{engine}", scene, visuals)

    def add(self, index: int, trial: Trial, scene: Scene, result: EpisodeResult) -> None:
        """Record one traced trial: its object, its frames, and what happened."""
        root = f"/{trial.engine}"
        self._stream.set_time("trial", sequence=index)
        self._stream.set_time("sim_time", duration=index * self.window_s)
        self._stream.log(f"{root}/object/parts", parts_mesh(scene))
        self._stream.log(f"{root}/outcome", rr.TextDocument(outcome_markdown(trial), media_type="text/markdown"))
        track = pack(result.trace or [], [link.name for link in scene.robot.links], Timing())
        send_track(self._stream, root, scene, track, index * self.window_s, {"trial": index})

    def close(self) -> None:
        self._stream.flush()
        self._stream.disconnect()


def blueprint(engines: tuple[str, ...], show_collision: bool) -> rrb.Blueprint:
    """The engines' 3D views side by side, each trial's outcome below its engine."""
    eye = rrb.EyeControls3D(position=EYE, look_target=TARGET, eye_up=(0.0, 0.0, 1.0))
    views = [rrb.Spatial3DView(origin=f"/{e}", name=e, eye_controls=eye,
                               contents=["+ $origin/**", *([] if show_collision else ["- $origin/robot/**/collision"])])
             for e in engines]
    outcomes = [rrb.TextDocumentView(origin=f"/{e}/outcome", name=f"{e} outcome") for e in engines]
    return rrb.Blueprint(rrb.Vertical(rrb.Horizontal(*views), rrb.Horizontal(*outcomes), row_shares=[4, 1]),
                         rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(state="expanded", timeline="sim_time"))


def outcome_markdown(trial: Trial) -> str:
    unit, scale = UNITS[trial.check]
    if trial.check == "walk":
        return "\n".join([
            f"**walk**, {trial.engine}, mu {trial.friction:g}",
            "",
            f"{trial.load * scale:.3g} {unit} along the closing axis = {trial.fraction:g} x the reach "
            f"({trial.threshold * scale:.3g} {unit})",
            "",
            f"walked **{trial.measure * scale:.2f} {unit}** across (least for a rigid base "
            f"{trial.detail['front_rim_mm']:.2f}, spinning freely {trial.detail['centre_mm']:.2f}): "
            f"**{trial.outcome}**",
        ])
    return "\n".join([
        f"**{trial.check.replace('_', '-')}**, {trial.engine}, mu {trial.friction:g}",
        "",
        f"load {trial.load * scale:.3g} {unit} = {trial.fraction:g} x the analytic threshold "
        f"({trial.threshold * scale:.3g} {unit})",
        "",
        f"outcome: **{trial.outcome}**",
    ])
