"""The public human logs' format: file names, line patterns, force-table shape, object names.

One session N of the study (docs/human-sessions.md) is `logs/config/config_logN.txt` (settings, force
table and action legend), `logs/human/human_error_logN.txt` (one line per push) and
`logs/human/human_reward_logN.txt` (one line per episode). The reader (adversaries.human_logs.log_reader)
and the writer of this project's own sessions (benchmarks.human.session_writer) both take the format
from here, so they agree on what a session's files are.
"""

from __future__ import annotations

import re

from backends.protocol.pushes import PUSH_DIRECTIONS
from objects.catalog import STUDY_OBJECTS

CONFIG_FILE = re.compile(r"config_log(\d+)\.txt")
"""A config log's file name; group 1 is the session id."""
ERROR_FILE = re.compile(r"human_error_log(\d+)\.txt")
"""An error (push) log's file name; group 1 is the session id."""
REWARD_FILE = re.compile(r"human_reward_log(\d+)\.txt")
"""A reward (episode) log's file name; group 1 is the session id."""

LEGEND_LINE = re.compile(r"(\d+):(\S+)")
"""A config's action-legend line, `index:name`."""
SETTING_LINE = re.compile(r"([^:]+):\s*(.*)")
"""A config's setting line, `key: value`."""

FORCE_ROWS = 1 + len(PUSH_DIRECTIONS)
"""Rows of a config's force table: one per action index 0..6 (0 = nothing)."""
FORCE_COLUMNS = 6
"""Columns of a force-table row: fx fy fz tx ty tz."""

# The logs name each object by its MuJoCo model file; objects/catalog.py holds the one table
# that maps those names to the project's objects (and why cube.xml is read as the T-shape).
OBJECT_BY_MODEL_FILE: dict[str, str] = {
    spec.study_model_file: spec.name for spec in STUDY_OBJECTS.values() if spec.study_model_file
}
OBJECT_NAMES: tuple[str, ...] = tuple(OBJECT_BY_MODEL_FILE.values())
"""The objects the logs can name, in the catalog's order."""
