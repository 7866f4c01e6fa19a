"""Analytic surfaces and a fake strip model for the path-strategy tests."""

from __future__ import annotations

from typing import Callable

import numpy as np

from csfc_core.contracts.geometry import Derivatives, Surface
from csfc_core.contracts.interfaces import PathRequest
from csfc_core.contracts.model import Grid
from csfc_core.contracts.region import Region


def _stack(*c):
    return np.stack(np.broadcast_arrays(*c), axis=-1)


class Example1(Surface):
    """The paper's Example 1: a ridge ``z = 10 exp(-40 (2u - 0.5 - v)^2) - 15`` over 100 x 100 mm."""

    domain = ((0.0, 1.0), (0.0, 1.0))

    def derivatives(self, u, v, order=2):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        g = 2 * u - 0.5 - v
        e = np.exp(-40 * g * g)
        z1 = -800 * g * e  # dz/dg
        z2 = -800 * e * (1 - 80 * g * g)  # d2z/dg2
        o, c = np.zeros_like(u), np.full_like(u, 100.0)
        S = _stack(100 * u - 50, 100 * v - 50, 10 * e - 15)
        Su, Sv = _stack(c, o, 2 * z1), _stack(o, c, -z1)
        Suu, Suv, Svv = _stack(o, o, 4 * z2), _stack(o, o, -2 * z2), _stack(o, o, z2)
        return Derivatives(S, Su, Sv, Suu, Suv, Svv)


class Wave(Surface):
    """A smooth non-trivial surface ``z = 5 sin(2 pi u) cos(pi v)`` over 50 x 40 mm (skewed in x)."""

    domain = ((0.0, 1.0), (0.0, 1.0))

    def derivatives(self, u, v, order=2):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        a, b = 2 * np.pi, np.pi
        z = 5 * np.sin(a * u) * np.cos(b * v)
        zu = 5 * a * np.cos(a * u) * np.cos(b * v)
        zv = -5 * b * np.sin(a * u) * np.sin(b * v)
        zuu = -a * a * z
        zuv = -5 * a * b * np.cos(a * u) * np.sin(b * v)
        zvv = -b * b * z
        o = np.zeros_like(u)
        S = _stack(50 * u + 10 * v, 40 * v, z)
        Su, Sv = _stack(50 + o, o, zu), _stack(10 + o, 40 + o, zv)
        return Derivatives(S, Su, Sv, _stack(o, o, zuu), _stack(o, o, zuv), _stack(o, o, zvv))


class FakeStrip:
    """Same method signatures as ``csfc_core.contracts.interfaces.StripModel``; widths from a formula.

    ``width(u, v)`` gives the strip width (mm) for every feed; the best feed
    direction is the constant 3-D vector ``direction`` projected on the
    tangent plane.
    """

    scallop = 0.1  # mm: the widths do not depend on it

    def __init__(self, surface: Surface, width: float | Callable = 2.0, direction=(1.0, 0.0, 0.0)):
        self.surface = surface
        self._width = width if callable(width) else (lambda u, v: np.full(np.shape(u), float(width)))
        self.direction = np.asarray(direction, float)

    def width(self, u, v, feed):
        return self._width(np.asarray(u, float), np.asarray(v, float))

    def halfwidths(self, u, v, feed):
        half = 0.5 * self._width(np.asarray(u, float), np.asarray(v, float))
        return half, half

    def width_uv(self, u, v, du, dv):
        return self._width(np.asarray(u, float), np.asarray(v, float))

    def pass_width_uv(self, u, v, du, dv, min_lead=0.0):
        return self.width_uv(u, v, du, dv)

    def edge_offset(self, u, v, feed, side, edge_kappa, clearance, min_lead=0.0, coarse=False):
        """A ball end's disc of half the strip width: beside the CC point, whatever the edge's bend."""
        half = 0.5 * self._width(np.asarray(u, float), np.asarray(v, float))
        return half + clearance, np.zeros_like(half)

    def footprint_outline(self, u, v, feed, directions: int = 32):
        """A ball end's: the disc of half the strip width about the CC point."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        n = self.surface.normal(u, v)
        f = np.broadcast_to(np.asarray(feed, float), n.shape)
        t = f - np.einsum("...i,...i->...", f, n)[..., None] * n
        t = t / np.linalg.norm(t, axis=-1, keepdims=True)
        left = np.cross(n, t)
        beta = 2 * np.pi * np.arange(directions) / directions
        half = 0.5 * self._width(u, v)[..., None, None]
        return half * (np.cos(beta)[:, None] * t[..., None, :] + np.sin(beta)[:, None] * left[..., None, :])

    def chord(self, uv_a, uv_b):
        a, b = np.asarray(uv_a, float), np.asarray(uv_b, float)
        return np.linalg.norm(self.surface.point(a[..., 0], a[..., 1]) - self.surface.point(b[..., 0], b[..., 1]), axis=-1)

    def spacing_limit(self, uv_a, uv_b):
        m = 0.5 * (np.asarray(uv_a, float) + np.asarray(uv_b, float))
        return self._width(m[..., 0], m[..., 1])

    def footprint_reach(self, u, v):
        """A flat end's: the whole strip width, farther than half of it (no spurs at bare nodes)."""
        return self._width(np.asarray(u, float), np.asarray(v, float))

    def footprint_trail(self, u, v):
        zero = np.zeros(np.shape(np.asarray(u, float)))
        return zero, zero

    def pose(self, u, v, feed):
        """A ball end's, shrunk to its centre: the tip at the CC point, the axis along the normal
        (a turn on the spot moves no tip, so the default turn cost is the paper's: none)."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        zero = np.zeros(u.shape)
        return self.surface.point(u, v), self.surface.normal(u, v), zero, zero

    def best_direction(self, u, v, samples: int = 72):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        n = self.surface.normal(u, v)
        f = self.direction - np.einsum("...i,i->...", n, self.direction)[..., None] * n
        f /= np.linalg.norm(f, axis=-1, keepdims=True)
        return f, self._width(u, v)


def request(surface: Surface, grid: Grid, options=None, strip=None, chord_tolerance: float = 0.01) -> PathRequest:
    """A PathRequest over the whole domain."""
    return PathRequest(
        surface=surface,
        region=Region.whole_domain(surface.domain),
        grid=grid,
        strip=strip if strip is not None else FakeStrip(surface),
        options=dict(options or {}),
        chord_tolerance=chord_tolerance,
        source="test.toml",
    )


def block_mask(rng: np.random.Generator, shape: tuple[int, int], holes: int, phase=(0, 0)) -> np.ndarray:
    """A cell mask whose holes are whole 2x2 blocks of the partition with the given phase."""
    n, m = shape
    mask = np.ones(shape, bool)
    a, b = phase
    for _ in range(holes):
        I = 2 * int(rng.integers(0, max((n - a) // 2, 1))) + a
        J = 2 * int(rng.integers(0, max((m - b) // 2, 1))) + b
        mask[I : I + 2, J : J + 2] = False
    return mask
