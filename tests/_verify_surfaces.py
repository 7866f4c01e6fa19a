"""Analytic surfaces and hand-built CL paths for the verifier tests."""

from __future__ import annotations

import numpy as np

from csfc_core.contracts.geometry import Derivatives, Surface
from csfc_core.contracts.model import MoveKind, Toolpath
from csfc_core.contracts.region import Region


def _stack(*parts):
    return np.stack(np.broadcast_arrays(*parts), axis=-1)


class Plane(Surface):
    """The plane z = 0 over [0, a] x [0, b] mm (x = u, y = v), normal +z."""

    def __init__(self, a: float = 20.0, b: float = 20.0):
        self.domain = ((0.0, a), (0.0, b))

    def derivatives(self, u, v, order=2):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        o, l = np.zeros_like(u), np.ones_like(u)
        return Derivatives(_stack(u, v, o), _stack(l, o, o), _stack(o, l, o), _stack(o, o, o), _stack(o, o, o), _stack(o, o, o))


class Cylinder(Surface):
    """A cylinder of radius R about the x axis; u = x (mm), v = arc length (mm).

    ``convex=True``: the outside, S = (u, R sin(v/R), R cos(v/R)), normal away
    from the axis. ``convex=False``: the inside of a trough,
    S = (u, R sin(v/R), -R cos(v/R)), normal towards the axis.
    """

    def __init__(self, R: float, convex: bool, length: float = 20.0, arc: float = 12.0):
        self.R, self.convex = R, convex
        self.domain = ((0.0, length), (-arc / 2, arc / 2))

    def derivatives(self, u, v, order=2):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        o, l = np.zeros_like(u), np.ones_like(u)
        R, t = self.R, v / self.R
        c = 1.0 if self.convex else -1.0
        S = _stack(u, R * np.sin(t), c * R * np.cos(t))
        Sv = _stack(o, np.cos(t), -c * np.sin(t))
        Svv = _stack(o, -np.sin(t) / R, -c * np.cos(t) / R)
        return Derivatives(S, _stack(l, o, o), Sv, _stack(o, o, o), _stack(o, o, o), Svv)

    def centre_line_point(self, u, v, offset):
        """Point at distance ``offset`` along the normal from S(u, v)."""
        return self.point(u, v) + offset * self.normal(u, v)


def toolpath(tips, axes, kinds) -> Toolpath:
    """A Toolpath with only the CL data set (CC data filled with the tips)."""
    tips = np.asarray(tips, float)
    axes = np.asarray(axes, float)
    n = len(tips)
    nan2 = np.full((n, 2), np.nan)
    return Toolpath(
        uv=nan2,
        points=tips.copy(),
        normals=axes.copy(),
        feed=np.zeros((n, 3)),
        kinds=np.asarray(kinds, np.int8),
        axes=axes,
        tips=tips,
    )


def passes(ys, x0, x1, z=0.0, axis=(0.0, 0.0, 1.0), points_per_pass=2, linked=True):
    """Parallel straight passes along x at the lateral positions ``ys``, zig-zag.

    Each pass is ``points_per_pass`` CL points from x0 to x1 (alternating
    direction) at height ``z``; with ``linked`` consecutive passes are joined
    by a feed move, else by retract, rapid and plunge via z + 10.
    ``axis`` may be a function of the pass direction (+1 or -1).
    """
    tips, axes, kinds = [], [], []
    for k, y in enumerate(ys):
        direction = 1.0 if k % 2 == 0 else -1.0
        xs = np.linspace(x0, x1, points_per_pass)[:: int(direction)]
        a = np.asarray(axis(direction) if callable(axis) else axis, float)
        a = a / np.linalg.norm(a)
        if k > 0 and not linked:
            last = tips[-1]
            for point, kind in (
                ((last[0], last[1], z + 10.0), MoveKind.RETRACT),
                ((xs[0], y, z + 10.0), MoveKind.RAPID),
            ):
                tips.append(np.array(point, float))
                axes.append(axes[-1])
                kinds.append(kind)
        for j, x in enumerate(xs):
            tips.append(np.array([x, y, z], float))
            axes.append(a)
            first = j == 0
            kinds.append(
                MoveKind.RAPID if (first and k == 0) else MoveKind.PLUNGE if (first and not linked) else MoveKind.FEED
            )
    return toolpath(np.array(tips), np.array(axes), np.array(kinds))


def region_box(u0, u1, v0, v1, domain=None) -> Region:
    return Region([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], domain=domain)
