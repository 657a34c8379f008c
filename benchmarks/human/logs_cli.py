"""Summarise the study's human adversary logs: tables on stdout, a JSON file, optional plots.

    python -m benchmarks.human_logs [PATH] [--human-logs DIR] [--json FILE] [--plots DIR]

PATH (or --human-logs, or the HAGBENCH_HUMAN_LOGS variable) is the folder that holds the
study's logs/. The JSON holds per-session, per-object and total push counts, the pilots and
every line the reader skipped; --plots draws one PNG per study session.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from adversaries.human_logs.log_reader import LOGS_ENV_VAR, read_human_logs, resolve_logs_dir
from adversaries.human_logs.log_summary import summarize
from adversaries.human_logs.sessions import HumanLogs, SessionLog
from backends.protocol.pushes import DIRECTION_NAMES
from benchmarks.human.session_writer import read_questionnaires, summarize_questionnaires
from benchmarks.plumbing.cli import OneLineParser, UsageError, run_main
from objects.support.files import write_json

if TYPE_CHECKING:
    from matplotlib.figure import Figure

PROG = "python -m benchmarks.human_logs"
HELD_COLOUR = "tab:green"
SNATCHED_COLOUR = "tab:red"


def build_parser() -> argparse.ArgumentParser:
    """The command line: where the logs are, and where the JSON and plots go."""
    parser = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "path", nargs="?", metavar="PATH",
        help=f"folder that holds the study's logs/ (default: --human-logs, then ${LOGS_ENV_VAR})",
    )
    parser.add_argument("--human-logs", metavar="DIR", help="the same folder, as an option")
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the summary here (atomically)")
    parser.add_argument("--plots", type=Path, metavar="DIR", help="write one PNG per study session here")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: Sequence[str] | None) -> None:
    args = build_parser().parse_args(argv)
    if args.path and args.human_logs and Path(args.path) != Path(args.human_logs):
        raise UsageError(
            f"PATH {args.path} and --human-logs {args.human_logs} differ; give the logs folder once"
        )
    root = resolve_logs_dir(args.path or args.human_logs)
    logs = read_human_logs(root)
    summary = summarize(logs)
    answers = read_questionnaires(root)
    if answers:
        summary["questionnaires"] = summarize_questionnaires(answers)
    print(format_tables(summary))
    if answers:
        print(format_questionnaires(summary["questionnaires"]))
    if args.json is not None:
        write_json_atomically(summary, args.json)
        print(f"\nwrote {args.json}")
    if args.plots is not None:
        written = plot_sessions(logs, args.plots)
        print(f"wrote {len(written)} plots to {args.plots}")


def format_tables(summary: dict[str, Any]) -> str:
    """Readable tables: per study session, per object, in total, the pilots and the read issues."""
    short = {name: name[:3] for name in DIRECTION_NAMES}
    direction_header = " ".join(f"{short[name]:>4}" for name in DIRECTION_NAMES)

    def directions(counts: dict[str, int]) -> str:
        return " ".join(f"{counts[name]:>4}" for name in DIRECTION_NAMES)

    def rate(value: float | None) -> str:
        return "   -" if value is None else f"{100 * value:3.0f}%"

    def number(value: float | None) -> str:
        return "-" if value is None else f"{value:g}"

    lines = [
        "Study sessions (pushes per direction; held = robot kept the object after the push)",
        f"{'session':>7} {'object':<10} {'alpha':>5} {'force':>5} {'down':>4} {'eps':>4} {'lifts':>5} "
        f"{'pushes':>6} {'held':>5}  {direction_header}",
    ]
    for session_id, row in summary["sessions"].items():
        lines.append(
            f"{session_id:>7} {row['object']:<10} {number(row['alpha']):>5} {number(row['force']):>5} "
            f"{number(row['down_force']):>4} {row['episodes']:>4} {row['lifts']:>5} {row['pushes']:>6} "
            f"{rate(row['robot_held_rate']):>5}  {directions(row['by_direction'])}"
        )
    lines += [
        "",
        "Per object",
        f"{'object':<10} {'sessions':>8} {'pushes':>6} {'held':>5}  {direction_header}",
    ]
    for name, row in summary["objects"].items():
        lines.append(
            f"{name:<10} {row['sessions']:>8} {row['pushes']:>6} {rate(row['robot_held_rate']):>5}  "
            f"{directions(row['by_direction'])}"
        )
    total = summary["total"]
    lines.append(
        f"{'total':<10} {total['sessions']:>8} {total['pushes']:>6} {rate(total['robot_held_rate']):>5}  "
        f"{directions(total['by_direction'])}"
    )
    if summary["pilots"]:
        lines += [
            "",
            "Pilot reward logs (no config, so no object or pushes; a run starts where episodes restart at 0)",
            f"{'log':>7} {'episodes':>8} {'runs':>4} {'grasped':>7}  rewards",
        ]
        for session_id, row in summary["pilots"].items():
            rewards = "yes" if row["has_rewards"] else "no (2 columns)"
            lines.append(
                f"{session_id:>7} {row['episodes']:>8} {row['runs']:>4} "
                f"{rate(row['grasp_success_rate']):>7}  {rewards}"
            )
    issues = summary["read_issues"]
    lines += ["", f"Read issues: {len(issues) or 'none'}"]
    for issue in issues:
        where = f"{issue['file']}:{issue['line']}" if issue["line"] is not None else issue["file"]
        lines.append(f"  {where}: {issue['why']}")
    return "\n".join(lines)


# -- the end-of-session answers of this project's keyboard sessions (benchmarks.human.session_writer) --------


def format_questionnaires(summary: dict[str, Any]) -> str:
    """The agreement items' means and answers, Cronbach's alpha over the sessions, the comments."""
    low, high = summary["scale"]
    lines = ["", f"End-of-session answers ({low} strongly disagree .. {high} strongly agree), "
             f"sessions {', '.join(map(str, summary['sessions']))}"]
    for item in summary["items"].values():
        mean = "-" if item["mean"] is None else f"{item['mean']:.2f}"
        lines.append(f"  {item['text']:<55} n {item['n']:>3}  mean {mean:>5}  answers {item['answers']}")
    alpha = summary["cronbach_alpha"]
    if alpha is None:
        lines.append("  Cronbach's alpha: - (needs two or more sessions answering both items, with some spread)")
    else:
        lo, hi = alpha["ci95"]
        lines.append(f"  Cronbach's alpha: {alpha['value']:.3f} [{lo:.3f}, {hi:.3f}] over {alpha['n_sessions']} "
                     "sessions (pingouin)")
    lines += [f"  comment {session_id}: {text}" for session_id, text in summary["comments"].items()]
    return "\n".join(lines)


def write_json_atomically(summary: dict[str, Any], path: Path) -> None:
    """Write `summary` to `path` so that a reader never sees a half-written file.

    Raises:
        UsageError: If the file cannot be written there (no such folder, no permission).
    """
    try:
        write_json(path, summary)
    except OSError as error:
        raise UsageError(f"cannot write {path}: {error.strerror or error}") from None


def plot_sessions(logs: HumanLogs, folder: Path) -> list[Path]:
    """One PNG per study session, `session_<id>.png` in `folder`.

    Raises:
        UsageError: If `folder` cannot be created.
    """
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UsageError(f"cannot create plot folder {folder}: {error.strerror or error}") from None
    written = []
    for session in logs.study_sessions:
        path = folder / f"session_{session.session_id}.png"
        plot_session(session).savefig(path, dpi=110)
        written.append(path)
    return written


def plot_session(session: SessionLog) -> Figure:
    """Pushes over episode index, one row per direction: green where the robot held, red where not.

    Args:
        session: A study session.

    Returns:
        A figure on an Agg canvas: pyplot's global state and display are never touched.
    """
    # Imported only when plots are asked for: matplotlib is most of this command's start-up time.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(9, 3.4))
    FigureCanvasAgg(figure)
    axes = figure.subplots()
    row_of = {name: row for row, name in enumerate(DIRECTION_NAMES)}
    failed = [record.episode for record in session.episodes if not record.grasp_success]
    axes.scatter(failed, [-1] * len(failed), marker="|", color="0.6", s=60, label="grasp failed (no push)")
    outcomes = ((True, HELD_COLOUR, "robot held"), (False, SNATCHED_COLOUR, "human snatched"))
    for kept, colour, label in outcomes:
        chosen = [push for push in session.pushes if push.robot_kept is kept]
        axes.scatter(
            [push.episode for push in chosen],
            [row_of[push.direction.name] for push in chosen],
            color=colour, s=42, label=f"{label} ({len(chosen)})", zorder=3,
        )
    axes.set_yticks([-1, *row_of.values()], ["no lift", *row_of.keys()])
    axes.set_ylim(-1.7, len(DIRECTION_NAMES) - 0.4)
    axes.set_xlim(-1, len(session.episodes))
    axes.set_xlabel("episode")
    axes.grid(axis="x", color="0.92")
    held = session.robot_held_rate
    held_text = "" if held is None else f", robot held {100 * held:.0f}%"
    force_text = "unknown" if session.force_n is None else f"{session.force_n:g}"
    axes.set_title(
        f"session {session.session_id}: {session.object_name} ({session.model_file}), alpha {session.alpha}, "
        f"push {force_text}: {len(session.pushes)} pushes in {len(session.episodes)} episodes{held_text}",
        fontsize=9,
    )
    axes.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    figure.tight_layout()
    return figure


if __name__ == "__main__":
    sys.exit(main())
