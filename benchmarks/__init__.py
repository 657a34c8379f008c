"""The suites, studies and tools built on the lower layers."""

import objects  # noqa: F401 - first: importing it pins numpy's code path before numpy loads
