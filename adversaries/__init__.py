"""The adversaries that push a held object: simulated, learned, and from the study's human logs."""

import objects  # noqa: F401 - first: importing it pins numpy's code path before numpy loads
