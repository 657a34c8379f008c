"""The grasp networks. Importing the package holds torch to one numerical path (grasp_net.numerics)."""

import objects  # noqa: F401 - first: importing it pins numpy's code path before numpy loads
from grasp_net.numerics import pin_torch

pin_torch()
