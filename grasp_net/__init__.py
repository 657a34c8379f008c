"""The grasp networks. Importing the package holds torch to one numerical path (grasp_net.numerics)."""

from grasp_net.numerics import pin_torch

pin_torch()
