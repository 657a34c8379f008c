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
from scipy.integrate import solve_ivp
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
    push = np.array([0.5, 0.0, 0.5 * lever_m])  # per pad, per newton of push
    weight = np.array([0.0, 0.5 * mass_kg * G, 0.0])
    line = _LineContact(mu, grip_n, tip_length_m)

    def ratio(u: np.ndarray) -> float:
        along = float(u @ push)
        return math.inf if along <= 1e-12 else (line.support(u) - float(u @ weight)) / along

    force = line.minimise(ratio, lever_m)
    return TwistThreshold(force, force * lever_m, 2.0 * mu * grip_n * tip_length_m / 4.0)


def lifted_squeeze_offset_m(radius_m: float, tip_radius_m: float, mu: float, grip_n: float, mass_kg: float,
                            tip_length_m: float) -> float:
    """The lateral offset beyond which a lifted upright cylinder, gripped off its axis, leaves the
    pads: squeezed out sideways, slid down, or turned about the closing axis by its weight.

    Off the table, each pad's line contact (normal at theta from the closing axis, sin(theta) =
    e / (R + r)) carries all of it. Across the pads, the two contacts' pushes must cancel:
    N_c sin(theta) = f cos(theta) and N_c cos(theta) + f sin(theta) = F, so the normal force is
    N_c = F cos(theta) and the horizontal friction f = F sin(theta). Each pad also carries half the
    weight, m g / 2, along the line; and the weight, whose line passes d = e R / (R + r) beside the
    line through the two contacts, turns the cylinder about it with m g d, which the pads resist
    with their moments about their normals, M each, whose parts along the closing axis add:
    2 M cos(theta) = m g d. The cylinder holds while each pad's load (f, m g / 2, M) lies in its
    line contact's friction set (the support-function test of `twist_out_threshold`, at the normal
    force N_c); the threshold is the largest offset that does, found by bisection (the load grows
    and N_c shrinks with e).
    """
    weight = mass_kg * G

    def holds(e: float) -> bool:
        sin_t = e / (radius_m + tip_radius_m)
        cos_t = math.sqrt(1.0 - sin_t**2)
        line = _LineContact(mu, grip_n * cos_t, tip_length_m)
        load = np.array([grip_n * sin_t, weight / 2.0, weight * e * radius_m / (radius_m + tip_radius_m) / (2 * cos_t)])
        return line.admits(load)

    return _largest_held(holds, radius_m + tip_radius_m, f"a grip of {grip_n} N per pad at mu {mu} cannot lift "
                         f"{mass_kg} kg")


def pivot_offset_m(mu: float, grip_n: float, contact_length_m: float, mass_kg: float) -> float:
    """The offset along a lifted bar, from its centre of mass to the pads, beyond which its weight
    turns it about the closing axis (or slides it down the pads).

    The pads press on the bar's two flat sides, each along a vertical line of length l: the part of
    the fingertip the bar's height covers, which for a short object is less than the tip's length.
    Off the table, each pad carries half the weight along its line, m g / 2, and half the weight's
    moment about the closing axis, m g e / 2, the weight acting e beside the lines, with no force
    along the pads. The bar holds while that load (0, m g / 2, m g e / 2) lies in the line
    contact's friction set (the support-function test of `twist_out_threshold`, with the line's
    length l); the threshold is the largest e that does, found by bisection. Without weight to
    carry it would be 2 mu N l / 4 / (m g): the pads' torsional grip over the shorter line.
    """
    weight = mass_kg * G
    line = _LineContact(mu, grip_n, contact_length_m)

    def holds(e: float) -> bool:
        return line.admits(np.array([0.0, weight / 2.0, weight * e / 2.0]))

    # The upper bound: twice the offset the torsional grip alone would hold.
    return _largest_held(holds, mu * grip_n * contact_length_m / weight,
                         f"a grip of {grip_n} N per pad at mu {mu} cannot lift {mass_kg} kg")


def _largest_held(holds, high: float, cannot: str) -> float:
    """The largest offset in [0, high] at which `holds` (true up to a threshold, false beyond),
    by bisection; ValueError(cannot) if it does not hold even at 0."""
    low = 0.0
    if not holds(low):
        raise ValueError(cannot)
    for _ in range(40):
        middle = (low + high) / 2.0
        low, high = (middle, high) if holds(middle) else (low, middle)
    return low


