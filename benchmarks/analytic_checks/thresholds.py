"""The analytic thresholds, derived from the contact model that every engine is given, before any
engine is run. docs/analytic-checks.md writes the derivations out; this module computes them.

The shared model: each pad is a fingertip cylinder (radius r, length L along the fingers) pressed
on the object with the normal force N (half the gripper's force limit: the two fingers share one
drive), Coulomb friction mu with an isotropic cone, and a line contact of uniform pressure N / L,
whose torsional grip about the contact normal is mu * N * L / 4 (`Scene.torsional_friction_m`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from backends.world.scene import GRAVITY

G = -GRAVITY[2]


def slip_force_n(mu: float, grip_n: float, mass_kg: float) -> float:
    """The push along the pads, through the centre of mass, at which a held box slips.

    Two pads give at most 2 mu N of friction in their tangent plane; the push (horizontal) and the
    weight (vertical) share it, so the box holds while sqrt(push^2 + (m g)^2) <= 2 mu N.
    """
    return math.sqrt((2.0 * mu * grip_n) ** 2 - (mass_kg * G) ** 2)


def squeeze_out_offset_m(radius_m: float, tip_radius_m: float, mu: float, grip_n: float, mass_kg: float) -> float:
    """The lateral offset of an upright cylinder's axis from the fingertips' axes beyond which the
    closing pads squeeze it out sideways, while it stands on the table.

    Two parallel upright cylinders (the object's, radius R, and a fingertip's, radius r) touch
    along a line, with the normal along the line between their axes, at the angle theta from the
    closing axis: sin(theta) = e / (R + r) at the offset e. Each finger presses along the closing
    axis with F (the pad's share of the grip). Its contact gives a normal force N and a friction
    force f, tangent in the horizontal plane: along the closing axis N cos(theta) + f sin(theta)
    = F; across it, the two contacts push the cylinder out with 2 (N sin(theta) - f cos(theta)),
    which the table's friction, at most mu m g, resists. With f at its limit mu N, the cylinder is
    squeezed out once F tan(theta - phi) > mu m g / 2, phi = atan(mu), so

        theta* = atan(mu) + atan(mu m g / (2 F)),   e* = (R + r) sin(theta*).

    Every contact of the object has the object's friction mu (the table's too). The cylinder
    cannot escape by turning about its axis: the two contacts' friction torques about it cancel.

    Raises:
        ValueError: If theta* reaches 90 degrees (no offset squeezes the cylinder out).
    """
    theta = math.atan(mu) + math.atan(mu * mass_kg * G / (2.0 * grip_n))
    if theta >= math.pi / 2.0:
        raise ValueError(f"at mu {mu} the table holds {mass_kg} kg against any squeeze of {grip_n} N")
    return (radius_m + tip_radius_m) * math.sin(theta)


@dataclass(frozen=True)
class TwistThreshold:
    """The push at which a box held high twists out of the pads.

    Attributes:
        force_n: The push along the pads, at the centre of mass, at the threshold.
        torque_nm: Its torque about the closing axis there (force times the lever arm).
        pure_torque_nm: The pads' torsional grip with no push force and no weight to carry
            (2 mu N L / 4), for comparison.
    """

    force_n: float
    torque_nm: float
    pure_torque_nm: float


def twist_out_threshold(mu: float, grip_n: float, tip_length_m: float, lever_m: float,
                        mass_kg: float) -> TwistThreshold:
    """The push along the pads, at a lever arm below the pads' line contacts, at which the held
    object starts to turn about the closing axis (or slide).

    Each pad is a line contact of length L (along the fingers, vertical) with uniform pressure
    p = N / L. In the pad's plane (y along the pads, z along the line), a load (F_y, F_z, M) about
    the line's centre is transmitted by friction if and only if, for every direction u = (u_y, u_z,
    u_m), u . load <= mu p * integral over s in [-L/2, L/2] of |(u_y - s u_m, u_z)| ds (the
    support function of the set of loads friction can give: a point's friction is any vector up
    to mu p ds). The two pads share the load equally: per pad (lambda P / 2, m g / 2,
    lambda P h / 2) for a push lambda P at the lever arm h. The threshold is the largest lambda
    that every direction admits, found by minimising over u.
    """
    p = grip_n / tip_length_m
    s = np.linspace(-tip_length_m / 2.0, tip_length_m / 2.0, 801)
    ds = s[1] - s[0]
    push = np.array([0.5, 0.0, 0.5 * lever_m])  # per pad, per newton of push
    weight = np.array([0.0, 0.5 * mass_kg * G, 0.0])

    def support(u: np.ndarray) -> float:
        speed = np.hypot(u[0] - s * u[2], u[1])
        return mu * p * float(np.sum(speed[1:] + speed[:-1]) * ds / 2.0)

    def ratio(angles: np.ndarray) -> float:
        a, b = angles
        u = np.array([math.cos(a) * math.cos(b), math.sin(b), math.sin(a) * math.cos(b) / lever_m])
        along = float(u @ push)
        if along <= 1e-12:
            return math.inf
        return (support(u) - float(u @ weight)) / along

    starts = [(a, b) for a in np.linspace(0.05, math.pi / 2 - 0.05, 7) for b in np.linspace(-1.2, 1.2, 7)]
    best = min(ratio(np.array(x)) for x in starts)
    best_start = min(starts, key=lambda x: ratio(np.array(x)))
    refined = minimize(ratio, np.array(best_start), method="Nelder-Mead",
                       options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 4000})
    force = min(best, float(refined.fun))
    return TwistThreshold(force, force * lever_m, 2.0 * mu * grip_n * tip_length_m / 4.0)
