"""Summary statistics of the human logs: push counts per session, per object and in total.

summarize turns what adversaries.human_logs.log_reader read into one JSON-ready dict, the one that
`python -m benchmarks.human_logs` prints as tables and writes with --json.
"""

from __future__ import annotations

from typing import Any

from adversaries.human_logs.log_format import OBJECT_NAMES
from adversaries.human_logs.sessions import HumanLogs, SessionLog, direction_counts, held_rate


def summarize(logs: HumanLogs) -> dict[str, Any]:
    """Counts per study session, per object and in total, the pilots, and the read issues.

    Returns:
        A JSON-ready dict with keys "logs_dir", "sessions" (by id: object, model_file, alpha,
        force, down_force, episodes, lifts, pushes, by_direction, robot_held_rate), "objects"
        (by name: sessions, session_ids, pushes, by_direction, robot_held_rate), "total"
        (sessions, pushes, by_direction, robot_held_rate), "pilots" (by id: episodes, runs,
        grasp_success_rate, has_rewards) and "read_issues" (file, line, text, why).
    """
    study = logs.study_sessions
    sessions = {
        str(session.session_id): {
            "object": session.object_name,
            "model_file": session.model_file,
            "alpha": session.alpha,
            "force": session.force_n,
            "down_force": session.down_force_n,
            "episodes": len(session.episodes),
            "lifts": session.lift_count,
            "pushes": len(session.pushes),
            "by_direction": session.by_direction,
            "robot_held_rate": session.robot_held_rate,
        }
        for session in study
    }
    objects: dict[str, dict[str, object]] = {}
    for name in OBJECT_NAMES:
        on_object = [session for session in study if session.object_name == name]
        if on_object:
            objects[name] = _pooled(on_object) | {"session_ids": [s.session_id for s in on_object]}
    pilots = {
        str(session.session_id): {
            "episodes": len(session.episodes),
            "runs": session.run_count,
            "grasp_success_rate": session.grasp_success_rate,
            "has_rewards": all(record.reward is not None for record in session.episodes),
        }
        for session in logs.pilots
    }
    read_issues = [
        {"file": str(issue.path), "line": issue.line_no, "text": issue.text, "why": issue.why}
        for issue in logs.issues
    ]
    return {
        "logs_dir": str(logs.root),
        "sessions": sessions,
        "objects": objects,
        "total": _pooled(study),
        "pilots": pilots,
        "read_issues": read_issues,
    }


def _pooled(sessions: list[SessionLog] | tuple[SessionLog, ...]) -> dict[str, object]:
    pushes = [push for session in sessions for push in session.pushes]
    return {
        "sessions": len(sessions),
        "pushes": len(pushes),
        "by_direction": direction_counts(pushes),
        "robot_held_rate": held_rate(pushes),
    }