class _LineContact:
    """A line contact of length L under the normal force N (uniform pressure N / L) with friction mu:
    the support function of the loads (F along the pad, F along the line, M about the normal) its
    friction can give, and the minimisation over directions the thresholds share."""

    def __init__(self, mu: float, normal_n: float, length_m: float):
        self.length_m = length_m
        self.scale = mu * normal_n / length_m
        self.s = np.linspace(-length_m / 2.0, length_m / 2.0, 801)
        self.ds = self.s[1] - self.s[0]

    def support(self, u: np.ndarray) -> float:
        speed = np.hypot(u[0] - self.s * u[2], u[1])
        return self.scale * float(np.sum(speed[1:] + speed[:-1]) * self.ds / 2.0)

    def direction(self, angles: np.ndarray, arm_m: float) -> np.ndarray:
        a, b = angles
        return np.array([math.cos(a) * math.cos(b), math.sin(b), math.sin(a) * math.cos(b) / arm_m])

    def minimise(self, objective, arm_m: float) -> float:
        """The least of objective(u) over directions u (spherical angles, the moment scaled by
        arm_m), from a grid of starts refined by Nelder-Mead."""
        starts = [np.array((a, b)) for a in np.linspace(-math.pi + 0.05, math.pi - 0.05, 13)
                  for b in np.linspace(-1.4, 1.4, 9)]
        values = [objective(self.direction(x, arm_m)) for x in starts]
        best = starts[int(np.argmin(values))]
        refined = minimize(lambda x: objective(self.direction(x, arm_m)), best, method="Nelder-Mead",
                           options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 4000})
        return min(min(values), float(refined.fun))

    def admits(self, load: np.ndarray) -> bool:
        """Whether friction can give this load: support(u) >= u . load for every direction u."""
        arm = self.length_m / 4.0
        return self.minimise(lambda u: (self.support(u) - float(u @ load)) / float(np.linalg.norm(u)), arm) >= -1e-12


# -- the walk: one finger meets a standing cylinder first ----------------------------------------

WALK_SUPPORTS: dict[str, tuple[float, float]] = {
    "front_rim": (1.0, 0.0),
    "opposite_rim": (1.0, 1.0),
    "centre": (0.0, 0.0),
}
"""Where the cylinder's base bears on the table, for walk_m: (distance from the axis in base
radii, angle as a multiple of theta from the push's direction). The front rim (the base's point
straight ahead of the push) is the least walk any support ahead of the axis gives; the rim point
opposite the contact (where the horizontal force's line leaves the base) and the centre (a base
that spins freely) are shown beside it."""


def walk_m(radius_m: float, tip_radius_m: float, across_m: float, along_m: float,
           support: str = "front_rim") -> float:
    """How far sideways one closing finger rolls an upright cylinder that it meets first, while it
    pushes the cylinder `along_m` along the closing axis to where the other finger meets it.

    The finger (a vertical cylinder of radius r) touches the cylinder (radius R) with the normal n
    at theta from the closing axis, sin(theta) = y / (R + r), y the cylinder's axis across the
    fingertips' axes. The cylinder slides on the table, whose friction acts at the support point
    p of its base. Quasi-statically the finger's force and the table's are equal and opposite and
    share one line, which passes through the contact c and p; p moves along that line (its
    friction opposes its velocity), and while that line lies inside the friction cone about n the
    contact rolls: the cylinder's material at c moves with the finger. Those two conditions give
    its turn rate, omega = V d_y / |p - c| for the line's unit direction d (V the finger's speed),
    and its axis's velocity, V x + omega R (-sin(theta), cos(theta)). The walk is the integral of
    dy/dx = omega R cos(theta) / (V - omega R sin(theta)) over the cylinder's travel along the
    axis. Small theta: front rim dy/dx = theta / 4, the rim opposite the contact theta / 2, the
    centre theta (exact: tan(theta)). Friction does not enter while the contact rolls, which it
    does for every support here while theta / 2 < atan(mu).

    Raises:
        ValueError: If the support is unknown.
    """
    if support not in WALK_SUPPORTS:
        raise ValueError(f"unknown support {support!r}; the supports are {', '.join(WALK_SUPPORTS)}")
    distance, turns = WALK_SUPPORTS[support]
    gap = radius_m + tip_radius_m

    def slope(_x: float, y: np.ndarray) -> np.ndarray:
        theta = math.asin(min(float(y[0]) / gap, 1.0))
        n = np.array([math.cos(theta), math.sin(theta)])
        contact = -radius_m * n
        point = distance * radius_m * np.array([math.cos(turns * theta), math.sin(turns * theta)])
        line = point - contact
        spin_r = radius_m * line[1] / float(line @ line)  # omega R / V
        return np.array([spin_r * n[0] / (1.0 - spin_r * n[1])])

    solved = solve_ivp(slope, (0.0, along_m), [across_m], rtol=1e-10, atol=1e-13)
    return float(solved.y[0, -1]) - across_m


def walk_reach_m(radius_m: float, tip_radius_m: float, across_m: float, open_half_span_m: float) -> float:
    """The largest offset along the closing axis at which the open finger still clears a cylinder
    standing `across_m` across: beyond it the finger would come down on the cylinder.

    open_half_span_m: Distance of each open fingertip's axis from the grasp's centre.
    """
    return open_half_span_m - math.sqrt((radius_m + tip_radius_m) ** 2 - across_m**2)
