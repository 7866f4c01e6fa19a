"""Analytic test surfaces with exact derivatives (no expression plugin needed).

Examples
--------
>>> s = Example1()
>>> [round(float(c), 6) for c in s.point(0.25, 0.0)]
[-25.0, -50.0, -5.0]
"""

from __future__ import annotations

import numpy as np

from csfc_core.contracts.geometry import Derivatives, Surface


def _b(u, v):
    u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
    return u, v, np.zeros_like(u), np.ones_like(u)


class Example1(Surface):
    """The paper's Example 1: x = 100u - 50, y = 100v - 50,
    z = 10 exp(-40 (2u - 0.5 - v)^2) - 15 on the unit square."""

    domain = ((0.0, 1.0), (0.0, 1.0))

    def derivatives(self, u, v, order=2):
        u, v, o, l = _b(u, v)
        q = 2.0 * u - 0.5 - v
        e = np.exp(-40.0 * q * q)
        z = 10.0 * e - 15.0
        zq = -800.0 * q * e
        zqq = (64000.0 * q * q - 800.0) * e
        S = np.stack([100.0 * u - 50.0, 100.0 * v - 50.0, z], -1)
        Su = np.stack([100.0 * l, o, 2.0 * zq], -1)
        Sv = np.stack([o, 100.0 * l, -zq], -1)
        if order < 2:
            return Derivatives(S, Su, Sv)
        Suu = np.stack([o, o, 4.0 * zqq], -1)
        Suv = np.stack([o, o, -2.0 * zqq], -1)
        Svv = np.stack([o, o, zqq], -1)
        return Derivatives(S, Su, Sv, Suu, Suv, Svv)


class Plane(Surface):
    """The plane ``S = (a u, b v, c u + d v)`` over ``[0, 1]^2`` (normal up for a, b > 0)."""

    domain = ((0.0, 1.0), (0.0, 1.0))

    def __init__(self, a=100.0, b=80.0, c=10.0, d=-5.0):
        self.a, self.b, self.c, self.d = a, b, c, d

    def derivatives(self, u, v, order=2):
        u, v, o, l = _b(u, v)
        S = np.stack([self.a * u, self.b * v, self.c * u + self.d * v], -1)
        Su = np.stack([self.a * l, o, self.c * l], -1)
        Sv = np.stack([o, self.b * l, self.d * l], -1)
        Z = np.stack([o, o, o], -1)
        return Derivatives(S, Su, Sv, Z, Z, Z)

    @property
    def area_element(self) -> float:
        return float(np.linalg.norm(np.cross([self.a, 0, self.c], [0, self.b, self.d])))


class Cylinder(Surface):
    """A circular cylinder of radius ``R`` with its axis along x.

    ``concave=True``: the inside (normal towards the axis), a trough;
    otherwise the outside, a ridge. ``u`` is x in mm, ``v`` the angle from
    the bottom (concave) or top (convex) in radians.
    """

    def __init__(self, R=20.0, concave=True, length=100.0, half_angle=1.0):
        self.R, self.concave = R, concave
        self.domain = ((0.0, length), (-half_angle, half_angle))

    def derivatives(self, u, v, order=2):
        u, v, o, l = _b(u, v)
        R = self.R
        if self.concave:
            # Trough: centre line at height R; (y, z) = (R sin v, R - R cos v); n = Su x Sv towards the axis.
            S = np.stack([u, R * np.sin(v), R - R * np.cos(v)], -1)
            Sv = np.stack([o, R * np.cos(v), R * np.sin(v)], -1)
            Svv = np.stack([o, -R * np.sin(v), R * np.cos(v)], -1)
        else:
            # Ridge: centre line at height -R; (y, z) = (R sin v, R cos v - R).
            S = np.stack([u, R * np.sin(v), R * np.cos(v) - R], -1)
            Sv = np.stack([o, R * np.cos(v), -R * np.sin(v)], -1)
            Svv = np.stack([o, -R * np.sin(v), -R * np.cos(v)], -1)
        Su = np.stack([l, o, o], -1)
        Z = np.stack([o, o, o], -1)
        return Derivatives(S, Su, Sv, Z, Z, Svv)


class Sphere(Surface):
    """Inside (concave) of a sphere of radius R centred at (0, 0, R): a bowl.

    (u, v) are (x, y) of the lower hemisphere: z = R - sqrt(R^2 - x^2 - y^2).
    """

    def __init__(self, R=10.0, half=5.0):
        self.R = R
        self.domain = ((-half, half), (-half, half))

    def derivatives(self, u, v, order=2):
        u, v, o, l = _b(u, v)
        R = self.R
        w = np.sqrt(R * R - u * u - v * v)
        S = np.stack([u, v, R - w], -1)
        Su = np.stack([l, o, u / w], -1)
        Sv = np.stack([o, l, v / w], -1)
        w3 = w**3
        Suu = np.stack([o, o, (R * R - v * v) / w3], -1)
        Suv = np.stack([o, o, u * v / w3], -1)
        Svv = np.stack([o, o, (R * R - u * u) / w3], -1)
        return Derivatives(S, Su, Sv, Suu, Suv, Svv)
